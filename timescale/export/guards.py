"""What the exported step (``ts_step``) holds a measurement to before it follows it.

A sample whose measured ``q`` moved farther since the last accepted one than
:data:`~timescale.tolerances.MEASUREMENT_JUMP_FACTOR` times the joint's speed bound allows
in the time between, or whose ``|q'|`` exceeds that factor times the bound, is refused
(``TS_JUMP``): a glitch of 1e4 rad on every joint had put lab2's reference on ``sf`` in one
sample, 1e8 rad on a UR5 joint likewise.  The bounds are :func:`velocity_bounds`; the
header writes them with where each comes from (:func:`guard_terms`).
"""

from __future__ import annotations

import dataclasses
import textwrap

import numpy as np

from ..simulation.loop_config import LoopConfig
from ..simulation.stability import check_stability, largest_stable_step
from ..tolerances import MEASUREMENT_JUMP_FACTOR

#: A plan's peak joint speed within this fraction above the velocity limit is on it (a plan
#: that rides the limit reaches it to round-off: 3e-10 on ur5-demo).
ON_LIMIT_RELATIVE = 1e-6


def velocity_bounds(cfg: LoopConfig) -> tuple[np.ndarray, list[str]]:
    """Per joint the speed (rad/s or m/s) the exported step's jump check holds a measurement
    to, and where it comes from: the joint's velocity limit, or the plan's own peak speed
    ``max |f_i'(s)| s'_n(s)`` (at the profile's nodes and 20001 points) where that is higher
    (by more than :data:`ON_LIMIT_RELATIVE`: a plan made without the limits) or the joint
    has no limit (lab2's); -1 (not checked) for a joint with no limit that the plan does not
    move."""
    prof = cfg.profile.profile
    s = np.union1d(prof.s, np.linspace(cfg.path.s0, cfg.path.sf, 20001))
    peak = (np.abs(np.asarray(cfg.path(s)[1], float)) * prof.sdot(s)[:, None]).max(axis=0)
    limit = np.asarray(cfg.model.limits.velocity, float)
    within = np.isfinite(limit) & (peak <= limit * (1 + ON_LIMIT_RELATIVE))
    out, why = np.where(within, limit, peak), []
    for i in range(cfg.n):
        if within[i]:
            why.append("velocity limit")
        elif out[i] > 0:
            why.append("the plan's peak" if not np.isfinite(limit[i]) else
                       "the plan's peak, above the limit")
        else:
            out[i] = -1.0
            why.append("not checked")
    return out, why


def guard_terms(cfg: LoopConfig) -> dict[str, str]:
    """The header's ``TS_VELOCITY_BOUNDS`` (``vel``), what each bound is (``vel_why``),
    ``TS_JUMP_FACTOR`` (``jump``), the torque command's unit (``tau_unit``), the joints'
    speed unit (``speed_unit``), the longest sample period at which the gains keep the
    tracking error stable (``dt_stable``, up to 1 s) and the longest ``ts_step`` takes
    (``dt_max``: that, at least ``cfg.dt``); a loop unstable at ``cfg.dt`` is
    refused (:func:`~timescale.simulation.stability.check_stability`)."""
    check_stability(cfg)
    longest = largest_stable_step(dataclasses.replace(cfg, dt=1.0))
    vel, why = velocity_bounds(cfg)
    joints = cfg.model.joint_units
    units = dict.fromkeys({"rad": "N m", "m": "N"}.get(u, u) for u in joints)
    return {"vel": ", ".join(repr(float(v)) for v in vel),
            "vel_why": textwrap.fill("; ".join(f"joint {i + 1} {w}" for i, w in enumerate(why)),
                                     84, initial_indent=" * ",
                                     subsequent_indent=" * ")[3:],
            "jump": repr(float(MEASUREMENT_JUMP_FACTOR)), "tau_unit": " or ".join(units),
            "speed_unit": " or ".join(f"{u}/s" for u in dict.fromkeys(joints)),
            "dt_stable": "(none)" if longest is None else f"{longest:.3g}",
            "dt_max": repr(float(max(longest or cfg.dt, cfg.dt)))}
