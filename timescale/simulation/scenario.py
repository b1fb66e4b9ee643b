"""Scenarios as data: a TOML file names the robot, the true plant, the path, the plan
(or a hand-made profile), the controller, the secondary loop and the simulation.

Every key is checked: an unknown key, a missing one or a value of the wrong type
is a :class:`ScenarioError` naming the table and the key.  See
``models/paper-fig5.toml`` for a commented example.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..bounds import (
    ADAPTATION_MAX_ROUNDS,
    MAX_GRID,
    SCENARIO_NUMBER_MAX,
    SIMULATION_MAX_STEPS,
    SUBSTEPS_MAX,
)
from ..data import models_dir, read_toml
from ..errors import ScenarioError, TimescaleError
from ..tolerances import ROUND_OFF_RELATIVE

#: What a key holds: ``(shape, domain)``.  Shapes: ``str``, ``bool``, ``table``, ``int``,
#: ``number`` (finite, at most SCENARIO_NUMBER_MAX in size), ``joints`` (one number or a
#: flat list of them, one per joint), ``vector3`` (3 numbers), ``list`` (a flat list of
#: numbers).  Domains: ``None`` (any), ``">0"``, ``">=0"``.
STR, BOOL, TABLE = ("str", None), ("bool", None), ("table", None)
NUMBER, POSITIVE, NON_NEGATIVE = ("number", None), ("number", ">0"), ("number", ">=0")

#: table -> key -> (what it holds, required, default)
SCHEMA: dict[str, dict[str, tuple[tuple, bool, Any]]] = {
    "": {"name": (STR, True, None), "description": (STR, False, ""),
         "robot": (TABLE, True, None), "plant": (TABLE, False, {}),
         "path": (TABLE, True, None), "limits": (TABLE, False, {}),
         "planner": (TABLE, False, {}), "profile": (TABLE, False, None),
         "controller": (TABLE, True, None), "loop": (TABLE, True, None),
         "adaptation": (TABLE, False, {}), "simulation": (TABLE, True, None)},
    "robot": {"name": (STR, True, None), "damping": (("joints", ">=0"), False, None),
              "torque_limits": (("joints", ">0"), False, None)},
    "plant": {"inertia_scale": (("joints", ">0"), False, 1.0),
              "payload_mass": (NON_NEGATIVE, False, 0.0),
              "payload_com": (("vector3", None), False, [0.0, 0.0, 0.0]),
              "damping": (("joints", ">=0"), False, None), "model_error": (STR, False, "")},
    "path": {"name": (STR, True, None)},
    "limits": {"torque_scale": (POSITIVE, False, 1.0), "velocity": (BOOL, False, True),
               "acceleration": (("list", ">0"), False, None)},
    "planner": {"method": (STR, False, "phase-plane"), "grid": (("int", ">=4"), False, 1000)},
    "profile": {"kind": (STR, True, None), "s": (("list", None), True, None),
                "sdot": (("list", ">=0"), True, None)},
    "controller": {"kind": (STR, True, None), "kp": (("joints", ">0"), True, None),
                   "kv": (("joints", ">=0"), True, None)},
    "loop": {"algorithm": (STR, True, None), "alpha": (NON_NEGATIVE, False, 20.0),
             "beta": (NON_NEGATIVE, False, 1.0), "k": (NON_NEGATIVE, False, 4.0),
             "a": (NON_NEGATIVE, False, 0.05), "conflict": (STR, False, "pareto")},
    # Algorithm 3 (timescale.simulation.adaptive.Adaptation): read when [loop] algorithm = "alg3"
    "adaptation": {"period": (NUMBER, False, 0.05), "headroom": (NUMBER, False, 0.995),
                   "scales": (BOOL, False, True), "payload_max": (NUMBER, False, 0.0),
                   "payload_radius": (NUMBER, False, 0.2), "friction": (BOOL, False, True),
                   "noise_std": (NUMBER, False, 0.05), "replan_change": (NUMBER, False, 1e-3),
                   "filter_hz": (NUMBER, False, None), "torque_jump": (NUMBER, False, 0.1)},
    "simulation": {"mode": (STR, False, "continuous"), "dt": (POSITIVE, True, None),
                   "substeps": (("int", ">=1"), False, 4), "duration": (POSITIVE, True, None),
                   "delay": (BOOL, False, False), "noise_q": (NON_NEGATIVE, False, 0.0),
                   "noise_qd": (NON_NEGATIVE, False, 0.0),
                   "disturbance": (("joints", None), False, None),
                   "disturbance_from": (NON_NEGATIVE, False, 0.0),
                   "seed": (("int", ">=0"), False, 0)},
}

_SHAPES = {"str": "a string", "bool": "true or false", "table": "a table",
           "int": "an integer", "number": "a finite number",
           "joints": "a finite number or a list of them (one per joint)",
           "vector3": "3 finite numbers (m)", "list": "a list of finite numbers"}
_DOMAINS = {None: "", ">0": " > 0", ">=0": " >= 0", ">=1": " >= 1", ">=4": " >= 4"}


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _value_error(what: tuple, value: Any) -> str | None:
    """Why ``value`` is not what ``what`` (a SCHEMA entry's shape and domain) holds, or
    None when it is."""
    shape, domain = what
    expected = _SHAPES[shape] + _DOMAINS[domain]
    if shape in ("str", "bool", "table"):
        ok = isinstance(value, {"str": str, "bool": bool, "table": dict}[shape])
        return None if ok else expected
    if shape == "int":
        low = int(domain.removeprefix(">="))
        if not (isinstance(value, int) and not isinstance(value, bool) and value >= low):
            return expected
        return None if value <= SCENARIO_NUMBER_MAX else (
            f"{expected}, at most {SCENARIO_NUMBER_MAX:g} (timescale.bounds."
            "SCENARIO_NUMBER_MAX)")
    if shape == "number" or (shape == "joints" and not isinstance(value, list)):
        items = [value]
    else:
        items = value if isinstance(value, list) else None
        if items is None or (shape == "vector3" and len(items) != 3) or not items:
            return expected
    for v in items:
        if not (_is_number(v) and math.isfinite(v)):
            return expected
        if abs(v) > SCENARIO_NUMBER_MAX:
            return (f"{expected}, at most {SCENARIO_NUMBER_MAX:g} in size "
                    "(timescale.bounds.SCENARIO_NUMBER_MAX)")
        if (domain == ">0" and not v > 0) or (domain == ">=0" and not v >= 0):
            return expected
    return None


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


def _shown(value: Any) -> str:
    """``repr(value)``, cut to 80 characters (a value can be a long list)."""
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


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
        why = _value_error(types, value)
        if why is not None:
            raise ScenarioError(f"{file}: {label} key {key!r} is {_shown(value)}, expected "
                                f"{why}")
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
    try:
        raw = read_toml(file, "scenario")
    except ScenarioError:
        raise
    except TimescaleError as exc:  # not UTF-8, not TOML, nested too deep
        raise ScenarioError(str(exc), hint=exc.hint or None) from None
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
    _check_together(spec, file.name)
    spec["name"], spec["description"] = top["name"], top["description"]
    return Scenario(top["name"], str(file), spec)


def _check_together(spec: dict[str, Any], file: str) -> None:
    """The checks of keys that go together: the profile's lists, the planner's grid for
    its method, the simulation's mode, step and length (every size bounded before any
    work: :mod:`timescale.bounds`); a payload's place with its mass."""
    plant = spec["plant"]
    if plant and not plant["payload_mass"] and any(plant["payload_com"]):
        raise ScenarioError(f"{file}: [plant] payload_com = {plant['payload_com']} without a "
                            "payload_mass: expected a mass > 0 (kg) for the payload it places",
                            hint="add payload_mass, or remove payload_com")
    prof = spec["profile"]
    if prof is not None:
        if prof["kind"] != "piecewise-linear":
            raise ScenarioError(f"{file}: [profile] kind {prof['kind']!r}: expected "
                                "'piecewise-linear'")
        s, sdot = prof["s"], prof["sdot"]
        if len(s) != len(sdot) or len(s) < 2:
            raise ScenarioError(f"{file}: [profile] s has {len(s)} values and sdot "
                                f"{len(sdot)}: expected lists of one length >= 2")
        back = next((k for k in range(1, len(s)) if s[k] < s[k - 1]), None)
        if back is not None:
            raise ScenarioError(f"{file}: [profile] s decreases from {s[back - 1]!r} to "
                                f"{s[back]!r} (values {back} and {back + 1}): expected "
                                "non-decreasing values")
    pl = spec["planner"]
    if pl["method"] not in MAX_GRID:
        raise ScenarioError(f"{file}: [planner] method {pl['method']!r}: expected one of "
                            f"{', '.join(MAX_GRID)}")
    if pl["grid"] > MAX_GRID[pl["method"]]:
        raise ScenarioError(f"{file}: [planner] grid {pl['grid']} is more than "
                            f"{MAX_GRID[pl['method']]} cells for {pl['method']} "
                            f"(timescale.bounds.MAX_GRID[{pl['method']!r}])")
    sim = spec["simulation"]
    if sim["mode"] not in ("continuous", "sampled"):
        raise ScenarioError(f"{file}: [simulation] mode {sim['mode']!r}: expected "
                            "'continuous' or 'sampled'")
    if sim["mode"] == "continuous":
        given = [f"{k} = {sim[k]!r}" for k in ("noise_q", "noise_qd") if sim[k]]
        given += ["delay = true"] if sim["delay"] else []
        if given:
            raise ScenarioError(f"{file}: [simulation] {', '.join(given)}: noise and delay "
                                "are read in sampled mode only, and mode is 'continuous'",
                                hint="set [simulation] mode = \"sampled\" (with substeps), "
                                     "or remove the key")
    elif sim["substeps"] > SUBSTEPS_MAX:
        raise ScenarioError(f"{file}: [simulation] substeps {sim['substeps']} is more than "
                            f"{SUBSTEPS_MAX} (timescale.bounds.SUBSTEPS_MAX)")
    dt, duration = float(sim["dt"]), float(sim["duration"])
    if dt > duration:
        raise ScenarioError(f"{file}: [simulation] dt {sim['dt']!r} is longer than duration "
                            f"{sim['duration']!r}: expected a step shorter than the run (s)")
    if spec["loop"]["algorithm"] == "alg3":
        _check_rounds(spec, file)
    per_sample = sim["substeps"] if sim["mode"] == "sampled" else 1
    steps = duration / dt * per_sample
    if steps > SIMULATION_MAX_STEPS:
        times = f" x substeps {per_sample}" if per_sample > 1 else ""
        raise ScenarioError(f"{file}: [simulation] duration {sim['duration']!r} / dt "
                            f"{sim['dt']!r}{times} is {steps:.3g} RK4 steps, more than "
                            f"{SIMULATION_MAX_STEPS} (timescale.bounds.SIMULATION_MAX_STEPS)",
                            hint="a shorter duration or a longer dt")


def scenario_names() -> list[str]:
    """Names of the scenarios shipped in ``models/``."""
    return sorted(p.stem for p in models_dir().glob("*.toml"))


def _per_joint(value, n, what, file):
    """One value per joint (n,) of a validated ``joints`` key (a number or a flat list)."""
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.size == 1:
        arr = np.full(n, float(arr[0]))
    if arr.shape != (n,):
        raise ScenarioError(f"{file}: {what} has {arr.size} values, expected 1 or {n}")
    return arr


def _check_covers(s: list, path, file: str) -> None:
    """A hand-made profile's ``s`` runs from the path's ``s0`` to its ``sf`` (equal within
    :data:`~timescale.tolerances.ROUND_OFF_RELATIVE` of the path's length)."""
    tol = ROUND_OFF_RELATIVE * (path.sf - path.s0)
    if abs(s[0] - path.s0) > tol or abs(s[-1] - path.sf) > tol:
        raise ScenarioError(f"{file}: [profile] s runs from {s[0]!r} to {s[-1]!r}: expected "
                            f"the interval of path {path.name!r}, from {path.s0!r} to "
                            f"{path.sf!r}", hint="start s at the path's s0 and end it at its sf")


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
    a, file = scenario.spec["adaptation"], Path(scenario.source).name
    _check_rounds(scenario.spec, file)
    try:
        return Adaptation(**{k: (float(v) if isinstance(v, (int, float))
                                 and not isinstance(v, bool) else v) for k, v in a.items()})
    except TimescaleError as exc:
        raise ScenarioError(f"{file}: [adaptation] {exc}") from exc


def _check_rounds(spec: dict[str, Any], file: str) -> None:
    """Algorithm 3 estimates and re-plans once a ``period`` (once a sample at most): at
    most :data:`~timescale.bounds.ADAPTATION_MAX_ROUNDS` rounds in ``duration``."""
    sim, period = spec["simulation"], spec["adaptation"]["period"]
    rounds = float(sim["duration"]) / max(float(period), float(sim["dt"]))
    if rounds > ADAPTATION_MAX_ROUNDS:
        raise ScenarioError(f"{file}: [simulation] duration {sim['duration']!r} / "
                            f"[adaptation] period {period!r} is {rounds:.3g} re-plans of "
                            f"Algorithm 3, more than {ADAPTATION_MAX_ROUNDS} (timescale."
                            "bounds.ADAPTATION_MAX_ROUNDS)", hint="a longer period")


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
        _check_covers(spec["profile"]["s"], path, file)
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
