"""Figures (matplotlib, imported only when a plot is made).

* :func:`plot_plan` - the paper's Figure 3: left, the ``s``-``s'`` diagram with
  the admissible-region boundary, each kind of limit's own curve (torque MVC, joint
  velocity, acceleration, tool speed), the switch points and the profile;
  right, the joint torques along ``s`` with their limits.
* :func:`plot_run` - the paper's panels of a closed-loop run.
* :func:`plot_adaptation` - Algorithm 2 against Algorithm 3 on one plant: the phase
  plane with Algorithm 3's re-planned profiles, its estimate converging, path errors.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..errors import TimescaleError


def _pyplot():
    # (matplotlib picks a non-interactive backend by itself where there is no display,
    # and a notebook's inline one in Jupyter: nothing is forced here)
    import matplotlib.pyplot as plt

    return plt


def _unit(robot: Any) -> str:
    """The unit of the joint coordinates (``Robot.joint_units``: rad, m, V, or a mix)."""
    return " or ".join(dict.fromkeys(robot.joint_units))


def _legend(ax, ncol: int = 1, fontsize: int = 7) -> None:
    """A legend under the axes, off the data."""
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.17), ncol=ncol, fontsize=fontsize,
              frameon=False)


def _path_error_axis(ax, t: np.ndarray, error: np.ndarray, unit: str, **kw) -> np.ndarray:
    """The path error against time on a log scale (a round-off error of 1e-9 is a line,
    not a band), floored at 1e-16; returns the floored error."""
    error = np.maximum(error, 1e-16)
    ax.semilogy(t, error, **kw)
    ax.set_xlabel("t  [s]")
    ax.set_ylabel(f"distance to the path  [{unit}]")
    return error


#: the legend of each kind of limit's curve in the phase plane (a kind of your own: its
#: ``kind``)
LIMIT_LABELS = {"torque": "torque limits (MVC)", "velocity": "joint velocity limits",
                "acceleration": "joint acceleration limits", "tool speed": "tool speed limit"}


def limit_curves(plan: Any, s: np.ndarray) -> list[tuple[str, np.ndarray]]:
    """Per kind of limit of ``plan`` (torques, joint velocities, accelerations, a tool
    speed, ...), the highest path speed ``s'`` (1/s) it admits on its own at ``s`` (N,):
    for a kind of rows, the maximum velocity curve of its rows alone; for a bound on the
    speed, ``min_k v_k / |w_k(s)|``.  NaN where even ``s' = 0`` is not admissible, inf
    where the kind does not bound ``s'``.  Returns ``(legend label, s')`` pairs."""
    from ..planning.constraints import ConstraintRows
    from ..planning.phase_sweeps import max_velocity_curve

    cons = plan.constraints
    sample = cons.dynamics.sample(s)
    eps, row = cons.zero_inertia_eps, 0
    curves = []
    for kind in cons.kinds:
        if kind.form == "rows":
            b = kind.rows(sample)
            k = b.A.shape[1]
            rows = ConstraintRows(s, b.A, b.B, b.C, b.D, b.lo, b.hi, np.full(s.size, np.inf))
            x = max_velocity_curve(rows, eps[row:row + k])
            row += k
        else:
            b = kind.speeds(sample)
            if b is None:
                continue
            with np.errstate(divide="ignore"):
                x = np.where(b.g > 0, b.v**2 / np.where(b.g > 0, b.g, 1.0), np.inf).min(axis=1)
        curves.append((LIMIT_LABELS.get(kind.kind, f"{kind.kind} limits"),
                       np.where(x >= 0, np.sqrt(np.maximum(x, 0.0)), np.nan)))
    return curves


def plot_plan(plan: Any, file: str | Path | None = None, title: str | None = None):
    """Figure 3 for a :class:`~timescale.planning.planner.Plan`; saved to ``file`` if given.

    Left, the phase plane: the admissible region's boundary (every limit at once, the
    planner's MVC), each kind of limit's own curve (:func:`limit_curves`: torques,
    joint velocities, accelerations, a tool speed), the profile and its switch points;
    right, the torques over their limits.  Returns the matplotlib figure.
    """
    plt = _pyplot()
    prof = plan.profile
    dyn = plan.constraints.dynamics
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.8))
    if prof.mvc_s is not None:
        ax1.plot(prof.mvc_s, np.sqrt(np.maximum(prof.mvc_x, 0)), color="0.8", lw=4.0,
                 label="admissible-region boundary (all limits)", zorder=1)
    s = np.linspace(prof.s0, prof.sf, 2000)
    for i, (label, curve) in enumerate(limit_curves(plan, s)):
        ax1.plot(s, curve, color=f"C{i + 1}", lw=1.0, ls="--", label=label, zorder=2)
    sd = prof.sdot(s)
    ax1.plot(s, sd, color="C0", lw=1.8, label=f"{plan.method} profile", zorder=3)
    for p in prof.switch_points:
        ax1.plot(p.s, p.sdot, "o", color="k", ms=4, zorder=4)
    if prof.switch_points:
        ax1.plot([], [], "o", color="k", ms=4, label="switch points")
    top = np.nanmax(sd) * 1.5 if np.isfinite(np.nanmax(sd)) else 1.0  # the curves near it
    ax1.set_ylim(0, top)
    ax1.set_xlim(prof.s0, prof.sf)
    ax1.set_xlabel("s  [path parameter, 1]")
    ax1.set_ylabel("ds/dt  [1/s]")
    ax1.set_title(title or f"{dyn.robot.name} along {dyn.path.name}: "
                  f"T = {prof.traversal_time:.4f} s")
    _legend(ax1, ncol=3)
    x, dx = prof.x(s)
    tau = dyn.sample(s).torque(np.sqrt(x), 0.5 * dx)
    tmax = plan.constraints.torque_max
    for i, name in enumerate(dyn.robot.joint_names):
        line, = ax2.plot(s, tau[:, i] / tmax[i], lw=1.2, label=name)
    ax2.axhline(1, color="k", lw=0.8, ls="--")
    ax2.axhline(-1, color="k", lw=0.8, ls="--")
    ax2.set_xlim(prof.s0, prof.sf)
    ax2.set_xlabel("s  [path parameter, 1]")
    ax2.set_ylabel("tau_i / tau_max_i  [1]")
    ax2.set_title("joint torques (limits dashed)")
    _legend(ax2, ncol=min(4, dyn.robot.n))
    return _finished(fig, file)


def _finished(fig, file: str | Path | None):
    """Lay ``fig`` out, save it to ``file`` if given; return it."""
    fig.tight_layout()
    if file is not None:
        save_figure(fig, file)
    return fig


def _end_time(metrics: dict) -> str:
    """When the robot reached the end, for a title."""
    t = metrics["traversal_time"]
    return "not reached" if t is None else f"{t:.3f} s"


def save_figure(fig, file: str | Path) -> None:
    """Save a figure, turning an unwritable destination into a :class:`TimescaleError`."""
    try:
        fig.savefig(file, dpi=120)
    except OSError as exc:
        raise TimescaleError(f"cannot write {str(file)!r}: {exc.strerror}") from exc
    finally:
        _pyplot().close(fig)


def plot_run(result: Any, file: str | Path | None = None, title: str | None = None):
    """The paper's panels for a :class:`~timescale.simulation.run.SimulationResult`.

    Path (``q2`` against ``q1`` for two joints, else every ``q_i`` against its
    reference), ``s'`` with ``s'_n`` and ``gamma s'_n`` against ``s``, torques
    against time with their limits, tracking errors, ``s`` and ``s_n`` against
    time, and the path error.
    """
    from ..simulation.metrics import path_error

    plt = _pyplot()
    cfg, rec = result.config, result.record
    path = cfg.path
    fig, axes = plt.subplots(2, 3, figsize=(14, 8.5))
    (a_path, a_speed, a_tau), (a_err, a_s, a_pe) = axes
    unit = _unit(cfg.plant)
    s_dense = path.grid(800)
    f_dense = path(s_dense)[0]
    if cfg.n == 2:
        a_path.plot(f_dense[:, 0], f_dense[:, 1], color="0.6", lw=3, label="path f(s)")
        a_path.plot(rec.q[:, 0], rec.q[:, 1], color="C0", lw=1.2, label="robot q(t)")
        a_path.set_xlabel(f"q1  [{unit}]")
        a_path.set_ylabel(f"q2  [{unit}]")
        a_path.set_aspect("equal", adjustable="datalim")
    else:
        ref = path(np.clip(rec.s, path.s0, path.sf))[0]
        for i in range(cfg.n):
            a_path.plot(rec.t, rec.q[:, i], lw=1.0, color=f"C{i}")
            a_path.plot(rec.t, ref[:, i], lw=0.8, ls="--", color=f"C{i}")
        a_path.set_xlabel("t  [s]")
        a_path.set_ylabel(f"q (solid), f(s(t)) (dashed)  [{unit}]")
        a_path.set_xlim(rec.t[0], rec.t[-1])
    a_path.set_title("path")
    if cfg.n == 2:
        _legend(a_path, ncol=2)
    sdn, _ = cfg.profile.at(s_dense)
    a_speed.plot(s_dense, sdn, color="0.5", lw=1.5, label="s'_n(s)")
    a_speed.plot(rec.s, rec.sdot, color="C0", lw=1.2, label="s'")
    if cfg.loop.kind == "alg2":
        sdn_run, _ = cfg.profile.at(rec.s[:-1])
        a_speed.plot(rec.s[:-1], rec.gamma * sdn_run, color="C3", lw=0.9, ls="--",
                     label="gamma s'_n")
    a_speed.set_xlim(path.s0, path.sf)
    a_speed.set_xlabel("s  [path parameter, 1]")
    a_speed.set_ylabel("ds/dt  [1/s]")
    a_speed.set_title("velocity profile")
    _legend(a_speed, ncol=3)
    tlim = cfg.plant.torque_limits
    t_in = rec.t[:-1]
    for i in range(cfg.n):
        a_tau.plot(t_in, rec.tau[:, i] / tlim[i], lw=0.9, label=cfg.model.joint_names[i])
    a_tau.axhline(1, color="k", ls="--", lw=0.8)
    a_tau.axhline(-1, color="k", ls="--", lw=0.8)
    a_tau.set_xlim(rec.t[0], rec.t[-1])
    a_tau.set_xlabel("t  [s]")
    a_tau.set_ylabel("tau_i / tau_max_i (applied)  [1]")
    a_tau.set_title("torques (limits dashed)")
    _legend(a_tau, ncol=min(4, cfg.n), fontsize=6)
    ref = path(np.clip(rec.s, path.s0, path.sf))[0]
    for i in range(cfg.n):
        a_err.plot(rec.t, ref[:, i] - rec.q[:, i], lw=0.9, label=f"e{i + 1}")
    a_err.set_xlim(rec.t[0], rec.t[-1])
    a_err.set_xlabel("t  [s]")
    a_err.set_ylabel(f"f(s(t)) - q(t)  [{unit}]")
    a_err.set_title("tracking errors")
    _legend(a_err, ncol=min(4, cfg.n), fontsize=6)
    a_s.plot(rec.t, rec.s, color="C0", label="s")
    if cfg.profile.timed:
        t_law = np.linspace(0.0, cfg.profile.duration, 400)
        a_s.plot(t_law, cfg.profile.law(t_law)[0], color="0.5", ls="--", label="s_n (nominal)")
    a_s.set_xlim(rec.t[0], rec.t[-1])
    a_s.set_xlabel("t  [s]")
    a_s.set_ylabel("s  [path parameter, 1]")
    a_s.set_title("path parameter")
    _legend(a_s, ncol=2)
    _path_error_axis(a_pe, rec.t, path_error(path, rec.q), unit, color="C3")
    a_pe.set_xlim(rec.t[0], rec.t[-1])
    a_pe.set_title("path error (log scale)")
    m = result.metrics
    fig.suptitle(title or f"{result.scenario} ({m.get('algorithm', cfg.loop.kind)}): max path "
                 f"error {m['max_path_error']:.3g}, traversal time {_end_time(m)}")
    return _finished(fig, file)


def plot_adaptation(alg2: Any, alg3: Any, own_profile: Any = None,
                    file: str | Path | None = None, title: str | None = None):
    """Algorithm 2 against Algorithm 3 on one plant (two
    :class:`~timescale.simulation.run.SimulationResult`, the second with its ``adaptation``
    log): the references in the ``s``-``s'`` plane with the nominal profile, Algorithm 3's
    re-planned profiles and (if given) the plant's own minimum-time profile; Algorithm 3's
    estimate against time; both path errors against time (log scale)."""
    from ..simulation.metrics import path_error

    log = alg3.adaptation
    if log is None:
        raise TimescaleError("plot_adaptation: the second run holds no adaptation log (run "
                             "it with Algorithm 3)")
    plt = _pyplot()
    fig, (a_pp, a_est, a_pe) = plt.subplots(1, 3, figsize=(15, 5.0))
    cfg = alg2.config
    s = cfg.path.grid(800)
    a_pp.plot(s, cfg.profile.at(s)[0], color="0.55", lw=1.5, label="nominal plan s'_n(s)")
    if own_profile is not None:
        a_pp.plot(s, own_profile.sdot(s), color="k", lw=1.0, ls=":",
                  label="true plant's own minimum time")
    for i, r in enumerate(log.replans):
        prof = r["profile"]
        if prof is None:
            continue
        ss = np.linspace(prof.s0, prof.sf, 300)
        a_pp.plot(ss, prof.sdot(ss), color="C2", lw=0.6, alpha=0.6,
                  label="Algorithm 3 re-plans" if i == 0 else None)
    for res, color, label in ((alg2, "C0", "Algorithm 2"), (alg3, "C3", "Algorithm 3")):
        a_pp.plot(res.record.s, res.record.sdot, color=color, lw=1.3, label=f"{label} s'")
    a_pp.set_xlabel("s  [path parameter]")
    a_pp.set_ylabel("ds/dt  [1/s]")
    a_pp.set_title("phase plane")
    a_pp.set_xlim(cfg.path.s0, cfg.path.sf)
    _legend(a_pp, ncol=2)
    t_est = log.t_estimate
    for j, name in enumerate(log.names):
        a_est.plot(t_est, log.estimate[:, j], lw=1.1, label=name)
    for r in log.replans:
        a_est.axvline(r["t"], color="0.85", lw=0.6, zorder=0)
    a_est.set_xlim(0, max(float(t_est[-1]) if t_est.size else 1.0, 1e-3))
    a_est.set_xlabel("t  [s]")
    a_est.set_ylabel("estimate phi  [scale - 1, or kg, kg m, kg m^2]")
    a_est.set_title("Algorithm 3's estimate (re-plans: grey lines)")
    _legend(a_est, ncol=3)
    for res, color, label in ((alg2, "C0", "Algorithm 2"), (alg3, "C3", "Algorithm 3")):
        error = path_error(cfg.path, res.record.q, res.record.s)
        _path_error_axis(a_pe, res.record.t, error, _unit(cfg.plant), color=color, lw=1.1,
                         label=f"{label}: max {error.max():.2g}")
    a_pe.set_title("path error (log scale)")
    _legend(a_pe, ncol=2, fontsize=8)
    fig.suptitle(title or f"{alg3.scenario}: at the end Algorithm 2 "
                 f"{_end_time(alg2.metrics)}, Algorithm 3 {_end_time(alg3.metrics)}")
    return _finished(fig, file)
