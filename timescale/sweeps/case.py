"""One sweep case, and one batch of them: what a worker process runs.

Per process, the base scenario is built once (its nominal plan, its compiled loops)
and cached by its content; every case then changes only data of the compiled step:
the plant (``LoopConfig(parametric_plant=True)``: inertial parameters, friction,
actuator limits), the gains, the loop's constants and the noise.  The algorithm and
the delay select one of a few compiled steps, built or loaded once per process.
Algorithm 3 (``alg3``) runs :func:`timescale.simulation.adaptive.run_adaptive` with the base
scenario's ``[adaptation]``; its step reads the controller's estimated model as data too.

Each case also records its plant's own minimum time on the path: time ratios are
against that physical limit.  It is the phase-plane sweeps' time
(:func:`timescale.planning.phase_plane.sweep_time`: the tree's parametric projection, the base
scenario's planner limits and grid, the plant's own actuator limits), without the
certification between nodes that ``plan()`` adds (a fifth of the cost; the certified
plan is at most 1e-4 slower, measured 2e-6 to 5e-5).  It is cached per plant within a
process (cases that differ only in the algorithm or the gains share it).

A case that fails (an infeasible plant, a bad combination) is a row with its
``error``, not a failed sweep.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import os
import socket
import time
from typing import Any

import numpy as np

from ..simulation.run import METRIC_KEYS, run_config
from ..simulation.scenario import Scenario, adaptation_of, build, limits_of, plant_of

#: base (config, plan) per scenario content, and plant minimum times per plant
_BASES: dict[str, tuple[Any, Any]] = {}
_MIN_TIMES: dict[str, float | None] = {}
_MIN_TIME_CACHE_SIZE = 4096

#: the metrics columns of a row, with the plant's own minimum time and the ratios
RESULT_KEYS = (*METRIC_KEYS, "plant_min_time", "time_ratio", "reference_time_ratio")


def _scenario_key(scenario: Scenario) -> str:
    from .spec import case_key

    return case_key(scenario, {})


def base(scenario: Scenario):
    """``(config, plan)`` of the base scenario, built once per process."""
    key = _scenario_key(scenario)
    if key not in _BASES:
        _BASES[key] = build(scenario)
    return _BASES[key]


def case_plant(scenario: Scenario, model, case: dict[str, Any]):
    """The true plant of a case: the base ``[plant]`` with the case's values."""
    table = dict(scenario.spec["plant"])
    for key in ("inertia_scale", "payload_mass", "payload_com"):
        if key in case:
            table[key] = case[key]
    plant = plant_of(table, model, scenario.name)
    if case.get("friction_scale", 1.0) != 1.0:
        plant = plant.with_friction(plant.damping * case["friction_scale"])
    if case.get("torque_limit_scale", 1.0) != 1.0:
        plant = plant.with_torque_limits(plant.torque_limits * case["torque_limit_scale"])
    return plant


def case_config(scenario: Scenario, case: dict[str, Any]):
    """The :class:`~timescale.simulation.closed_loop.LoopConfig` of a case (the base's, with the
    plant as data and the case's values), and the base plan."""
    from ..online.controllers import Gains

    cfg, nominal = base(scenario)
    plant = case_plant(scenario, cfg.model, case)
    loop = cfg.loop
    changes = {k: case[k] for k in ("alpha", "beta", "k", "a") if k in case}
    if "algorithm" in case:  # Algorithm 3 runs over Algorithm 2 (run_case)
        changes["kind"] = "alg2" if case["algorithm"] == "alg3" else case["algorithm"]
    loop = dataclasses.replace(loop, **changes)
    kp = np.full(cfg.n, case["kp"]) if "kp" in case else cfg.gains.kp
    kv = np.full(cfg.n, case["kv"]) if "kv" in case else cfg.gains.kv
    noise = (case.get("noise_q", cfg.noise[0]), case.get("noise_qd", cfg.noise[1]))
    cfg = dataclasses.replace(cfg, plant=plant, parametric_plant=True, loop=loop,
                              gains=Gains.of(kp, kv, cfg.n), noise=noise,
                              delay=case.get("delay", cfg.delay),
                              name=f"sweep_{scenario.name}_{loop.kind}")
    return cfg, nominal


def plant_min_time(scenario: Scenario, cfg) -> float | None:
    """The plant's own minimum time along the path (s), None where the path is not
    feasible for it.  Cached by the plant's parameters."""
    from ..errors import TimescaleError
    from ..planning.constraints import PathConstraints
    from ..planning.phase_plane import sweep_time
    from ..projection import project
    from ..simulation.loop_config import plant_parameters

    plant = cfg.plant
    blob = plant_parameters(plant).tobytes()  # what the parametric step reads
    key = _scenario_key(scenario) + hashlib.sha256(blob).hexdigest()
    if key not in _MIN_TIMES:
        if len(_MIN_TIMES) >= _MIN_TIME_CACHE_SIZE:
            _MIN_TIMES.clear()
        try:
            dyn = project(plant, cfg.path, parametric=True)
            _MIN_TIMES[key] = sweep_time(PathConstraints(dyn, limits_of(scenario.spec)),
                                         scenario.spec["planner"]["grid"])
        except TimescaleError:
            _MIN_TIMES[key] = None
    return _MIN_TIMES[key]


def _ratio(a: float | None, b: float | None) -> float | None:
    return None if a is None or b is None or b <= 0 else a / b


def run_case(scenario: Scenario, case: dict[str, Any], seed: int = 0) -> dict[str, Any]:
    """The metrics of one case (:data:`RESULT_KEYS`, and ``error`` when it failed)."""
    out: dict[str, Any] = dict.fromkeys(RESULT_KEYS)
    out["error"] = None
    try:
        cfg, nominal = case_config(scenario, case)
        duration = float(scenario.spec["simulation"]["duration"])
        adaptation = adaptation_of(scenario, case.get("algorithm"))
        if adaptation is None:
            _, metrics = run_config(cfg, duration, seed)
        else:
            from ..simulation.adaptive import run_adaptive

            _, metrics, _ = run_adaptive(cfg, nominal.constraints, nominal.grid, adaptation,
                                         duration, seed)
        out.update({k: metrics.get(k) for k in METRIC_KEYS})
        out["plan_traversal_time"] = None if nominal is None else nominal.traversal_time
        out["plant_min_time"] = plant_min_time(scenario, cfg)
        out["time_ratio"] = _ratio(out["traversal_time"], out["plant_min_time"])
        out["reference_time_ratio"] = _ratio(out["reference_arrival_time"],
                                             out["plant_min_time"])
    except Exception as exc:  # noqa: BLE001 - one failed case must not lose the sweep
        out["error"] = f"{type(exc).__name__}: {exc}"
    for k, v in out.items():  # numpy scalars -> Python (one Parquet type per column)
        if isinstance(v, np.generic):
            out[k] = v.item()
        if isinstance(v, float) and not math.isfinite(v):
            out[k] = None
    return out


def case_seed(key: str) -> int:
    """The noise seed of a case (``run_config(..., seed)``, the row's ``seed``): from its
    key, so reproducible and independent per case."""
    return int(key[:8], 16)


def run_batch(scenario: Scenario,
              cases: list[tuple[str, int, dict[str, Any]]]) -> list[dict[str, Any]]:
    """Run ``(key, index, case)`` triples; one row per case (inputs, metrics, wall time,
    the worker and its library versions)."""
    from ..planning.trajectory import versions as library_versions

    worker = f"{socket.gethostname()}:{os.getpid()}"
    versions = library_versions()
    rows = []
    for key, index, case in cases:
        t0 = time.perf_counter()
        seed = case_seed(key)
        row = {"case_key": key, "case_index": index, **case, "seed": seed}
        row.update(run_case(scenario, case, seed))
        row["wall_time"] = time.perf_counter() - t0
        row["worker"] = worker
        row.update({f"version_{k}": v for k, v in versions.items()})
        rows.append(row)
    return rows
