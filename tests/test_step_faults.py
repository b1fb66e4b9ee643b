"""Faults the on-line step must not follow (issue 21, item 5).

The simulator: a loop whose tracking error grows at its step (``kp = 1e12`` at 1 ms) is
refused before it runs, by the linearised error map at that step
(:mod:`timescale.simulation.stability`, checked here against closed forms worked out by
hand), and a run whose state becomes NaN or infinite ends as "diverged", never as
"reached the end".

The exported C step (``ts_step``): a non-finite measurement, a non-finite or impossible
state, and a measurement that moved farther than the velocity limits allow since the
last accepted one are each refused with their own status, the reference left where it
was and the torque 0 (compiled and run, ``tests/c/step_fault_driver.c``).
"""

from __future__ import annotations

import dataclasses
import functools
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from timescale import TimescaleError, load_robot
from timescale.simulation.closed_loop import rollout
from timescale.simulation.metrics import run_metrics
from timescale.simulation.run import run_config
from timescale.simulation.scenario import build, load_scenario
from timescale.simulation.twin import reference_run
from timescale.tolerances import DIVERGED_MAGNITUDE


# -- the simulator: refused before it runs -------------------------------------------
def _fig5(**changes):
    cfg, _ = build(load_scenario("paper-fig5"))
    return dataclasses.replace(cfg, **changes)


def _rk4(z: complex) -> complex:
    return 1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24


@pytest.mark.parametrize("kp,kv,mode,dt,delay", [
    (81.0, 18.0, "continuous", 1e-3, False), (1e12, 18.0, "continuous", 1e-3, False),
    (4e6, 100.0, "continuous", 1e-3, False), (289.0, 21.0, "sampled", 0.017, False),
    (289.0, 0.0, "sampled", 0.017, False), (2500.0, 100.0, "sampled", 0.017, False),
    (289.0, 21.0, "sampled", 0.017, True), (2500.0, 100.0, "sampled", 0.017, True)])
def test_error_map_against_closed_forms(kp, kv, mode, dt, delay):
    """Plant = model, no friction: computed torque leaves ``e'' = -kp e - kv e'`` per joint.
    Continuous RK4 multiplies each mode by R(h lambda) (lambda the roots of
    ``l^2 + kv l + kp``); a held torque over the sample gives the exact double-integrator
    map ``[[1 - kp h^2/2, h - kv h^2/2], [-kp h, 1 - kv h]]`` (RK4 is exact on it), the
    delay one built by hand from ``u_k = -(kp e_{k-1} + kv e'_{k-1})``."""
    from timescale.simulation.stability import spectral_radius

    robot = load_robot("lab2", damping=0.0)
    cfg = _fig5(model=robot, plant=robot, mode=mode, dt=dt, delay=delay, substeps=4,
                gains=type(_fig5().gains).of(kp, kv, 2), name="closed-form")
    h = dt
    if mode == "continuous":
        roots = np.roots([1.0, kv, kp])
        expected = max(abs(_rk4(h * r)) for r in roots)
    elif not delay:
        a = np.array([[1 - kp * h**2 / 2, h - kv * h**2 / 2], [-kp * h, 1 - kv * h]])
        expected = np.abs(np.linalg.eigvals(a)).max()
    else:   # state (e_k, e'_k, e_{k-1}, e'_{k-1})
        a = np.array([[1, h, -kp * h**2 / 2, -kv * h**2 / 2], [0, 1, -kp * h, -kv * h],
                      [1, 0, 0, 0], [0, 1, 0, 0]])
        expected = np.abs(np.linalg.eigvals(a)).max()
    rho, _ = spectral_radius(cfg)
    assert rho == pytest.approx(expected, rel=1e-6)   # (kp = 81, kv = 18: a double root)
    if kv == 0.0:   # held torque, no damping: det = 1 + kp h^2 / 2 > 1, never stable
        assert rho > 1


def test_unstable_gains_refused_before_the_run():
    """paper-fig5 with kp = 1e12 'reached the end' after 0.005 s of a 3.05 s plan: now
    refused, naming the gains, the step and how fast the error grows, with a step that
    would be stable (the error's modes are nearly imaginary, +-1e6 i: RK4's bound on the
    imaginary axis, 2 sqrt(2) / 1e6 = 2.83e-6 s)."""
    cfg = _fig5(gains=type(_fig5().gains).of(1e12, 18.0, 2), name="kp1e12")
    with pytest.raises(TimescaleError) as err:
        run_config(cfg, 8.0)
    text = str(err.value)
    assert "kp = 1e+12" in text and "dt = 0.001 s" in text and "unstable" in text
    dt_max = float(err.value.hint.split("dt <= ")[1].split(" s")[0])
    assert 2.5e-6 < dt_max < 3.0e-6


def test_cli_refuses_unstable_gains(tmp_path):
    scenario = (Path(load_scenario("paper-fig5").source).read_text()
                .replace("kp = [81.0, 81.0]", "kp = 1e12"))
    file = tmp_path / "fig5-stiff.toml"
    file.write_text(scenario)
    res = subprocess.run([sys.executable, "-m", "timescale", "simulate", str(file)],
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 2, res.stdout + res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: gains kp = 1e+12")
    assert lines[0].count("; hint: ") == 1 and "Traceback" not in res.stderr


def test_export_c_refuses_unstable_gains(tmp_path):
    """export-c at its sample period: kp = 1e12 with kv = 100 held over 1 ms is unstable
    (held torque needs kp h / 2 < kv: h < 2e-10 s); exit 2, one line, no file written."""
    from timescale import load_path, plan

    plan(load_robot("lab2"), load_path("paper-ellipse")).trajectory.save(tmp_path / "p.npz")
    res = subprocess.run([sys.executable, "-m", "timescale", "export-c", str(tmp_path / "p.npz"),
                          "--out", str(tmp_path / "out"), "--kp", "1e12", "--kv", "100"],
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 2, res.stdout + res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: gains kp = 1e+12, kv = 100")
    dt_max = float(lines[0].split("dt <= ")[1].split(" s")[0])
    assert 1.98e-10 <= dt_max <= 2.0e-10    # (bisection to 1 % from below)
    assert not (tmp_path / "out" / "timescale_online.c").exists()


def test_the_shipped_scenarios_are_stable():
    """Every scenario in models/ passes (measured spectral radii 0.87 to 0.99)."""
    from timescale.simulation.scenario import scenario_names
    from timescale.simulation.stability import check_stability, spectral_radius

    for name in scenario_names():
        cfg, _ = build(load_scenario(name))
        check_stability(cfg)
        assert spectral_radius(cfg)[0] < 1


# -- the simulator: a run that diverges ends as diverged ------------------------------
def test_diverged_run_is_reported_as_diverged():
    """A plant whose friction is too stiff for RK4 at 1 ms (D/H = 1e4 /s: h|lambda| = 10,
    RK4 grows 291-fold per step) overflows to inf and NaN within 400 steps.  run_config
    refuses it beforehand; rolled out anyway, its metrics say "diverged" with the time,
    not "reached the end", and cover only its part below DIVERGED_MAGNITUDE."""
    base = _fig5()
    plant = base.plant.with_friction(1e4)
    cfg = dataclasses.replace(base, plant=plant, name="stiff-friction")
    with pytest.raises(TimescaleError, match="unstable"):
        run_config(cfg, 1.0)
    rec = rollout(cfg, 400)
    assert not np.isfinite(rec.z).all()              # it did diverge
    m = run_metrics(cfg, rec)
    assert m["diverged"] and not m["reached_end"] and m["traversal_time"] is None
    assert m["end_reason"].startswith("diverged at t = ")
    first_bad = int(np.flatnonzero(~np.isfinite(rec.z).all(axis=1))[0])
    assert m["end_index"] < first_bad
    assert np.abs(rec.z[:m["end_index"] + 1, :7]).max() <= DIVERGED_MAGNITUDE
    assert np.isfinite([m["max_path_error"], m["rms_path_error"], m["end_error"]]).all()


def test_finite_runs_are_not_diverged():
    cfg = _fig5()
    rec, m = run_config(cfg, 8.0)
    assert m["reached_end"] and not m["diverged"]
    assert m["end_reason"] == "reached the end"


# -- the exported step: what ts_step refuses -----------------------------------------
DRIVER = Path(__file__).parent / "c" / "step_fault_driver.c"
needs_gcc = pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler")


@functools.cache
def _exported(robot_name: str, path_name: str, kp: float, kv: float, folder: str):
    """A plan exported (Algorithm 2, 1 ms) and compiled with the fault driver: the loop
    config, the plan and the program."""
    from timescale import load_path, plan
    from timescale.export.plan_file import config_from_file
    from timescale.export.step import export_c
    from timescale.online.controllers import Gains
    from timescale.online.scaling import SecondaryLoop

    out = Path(folder)
    robot = load_robot(robot_name)
    p = plan(robot, load_path(path_name))
    p.trajectory.save(out / "plan.npz")
    cfg = config_from_file(out / "plan.npz", "computed-torque", Gains.of(kp, kv, robot.n),
                           SecondaryLoop("alg2"), 1e-3)
    written = export_c(cfg, out / "c")
    exe = out / "faults"
    subprocess.run(["gcc", "-std=c99", "-pedantic", "-Wall", "-O2", "-I", str(out / "c"),
                    "-o", str(exe), str(DRIVER), written["source"], "-lm"], check=True,
                   capture_output=True)
    return cfg, p, exe


@pytest.fixture(scope="module")
def lab2(tmp_path_factory):
    return _exported("lab2", "paper-ellipse", 81.0, 18.0, str(tmp_path_factory.mktemp("lab2")))


@pytest.fixture(scope="module")
def ur5(tmp_path_factory):
    return _exported("ur5", "ur5-demo", 2500.0, 100.0, str(tmp_path_factory.mktemp("ur5")))


def _drive(exe, lines: list[str]) -> list[list[float]]:
    """Run the driver on command lines; its steps' output lines as numbers (status, s, s',
    x_f, s'', tau)."""
    res = subprocess.run([str(exe)], input="\n".join(lines) + "\n", capture_output=True,
                         text=True, check=True, timeout=120)
    return [[float(v) for v in ln.split()] for ln in res.stdout.splitlines()
            if not ln.startswith("init")]


def _m(q, qd, dt) -> str:
    return "m " + " ".join(repr(float(v)) for v in (*q, *qd, dt))


def _measurements(cfg, steps: int):
    """The measurements of the loop run in plain Python on the exact model."""
    ref = reference_run(cfg, steps)
    return ref.q[:-1], ref.qd[:-1]


def _glitch(cfg, p, exe, joints, offset, k=100):
    """Sample k's q is off by ``offset`` on ``joints``; the rest is the exact run's."""
    steps = int(1.3 * p.traversal_time / cfg.dt)
    q, qd = _measurements(cfg, steps)
    clean = np.array(_drive(exe, [_m(a, b, cfg.dt) for a, b in zip(q, qd)]))
    bad_q = q.copy()
    bad_q[k, joints] += offset
    out = np.array(_drive(exe, [_m(a, b, cfg.dt) for a, b in zip(bad_q, qd)]))
    return clean, out


def _assert_refused_and_unmoved(cfg, p, clean, out, k=100):
    n = cfg.n
    assert out[k, 0] == -3                                  # TS_JUMP
    np.testing.assert_array_equal(out[k, 1:4], out[k - 1, 1:4])   # s, s', x_f as they were
    assert np.all(out[k, 5:5 + n] == 0.0)                   # no command
    after = out[k + 1:]
    assert np.all(after[:, 0] >= 0)                         # the next samples are followed
    peak = p.profile.sdot(p.profile.s).max()
    assert after[:, 2].max() <= 1.01 * peak
    # it arrives when the clean run does, to a few samples (lab2: 1 ms before it; the
    # measurements are the clean run's, whose robot the refused sample left a step ahead)
    t_out = (np.flatnonzero(out[:, 1] >= cfg.path.sf)[0] + 1) * cfg.dt
    t_clean = (np.flatnonzero(clean[:, 1] >= cfg.path.sf)[0] + 1) * cfg.dt
    assert abs(t_out - t_clean) <= 5 * cfg.dt
    assert np.abs(out[:, 1] - clean[:, 1]).max() <= 2 * peak * cfg.dt


@needs_gcc
def test_a_glitch_of_1e4_does_not_move_the_reference(lab2):
    """lab2: every joint's q off by 1e4 at one sample used to put the reference on sf at
    that sample (s = 6.283 after 0.1 s of a 3.05 s plan); now refused (-3), the reference
    kept, and the run goes on as the clean one, one sample behind at most."""
    cfg, p, exe = lab2
    clean, out = _glitch(cfg, p, exe, [0, 1], 1e4)
    _assert_refused_and_unmoved(cfg, p, clean, out)


@needs_gcc
def test_a_glitch_of_1e8_does_not_move_the_reference(ur5):
    """ur5: joint 2's q off by 1e8 at one sample used to put the reference on sf within the
    millisecond; now refused (-3), as above."""
    cfg, p, exe = ur5
    clean, out = _glitch(cfg, p, exe, [1], 1e8)
    _assert_refused_and_unmoved(cfg, p, clean, out)


@needs_gcc
def test_a_bad_state_is_refused(lab2):
    """A state ts_step never leaves - s = NaN used to give status 0 with s = sf - is
    refused (-2) and left as it was, torque 0; ts_init starts again."""
    cfg, p, exe = lab2
    q, qd = _measurements(cfg, 3)
    sf = cfg.path.sf
    for state in (("nan", 0.5, 0.0), (1.0, "nan", 0.0), (1.0, 0.5, "inf"), (1.0, -0.1, 0.0),
                  (sf + 0.1, 0.0, 0.0), (-0.1, 0.5, 0.0), (1.0, "inf", 0.0)):
        x = "x " + " ".join(str(v) for v in state)
        out = _drive(exe, [_m(q[0], qd[0], cfg.dt), x, _m(q[1], qd[1], cfg.dt), "i",
                           _m(q[0], qd[0], cfg.dt)])
        assert out[0][0] == 0 and out[1][0] == -2, state
        kept = [float(v) for v in state]
        np.testing.assert_array_equal(out[1][1:4], kept)
        assert all(v == 0.0 for v in out[1][5:])
        assert out[2][0] == 0 and out[2][1] > cfg.path.s0      # after ts_init: followed


@needs_gcc
def test_the_jump_bound_is_the_documented_factor(ur5):
    """A measurement may move TS_JUMP_FACTOR (2) x the velocity limit x the time since the
    last accepted one: 0.95 of that is followed, 1.05 refused, and after a refusal the
    allowance covers the time since (two samples); likewise |q'| against 2 x the limit."""
    from timescale.tolerances import MEASUREMENT_JUMP_FACTOR

    cfg, p, exe = ur5
    q, qd = _measurements(cfg, 2)
    dt, v = cfg.dt, cfg.model.limits.velocity
    step = MEASUREMENT_JUMP_FACTOR * v[0] * dt
    first = _m(q[0], qd[0], dt)

    def moved(fraction, samples=1):
        a = q[0].copy()
        a[0] += fraction * step * samples
        return _m(a, qd[0], dt)

    out = _drive(exe, ["i", first, moved(0.95), "i", first, moved(1.05),
                       "i", first, moved(3.0), moved(0.95, 2)])
    assert [r[0] >= 0 for r in out] == [True, True, True, False, True, False, True]
    assert out[3][0] == -3 and out[5][0] == -3
    fast = qd[0].copy()
    for fraction, ok in ((0.95, True), (1.05, False)):
        fast[0] = fraction * MEASUREMENT_JUMP_FACTOR * v[0]
        out = _drive(exe, ["i", _m(q[0], fast, dt)])
        assert (out[0][0] >= 0) == ok and (ok or out[0][0] == -3)


@needs_gcc
def test_non_finite_measurements_and_overflow(lab2):
    """A NaN or infinite q' or dt <= 0: -1, as a NaN q was; a finite q so large that the
    step's numbers overflow (1e307: kp e is inf): -4, no torque."""
    cfg, _, exe = lab2
    q, qd = _measurements(cfg, 2)
    inf_qd = qd[0].copy()
    inf_qd[1] = np.inf
    huge = q[0].copy()
    huge[0] = 1e307
    out = _drive(exe, ["i", _m(q[0], inf_qd, cfg.dt), _m(q[0], qd[0], 0.0),
                       _m(q[0], qd[0], -cfg.dt), "i", _m(huge, qd[0], cfg.dt),
                       _m(q[0], qd[0], cfg.dt)])
    assert [r[0] for r in out[:3]] == [-1, -1, -1]
    assert out[3][0] == -4 and all(v == 0.0 for v in out[3][5:])
    assert out[4][0] == 0


def test_a_sample_period_beyond_the_stable_one_is_refused(lab2):
    """dt = 10 s or 1e308 s moved the reference to the path's end in one call (the second
    audit); now a dt above TS_DT_MAX (the header's: the longest period at which the gains
    keep the loop stable, from the linearised loop) is -1, the reference where it was; just
    below it, a step."""
    from timescale.simulation.stability import largest_stable_step

    cfg, _, exe = lab2
    header = (exe.parent / "c" / "timescale_online.h").read_text()
    dt_max = float(header.split("#define TS_DT_MAX ")[1].split()[0])
    assert dt_max == pytest.approx(largest_stable_step(dataclasses.replace(cfg, dt=1.0)))
    q, qd = _measurements(cfg, 1)
    out = _drive(exe, ["i", _m(q[0], qd[0], 10.0), _m(q[0], qd[0], 1e308),
                       _m(q[0], qd[0], dt_max * 1.001), _m(q[0], qd[0], dt_max * 0.999)])
    assert [r[0] for r in out[:3]] == [-1, -1, -1]
    assert all(r[1] == out[0][1] and r[2] == out[0][2] for r in out[:3])
    assert out[3][0] in (0, 2) and out[3][1] > out[0][1]


def test_the_header_says_what_each_status_means_and_that_tau_is_unclipped(tmp_path):
    """Every status of STATUS is defined in the header with its value and a line saying
    what it means; out.tau is said to be NOT clipped; the speed bounds and the factor."""
    from timescale import load_path, plan
    from timescale.export.plan_file import config_from_file
    from timescale.export.step import STATUS, export_c
    from timescale.online.controllers import Gains
    from timescale.online.scaling import SecondaryLoop

    robot = load_robot("lab2")
    plan(robot, load_path("paper-ellipse")).trajectory.save(tmp_path / "plan.npz")
    cfg = config_from_file(tmp_path / "plan.npz", "computed-torque", Gains.of(81, 18, 2),
                           SecondaryLoop("alg2"), 1e-3)
    export_c(cfg, tmp_path)
    header = (tmp_path / "timescale_online.h").read_text()
    names = {"following": "TS_FOLLOWING", "arrived": "TS_ARRIVED", "conflict": "TS_CONFLICT",
             "bad input": "TS_BAD_INPUT", "bad state": "TS_BAD_STATE", "jump": "TS_JUMP",
             "overflow": "TS_OVERFLOW"}
    assert set(names) == set(STATUS)
    for key, macro in names.items():
        value = STATUS[key]
        literal = str(value) if value >= 0 else f"({value})"
        line = next(ln for ln in header.splitlines() if ln.startswith(f"#define {macro} "))
        assert line.split()[2] == literal and "/*" in line and len(line.split("/*")[1]) > 10
    assert "NOT clipped to the torque" in header
    assert "#define TS_JUMP_FACTOR 2.0" in header and "#define TS_VELOCITY_BOUNDS {" in header
    assert "joint 1 the plan's peak; joint 2 the plan's peak" in header   # lab2: no limits
    assert "(V)" in header and "(V/s, per joint" in header                # lab2's units


# -- the gains have no default ------------------------------------------------------
def test_export_c_without_gains_is_a_clean_error(tmp_path):
    """export-c's --kp 2500 --kv 100 were the UR5's whatever the robot (on lab2, in nominal
    execution at 1 ms on the exact model, they commanded 96x its torque limits; lab2's own
    81, 18: 1.1x); now they are required: without either, exit 2 with one line naming the
    missing flag and the scenarios' gains as a hint, and no file written."""
    from timescale import load_path, plan

    plan(load_robot("lab2"), load_path("paper-ellipse")).trajectory.save(tmp_path / "p.npz")
    base = [sys.executable, "-m", "timescale", "export-c", str(tmp_path / "p.npz"), "--out",
            str(tmp_path / "out")]
    for flags, missing in (([], "--kp and --kv"), (["--kp", "81"], "--kv"),
                           (["--kv", "18"], "--kp")):
        res = subprocess.run(base + flags, capture_output=True, text=True, timeout=600)
        assert res.returncode == 2, res.stdout + res.stderr
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"error: {missing} not given"), lines
        assert "hint: " in lines[0] and "kp 81, kv 18 on lab2" in lines[0]
        assert not (tmp_path / "out").exists()
    res = subprocess.run(base + ["--kp", "81", "--kv", "18"], capture_output=True, text=True,
                         timeout=600)
    assert res.returncode == 0 and (tmp_path / "out" / "timescale_online.c").exists()


def test_execute_without_gains_is_a_clean_error():
    from timescale import load_path, plan
    from timescale.simulation.run import execute

    robot = load_robot("lab2")
    p = plan(robot, load_path("paper-ellipse"))
    with pytest.raises(TimescaleError, match="kp and kv not given") as err:
        execute(p, robot)
    assert "kp 81, kv 18 on lab2" in err.value.hint
