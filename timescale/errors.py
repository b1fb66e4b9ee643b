"""The exceptions of timescale: one base class, one exit status per kind of failure.

Every error timescale raises is a :class:`TimescaleError` (a ``ValueError``, as bad
input mostly is), with a message that names the bad value and what was expected, and a
``hint`` (what to try).  The command line prints both on one ``error:`` line and exits
with the class's ``exit_code``:

* **2, bad input** - :class:`TimescaleError` itself and :class:`RobotModelError`,
  :class:`PathError`, :class:`ScenarioError`, :class:`SweepSpecError`,
  :class:`SweepError`;
* **3, no trajectory** - :class:`InfeasiblePathError` (the limits admit no motion along
  the path) and :class:`NotAdmissibleError` (the planner cannot make its profile hold the
  limits between grid points);
* **1, a solver or the machine failed** - :class:`SolverError` (IPOPT did not converge),
  :class:`CompilationError` (generated C did not build or load), :class:`SweepIncomplete`
  (batches a cluster could not run); and any other exception, which is a bug.
"""

from __future__ import annotations


class TimescaleError(ValueError):
    """Base class of every error timescale raises; as such, bad input (exit status 2).

    Args:
        message: what is wrong: the bad value and what was expected.
        hint: what to try (default: the class's).
    """

    exit_code: int = 2
    hint: str = ""

    def __init__(self, message: str = "", *, hint: str | None = None) -> None:
        super().__init__(message)
        if hint is not None:
            self.hint = hint


class RobotModelError(TimescaleError):
    """A robot could not be loaded or built: unknown name, bad URDF, missing limits, ..."""

    hint = "'timescale robots' lists the built-in robots; a URDF needs masses, inertias and limits"


class PathError(TimescaleError):
    """A path is malformed or does not fit the robot (dimension, NaN, limits, ...)."""


class ScenarioError(TimescaleError):
    """A scenario file is malformed: the message names the table and key."""

    hint = ("the shipped scenarios (timescale.data.models_dir(), models/ in the repository) "
            "show every table and key")


class SweepSpecError(TimescaleError):
    """A sweep spec is malformed: the message names the key."""

    hint = ("the shipped specs (sweeps/ of timescale.data.models_dir(), models/sweeps/ in "
            "the repository) show every key")


class SweepError(TimescaleError):
    """A sweep cannot start or finish as asked (an output folder in the way, a
    scheduler that does not answer, batches that could not be run)."""


class InfeasiblePathError(TimescaleError):
    """No trajectory satisfies the limits; the message names where, which joint, which bound."""

    exit_code = 3
    hint = "raise the torque limits (--torque-scale), lower the end speeds, or change the path"


class NotAdmissibleError(TimescaleError):
    """The planner could not make its profile hold the limits between grid points (a path
    whose derivatives change faster than the grid can follow); the message says where."""

    exit_code = 3
    hint = "smooth the waypoints or plan with a finer grid (--grid)"


class SolverError(TimescaleError):
    """A numerical solver failed on valid input (IPOPT did not converge, ...)."""

    exit_code = 1
    hint = "the phase-plane planner (--method phase-plane) needs no solver; or try another --grid"


class CompilationError(SolverError):
    """Generated C code could not be built or loaded."""

    hint = ("check the C compiler (CC, TIMESCALE_CFLAGS) and the cache folder "
            "(TIMESCALE_CACHE_DIR); --debug shows the traceback")


class SweepIncomplete(SweepError):
    """Batches the cluster could not run (its workers died more often than Dask allows):
    their cases stay unfinished, for ``--resume``."""

    exit_code = 1
    hint = "run the same command with --resume to finish the unfinished cases"


#: Every exception type, for ``from timescale.errors import *`` and the docs.
__all__ = ["TimescaleError", "RobotModelError", "PathError", "ScenarioError",
           "SweepSpecError", "SweepError", "InfeasiblePathError", "NotAdmissibleError",
           "SolverError", "CompilationError", "SweepIncomplete"]
