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
from timescale.closed_loop import reference_run
from timescale.controllers import Gains
from timescale.export_c import config_from_file, export_c
from timescale.online import SecondaryLoop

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
    from timescale.closed_loop import model_parameters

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
    for bad in (0, 3):  # a massless first link, a NaN centre of mass
        model = model_parameters(heavier)
        model[bad] = 0.0 if bad == 0 else np.nan
        text = " ".join(repr(float(v)) for v in model) + "\n"
        out = subprocess.run([str(exe)], input=text, capture_output=True, text=True)
        assert out.stdout.splitlines()[0] == "-1"
