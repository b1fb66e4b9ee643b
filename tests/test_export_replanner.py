"""Algorithm 3's re-planner exported as C99 (``export-c --algorithm alg3``), compiled by
the system compiler into a small program, against the Python re-planner it stands in for
(:meth:`timescale.planning.replanner.Replanner.profile`)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from timescale import Limits, load_path, load_robot, plan
from timescale.errors import InfeasiblePathError
from timescale.export.plan_file import config_from_file, replan_from_file
from timescale.export.step import export_c
from timescale.online.controllers import Gains
from timescale.online.scaling import SecondaryLoop
from timescale.planning.replanner import Replanner
from timescale.simulation.adaptive import Adaptation, adaptive_config
from timescale.simulation.loop_config import model_parameters

DRIVER = Path(__file__).parent / "c" / "replan_driver.c"
pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler")

CASES = {
    # robot, path, gains, the true plant (the estimated model handed to the re-planner)
    "lab2 x1.5 mass (analytic path)": (lambda: load_robot("lab2"), "paper-ellipse",
                                       (81.0, 18.0), lambda r: r.with_scaled_inertia([1.5, 1.5])),
    "ur5 + 5 kg (spline, velocity limits)": (lambda: load_robot("ur5", damping=0.5), "ur5-demo",
                                             (2500.0, 100.0),
                                             lambda r: r.with_payload(5.0, [0, 0.05, 0])),
    # a free end (Limits(end_speed="max")): the re-plans arrive on the limit curve too
    "lab2 x1.5 mass, free end": (lambda: load_robot("lab2"), "paper-ellipse", (81.0, 18.0),
                                 lambda r: r.with_scaled_inertia([1.5, 1.5])),
}
#: the limits each case is planned under (default: at rest at both ends)
LIMITS = {"lab2 x1.5 mass, free end": Limits(end_speed="max")}
#: slopes to this fraction of the largest (default 1e-10): a free end arrives on stiff
#: forward cells (an implicit step solved by Illinois iterations at each of the last
#: graded cells), where the C export (gcc -O2) and the in-process kernel (-O3
#: -march=native) differ by round-off that the solve carries to 1.2e-9 (measured)
SLOPE_TOLERANCE = {"lab2 x1.5 mass, free end": 5e-9}
HEADROOM = 0.995


def _export(tmp_path: Path, case: str):
    make, path_name, (kp, kv), plant = CASES[case]
    robot = make()
    p = plan(robot, load_path(path_name), LIMITS.get(case))
    file = tmp_path / "plan.npz"
    p.trajectory.save(file)
    cfg = config_from_file(file, "computed-torque", Gains.of([kp], [kv], robot.n),
                           SecondaryLoop("alg2"), 0.001)
    constraints, grid = replan_from_file(file, cfg)
    cfg = adaptive_config(cfg, grid)
    est = Adaptation().estimator(cfg.model, cfg.dt, held_torque=True)
    written = export_c(cfg, tmp_path / "out", est, (constraints, grid, HEADROOM))
    assert written["replanner"]
    exe = tmp_path / "replan"
    subprocess.run(["gcc", "-std=c99", "-pedantic", "-Wall", "-Werror", "-O2", "-I",
                    str(tmp_path / "out"), "-o", str(exe), str(DRIVER), written["source"],
                    "-lm"], check=True, capture_output=True)
    return p, cfg, constraints, grid, plant(robot), exe


def _run(exe, model, states, *args) -> list[list[float]]:
    text = " ".join(repr(float(v)) for v in model) + "\n" + "\n".join(
        " ".join(repr(float(v)) for v in st) for st in states) + "\n"
    out = subprocess.run([str(exe), *args], input=text, capture_output=True, text=True,
                         check=True)
    lines = [[float(v) for v in line.split()] for line in out.stdout.splitlines()]
    assert lines[0] == [0.0]                                   # ts_set_model took it
    return lines[1:]


@pytest.mark.parametrize("case", list(CASES))
def test_exported_replanner_equals_the_python_replanner(tmp_path, case):
    """From six states along the path (at rest, on the nominal profile, below and far
    above it, near the end) with the estimated model set through ts_set_model, the C
    re-plan has the Python re-plan's cells at the same nodes (1e-12), its s'^2 to 1e-10
    of the largest and its slopes to 1e-10 of the largest (measured: 5e-16 and 3e-11)."""
    p, cfg, constraints, grid, plant, exe = _export(tmp_path, case)
    model = model_parameters(plant)
    m = plant.tree.LINK_PARAMETERS * plant.n
    path, prof = cfg.path, p.profile

    def at(f):
        return path.s0 + f * (path.sf - path.s0)

    def nominal(f):
        return float(np.sqrt(max(float(np.ravel(prof.x(np.array([at(f)])))[0]), 0.0)))
    states = [(at(0.0), 0.0), (at(0.1), nominal(0.1)), (at(0.37), 0.5 * nominal(0.37)),
              (at(0.6), 10.0 * nominal(0.6) + 1.0), (at(0.9), nominal(0.9)), (at(0.999), 0.1)]
    lines = _run(exe, model, [(s, sd, 0.0) for s, sd in states])
    replanner = Replanner(constraints, grid, HEADROOM)
    crossings = 0
    for (s, sd), line in zip(states, lines):
        ref = replanner.profile(model[:m], model[m:], s, sd)
        assert ref is not None and line[0] == 0, (s, sd, line[:2])
        cells = int(line[1])
        v = np.array(line[2:])
        S = v[:cells + 1]
        XA, XB, DA, DB = (v[cells + 1 + i * cells:cells + 1 + (i + 1) * cells]
                          for i in range(4))
        assert cells == ref.s.size - 1, (s, cells, ref.s.size - 1)
        assert np.abs(S - ref.s).max() <= 1e-12 * (1 + abs(path.sf))
        top = np.abs(ref.xa).max()
        assert np.abs(XA - ref.xa).max() <= 1e-10 * top and np.abs(XB - ref.xb).max() <= 1e-10 * top
        slope = max(np.abs(ref.da).max(), np.abs(ref.db).max())
        assert np.abs(DA - ref.da).max() <= SLOPE_TOLERANCE.get(case, 1e-10) * slope
        assert np.abs(DB - ref.db).max() <= SLOPE_TOLERANCE.get(case, 1e-10) * slope
        crossings += sum(k.endswith(">") for k in ref.info["cell_kind"])
    assert crossings > 0                                   # crossing nodes were inserted


def test_exported_replanner_statuses(tmp_path):
    """Within 3 cells of the end there is nothing to re-plan (1; the Python re-planner
    returns None); a model too heavy to hold the path against gravity has no motion
    (a 200 kg payload on the ur5: -1; the Python re-planner raises InfeasiblePathError); a NaN
    state is refused (-2); ts_replan hands a new profile over and restarts x_f at 0."""
    p, cfg, constraints, grid, plant, exe = _export(tmp_path,
                                                    "ur5 + 5 kg (spline, velocity limits)")
    path = cfg.path
    replanner = Replanner(constraints, grid, HEADROOM)
    end = float(replanner.nodes[-3])                     # two nodes left after it
    heavy = plant.with_payload(200.0, [0.0, 0.0, 0.0])      # beyond the wrist's torques
    m = plant.tree.LINK_PARAMETERS * plant.n
    hm = model_parameters(heavy)
    assert replanner.profile(hm[:m], hm[m:], end, 0.1) is None
    with pytest.raises(InfeasiblePathError):
        replanner.profile(hm[:m], hm[m:], path.s0, 0.0)
    assert [ln[:2] for ln in _run(exe, hm, [(end, 0.1, 0.0), (path.s0, 0.0, 0.0),
                                            (np.nan, 0.0, 0.0), (path.s0 - 0.1, 1.0, 0.0),
                                            (path.sf + 0.1, 1.0, 0.0)])] == [
        [1, 0], [-1, 0], [-2, 0], [-2, 0], [1, 0]]
    # ts_reset_model: the exported (nominal) model again, which can move
    assert _run(exe, hm, [(path.s0, 0.0, 0.0)], "reset")[0][0] == 0
    got = _run(exe, model_parameters(plant), [(path.s0, 0.0, 0.7)], "set")
    assert got == [[0.0, 0.0]]


def test_cli_exports_the_replanner(tmp_path):
    """``export-c --algorithm alg3`` declares ts_replan; --headroom without alg3 and a plan
    made with a tool-speed limit are refused (exit 2, one error line)."""
    from timescale.planning.constraint_kinds import ToolSpeed

    robot = load_robot("lab2")
    plan(robot, load_path("paper-ellipse")).trajectory.save(tmp_path / "plan.npz")
    base = [sys.executable, "-m", "timescale", "export-c", "--kp", "81", "--kv", "18",
            "--dt", "0.01"]
    res = subprocess.run(base + [str(tmp_path / "plan.npz"), "--out", str(tmp_path / "a"),
                                 "--algorithm", "alg3", "--headroom", "0.99"],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    header = (tmp_path / "a" / "timescale_online.h").read_text()
    assert "int ts_replan(ts_state *state);" in header and "0.99 x the torque" in header
    res = subprocess.run(base + [str(tmp_path / "plan.npz"), "--out", str(tmp_path / "b"),
                                 "--headroom", "0.99"], capture_output=True, text=True)
    assert res.returncode == 2 and "--headroom" in res.stderr and "alg3" in res.stderr
    plan(robot, load_path("paper-ellipse"), extra_constraints=[ToolSpeed(robot, 1.0)]
         ).trajectory.save(tmp_path / "tool.npz")
    res = subprocess.run(base + [str(tmp_path / "tool.npz"), "--out", str(tmp_path / "c"),
                                 "--algorithm", "alg3"], capture_output=True, text=True)
    assert res.returncode == 2 and "tool speed" in res.stderr, res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
