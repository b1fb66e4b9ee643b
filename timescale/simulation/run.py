"""``simulate()``: a scenario run end to end - plan, closed loop in generated C, metrics.

The run stops at the first time the end condition holds (see
:func:`timescale.simulation.metrics.run_metrics`) or at the scenario's ``duration``,
whichever comes first; it is rolled out in chunks of :data:`CHUNK_SECONDS`
so a run that ends early does not pay for the whole horizon.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import TimescaleError
from ..planning.planner import Plan
from ..tolerances import END_REST_SPEED
from .closed_loop import RunRecord, compiled_step, disturbance_inputs, rollout
from .loop_config import LoopConfig, initial_state
from .metrics import run_ended, run_metrics
from .scenario import Scenario, adaptation_of, build, load_scenario
from .stability import check_stability
from .twin import reference_run

#: Length of one rolled-out chunk (s of simulated time).
CHUNK_SECONDS = 1.0

METRIC_KEYS = ("reached_end", "end_reason", "traversal_time", "reference_arrival_time",
               "plan_traversal_time", "end_error", "max_path_error", "rms_path_error",
               "max_tracking_error", "saturation_fraction", "min_gamma")


@dataclass
class SimulationResult:
    """A finished run: its config, the nominal plan (if planned), the traces and metrics
    (and for Algorithm 3, its :class:`~timescale.simulation.adaptive.AdaptationLog`)."""

    scenario: str
    config: LoopConfig
    plan: Plan | None
    record: RunRecord
    metrics: dict[str, Any]
    adaptation: Any = None  # Algorithm 3's AdaptationLog (estimates, re-plans)

    def summary(self) -> dict[str, Any]:
        """The metrics of ``timescale simulate --json``: :data:`METRIC_KEYS`
        (``plan_traversal_time`` is None for a hand-made profile), and for Algorithm 3
        its ``adaptation`` (final estimate, re-plans and their wall times)."""
        out = {k: self.metrics.get(k) for k in METRIC_KEYS}
        if "adaptation" in self.metrics:
            out["adaptation"] = self.metrics["adaptation"]
        return out

    def save(self, file: str | Path) -> None:
        """Write the traces to ``.npz``, one named array each (:data:`TRACE_UNITS`: ``t``
        (N+1,) and the state traces ``q, qd`` (N+1, n), ``s, sdot, xf`` (N+1,); the
        per-step traces ``tau_cmd, tau`` (N, n), ``sddot, sddot_min, sddot_max, gamma,
        u_s`` (N,)), with ``units`` and ``metrics`` as JSON strings and the scenario name.
        Joint coordinates and torques are in the joints' own units (rad or m, N m or N;
        the lab robot's are volts); ``joint_units`` says which per joint."""
        import json

        rec = self.record
        robot = self.config.plant
        joints = robot.joint_units
        traces = {name: getattr(rec, name) if name != "t" else rec.t for name in TRACE_UNITS}
        q_unit = " or ".join(dict.fromkeys(joints))
        tau_unit = " or ".join(dict.fromkeys({"rad": "N m", "m": "N"}.get(u, u) for u in joints))
        units = {k: v.replace("joint torque", tau_unit).replace("joint", q_unit)
                 for k, v in TRACE_UNITS.items()}
        try:
            np.savez(file, **traces, scenario=self.scenario,
                     joint_names=np.array(robot.joint_names), joint_units=np.array(joints),
                     units=json.dumps(units),
                     metrics=json.dumps({k: v for k, v in self.metrics.items()}))
        except OSError as exc:
            raise TimescaleError(f"cannot write {str(file)!r}: {exc.strerror}") from exc


#: The traces :meth:`SimulationResult.save` writes, with their units ("joint": the joints'
#: own unit, rad, m or the robot's; "joint torque": N m, N or the robot's).
TRACE_UNITS = {
    "t": "s", "q": "joint", "qd": "joint/s", "s": "1 (path parameter)", "sdot": "1/s",
    "xf": "1 (Algorithm 2's filter state, eq. 24)",
    "tau_cmd": "joint torque, commanded", "tau": "joint torque, applied",
    "sddot": "1/s^2", "sddot_min": "1/s^2", "sddot_max": "1/s^2",
    "gamma": "1 (Algorithm 2's gamma, eq. 24)",
    "u_s": "1/s^2 (the secondary loop's path acceleration, eqs. 22-23)"}


def run_config(cfg: LoopConfig, duration: float, seed: int = 0, hold: float = 0.0, *,
               chunk_seconds: float = CHUNK_SECONDS, after_chunk=None,
               twin: bool = False) -> tuple[RunRecord, dict]:
    """Roll the loop out until the run has ended (:func:`timescale.simulation.metrics.run_metrics`:
    the reference at ``sf``, the robot within
    :data:`~timescale.tolerances.END_TOLERANCE_Q` of ``f(sf)``) or ``duration`` (s) has
    passed; return the traces and the metrics.  ``hold`` (s): go on recording that long
    after the run ended (to see the robot settle; the metrics are those of the end).

    ``chunk_seconds``: the length of one rolled-out call.  ``after_chunk(cfg, rec, w,
    ended)``, if given, runs after each call with its record and inputs and whether the
    run has ended, and returns the config and the state to go on from (Algorithm 3
    estimates and re-plans there; the step's structure must stay the same).  ``twin``:
    the plain-Python step (:func:`timescale.simulation.twin.reference_run`) instead of the
    generated C.  A loop whose linearised tracking error grows at its step is refused
    (:func:`timescale.simulation.stability.check_stability`); one that diverges anyway ends
    there, as "diverged" (:func:`timescale.simulation.metrics.diverged_index`)."""
    for what, value in (("duration", duration), ("hold", hold)):
        if not (isinstance(value, (int, float)) and math.isfinite(value)
                and (value > 0 or (what == "hold" and value == 0))):
            raise TimescaleError(f"{what} {value!r}: expected a finite time "
                                 f"{'>= 0' if what == 'hold' else '> 0'} (s)")
    check_stability(cfg)   # a loop whose tracking error grows at its step: refused
    total = int(math.ceil(duration / cfg.dt - 1e-9))
    chunk = max(1, int(round(chunk_seconds / cfg.dt)))
    w_all = disturbance_inputs(cfg, total, seed)
    z0 = initial_state(cfg)
    parts_z, parts_y, done = [z0[None, :]], [], 0
    step = None if twin else compiled_step(cfg)

    def roll(c, steps, z, w=None):
        return reference_run(c, steps, z, w) if twin else rollout(c, steps, z, w, step=step)
    while done < total:
        steps = min(chunk, total - done)
        w = w_all[done:done + steps]
        rec = roll(cfg, steps, parts_z[-1][-1], w)
        parts_z.append(rec.z[1:])
        parts_y.append(rec.y)
        done += steps
        z = np.vstack(parts_z)
        record = RunRecord(z[:, 2 * cfg.n + 3], z, np.vstack(parts_y), cfg.n)
        ended = run_ended(cfg, record)
        if after_chunk is not None:
            cfg, z_next = after_chunk(cfg, rec, w, ended)
            parts_z[-1] = np.vstack([parts_z[-1][:-1], z_next])
        if ended:
            break
    if after_chunk is not None:  # the state it went on from
        z = np.vstack(parts_z)
        record = RunRecord(z[:, 2 * cfg.n + 3], z, np.vstack(parts_y), cfg.n)
    metrics = run_metrics(cfg, record)
    k = metrics["end_index"]
    record = RunRecord(record.t[:k + 1], record.z[:k + 1], record.y[:max(k, 1)], cfg.n)
    extra = int(math.ceil(hold / cfg.dt - 1e-9))
    if extra:
        more = roll(cfg, extra, record.z[-1])
        z = np.vstack([record.z, more.z[1:]])
        record = RunRecord(z[:, 2 * cfg.n + 3], z, np.vstack([record.y, more.y]), cfg.n)
    return record, metrics


def simulate(scenario: Scenario | str | Path, algorithm: str | None = None) -> SimulationResult:
    """Run a scenario (a :class:`Scenario`, a name in ``models/`` or a TOML file)."""
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    cfg, plan = build(scenario, algorithm)
    sim = scenario.spec["simulation"]
    adaptation = adaptation_of(scenario, algorithm)
    log = None
    if adaptation is None:
        record, metrics = run_config(cfg, float(sim["duration"]), sim["seed"])
    else:
        if plan is None:
            raise TimescaleError(f"scenario {scenario.name!r}: Algorithm 3 re-plans, so it "
                                 "needs a planned trajectory, not a hand-made [profile]")
        from .adaptive import run_adaptive

        record, metrics, log = run_adaptive(cfg, plan.constraints, plan.grid, adaptation,
                                            float(sim["duration"]), sim["seed"])
    if plan is not None:
        metrics["plan_traversal_time"] = plan.traversal_time
    metrics["algorithm"] = "alg3" if adaptation is not None else cfg.loop.kind
    return SimulationResult(scenario.name, cfg, plan, record, metrics, log)


def execute(plan: Plan, plant, *, algorithm: str = "alg2", kp=None, kv=None,
            controller: str = "computed-torque", alpha: float = 20.0,
            beta: float = 1.0, k: float = 4.0, a: float = 0.05, dt: float = 1e-3,
            duration: float | None = None, conflict: str = "pareto",
            hold: float = 0.0, parametric_plant: bool = False) -> SimulationResult:
    """Execute a plan on a (true) plant in closed loop, continuous time, generated C.

    Args:
        plan: the nominal plan (its robot is the controller's model).
        plant: the true robot, e.g. ``robot.with_payload(2.0)``.
        algorithm: ``"nominal"``, ``"alg1"`` or ``"alg2"``; ``alpha, beta, k, a`` its constants.
        kp, kv: computed-torque gains (1/s^2, 1/s), or torque gains for feedforward-PD;
            one or one per joint, required (no default suits every robot:
            :data:`~timescale.online.controllers.GAINS_HINT`).
        duration: time limit (default: three times the plan's traversal time).
        conflict: the ``s''`` where the on-line bounds conflict, ``"pareto"`` or the
            paper's ``"paper"`` (:mod:`timescale.online.scaling`).
        hold: keep recording this long (s) after the run ended, to see the robot settle.
        parametric_plant: the plant's inertial parameters, friction and torque limits as
            data of the generated step: one compiled loop for every variant of the
            robot (a study over plants compiles once; each step costs a little more).
    """
    from ..online.controllers import Gains
    from ..online.scaling import SecondaryLoop

    dyn = plan.constraints.dynamics
    arrival = plan.trajectory.arrival_speed()
    if arrival > END_REST_SPEED:
        warnings.warn(f"the plan arrives with the joints moving (up to {arrival:.3g} per s: "
                      "its end speed is not 0): the reference stops at the path's end, and the "
                      "robot brakes there off the plan", RuntimeWarning, stacklevel=2)
    cfg = LoopConfig.from_plan(plan, plant, controller, Gains.required(kp, kv, dyn.robot.n),
                               SecondaryLoop(algorithm, alpha, beta, k, a, conflict), dt=dt,
                               name=f"{dyn.robot.name}_{algorithm}",
                               parametric_plant=parametric_plant)
    horizon = 3 * plan.traversal_time if duration is None else duration
    record, metrics = run_config(cfg, horizon, hold=hold)
    metrics["plan_traversal_time"] = plan.traversal_time
    return SimulationResult(f"{dyn.robot.name} along {dyn.path.name}", cfg, plan, record, metrics)
