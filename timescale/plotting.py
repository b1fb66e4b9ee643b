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
