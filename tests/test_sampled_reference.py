"""Nominal execution in the sampled loop: the reference follows the profile's time law.

In the paper's sampled experiment (``paper-experiment``: h = 17 ms, torque held over each
sample) nominal execution's reference used to advance by one Taylor step holding the
sample's ``s''`` (``s += h s' + h^2 s''/2``): it drifted ahead of the plan, arrived at
3.009 s against the plan's 3.054 s, and so commanded a motion faster than the limits
allow.  It now integrates the nominal law between samples as the continuous loop does
(RK4, ``substeps`` steps per sample), so its ``s(t)`` is the profile's own time law.

The time law here is the planner's (:meth:`~timescale.planning.profile.PathProfile.s_at`:
Gauss-Legendre quadrature of ``dt = ds / s'`` per cell and a Newton inverse), an
independent computation of the same profile.
"""

from __future__ import annotations

import dataclasses
from functools import cache

import casadi as ca
import numpy as np
import pytest

from timescale.export.step import export_parameters, online_function
from timescale.simulation.closed_loop import rollout
from timescale.simulation.scenario import build, load_scenario
from timescale.simulation.twin import reference_run


@cache
def _experiment():
    cfg, p = build(load_scenario("paper-experiment"), "nominal")
    assert cfg.mode == "sampled" and cfg.dt == pytest.approx(0.017)
    return cfg, p, rollout(cfg, int((p.traversal_time + 0.5) / cfg.dt))


def test_sampled_nominal_reference_arrives_with_the_plan():
    """The reference reaches sf at the first sample at or after the plan's traversal time
    (3.0545 s): 3.060 s, one sample of 17 ms being the resolution (was 3.009 s, 2.7
    samples early)."""
    cfg, p, rec = _experiment()
    arrived = np.flatnonzero(rec.s >= cfg.path.sf)
    assert arrived.size
    t_arrival = rec.t[arrived[0]]
    assert p.traversal_time - 1e-9 <= t_arrival <= p.traversal_time + cfg.dt + 1e-9


def test_sampled_nominal_reference_follows_the_time_law():
    """At every sample before arrival ``s`` is the time law's ``s_n(t)`` to 2e-4 and
    ``s'`` the profile's ``s'_n(s)`` to 5e-3 of its peak: RK4 at 1 ms (17 steps per sample)
    loses O(dt^2 |jump of s''|) at each bang-bang switch, as the continuous loop at 1 ms
    does (measured both: 1.34e-4 in s; s' 2e-3 of the peak, 6e-3 continuous); the old
    update drifted 9.3e-3 ahead in s."""
    cfg, p, rec = _experiment()
    before = rec.t < p.traversal_time
    law = p.profile.s_at(rec.t[before])
    assert np.abs(rec.s[before] - law).max() <= 2e-4
    sdn = p.profile.sdot(rec.s[before])
    peak = p.profile.sdot(p.profile.s).max()
    assert np.abs(rec.sdot[before] - sdn).max() <= 5e-3 * peak


def test_sampled_nominal_twin_and_exported_step_agree():
    """The plain-Python twin and the exported C step's function (evaluated by CasADi,
    fed the run's own measurements) take the same reference as the generated loop."""
    cfg, p, _ = _experiment()
    steps = int(p.traversal_time / cfg.dt) - 2
    c = rollout(cfg, steps)
    r = reference_run(cfg, steps)
    assert np.abs(c.z - r.z).max() <= 1e-10
    side = dataclasses.replace(cfg, plant=cfg.model)
    fn = online_function(side)
    par = ca.DM(export_parameters(side))
    n = cfg.n
    for k in range(0, steps, 7):
        state = c.z[k, 2 * n:2 * n + 3]
        out = fn(c.z[k, :n], c.z[k, n:2 * n], state, cfg.dt, par)
        assert np.abs(np.array(out[0]).reshape(-1) - c.z[k + 1, 2 * n:2 * n + 3]).max() <= 1e-10
        assert np.abs(np.array(out[1]).reshape(-1) - c.tau_cmd[k]).max() <= 1e-9
