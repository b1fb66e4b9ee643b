"""The exported C99 on-line step (``timescale export-c``), compiled by the system compiler
into a small program, against the plain-Python loop over a whole run."""

from __future__ import annotations

import dataclasses
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from timescale import load_path, load_robot, plan
from timescale.export.plan_file import config_from_file
from timescale.export.step import export_c
from timescale.online.controllers import Gains
from timescale.online.scaling import SecondaryLoop
from timescale.simulation.twin import reference_run

DRIVER = Path(__file__).parent / "c" / "export_driver.c"
pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler")


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    folder = tmp_path_factory.mktemp("export")
    robot = load_robot("lab2")
    p = plan(robot, load_path("paper-ellipse"))
    file = folder / "plan.npz"
    p.trajectory.save(file)
    cfg = config_from_file(file, "computed-torque", Gains.of(81.0, 18.0, 2),
                           SecondaryLoop("alg2"), 0.01)
    written = export_c(cfg, folder / "out")
    exe = folder / "driver"
    subprocess.run(["gcc", "-std=c99", "-pedantic", "-O2", "-I", str(folder / "out"), "-o",
                    str(exe), str(DRIVER), written["source"], "-lm"], check=True,
                   capture_output=True)
    return cfg, p, exe


def _run(exe, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The initial state (s, s', x_f), then per sample: status, s, s', x_f, s'', tau."""
    text = "\n".join(" ".join(repr(float(v)) for v in r) for r in rows) + "\n"
    out = subprocess.run([str(exe)], input=text, capture_output=True, text=True, check=True)
    lines = [[float(v) for v in line.split()] for line in out.stdout.splitlines()]
    return np.array(lines[0]), np.array(lines[1:])


def test_exported_step_equals_the_python_loop_over_a_run(exported):
    """The plant (5 % heavier than the model) is simulated by the Python loop; the C
    program reads the same measurements and must give the same reference and torque."""
    cfg, p, exe = exported
    cfg = dataclasses.replace(cfg, plant=cfg.model.with_scaled_inertia([1.05, 1.05]))
    steps = int(1.3 * p.traversal_time / cfg.dt)
    ref = reference_run(cfg, steps)
    n = cfg.n
    rows = np.column_stack([ref.q[:-1], ref.qd[:-1], np.full(steps, cfg.dt)])
    init, out = _run(exe, rows)
    assert init == pytest.approx(ref.z[0, 2 * n:2 * n + 3], abs=0)
    state = ref.z[1:, 2 * n:2 * n + 3]                      # s, s', x_f after each step
    assert np.abs(out[:, 1:4] - state).max() <= 1e-10
    tau = ref.tau_cmd
    assert np.abs(out[:, 5:5 + n] - tau).max() <= 1e-10 * max(1.0, np.abs(tau).max())
    assert np.abs(out[:, 4] - ref.sddot).max() <= 1e-10 * max(1.0, np.abs(ref.sddot).max())
    # the run arrives: status 1 from the step after the reference reached sf
    arrived = np.flatnonzero(state[:, 0] >= cfg.path.sf)
    assert arrived.size and np.all(out[arrived[0] + 1:, 0] == 1)
    assert np.all(out[:arrived[0], 0] != 1)


def test_exported_step_refuses_bad_input(exported):
    _, _, exe = exported
    rows = np.array([[np.nan, 0, 0, 0, 0.01], [0, 0, 0, 0, 0.0], [0, 0, 0, 0, 0.01]])
    _, out = _run(exe, rows)
    assert out[0, 0] == -1 and out[1, 0] == -1 and np.all(out[:2, 5:] == 0)
    assert out[2, 0] == 0 and out[2, 1] > 0          # the state was left as it was


def test_cli_export_c(tmp_path):
    res = subprocess.run([sys.executable, "-m", "timescale", "export-c", str(tmp_path / "x.npz"),
                          "--out", str(tmp_path)], capture_output=True, text=True)
    assert res.returncode == 2
    assert res.stderr.startswith("error:") and "x.npz" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_exported_model_as_data_takes_an_estimate(tmp_path):
    """``export-c --algorithm alg3``: the exported step reads its controller model as data;
    ``ts_set_model`` with a 5 %-heavier model's parameters gives the Python loop run with
    that model (1e-10), and refuses a massless link or a NaN (returns -1)."""
    from timescale.simulation.loop_config import model_parameters

    robot = load_robot("lab2")
    p = plan(robot, load_path("paper-ellipse"))
    file = tmp_path / "plan.npz"
    p.trajectory.save(file)
    res = subprocess.run([sys.executable, "-m", "timescale", "export-c", str(file), "--out",
                          str(tmp_path / "out"), "--kp", "81", "--kv", "18", "--dt", "0.01",
                          "--algorithm", "alg3"], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    header = (tmp_path / "out" / "timescale_online.h").read_text()
    assert "int ts_set_model(const double *model);" in header
    exe = tmp_path / "driver"
    subprocess.run(["gcc", "-std=c99", "-pedantic", "-O2", "-I", str(tmp_path / "out"), "-o",
                    str(exe), str(DRIVER),
                    str(tmp_path / "out" / "timescale_online.c"), "-lm"], check=True,
                   capture_output=True)
    heavier = robot.with_scaled_inertia([1.05, 1.05])
    cfg = config_from_file(file, "computed-torque", Gains.of(81.0, 18.0, 2),
                           SecondaryLoop("alg2"), 0.01)
    cfg = dataclasses.replace(cfg, plant=heavier, model_parameters=model_parameters(heavier))
    steps = int(1.3 * p.traversal_time / cfg.dt)
    ref = reference_run(cfg, steps)
    n = cfg.n
    rows = np.column_stack([ref.q[:-1], ref.qd[:-1], np.full(steps, cfg.dt)])
    text = " ".join(repr(float(v)) for v in model_parameters(heavier)) + "\n" + "\n".join(
        " ".join(repr(float(v)) for v in r) for r in rows) + "\n"
    out = subprocess.run([str(exe)], input=text, capture_output=True, text=True, check=True)
    lines = [[float(v) for v in line.split()] for line in out.stdout.splitlines()]
    assert lines[0] == [0.0]
    got = np.array(lines[2:])
    assert np.abs(got[:, 1:4] - ref.z[1:, 2 * n:2 * n + 3]).max() <= 1e-10
    tau = ref.tau_cmd
    assert np.abs(got[:, 5:5 + n] - tau).max() <= 1e-10 * max(1.0, np.abs(tau).max())
    n10 = 10 * robot.n
    for bad, value in ((0, 0.0), (3, np.nan), (4, -1e-3), (5, 1.0), (1, 1e200),
                       (n10, -0.1)):
        # a massless first link, a NaN centre of mass, a negative inertia, an inertia that
        # is no rigid body's (|xy| > sqrt(xx yy)), a value beyond 1e12, a negative friction
        model = model_parameters(heavier)
        model[bad] = value
        text = " ".join(repr(float(v)) for v in model) + "\n"
        out = subprocess.run([str(exe)], input=text, capture_output=True, text=True)
        assert out.stdout.splitlines()[0] == "-1"


def test_set_profile_hands_a_new_plan_to_the_running_step(exported, tmp_path):
    """ts_set_profile at a sample: from there the C step follows the new profile exactly as
    the Python loop does when its profile is swapped at that sample (1e-10); a profile
    that does not end at sf, or has a negative s'^2, is refused (-1) and changes nothing."""
    from timescale.online.reference_profile import ReferenceProfile
    from timescale.planning.constraints import Limits

    cfg, p, exe = exported
    folder = Path(exe).parent
    swap_exe = folder / "driver_swap"
    subprocess.run(["gcc", "-std=c99", "-pedantic", "-O2", "-DTS_PROFILE_SWAP", "-I",
                    str(folder / "out"), "-o", str(swap_exe), str(DRIVER),
                    str(folder / "out" / "timescale_online.c"), "-lm"], check=True,
                   capture_output=True)
    cfg = dataclasses.replace(cfg, plant=cfg.model.with_scaled_inertia([1.05, 1.05]))
    slower = plan(cfg.model, cfg.path, Limits(torque_scale=0.8)).profile
    k, steps, n = 60, int(1.5 * p.traversal_time / cfg.dt), cfg.n
    first = reference_run(cfg, k)
    swapped = dataclasses.replace(cfg, profile=ReferenceProfile(slower, True))
    second = reference_run(swapped, steps - k, z0=first.z[-1])
    q = np.vstack([first.q[:-1], second.q[:-1]])
    qd = np.vstack([first.qd[:-1], second.qd[:-1]])
    rows = np.column_stack([q, qd, np.full(steps, cfg.dt)])

    def run_with(profile_arrays) -> list[list[float]]:
        head = f"{int(profile_arrays[0])} {int(profile_arrays[1])} "
        text = head + " ".join(repr(float(v)) for v in profile_arrays[2:]) + "\n" + "\n".join(
            " ".join(repr(float(v)) for v in r) for r in rows) + "\n"
        out = subprocess.run([str(swap_exe)], input=text, capture_output=True, text=True,
                             check=True)
        return [line.split() for line in out.stdout.splitlines()]

    good = [k, slower.cells, *slower.s, *slower.xa, *slower.xb, *slower.da, *slower.db]
    lines = run_with(good)
    assert lines[1 + k] == ["set", "0"] and lines[-1][0] == "again"
    _, unchanged = _run(exe, rows)              # the same measurements, no new profile
    # ts_init starts again on the exported plan, not on the profile handed over
    assert [float(v) for v in lines[-1][1:]] == unchanged[0].tolist()
    lines = lines[:-1]
    out = np.array([[float(v) for v in ln] for ln in lines[1:1 + k] + lines[2 + k:]])
    state = np.vstack([first.z[1:, 2 * n:2 * n + 3], second.z[1:, 2 * n:2 * n + 3]])
    assert np.abs(out[:, 1:4] - state).max() <= 1e-10
    tau = np.vstack([first.tau_cmd, second.tau_cmd])
    assert np.abs(out[:, 5:5 + n] - tau).max() <= 1e-10 * max(1.0, np.abs(tau).max())
    # the new profile is slower: the run after the swap is not the original one
    original = reference_run(cfg, steps)
    assert np.abs(original.z[k + 20:, 2 * n + 1] - state[k + 19:, 1]).max() > 1e-3
    short = list(good)
    short[2 + slower.cells] *= 0.99                       # s[cells] is not sf
    negative = list(good)
    negative[3 + slower.cells + 5] = -1.0                 # xa[5] < 0
    j = int(np.searchsorted(slower.s, first.s[-1] + 0.1))  # a tail ahead of the reference
    ahead = [k, slower.cells - j, *slower.s[j:], *(getattr(slower, a)[j:]
                                                    for a in ("xa", "xb", "da", "db"))]
    ahead = ahead[:2] + [v for part in ahead[2:] for v in np.atleast_1d(part)]
    for bad in (short, negative, ahead):
        lines = run_with(bad)[:-1]
        assert lines[1 + k] == ["set", "-1"]
        kept = np.array([[float(v) for v in ln] for ln in lines[1:1 + k] + lines[2 + k:]])
        np.testing.assert_array_equal(kept, unchanged)
