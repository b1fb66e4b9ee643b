"""timescale: torque-limited path following by on-line trajectory time scaling.

The public API is re-exported here lazily, so that ``import timescale`` (and the
CLI's ``--help``) does not import CasADi or Pinocchio until they are needed.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

__version__ = "0.1.0"

_EXPORTS = {
    "load_robot": "timescale.robot.load",
    "robot_names": "timescale.robot.load",
    "Robot": "timescale.robot.model",
    "JointLimits": "timescale.robot.model",
    "JointPath": "timescale.path.paths",
    "Path": "timescale.path.paths",
    "load_path": "timescale.path.paths",
    "spline_path": "timescale.path.paths",
    "path_names": "timescale.path.paths",
    "project": "timescale.projection",
    "ProjectedDynamics": "timescale.projection",
    "plan": "timescale.planning.planner",
    "replan": "timescale.planning.replanner",
    "Limits": "timescale.planning.constraints",
    "simulate": "timescale.simulation.run",
    "execute": "timescale.simulation.run",
    "compile_function": "timescale.codegen.compile",
    "compile_functions": "timescale.codegen.compile",
    "TimescaleError": "timescale.errors",
    "RobotModelError": "timescale.errors",
    "PathError": "timescale.errors",
    "ScenarioError": "timescale.errors",
    "SweepSpecError": "timescale.errors",
    "SweepError": "timescale.errors",
    "InfeasiblePathError": "timescale.errors",
    "NotAdmissibleError": "timescale.errors",
    "SolverError": "timescale.errors",
    "CompilationError": "timescale.errors",
    "SweepIncomplete": "timescale.errors",
}

__all__ = sorted(_EXPORTS) + ["__version__"]


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'timescale' has no attribute {name!r}")
    return getattr(import_module(module), name)
