"""Algorithm 3's estimator exported as C99 (``export-c --algorithm alg3``), compiled by the
system compiler into a small program, against the numpy estimator it stands in for."""

from __future__ import annotations

import dataclasses
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from timescale import execute, load_path, load_robot, plan
from timescale.export.plan_file import config_from_file
from timescale.export.step import export_c
from timescale.online.controllers import Gains
from timescale.online.scaling import SecondaryLoop
from timescale.robot.regressor import inertial_parameters
from timescale.simulation.adaptive import Adaptation
from timescale.simulation.loop_config import model_parameters

DRIVER = Path(__file__).parent / "c" / "estimator_driver.c"
pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler")

CASES = {
    # robot, path, plant, gains, adaptation, torque held over each sample
    "ur5 payload + friction": ("ur5", "ur5-demo", lambda r: r.with_payload(3.0, [0, .05, 0]),
                               (2500.0, 100.0), Adaptation(payload_max=10.0, scales=False),
                               False),
    "lab2 scales + friction, held": ("lab2", "paper-ellipse",
                                     lambda r: r.with_scaled_inertia([1.3, 0.8]), (81.0, 18.0),
                                     Adaptation(), True),
}


def _export(tmp_path: Path, case: str):
    name, path, plant, (kp, kv), adaptation, held = CASES[case]
    robot = load_robot(name, damping=0.5) if name == "ur5" else load_robot(name)
    p = plan(robot, load_path(path))
    run = execute(p, plant(robot), kp=kp, kv=kv)
    p.trajectory.save(tmp_path / "plan.npz")
    cfg = config_from_file(tmp_path / "plan.npz", "computed-torque",
                           Gains.of([kp], [kv], robot.n), SecondaryLoop("alg2"),
                           run.config.dt)
    cfg = dataclasses.replace(cfg, model_parameters=model_parameters(cfg.model))
    est = adaptation.estimator(cfg.model, run.config.dt, held_torque=held)
    written = export_c(cfg, tmp_path / "out", est)
    exe = tmp_path / "estimator"
    subprocess.run(["gcc", "-std=c99", "-pedantic", "-Wall", "-Werror", "-O2", "-I",
                    str(tmp_path / "out"), "-o", str(exe), str(DRIVER), written["source"],
                    "-lm"], check=True, capture_output=True)
    return run, adaptation, held, cfg, exe, written


def _lines(exe, rows, *args) -> list[list[float]]:
    text = "\n".join(" ".join(repr(float(v)) for v in r) for r in rows) + "\n"
    out = subprocess.run([str(exe), *args], input=text, capture_output=True, text=True,
                         check=True)
    return [[float(v) for v in line.replace("model", "").split()]
            for line in out.stdout.splitlines()]


def _model(pm, phi: np.ndarray) -> np.ndarray:
    """What ts_estimate_model must give: ParameterMap.physical, then the links' inertial
    parameters and the friction (numpy)."""
    body = pm.physical(np.asarray(phi, float).copy())
    return np.concatenate([inertial_parameters(pm.pi(body)), pm.damping(body)])


@pytest.mark.parametrize("case", list(CASES))
def test_exported_estimator_equals_the_numpy_estimator(tmp_path, case):
    """Fed a closed-loop run sample by sample, the exported estimator gives the numpy
    estimator's estimate after every sample (1e-10 of each entry's box; it lags by one
    sample, as ``feed`` does), updates on the same samples (hold-offs after torque steps,
    the excitation gate), and ts_estimate_model turns the last estimate into the numpy
    model (1e-10 of its largest entry)."""
    run, adaptation, held, cfg, exe, written = _export(tmp_path, case)
    rec = run.record
    limits = cfg.model.torque_limits
    q, v, tau = rec.q[:-1], rec.qd[:-1], np.clip(rec.tau, -limits, limits)
    lines = _lines(exe, np.column_stack([q, v, tau]))
    got, model = np.array(lines[:-1]), np.array(lines[-1])
    twin = adaptation.estimator(cfg.model, cfg.dt, held_torque=held)
    twin.native = False
    ref = twin.feed(q, v, tau)
    pm = twin.params
    assert written["estimates"] == list(pm.names)
    width = pm.upper - pm.lower
    assert got.shape == (q.shape[0], 1 + pm.size) and ref.shape == (q.shape[0] - 1, pm.size)
    assert np.all(got[0, 1:] == 0) and got[0, 0] == 0          # the first sample waits
    assert np.abs((got[1:, 1:] - ref) / width).max() <= 1e-10
    assert int((got[:, 0] == 1).sum()) == twin.updates > q.shape[0] // 2
    assert np.all(np.isin(got[:, 0], [0, 1]))
    assert np.abs(ref[-1] - ref[len(ref) // 2]).max() > 0     # the estimate moved
    expected = _model(pm, ref[-1])
    assert model[0] == 0
    assert np.abs(model[1:] - expected).max() <= 1e-10 * np.abs(expected).max()


def test_exported_estimate_model_makes_a_rigid_body(tmp_path):
    """ts_estimate_model on estimates across (and beyond) the box: the payload's centre of
    mass pulled within its radius and its inertia made positive semi-definite as numpy's
    ParameterMap.physical does (1e-9 of the largest entry: Jacobi's eigenvectors against
    LAPACK's), and -1 for a NaN."""
    *_, cfg, exe, _ = _export(tmp_path, "ur5 payload + friction")
    pm = Adaptation(payload_max=10.0, scales=False).parameter_map(cfg.model)
    rng = np.random.default_rng(3)
    width = pm.upper - pm.lower
    phis = rng.uniform(pm.lower - 0.2 * width, pm.upper + 0.2 * width, size=(300, pm.size))
    phis[:50, 0] = rng.uniform(0, 1e-9, 50)                     # payloads of no mass
    nan = np.zeros(pm.size)
    nan[3] = np.nan
    lines = _lines(exe, np.vstack([phis, nan]), "model")
    got = np.array(lines[:-1])
    assert lines[-1][0] == -1
    assert np.all(got[:, 0] == 0)
    clipped = 0
    for phi, row in zip(phis, got[:, 1:]):
        expected = _model(pm, phi)
        assert np.abs(row - expected).max() <= 1e-9 * np.abs(expected).max()
        clipped += not np.allclose(pm.physical(phi.copy()), np.clip(phi, pm.lower, pm.upper))
    assert clipped > 100                                          # the rigid-body branch ran


def test_cli_exports_the_estimator(tmp_path):
    """``export-c --algorithm alg3 --payload-max 10``: the header declares the estimator with
    the payload's entries; without alg3 there is no estimator."""
    robot = load_robot("lab2")
    plan(robot, load_path("paper-ellipse")).trajectory.save(tmp_path / "plan.npz")
    base = [sys.executable, "-m", "timescale", "export-c", str(tmp_path / "plan.npz"),
            "--kp", "81", "--kv", "18", "--dt", "0.01"]
    res = subprocess.run(base + ["--out", str(tmp_path / "a"), "--algorithm", "alg3",
                                 "--payload-max", "2", "--no-friction"],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    header = (tmp_path / "a" / "timescale_online.h").read_text()
    assert "int ts_estimator_feed(" in header and "payload_m" in header
    assert "] friction_" not in header and "] scale_" in header
    assert "#define TS_ESTIMATES 11" in header                  # one scale, a payload of 10
    res = subprocess.run(base + ["--out", str(tmp_path / "b")], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert "ts_estimator_feed" not in (tmp_path / "b" / "timescale_online.h").read_text()
    for flags, says in ((["--payload-max", "2"], "--algorithm alg3"),
                        (["--algorithm", "alg3", "--payload-radius", "0.1"], "--payload-max"),
                        (["--algorithm", "alg3", "--payload-max", "-1"], "--payload-max -1"),
                        (["--algorithm", "alg3", "--noise-std", "0"], "--noise-std 0")):
        res = subprocess.run(base + ["--out", str(tmp_path / "c"), *flags],
                             capture_output=True, text=True)
        assert res.returncode == 2 and says in res.stderr, (flags, res.stderr)
        assert res.stderr.startswith("error:") and len(res.stderr.strip().splitlines()) == 1
    if shutil.which("g++"):  # the header links from C++ (extern "C")
        obj = tmp_path / "online.o"
        subprocess.run(["gcc", "-std=c99", "-O1", "-c", "-o", str(obj),
                        str(tmp_path / "a" / "timescale_online.c")], check=True)
        main = tmp_path / "main.cpp"
        main.write_text('#include "timescale_online.h"\nint main() { double phi[TS_ESTIMATES];'
                        ' ts_estimator_init(); ts_estimate(phi); return phi[0] != 0.0; }\n')
        subprocess.run(["g++", "-I", str(tmp_path / "a"), "-o", str(tmp_path / "cpp"),
                        str(main), str(obj), "-lm"], check=True, capture_output=True)
        assert subprocess.run([str(tmp_path / "cpp")]).returncode == 0
