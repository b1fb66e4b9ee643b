"""Figures (matplotlib, imported only when a plot is made).

* :func:`plot_plan` - the paper's Figure 3: left, the ``s``-``s'`` diagram with
  the admissible-region boundary (MVC), the switch points and the profile;
  right, the joint torques along ``s`` with their limits.
"""

from __future__ import annotations

from pathlib import Path as FilePath
from typing import Any

import numpy as np

from .errors import TimescaleError


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_plan(plan: Any, file: str | FilePath | None = None, title: str | None = None):
    """Figure 3 for a :class:`~timescale.planning.Plan`; saved to ``file`` if given.

    Returns the matplotlib figure.
    """
    plt = _pyplot()
    prof = plan.profile
    dyn = plan.constraints.dynamics
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    if prof.mvc_s is not None:
        ax1.plot(prof.mvc_s, np.sqrt(np.maximum(prof.mvc_x, 0)), color="0.45", lw=1.2,
                 label="admissible-region boundary (MVC)")
    s = np.linspace(prof.s0, prof.sf, 2000)
    sd = prof.sdot(s)
    ax1.plot(s, sd, color="C0", lw=1.8, label=f"{plan.method} profile")
    for p in prof.switch_points:
        ax1.plot(p.s, p.sdot, "o", color="C3", ms=5)
    if prof.switch_points:
        ax1.plot([], [], "o", color="C3", ms=5, label="switch points")
    top = np.nanmax(sd) * 1.8 if np.isfinite(np.nanmax(sd)) else 1.0
    ax1.set_ylim(0, top)
    ax1.set_xlabel("s")
    ax1.set_ylabel("ds/dt  [1/s]")
    ax1.set_title(title or f"{dyn.robot.name} along {dyn.path.name}: "
                  f"T = {prof.traversal_time:.4f} s")
    ax1.legend(loc="best", fontsize=8)
    x, dx = prof.x(s)
    tau = dyn.sample(s).torque(np.sqrt(x), 0.5 * dx)
    tmax = plan.constraints.torque_max
    for i, name in enumerate(dyn.robot.joint_names):
        line, = ax2.plot(s, tau[:, i] / tmax[i], lw=1.2, label=name)
    ax2.axhline(1, color="k", lw=0.8, ls="--")
    ax2.axhline(-1, color="k", lw=0.8, ls="--")
    ax2.set_xlabel("s")
    ax2.set_ylabel("tau_i / tau_max_i")
    ax2.set_title("joint torques (limits dashed)")
    ax2.legend(loc="best", fontsize=7, ncol=2)
    fig.tight_layout()
    if file is not None:
        save_figure(fig, file)
    return fig


def save_figure(fig, file: str | FilePath) -> None:
    """Save a figure, turning an unwritable destination into a :class:`TimescaleError`."""
    try:
        fig.savefig(file, dpi=120)
    except OSError as exc:
        raise TimescaleError(f"cannot write {str(file)!r}: {exc.strerror}") from exc
    finally:
        _pyplot().close(fig)


def plot_run(result: Any, file: str | FilePath | None = None, title: str | None = None):
    """The paper's panels for a :class:`~timescale.simulation.SimulationResult`.

    Path (``q2`` against ``q1`` for two joints, else every ``q_i`` against its
    reference), ``s'`` with ``s'_n`` and ``gamma s'_n`` against ``s``, torques
    against time with their limits, tracking errors, ``s`` and ``s_n`` against
    time, and the path error.
    """
    from .metrics import path_error

    plt = _pyplot()
    cfg, rec = result.config, result.record
    path = cfg.path
    fig, axes = plt.subplots(2, 3, figsize=(14, 7.5))
    (a_path, a_speed, a_tau), (a_err, a_s, a_pe) = axes
    s_dense = path.grid(800)
    f_dense = path(s_dense)[0]
    if cfg.n == 2:
        a_path.plot(f_dense[:, 0], f_dense[:, 1], color="0.6", lw=3, label="path f(s)")
        a_path.plot(rec.q[:, 0], rec.q[:, 1], color="C0", lw=1.2, label="robot q(t)")
        a_path.set_xlabel("q1")
        a_path.set_ylabel("q2")
        a_path.set_aspect("equal", adjustable="datalim")
    else:
        ref = path(np.clip(rec.s, path.s0, path.sf))[0]
        for i in range(cfg.n):
            a_path.plot(rec.t, rec.q[:, i], lw=1.0, color=f"C{i}")
            a_path.plot(rec.t, ref[:, i], lw=0.8, ls="--", color=f"C{i}")
        a_path.set_xlabel("t [s]")
        a_path.set_ylabel("q (solid), f(s(t)) (dashed)")
    a_path.set_title("path")
    a_path.legend(fontsize=7, loc="best") if cfg.n == 2 else None
    sdn, _ = cfg.profile.at(s_dense)
    a_speed.plot(s_dense, sdn, color="0.5", lw=1.5, label="s'_n(s)")
    a_speed.plot(rec.s, rec.sdot, color="C0", lw=1.2, label="s'")
    if cfg.loop.kind == "alg2":
        sdn_run, _ = cfg.profile.at(rec.s[:-1])
        a_speed.plot(rec.s[:-1], rec.gamma * sdn_run, color="C3", lw=0.9, ls="--",
                     label="gamma s'_n")
    a_speed.set_xlabel("s")
    a_speed.set_ylabel("ds/dt")
    a_speed.set_title("velocity profile")
    a_speed.legend(fontsize=7)
    tlim = cfg.plant.torque_limits
    t_in = rec.t[:-1]
    for i in range(cfg.n):
        a_tau.plot(t_in, rec.tau[:, i] / tlim[i], lw=0.9, label=cfg.model.joint_names[i])
    a_tau.axhline(1, color="k", ls="--", lw=0.8)
    a_tau.axhline(-1, color="k", ls="--", lw=0.8)
    a_tau.set_xlabel("t [s]")
    a_tau.set_ylabel("tau_i / tau_max_i (applied)")
    a_tau.set_title("torques")
    a_tau.legend(fontsize=6, ncol=2)
    ref = path(np.clip(rec.s, path.s0, path.sf))[0]
    for i in range(cfg.n):
        a_err.plot(rec.t, ref[:, i] - rec.q[:, i], lw=0.9, label=f"e{i + 1}")
    a_err.set_xlabel("t [s]")
    a_err.set_ylabel("f(s(t)) - q(t)")
    a_err.set_title("tracking errors")
    a_err.legend(fontsize=6, ncol=2)
    a_s.plot(rec.t, rec.s, color="C0", label="s")
    if cfg.profile.timed:
        t_law = np.linspace(0.0, cfg.profile.duration, 400)
        a_s.plot(t_law, cfg.profile.law(t_law)[0], color="0.5", ls="--", label="s_n (nominal)")
    a_s.set_xlabel("t [s]")
    a_s.set_ylabel("s")
    a_s.set_title("path parameter")
    a_s.legend(fontsize=7)
    a_pe.plot(rec.t, path_error(path, rec.q), color="C3")
    a_pe.set_xlabel("t [s]")
    a_pe.set_ylabel("distance to the path")
    a_pe.set_title("path error")
    m = result.metrics
    end = "not reached" if m["traversal_time"] is None else f"{m['traversal_time']:.3f} s"
    fig.suptitle(title or f"{result.scenario} ({cfg.loop.kind}): max path error "
                 f"{m['max_path_error']:.3g}, traversal time {end}")
    fig.tight_layout()
    if file is not None:
        save_figure(fig, file)
    return fig
