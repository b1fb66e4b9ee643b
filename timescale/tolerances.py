"""Numerical tolerances used across timescale, in one documented place.

Each constant says what it measures and in which unit.  Code imports the
constant instead of writing the number.
"""

from __future__ import annotations

#: Two consecutive spline waypoints closer than this (joint-space Euclidean
#: distance, rad or m) are treated as duplicates: the path would not move.
DUPLICATE_WAYPOINT_DISTANCE: float = 1e-12

#: Slack allowed when checking a path against the joint position limits
#: (rad or m), so that a waypoint exactly on a limit is accepted.
POSITION_LIMIT_SLACK: float = 1e-9

#: Number of points on which a path is sampled to check it against the joint
#: position limits between waypoints.
PATH_LIMIT_CHECK_POINTS: int = 2001

#: A mass-matrix eigenvalue below this (kg m^2 or kg) at a random configuration
#: means some joint moves no mass: forward dynamics would be singular.
MIN_MASS_MATRIX_EIGENVALUE: float = 1e-10
