"""A plan saved by ``timescale plan --out`` (``.npz``) made ready for ``export-c``: its
sampled loop with the robot and path rebuilt and checked against the saved motion
(:func:`config_from_file`), and for Algorithm 3 the nominal constraints and grid the
re-planner re-uses (:func:`replan_from_file`) and everything
:func:`timescale.export.step.export_c` takes (:func:`adaptive_export`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..errors import TimescaleError
from ..online.estimation import RecursiveEstimator
from ..simulation.loop_config import LoopConfig


def config_from_file(file: str | Path, controller: str, gains: Any, loop: Any,
                     dt: float) -> LoopConfig:
    """The sampled loop of a plan saved as ``.npz`` (``timescale plan --out``): its robot
    (by name, with the saved torque limits and friction) and path rebuilt, the path
    checked against the saved joint table, the saved profile itself."""
    from ..online.reference_profile import ReferenceProfile
    from ..path.paths import ANALYTIC_PATHS, load_path, spline_path
    from ..planning.trajectory import NominalTrajectory
    from ..robot.load import load_robot

    traj = NominalTrajectory.load(file)
    meta = traj.metadata
    try:
        name = meta["robot"]
        limits, damping = meta["robot_torque_limits"], meta["robot_damping"]
    except KeyError as exc:
        raise TimescaleError(f"{str(file)!r} holds no {exc.args[0]!r}: plan it again with "
                             "this version of timescale to export it") from exc
    source = meta.get("robot_source") or name
    robot = load_robot(name if not str(source).endswith(".urdf") else source,
                       torque_limits=limits, damping=damping)
    if meta["path"] in ANALYTIC_PATHS:
        path = load_path(meta["path"])
    elif meta.get("waypoints") is not None:
        path = spline_path(np.asarray(meta["waypoints"]), name=meta["path"])
    else:
        raise TimescaleError(f"{str(file)!r}: path {meta['path']!r} is neither built in nor "
                             "saved with its waypoints")
    table = traj.joint_table
    if table is not None:  # rows: s, then q, ... - the rebuilt path must give the same q
        gap = np.abs(path(table[:, 0])[0] - table[:, 1:1 + robot.n]).max()
        if gap > 1e-9:
            raise TimescaleError(f"{str(file)!r}: the path rebuilt from its waypoints differs "
                                 f"from the saved trajectory by {gap:.3g} (made with other "
                                 "spline options?)")
    gains_obj = gains(robot.n) if callable(gains) else gains
    return LoopConfig(robot, robot, path, ReferenceProfile(traj.profile, True), controller,
                      gains_obj, loop, mode="sampled", dt=dt, name=Path(file).stem)


def adaptive_export(file: str | Path, cfg: LoopConfig, adaptation: Any
                    ) -> tuple[LoopConfig, RecursiveEstimator, tuple[Any, int, float]]:
    """What :func:`export_c` takes for Algorithm 3 from a plan saved as ``.npz`` and its
    loop ``cfg`` (:func:`config_from_file`, Algorithm 2 with computed torque): ``cfg``
    with its model as data and room for a re-plan, the estimator of ``adaptation``
    (:class:`~timescale.simulation.adaptive.Adaptation`) at ``cfg.dt`` with the torque held
    over each sample (the exported step is a digital controller), and the re-planner's
    ``(constraints, grid, headroom)``::

        cfg = config_from_file("plan.npz", "computed-torque", gains, SecondaryLoop("alg2"), dt)
        cfg, estimator, replan = adaptive_export("plan.npz", cfg, Adaptation(payload_max=10))
        export_c(cfg, "out/", estimator, replan)
    """
    from ..simulation.adaptive import adaptive_config

    constraints, grid = replan_from_file(file, cfg)
    cfg = adaptive_config(cfg, grid)
    return (cfg, adaptation.estimator(cfg.model, cfg.dt, held_torque=True),
            (constraints, grid, adaptation.headroom))


def replan_from_file(file: str | Path, cfg: LoopConfig) -> tuple[Any, int]:
    """The nominal plan's constraints and grid, from a plan saved as ``.npz``, for the
    exported re-planner: the limits it was planned under (its metadata), on ``cfg``'s
    robot and path (:func:`config_from_file`)."""
    from ..planning.constraints import Limits, PathConstraints
    from ..planning.trajectory import NominalTrajectory
    from ..projection import project

    meta = NominalTrajectory.load(file).metadata
    extra = meta.get("extra_constraints") or []
    if extra:
        kinds = ", ".join(repr(e.get("kind")) for e in extra)
        raise TimescaleError(f"{str(file)!r} was planned with {kinds} limits, which the "
                             "exported re-planner does not hold: export it with --algorithm "
                             "alg2, or plan it without them")
    try:
        limits, grid = Limits(**meta["limits"]), int(meta["grid"])
    except KeyError as exc:
        raise TimescaleError(f"{str(file)!r} holds no {exc.args[0]!r}: plan it again with "
                             "this version of timescale to export its re-planner") from exc
    return PathConstraints(project(cfg.model, cfg.path), limits), grid
