"""Sweep specs as data: a base scenario and the axes along which its runs vary.

A spec is a TOML file (see ``models/sweeps/paper-mass.toml``)::

    name = "paper-mass"
    scenario = "paper-fig5"            # the base: a scenario name or file
    batch = 25                          # cases per task (optional)

    [sample]
    mode = "grid"                       # every combination; or "random" (count, seed,
                                        # and cross: axes run with each of their values)

    [axes]
    inertia_scale = { from = 0.8, to = 1.5, num = 8 }   # a range (grid: num points)
    algorithm = ["nominal", "alg1", "alg2"]            # or a list of values

Each axis value replaces one number of the base scenario for that case
(:data:`AXES` says which).  In ``"random"`` mode every case draws each axis
independently: uniformly in a range, or one of a list's values; an axis named in
``[sample] cross`` is not drawn: every draw runs with each of its values (the same
plants for every algorithm, to compare them case by case).  A case is keyed by
a hash of the base scenario's content and its own values (:func:`case_key`), so a
resumed sweep knows which cases it has finished.

Every key is checked before any work starts: an unknown key or axis, an empty range
or list, a value of the wrong type or outside its domain is a :class:`SweepSpecError`
naming the key.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..bounds import SCENARIO_NUMBER_MAX, SWEEP_MAX_CASES
from ..data import read_toml
from ..errors import SweepSpecError, TimescaleError
from ..online.scaling import RUN_ALGORITHMS
from ..simulation.scenario import Scenario, ScenarioError, load_scenario


def _positive(v: float) -> bool:
    return v > 0


def _non_negative(v: float) -> bool:
    return v >= 0


#: axis -> (kind, domain check, what it replaces in the base scenario)
AXES: dict[str, tuple[str, Any, str]] = {
    "inertia_scale": ("number", _positive,
                      "[plant] inertia_scale: factor on every link's mass and inertia"),
    "payload_mass": ("number", _non_negative, "[plant] payload_mass (kg)"),
    "payload_com": ("vector3", None, "[plant] payload_com (m, the last joint's frame)"),
    "friction_scale": ("number", _non_negative, "factor on the plant's viscous friction"),
    "torque_limit_scale": ("number", _positive,
                           "factor on the plant's actuator limits (the scaler keeps the "
                           "model's)"),
    "noise_q": ("number", _non_negative, "[simulation] noise_q (sampled mode)"),
    "noise_qd": ("number", _non_negative, "[simulation] noise_qd (sampled mode)"),
    "delay": ("bool", None, "[simulation] delay (sampled mode)"),
    "algorithm": ("choice", RUN_ALGORITHMS, "[loop] algorithm"),
    "kp": ("number", _positive, "[controller] kp, every joint"),
    "kv": ("number", _non_negative, "[controller] kv, every joint"),
    "alpha": ("number", _non_negative, "[loop] alpha"),
    "beta": ("number", _non_negative, "[loop] beta"),
    "k": ("number", _non_negative, "[loop] k"),
    "a": ("number", _non_negative, "[loop] a"),
}

#: axes that only a sampled base scenario reads
SAMPLED_ONLY = ("noise_q", "noise_qd", "delay")

TOP_KEYS = ("name", "description", "scenario", "batch", "sample", "axes")
SAMPLE_KEYS = {"grid": ("mode",), "random": ("mode", "count", "seed", "cross")}
DEFAULT_BATCH = 25
MAX_CASES = SWEEP_MAX_CASES  # the former name


@dataclass(frozen=True)
class SweepSpec:
    """A validated spec: its base scenario and the cases (axis -> value), in order."""

    name: str
    description: str
    source: str
    scenario: Scenario
    axes: dict[str, Any]
    mode: str
    cases: list[dict[str, Any]]
    batch: int
    draws: list[int] | None = None

    def keys(self) -> list[str]:
        """:func:`case_key` of every case, in order."""
        if self.mode != "random":
            return [case_key(self.scenario, c) for c in self.cases]
        draws = self.draws if self.draws is not None else range(len(self.cases))
        return [case_key(self.scenario, c, i) for i, c in zip(draws, self.cases)]


def case_key(scenario: Scenario, case: dict[str, Any], draw: int | None = None) -> str:
    """A case's identity: a hash of the base scenario's validated content, the case's
    axis values and, for random samples, the draw's number (two draws may pick the same
    values; each is a case of its own) - 16 hex digits."""
    blob = json.dumps({"scenario": scenario.spec, "case": case, "draw": draw},
                      sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _fail(file: str, key: str, message: str) -> SweepSpecError:
    return SweepSpecError(f"{file}: {key} {message}")


def _check_value(file: str, axis: str, value: Any) -> Any:
    kind, domain, _ = AXES[axis]
    where = f"[axes] {axis}"
    if kind == "number":
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not math.isfinite(value):
            raise _fail(file, where, f"has value {value!r}, expected a finite number")
        if abs(value) > SCENARIO_NUMBER_MAX:
            raise _fail(file, where, f"has value {value!r}, expected at most "
                        f"{SCENARIO_NUMBER_MAX:g} in size (timescale.bounds.SCENARIO_NUMBER_MAX)")
        if not domain(value):
            raise _fail(file, where, f"has value {value!r}, expected a number "
                        f"{'> 0' if domain is _positive else '>= 0'}")
        return float(value)
    if kind == "bool":
        if not isinstance(value, bool):
            raise _fail(file, where, f"has value {value!r}, expected true or false")
        return value
    if kind == "choice":
        if value not in domain:
            raise _fail(file, where, f"has value {value!r}, expected one of "
                        f"{', '.join(domain)}")
        return value
    ok = (isinstance(value, list) and len(value) == 3
          and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                  and math.isfinite(v) and abs(v) <= SCENARIO_NUMBER_MAX for v in value))
    if not ok:
        raise _fail(file, where, f"has value {value!r}, expected 3 finite numbers (m)")
    return [float(v) for v in value]


def _axis(file: str, axis: str, raw: Any, mode: str) -> dict[str, Any]:
    """One axis as ``{"values": [...]}`` or ``{"from": a, "to": b[, "num": n]}``."""
    where = f"[axes] {axis}"
    kind = AXES[axis][0]
    if isinstance(raw, list):
        if not raw:
            raise _fail(file, where, "is an empty list: expected at least one value")
        if kind == "vector3" and not isinstance(raw[0], list):
            raw = [raw]  # one com, written as a single 3-vector
        values = [_check_value(file, axis, v) for v in raw]
        seen: set[Any] = set()
        for v in values:
            key = tuple(v) if isinstance(v, list) else v
            if key in seen:
                raise _fail(file, where, f"lists {v!r} twice: expected distinct values "
                            "(each case is run once)")
            seen.add(key)
        return {"values": values}
    if isinstance(raw, dict):
        if kind != "number":
            raise _fail(file, where, "is a range: expected a list of values "
                        f"({AXES[axis][2]})")
        allowed = ("from", "to", "num") if mode == "grid" else ("from", "to")
        for k in raw:
            if k not in allowed:
                raise _fail(file, f"{where}.{k}", f"is not a range key in {mode} mode "
                            f"(expected {', '.join(allowed)})")
        for k in allowed:
            if k not in raw:
                raise _fail(file, where, f"misses {k!r} (a {mode} range is "
                            f"{{{', '.join(f'{a} = ...' for a in allowed)}}})")
        lo, hi = _check_value(file, axis, raw["from"]), _check_value(file, axis, raw["to"])
        if hi < lo:
            raise _fail(file, where, f"is an empty range: from = {lo!r} > to = {hi!r}")
        out = {"from": lo, "to": hi}
        if mode == "grid":
            num = raw["num"]
            if isinstance(num, bool) or not isinstance(num, int) or num < 1:
                raise _fail(file, f"{where}.num", f"is {num!r}, expected an integer >= 1")
            out["num"] = num
        return out
    if isinstance(raw, (str, bool, int, float)):
        return {"values": [_check_value(file, axis, raw)]}
    raise _fail(file, where, f"is {raw!r}: expected a value, a list of values or a range")


def _grid_values(ax: dict[str, Any]) -> list[Any]:
    if "values" in ax:
        return ax["values"]
    return [float(v) for v in np.linspace(ax["from"], ax["to"], ax["num"])]


def _random_cases(axes: dict[str, dict], count: int, seed: int) -> list[dict[str, Any]]:
    rng = np.random.default_rng(seed)
    draws = {}
    for name, ax in axes.items():  # one stream per axis, in the spec's order
        if "values" in ax:
            idx = rng.integers(0, len(ax["values"]), count)
            draws[name] = [ax["values"][i] for i in idx]
        else:
            draws[name] = [float(v) for v in rng.uniform(ax["from"], ax["to"], count)]
    return [{name: draws[name][i] for name in axes} for i in range(count)]


def sweeps_dir() -> Path:
    """The folder of the shipped sweep specs (``models/sweeps/``)."""
    from ..data import models_dir

    return models_dir() / "sweeps"


def sweep_names() -> list[str]:
    """Names of the shipped sweep specs."""
    return sorted(p.stem for p in sweeps_dir().glob("*.toml"))


def load_sweep_spec(file: str | Path) -> SweepSpec:
    """Read and validate a sweep spec (a TOML file, or a name in ``models/sweeps/``)."""
    path = Path(file)
    if not path.is_file():
        shipped = sweeps_dir() / f"{str(file).removesuffix('.toml')}.toml"
        if not shipped.is_file():
            raise SweepSpecError(f"sweep spec {str(file)!r} not found: expected a TOML file "
                                 f"or one of {', '.join(sweep_names())}")
        path = shipped
    name = path.name
    try:
        raw = read_toml(path, "sweep spec")
    except TimescaleError as exc:
        raise SweepSpecError(str(exc)) from exc
    for key in raw:
        if key not in TOP_KEYS:
            raise _fail(name, f"top-level key {key!r}", f"is unknown (expected one of "
                        f"{', '.join(TOP_KEYS)})")
    for key in ("name", "scenario", "axes"):
        if key not in raw:
            raise _fail(name, f"key {key!r}", "is missing")
    for key in ("name", "scenario", "description"):
        if key in raw and not isinstance(raw[key], str):
            raise _fail(name, f"key {key!r}", f"is {raw[key]!r}, expected a string")
    batch = raw.get("batch", DEFAULT_BATCH)
    if isinstance(batch, bool) or not isinstance(batch, int) or batch < 1:
        raise _fail(name, "key 'batch'", f"is {batch!r}, expected an integer >= 1")
    sample = raw.get("sample", {"mode": "grid"})
    if not isinstance(sample, dict):
        raise _fail(name, "[sample]", f"is {sample!r}, expected a table")
    mode = sample.get("mode", "grid")
    if not isinstance(mode, str) or mode not in SAMPLE_KEYS:
        raise _fail(name, "[sample] mode", f"is {mode!r}, expected 'grid' or 'random'")
    for key in sample:
        if key not in SAMPLE_KEYS[mode]:
            raise _fail(name, f"[sample] {key}", f"is not read in {mode} mode (expected "
                        f"{', '.join(SAMPLE_KEYS[mode])})")
    axes_raw = raw["axes"]
    if not isinstance(axes_raw, dict) or not axes_raw:
        raise _fail(name, "[axes]", "is empty: expected at least one axis (one of "
                    f"{', '.join(AXES)})")
    for axis in axes_raw:
        if axis not in AXES:
            raise _fail(name, f"[axes] {axis}", f"is not an axis (expected one of "
                        f"{', '.join(AXES)})")
    axes = {axis: _axis(name, axis, value, mode) for axis, value in axes_raw.items()}
    base_name = raw["scenario"]
    local = path.parent / base_name
    try:
        scenario = load_scenario(local if local.is_file() else base_name)
    except ScenarioError as exc:
        raise _fail(name, "key 'scenario'", f"= {base_name!r}: {exc}") from exc
    sim_mode = scenario.spec["simulation"]["mode"]
    for axis in axes:
        if axis in SAMPLED_ONLY and sim_mode != "sampled":
            raise _fail(name, f"[axes] {axis}", f"needs a sampled base scenario; "
                        f"{scenario.name!r} runs in {sim_mode} mode")
    if mode == "grid":  # counted from the axes' sizes: no value is built before
        sizes = [len(ax["values"]) if "values" in ax else ax["num"] for ax in axes.values()]
        total = math.prod(sizes)
        if total > MAX_CASES:
            raise _fail(name, "[axes]", f"make {total} cases, more than {MAX_CASES} "
                        "(timescale.bounds.SWEEP_MAX_CASES)")
        cases = [dict(zip(axes, combo))
                 for combo in itertools.product(*(_grid_values(ax) for ax in axes.values()))]
    else:
        count, seed = sample.get("count"), sample.get("seed", 0)
        if isinstance(count, bool) or not isinstance(count, int) or not 1 <= count <= MAX_CASES:
            raise _fail(name, "[sample] count", f"is {count!r}, expected an integer in "
                        f"1..{MAX_CASES} (timescale.bounds.SWEEP_MAX_CASES)")
        if isinstance(seed, bool) or not isinstance(seed, int) \
                or not 0 <= seed <= SCENARIO_NUMBER_MAX:
            raise _fail(name, "[sample] seed", f"is {seed!r}, expected an integer from 0 to "
                        f"{SCENARIO_NUMBER_MAX:g} (timescale.bounds.SCENARIO_NUMBER_MAX)")
        cross = sample.get("cross", [])
        if not (isinstance(cross, list) and all(isinstance(c, str) for c in cross)):
            raise _fail(name, "[sample] cross", f"is {cross!r}, expected a list of axis names")
        for c in cross:
            if c not in axes or "values" not in axes[c]:
                raise _fail(name, "[sample] cross", f"names {c!r}: expected an axis of "
                            "[axes] given as a list of values")
        total = count * math.prod(len(axes[c]["values"]) for c in cross)
        if total > MAX_CASES:
            raise _fail(name, "[sample] cross", f"makes {total} cases, more "
                        f"than {MAX_CASES} (timescale.bounds.SWEEP_MAX_CASES)")
        drawn = _random_cases({k: v for k, v in axes.items() if k not in cross}, count, seed)
        combos = list(itertools.product(*(axes[c]["values"] for c in cross)))
        cases = [{**d, **dict(zip(cross, combo))} for d in drawn for combo in combos]
        draws = [i for i in range(count) for _ in combos]
        return SweepSpec(raw["name"], raw.get("description", ""), str(path), scenario, axes,
                         mode, cases, batch, draws)
    return SweepSpec(raw["name"], raw.get("description", ""), str(path), scenario, axes,
                     mode, cases, batch)
