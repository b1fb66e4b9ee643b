"""The robot model: rigid-body algorithms as CasADi SX over a Pinocchio kinematic tree
(:mod:`.rigid_body`, :mod:`.spatial`), the :class:`~.model.Robot` with its limits and
friction (:mod:`.model`), URDF and built-in robots and :func:`~.load.load_robot`, and the
inverse dynamics linear in the inertial parameters (:mod:`.regressor`).

May import: :mod:`timescale.codegen` and the base modules (errors, tolerances, data).
"""
