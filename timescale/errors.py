"""The exceptions of timescale.

Every error caused by bad input is a :class:`TimescaleError` (a ``ValueError``),
with a message that names the bad value and what was expected.  Subclasses say
which stage refused the input.
"""

from __future__ import annotations


class TimescaleError(ValueError):
    """Base class of every error timescale raises for bad input or an infeasible problem."""


class RobotModelError(TimescaleError):
    """A robot could not be loaded or built: unknown name, bad URDF, missing limits, ..."""


class PathError(TimescaleError):
    """A path is malformed or does not fit the robot (dimension, NaN, limits, ...)."""


class CompilationError(TimescaleError):
    """Generated C code could not be built or loaded."""


class NotAdmissibleError(TimescaleError):
    """The planner could not make its profile hold the limits between grid points (a path
    whose derivatives change faster than the grid can follow); the message says where."""
