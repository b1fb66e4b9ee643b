"""Algorithm 3: on-line model adaptation and re-planning, with Algorithm 2 under it.

Algorithm 2 buys path accuracy with time: it never learns the robot it drives.
Algorithm 3 does, every ``period`` seconds of the loop:

1. **estimate** the model error from the measured motion and the torque the controller
   commanded (clipped to the actuators' limits: what it knows was applied), with the
   recursive least squares of :mod:`timescale.online.estimation` - fed sample by sample
   (:meth:`~timescale.online.estimation.RecursiveEstimator.feed`), so the estimate lags the
   loop by one sample and one period - and make it a rigid body
   (:meth:`~timescale.online.error_model.ParameterMap.physical`: a payload's centre of mass
   within its radius, its inertia positive; else the estimated mass matrix may lose
   its definiteness and the computed-torque loop diverge);
2. **adopt** the estimate in the controller: the generated step reads its model's
   inertial parameters and friction as data (``LoopConfig.model_parameters``), so the
   computed-torque law and the on-line bounds ``b1, b2`` use the estimated robot;
3. **re-plan** the rest of the path from the reference's current ``(s, s')`` with the
   estimated model (:class:`~timescale.planning.replanner.Replanner`: the phase-plane
   sweeps on the plan's own grid from ``s`` on, the torque limits times ``headroom``),
   and hand the new profile to the step as data (``LoopConfig.profile_capacity`` fixes
   the table's size, so one compiled step reads every re-plan); Algorithm 2's filter
   state restarts (``x_f = 0``: the new profile starts where the reference is).  A
   re-plan happens only when the estimate has moved by more than ``replan_change``
   prior standard deviations since the last.

Algorithm 2's gamma filter stays under it as the safety net: between re-plans, and
wherever the estimate is still wrong, it scales the profile so that the torques stay
in their limits.  ``headroom`` below 1 leaves it room: a profile planned at the full
limits rides them, and every model error left pushes the reference off its time law
(measured on the paper's case with the exact model: 1.0010x the minimum time at the
full limits, 1.0026x with 0.995, and path error 2.6e-4 against 1e-10).

The 1 kHz loop is the generated C step (:func:`timescale.simulation.closed_loop.rollout`, one call
per period); the estimator and the re-planner run between the calls, at the rate
``1 / period`` (20 Hz by default), as a real controller would run them beside its
servo loop.  :func:`run_adaptive` with ``twin=True`` runs the same loop with the
plain-Python step (:func:`timescale.simulation.twin.reference_run`) instead.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import TimescaleError
from ..online.error_model import ParameterMap
from ..online.estimation import RecursiveEstimator
from ..online.reference_profile import ReferenceProfile
from ..planning.constraints import PathConstraints
from ..planning.phase_plane import InfeasiblePathError
from ..planning.replanner import Replanner
from ..robot.regressor import inertial_parameters
from .closed_loop import RunRecord
from .loop_config import LoopConfig, model_parameters
from .loop_data import capacity
from .run import run_config

#: cells of a re-plan's profile table, per cell of the plan's grid (crossings add cells)
PROFILE_CAPACITY_FACTOR = 2
#: the estimator's low-pass corner (Hz) unless the loop samples slower than five times it
DEFAULT_FILTER_HZ = 50.0
#: the re-plans' factor on the torque limits (Algorithm 2's room under them)
DEFAULT_HEADROOM = 0.995


@dataclass(frozen=True)
class Adaptation:
    """Algorithm 3's settings.

    Attributes:
        period: time between two estimate-and-re-plan rounds (s).
        headroom: factor on the torque limits of the re-planned profiles (<= 1).
        scales: estimate an inertia scale per link; ``payload_max`` (kg) > 0: estimate a
            payload on the last link (mass, centre of mass within ``payload_radius`` m,
            inertia); ``friction``: an added viscous friction per joint
            (:meth:`~timescale.online.error_model.ParameterMap.of`; on by default: an unmodelled
            friction error otherwise lands in the inertias - measured, ur5 with damping
            2.0 against the model's 0.5: 1.46x its minimum time and a negative payload
            inertia, against 1.002x with it).
        noise_std: the torque noise the estimator expects (N m).
        replan_change: re-plan when the estimate has moved by more than this many prior
            standard deviations (any entry) since the last re-plan.
        filter_hz, torque_jump: the estimator's low-pass corner (Hz; default 50 Hz, or a
            fifth of the loop's sampling rate where that is lower) and the torque step
            (fraction of the limit) after which it holds off
            (:class:`~timescale.online.estimation.RecursiveEstimator`).  Higher than the
            estimator's defaults (20 Hz, 0.02), which suit a noisy measured ``q'``: an
            estimate 75 ms late lets a wrong model drive the fastest part of a UR5 plan
            (measured, 8 kg payload: 1.31x its own minimum time and 0.68 rad of path
            error, against 1.002x and 0.022 rad with these).
    """

    period: float = 0.05
    headroom: float = DEFAULT_HEADROOM
    scales: bool = True
    payload_max: float = 0.0
    payload_radius: float = 0.2
    friction: bool = True
    noise_std: float = 0.05
    replan_change: float = 1e-3
    filter_hz: float | None = None
    torque_jump: float = 0.1

    def __post_init__(self) -> None:
        for name, lo in (("period", 0.0), ("noise_std", 0.0), ("replan_change", 0.0),
                         ("payload_radius", 0.0), ("torque_jump", 0.0)):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > lo):
                raise TimescaleError(f"adaptation {name} = {value!r}: expected a finite "
                                     f"number > {lo:g}")
        if self.filter_hz is not None and not (
                isinstance(self.filter_hz, (int, float)) and math.isfinite(self.filter_hz)
                and self.filter_hz > 0):
            raise TimescaleError(f"adaptation filter_hz = {self.filter_hz!r}: expected a "
                                 "finite corner frequency > 0 (Hz)")
        if not (isinstance(self.headroom, (int, float)) and 0 < self.headroom <= 1):
            raise TimescaleError(f"adaptation headroom = {self.headroom!r}: expected a factor "
                                 "in (0, 1] on the torque limits")
        if not (isinstance(self.payload_max, (int, float)) and math.isfinite(self.payload_max)
                and self.payload_max >= 0):
            raise TimescaleError(f"adaptation payload_max = {self.payload_max!r}: expected a "
                                 "mass >= 0 (kg)")

    def parameter_map(self, robot) -> ParameterMap:
        return ParameterMap.of(robot, scales=self.scales, payload_max=self.payload_max,
                               payload_radius=self.payload_radius, friction=self.friction)

    def estimator(self, robot, dt: float, held_torque: bool) -> RecursiveEstimator:
        """The estimator of ``robot``'s error sampled every ``dt`` (s); ``held_torque``: the
        torque is held between samples (a digital controller: the sampled loop)."""
        corner = (min(DEFAULT_FILTER_HZ, 0.2 / dt) if self.filter_hz is None
                  else float(self.filter_hz))
        return RecursiveEstimator(self.parameter_map(robot), dt, self.noise_std, corner,
                                  self.torque_jump, held_torque=held_torque)


@dataclass
class AdaptationLog:
    """What Algorithm 3 did: ``t_estimate`` (K,) and ``estimate`` (K, m) after each sample
    processed; per re-plan: time, ``s``, ``s'``, the estimate, the profile and its wall
    time (s); ``names`` of the estimated parameters."""

    names: tuple[str, ...]
    t_estimate: np.ndarray = field(default_factory=lambda: np.zeros(0))
    estimate: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    replans: list[dict] = field(default_factory=list)

    def summary(self, params: ParameterMap | None = None) -> dict:
        """``estimate``: the model the controller ended with (the last estimate made a rigid
        body); ``raw_estimate``: the filter's own; ``at_bounds``: the entries of the model
        held at their box or the payload's radius, where the true error may lie beyond
        what the estimator can represent (then ``warnings`` says so)."""
        raw = self.estimate[-1] if self.estimate.size else np.zeros(len(self.names))
        adopted = raw if params is None else params.physical(raw.copy())
        walls = [r["wall"] for r in self.replans]
        bounds = [] if params is None else params.at_bounds(adopted)
        out = {"estimate": dict(zip(self.names, map(float, adopted))),
               "raw_estimate": dict(zip(self.names, map(float, raw))),
               "at_bounds": bounds,
               "replans": len(self.replans),
               "replan_wall_median": float(np.median(walls)) if walls else None,
               "replan_wall_max": float(np.max(walls)) if walls else None,
               "replans_kept_previous": sum(r["profile"] is None for r in self.replans),
               "warnings": []}
        if bounds:
            out["warnings"].append(
                f"the estimate ends at its bounds ({', '.join(bounds)}): the model error may "
                "be larger than [adaptation] lets the estimator represent (payload_max, "
                "payload_radius, the scales' range) - widen them")
        return out


def adaptive_config(cfg: LoopConfig, grid: int) -> LoopConfig:
    """``cfg`` made ready for Algorithm 3: its model as data (at the nominal values) and a
    profile table large enough for every re-plan on a grid of ``grid`` cells."""
    if cfg.loop.kind != "alg2":
        raise TimescaleError(f"Algorithm 3 runs over Algorithm 2: the loop is "
                             f"{cfg.loop.kind!r}")
    if cfg.controller != "computed-torque":
        raise TimescaleError(f"Algorithm 3 adapts the computed-torque controller, not "
                             f"{cfg.controller!r}")
    cells = max(PROFILE_CAPACITY_FACTOR * grid, cfg.profile.profile.cells)
    return dataclasses.replace(cfg, model_parameters=model_parameters(cfg.model),
                               profile_capacity=capacity(cells))


def run_adaptive(cfg: LoopConfig, constraints: PathConstraints, grid: int,
                 adaptation: Adaptation, duration: float, seed: int = 0,
                 twin: bool = False) -> tuple[RunRecord, dict, AdaptationLog]:
    """Run Algorithm 3 (module doc) on ``cfg``'s plant until the run has ended
    (:func:`timescale.simulation.metrics.run_metrics`) or ``duration`` (s) has passed.

    Args:
        cfg: the loop of the nominal plan, with Algorithm 2 and computed torque.
        constraints, grid: the nominal plan's constraints and grid (the re-plans re-use
            them).
        adaptation: the settings.
        seed: of the measurement noise (sampled mode).
        twin: run the plain-Python step instead of the generated C (the test of the C).

    Returns:
        The record, the metrics (:func:`timescale.simulation.metrics.run_metrics`; a stall is judged
        against the latest re-plan's mean speed) with the adaptation's summary under
        ``"adaptation"``, and the log.
    """
    cfg = adaptive_config(cfg, grid)
    n, dt = cfg.n, cfg.dt
    if adaptation.period < dt * (1 - 1e-9):  # a round runs between steps: at most one each
        raise TimescaleError(f"adaptation period {adaptation.period!r} s is shorter than the "
                             f"loop's time step dt = {dt!r} s: expected at least one step "
                             "(a period is a whole number of steps)",
                             hint=f"period = {dt!r} re-plans after every step")
    est = adaptation.estimator(cfg.model, dt, held_torque=cfg.mode == "sampled")
    pmap = est.params
    replanner = Replanner(constraints, grid, adaptation.headroom)
    limits = cfg.model.torque_limits
    estimates = []
    last_phi = est.phi.copy()
    log = AdaptationLog(pmap.names)

    def adapt(cfg: LoopConfig, rec: RunRecord, w: np.ndarray, ended: bool):
        nonlocal last_phi
        z = rec.z[-1].copy()
        # what the controller measured and knows it applied
        q_m = rec.z[:-1, :n] + w[:, :n]
        v_m = rec.z[:-1, n:2 * n] + w[:, n:2 * n]
        tau = np.clip(rec.y[:, :n], -limits, limits)
        estimates.append(est.feed(q_m, v_m, tau))
        if ended:  # a stall: against the latest re-plan's mean speed
            return cfg, z
        phi = pmap.physical(est.phi.copy())  # a rigid body, for the controller
        moved = np.abs(phi - last_phi) / pmap.prior_std
        if moved.max() <= adaptation.replan_change:
            return cfg, z
        theta = inertial_parameters(pmap.pi(phi))
        damping = pmap.damping(phi)
        s, sd = float(z[2 * n]), float(z[2 * n + 1])
        t0 = time.perf_counter()
        try:
            profile = replanner.profile(theta, damping, s, sd)
        except InfeasiblePathError:
            profile = None  # the estimated model admits no motion from here: keep the last
        log.replans.append({"t": float(z[2 * n + 3]), "s": s, "sdot": sd,
                            "estimate": est.phi.copy(), "adopted": phi, "profile": profile,
                            "wall": time.perf_counter() - t0})
        last_phi = phi
        changes = {"model_parameters": np.concatenate([theta, damping])}
        if profile is not None:
            changes["profile"] = ReferenceProfile(profile, True)
            z[2 * n + 2] = 0.0  # Algorithm 2's filter restarts on the new profile
        return dataclasses.replace(cfg, **changes), z

    record, metrics = run_config(cfg, duration, seed, chunk_seconds=adaptation.period,
                                 after_chunk=adapt, twin=twin)
    est_all = np.vstack(estimates) if estimates else np.zeros((0, pmap.size))
    log.estimate = est_all
    log.t_estimate = dt * np.arange(est_all.shape[0])
    metrics["adaptation"] = log.summary(pmap)
    return record, metrics, log
