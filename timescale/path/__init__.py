"""The geometric path ``q = f(s)``: :class:`~.paths.JointPath` with exact ``f', f''``, the
built-in and CSV paths, and C2 cubic splines (:mod:`.spline`).

May import: :mod:`timescale.codegen` and the base modules (not :mod:`timescale.robot`: a
path knows only its joint count and is checked against a robot by the projection).
"""
