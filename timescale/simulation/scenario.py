"""Scenarios as data: a TOML file names the robot, the true plant, the path, the plan
(or a hand-made profile), the controller, the secondary loop and the simulation.

Every key is checked: an unknown key, a missing one or a value of the wrong type
is a :class:`ScenarioError` naming the table and the key.  See
``models/paper-fig5.toml`` for a commented example.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..data import models_dir, read_toml
from ..errors import ScenarioError, TimescaleError

NUM = (int, float)

#: table -> key -> (accepted types, required, default)
SCHEMA: dict[str, dict[str, tuple[tuple, bool, Any]]] = {
    "": {"name": ((str,), True, None), "description": ((str,), False, ""),
         "robot": ((dict,), True, None), "plant": ((dict,), False, {}),
         "path": ((dict,), True, None), "limits": ((dict,), False, {}),
         "planner": ((dict,), False, {}), "profile": ((dict,), False, None),
         "controller": ((dict,), True, None), "loop": ((dict,), True, None),
         "adaptation": ((dict,), False, {}), "simulation": ((dict,), True, None)},
    "robot": {"name": ((str,), True, None), "damping": ((list, *NUM), False, None),
              "torque_limits": ((list, *NUM), False, None)},
    "plant": {"inertia_scale": ((list, *NUM), False, 1.0), "payload_mass": (NUM, False, 0.0),
              "payload_com": ((list,), False, [0.0, 0.0, 0.0]),
              "damping": ((list, *NUM), False, None), "model_error": ((str,), False, "")},
    "path": {"name": ((str,), True, None)},
    "limits": {"torque_scale": (NUM, False, 1.0), "velocity": ((bool,), False, True),
               "acceleration": ((list,), False, None)},
    "planner": {"method": ((str,), False, "phase-plane"), "grid": ((int,), False, 1000)},
    "profile": {"kind": ((str,), True, None), "s": ((list,), True, None),
                "sdot": ((list,), True, None)},
    "controller": {"kind": ((str,), True, None), "kp": ((list, *NUM), True, None),
                   "kv": ((list, *NUM), True, None)},
    "loop": {"algorithm": ((str,), True, None), "alpha": (NUM, False, 20.0),
             "beta": (NUM, False, 1.0), "k": (NUM, False, 4.0), "a": (NUM, False, 0.05),
             "conflict": ((str,), False, "pareto")},
    # Algorithm 3 (timescale.simulation.adaptive.Adaptation): read when [loop] algorithm = "alg3"
    "adaptation": {"period": (NUM, False, 0.05), "headroom": (NUM, False, 0.995),
                   "scales": ((bool,), False, True), "payload_max": (NUM, False, 0.0),
                   "payload_radius": (NUM, False, 0.2), "friction": ((bool,), False, True),
                   "noise_std": (NUM, False, 0.05), "replan_change": (NUM, False, 1e-3),
                   "filter_hz": (NUM, False, None), "torque_jump": (NUM, False, 0.1)},
    "simulation": {"mode": ((str,), False, "continuous"), "dt": (NUM, True, None),
                   "substeps": ((int,), False, 4), "duration": (NUM, True, None),
                   "delay": ((bool,), False, False), "noise_q": (NUM, False, 0.0),
                   "noise_qd": (NUM, False, 0.0), "disturbance": ((list, *NUM), False, None),
                   "disturbance_from": (NUM, False, 0.0),
                   "seed": ((int,), False, 0)},
}


#: Keys an older scenario may hold, and why they are gone.
_RETIRED = {k: "every run ends by one rule (the reference at s = sf and the robot within "
               "timescale.tolerances.END_TOLERANCE_Q of f(sf)); remove the key"
            for k in ("end_tolerance_s", "end_tolerance_q")}


@dataclass(frozen=True)
class Scenario:
    """A validated scenario: ``spec`` holds every table with defaults filled in."""

    name: str
    source: str
    spec: dict[str, Any]

    def table(self, name: str) -> dict[str, Any]:
        return self.spec[name]


def _check_table(where: str, table: dict, schema: dict, file: str) -> dict:
    label = f"[{where}]" if where else "top level"
    out = {}
    for key in table:
        if key in _RETIRED:
            raise ScenarioError(f"{file}: {label} key {key!r} is no longer read: {_RETIRED[key]}")
        if key not in schema:
            raise ScenarioError(f"{file}: {label} has unknown key {key!r} (expected one of "
                                f"{', '.join(sorted(schema))})")
    for key, (types, required, default) in schema.items():
        if key not in table:
            if required:
                raise ScenarioError(f"{file}: {label} misses required key {key!r}")
            out[key] = default
            continue
        value = table[key]
        bad_bool = isinstance(value, bool) and bool not in types
        if not isinstance(value, types) or bad_bool:
            names = "/".join(t.__name__ for t in types)
            raise ScenarioError(f"{file}: {label} key {key!r} is {value!r}, expected {names}")
        out[key] = value
    return out


def load_scenario(name_or_file: str | Path) -> Scenario:
    """Read and validate a scenario by name (``models/<name>.toml``) or file path."""
    key = str(name_or_file)
    file = Path(key)
    if not file.is_file():
        shipped = models_dir() / f"{key.removesuffix('.toml')}.toml"
        if shipped.is_file():
            file = shipped
        else:
            raise ScenarioError(f"scenario {key!r} not found: expected a TOML file or one of "
                                f"{', '.join(scenario_names())}")
    raw = read_toml(file)
    top = _check_table("", raw, SCHEMA[""], file.name)
    spec = {}
    for table, schema in SCHEMA.items():
        if not table:
            continue
        value = top.get(table)
        if value is None:
            if table == "profile":
                spec[table] = None
                continue
            value = {}
        spec[table] = _check_table(table, value, schema, file.name)
    if spec["profile"] is not None and spec["profile"]["kind"] != "piecewise-linear":
        raise ScenarioError(f"{file.name}: [profile] kind {spec['profile']['kind']!r}: "
                            "expected 'piecewise-linear'")
    spec["name"], spec["description"] = top["name"], top["description"]
    return Scenario(top["name"], str(file), spec)


def scenario_names() -> list[str]:
    """Names of the scenarios shipped in ``models/``."""
    return sorted(p.stem for p in models_dir().glob("*.toml"))


def _per_joint(value, n, what, file):
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.size == 1:
        arr = np.full(n, float(arr[0]))
    if arr.shape != (n,):
        raise ScenarioError(f"{file}: {what} has {arr.size} values, expected 1 or {n}")
    return arr


def plant_of(table: dict[str, Any], model, file: str = "scenario"):
    """The true plant of a ``[plant]`` table (validated, defaults filled in): the
    model with its links' inertias scaled, a payload, and its friction replaced."""
    n = model.n
    plant = model.with_scaled_inertia(_per_joint(table["inertia_scale"], n,
                                                 "[plant] inertia_scale", file))
    if table["payload_mass"]:
        plant = plant.with_payload(float(table["payload_mass"]), table["payload_com"])
    if table["damping"] is not None:
        plant = plant.with_friction(_per_joint(table["damping"], n, "[plant] damping", file))
    return plant


def adaptation_of(scenario: Scenario, algorithm: str | None = None):
    """Algorithm 3's :class:`~timescale.simulation.adaptive.Adaptation` from
    ``[adaptation]`` when the run is Algorithm 3 (``algorithm``, else ``[loop] algorithm``,
    is ``"alg3"``), else None."""
    from .adaptive import Adaptation

    if (algorithm or scenario.spec["loop"]["algorithm"]) != "alg3":
        return None
    a = scenario.spec["adaptation"]
    try:
        return Adaptation(**{k: (float(v) if isinstance(v, (int, float))
                                 and not isinstance(v, bool) else v) for k, v in a.items()})
    except TimescaleError as exc:
        raise ScenarioError(f"{Path(scenario.source).name}: [adaptation] {exc}") from exc


def limits_of(spec: dict[str, Any]):
    """The planner's :class:`~timescale.planning.constraints.Limits` of a scenario's
    ``[limits]``."""
    from ..planning.constraints import Limits

    lim = spec["limits"]
    return Limits(torque_scale=float(lim["torque_scale"]), velocity=lim["velocity"],
                  acceleration=lim["acceleration"])


def build(scenario: Scenario, algorithm: str | None = None):
    """Everything a run needs: ``(config, plan or None)``.

    Plans the nominal trajectory with the nominal model unless the scenario gives
    a hand-made ``[profile]``.  ``algorithm`` overrides ``[loop] algorithm``.
    """
    from ..online.controllers import Gains
    from ..online.reference_profile import ReferenceProfile
    from ..online.scaling import RUN_ALGORITHMS, SecondaryLoop
    from ..path.paths import load_path
    from ..planning.planner import plan
    from ..robot.load import load_robot
    from .loop_config import LoopConfig

    spec, file = scenario.spec, Path(scenario.source).name
    r = spec["robot"]
    model = load_robot(r["name"], damping=r["damping"], torque_limits=r["torque_limits"])
    n = model.n
    plant = plant_of(spec["plant"], model, file)
    path = load_path(spec["path"]["name"])
    result = None
    if spec["profile"] is not None:
        profile = ReferenceProfile.piecewise_linear(spec["profile"]["s"],
                                                    spec["profile"]["sdot"])
    else:
        result = plan(model, path, limits_of(spec), method=spec["planner"]["method"],
                      grid=spec["planner"]["grid"])
        profile = ReferenceProfile.from_trajectory(result.trajectory)
    c = spec["controller"]
    gains = Gains.of(c["kp"], c["kv"], n)
    lp = spec["loop"]
    kind = algorithm or lp["algorithm"]
    if kind not in RUN_ALGORITHMS:
        raise ScenarioError(f"scenario {scenario.name!r}: [loop] algorithm {kind!r}: expected "
                            f"one of {', '.join(RUN_ALGORITHMS)}")
    # Algorithm 3 runs over Algorithm 2 (timescale.simulation.adaptive)
    loop = SecondaryLoop("alg2" if kind == "alg3" else kind, float(lp["alpha"]),
                         float(lp["beta"]), float(lp["k"]), float(lp["a"]), lp["conflict"])
    sim = spec["simulation"]
    dist = None if sim["disturbance"] is None else _per_joint(sim["disturbance"], n,
                                                               "[simulation] disturbance", file)
    cfg = LoopConfig(model, plant, path, profile, c["kind"], gains, loop, mode=sim["mode"],
                     dt=float(sim["dt"]), substeps=sim["substeps"], delay=sim["delay"],
                     noise=(float(sim["noise_q"]), float(sim["noise_qd"])), disturbance=dist,
                     disturbance_from=float(sim["disturbance_from"]),
                     name=f"{scenario.name}_{kind}",
                     zero_inertia_eps=None if result is None
                     else result.constraints.zero_inertia_eps[:n])  # the plan's own
    return cfg, result
