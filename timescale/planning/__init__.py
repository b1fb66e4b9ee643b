"""Minimum-time planning along a path: the constraints as objects emitting rows of one
coefficient form (:mod:`.constraint_kinds`, :mod:`.constraints`), the phase-plane
planner (:mod:`.phase_plane`: grid and rounds; :mod:`.phase_sweeps`: the MVC and the
sweeps; :mod:`.assembly`: the profile's cells; :mod:`.core`: the C library they call,
built at install), its certification between the nodes (:mod:`.admissibility`) and back-off
(:mod:`.margins`), the collocation cross-check (:mod:`.collocation`), the profile and
the nominal trajectory (:mod:`.profile`, :mod:`.trajectory`), the independent re-check
(:mod:`.recheck`) and :func:`~.planner.plan`.

May import: :mod:`timescale.projection`, :mod:`timescale.robot`, :mod:`timescale.path`,
:mod:`timescale.codegen` and the base modules.
"""
