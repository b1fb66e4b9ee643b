"""Robustness sweeps (issue 12): specs checked before any work, results in Parquet equal to
independent runs, every case exactly once when a worker dies, resume."""

from __future__ import annotations

import io
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from timescale import load_path, plan
from timescale.progress import Progress
from timescale.simulation.run import simulate
from timescale.simulation.scenario import load_scenario
from timescale.sweeps.campaign import SweepError, read_results, run_sweep
from timescale.sweeps.report import plot_axes, summary_rows
from timescale.sweeps.spec import load_sweep_spec

SPEC = """
name = "small"
scenario = "paper-fig5"
batch = 2
[sample]
mode = "grid"
[axes]
inertia_scale = {{ from = 0.9, to = 1.3, num = {num} }}
algorithm = ["nominal", "alg2"]
"""


def _spec(tmp_path: Path, num: int = 3, text: str | None = None) -> Path:
    file = tmp_path / "small.toml"
    file.write_text(SPEC.format(num=num) if text is None else text)
    return file


def test_results_equal_independent_runs(tmp_path, client):
    """Each Parquet row holds what a scenario file with the case's values gives through
    simulate() (its own compiled plant, not the sweep's parametric one), and the plant's
    own minimum time is plan()'s for that plant; the plots and the summary read it."""
    spec = load_sweep_spec(_spec(tmp_path))
    outcome = run_sweep(spec, tmp_path / "out", client=client, progress=False)
    assert (outcome.total, outcome.ran, outcome.skipped, outcome.unfinished) == (6, 6, 0, 0)
    rows = read_results(tmp_path / "out").to_pylist()
    assert [r["case_index"] for r in rows] == list(range(6))
    base = Path(load_scenario("paper-fig5").source).read_text()
    for r in rows[::2] + rows[-1:]:  # both algorithms, three plants
        assert r["error"] is None
        text = base.replace("inertia_scale = 1.05", f"inertia_scale = {r['inertia_scale']!r}")
        assert text != base
        file = tmp_path / f"case{r['case_index']}.toml"
        file.write_text(text.replace('name = "paper-fig5"', f'name = "case{r["case_index"]}"'))
        m = simulate(file, r["algorithm"]).metrics
        for key in ("max_path_error", "rms_path_error", "end_error", "min_gamma"):
            assert r[key] == pytest.approx(m[key], rel=1e-9, abs=1e-12), key
        assert r["reference_arrival_time"] == pytest.approx(m["reference_arrival_time"],
                                                            abs=1e-12)
        assert r["end_reason"] == m["end_reason"]
        plant = load_scenario(file)
        from timescale.simulation.scenario import build

        true_plant = build(plant)[0].plant
        own = plan(true_plant, load_path("paper-ellipse")).traversal_time
        # the sweeps' time, uncertified between nodes: under the certified plan's, by
        # less than 1e-4 relative (measured 2e-6)
        assert own * (1 - 1e-4) <= r["plant_min_time"] <= own * (1 + 1e-12)
        assert r["reference_time_ratio"] == pytest.approx(r["reference_arrival_time"] / own,
                                                          rel=1e-4)
        assert r["version_casadi"] and r["worker"] and r["wall_time"] > 0
    table = read_results(tmp_path / "out")
    summary = {row[0]: row for row in summary_rows(table, "alg2")}
    assert set(summary) == {"nominal", "alg2"} and summary["alg2"][1] == "3"
    pe = {a: max(r["max_path_error"] for r in rows if r["algorithm"] == a)
          for a in ("nominal", "alg2")}
    assert float(summary["alg2"][6]) == pytest.approx(pe["alg2"], rel=1e-3)
    files = plot_axes(table, spec, tmp_path)
    assert [f.name for f in files] == ["plot_inertia_scale.png"] and files[0].stat().st_size


def test_killed_worker_every_case_once(tmp_path, client):
    """SIGKILL one worker process once the first batches are written: the batch it held
    runs again elsewhere, and the dataset holds every case exactly once."""
    spec = load_sweep_spec(_spec(tmp_path, num=10))
    pids = list(client.run(os.getpid).values())
    parts: list[Path] = []
    killed = threading.Event()

    def on_part(part: Path) -> None:
        parts.append(part)
        if len(parts) == 2 and not killed.is_set():
            os.kill(pids[0], signal.SIGKILL)
            killed.set()
    outcome = run_sweep(spec, tmp_path / "out", client=client, progress=False,
                        on_part=on_part)
    assert killed.is_set()
    keys = read_results(tmp_path / "out").column("case_key").to_pylist()
    assert len(keys) == len(set(keys)) == 20 and outcome.unfinished == 0
    assert sorted(keys) == sorted(spec.keys())
    assert pids[0] not in client.run(os.getpid).values()  # it did die (and was replaced)


def test_resume_runs_only_the_missing_cases(tmp_path, client):
    spec = load_sweep_spec(_spec(tmp_path))
    out = tmp_path / "out"
    run_sweep(spec, out, client=client, progress=False)
    first = {r["case_key"]: r for r in read_results(out).to_pylist()}
    lost = sorted((out / "results").glob("part-*.parquet"))[1]
    lost.unlink()  # as if the driver had stopped before writing that batch
    with pytest.raises(SweepError, match="already holds sweep results: pass --resume"):
        run_sweep(spec, out, client=client, progress=False)
    outcome = run_sweep(spec, out, client=client, progress=False, resume=True)
    assert (outcome.ran, outcome.skipped) == (2, 4)
    again = {r["case_key"]: r for r in read_results(out).to_pylist()}
    assert set(again) == set(first)
    for k, r in first.items():
        assert again[k]["max_path_error"] == r["max_path_error"]
    assert run_sweep(spec, out, client=client, progress=False, resume=True).ran == 0
    other = load_sweep_spec(_spec(tmp_path, num=4))
    with pytest.raises(SweepError, match="holds the results of other cases"):
        run_sweep(other, out, client=client, progress=False, resume=True)
    # resuming into a folder with nothing to resume says so, and runs every case
    with pytest.warns(RuntimeWarning, match="holds no results of this sweep yet"):
        fresh = run_sweep(spec, tmp_path / "fresh", client=client, progress=False,
                          resume=True)
    assert (fresh.ran, fresh.skipped) == (6, 0)


def test_random_samples_are_seeded(tmp_path):
    text = (SPEC.format(num=1).replace('mode = "grid"', 'mode = "random"\ncount = 50\nseed = 4')
            .replace(", num = 1 }", " }"))
    a = load_sweep_spec(_spec(tmp_path, text=text))
    b = load_sweep_spec(_spec(tmp_path, text=text))
    x = np.array([c["inertia_scale"] for c in a.cases])
    assert a.keys() == b.keys() and len(set(a.keys())) == 50
    assert 0.9 <= x.min() and x.max() <= 1.3 and x.std() > 0.05
    assert {c["algorithm"] for c in a.cases} == {"nominal", "alg2"}


def test_progress_lines_without_a_terminal():
    """In a log, counted work is one line at each tenth and a named step one line; on a
    terminal, tqdm's bar, whose line ends when the work does."""
    stream = io.StringIO()
    bar = Progress(40, "sweep", "cases", stream=stream, tty=False)
    for _ in range(20):
        bar.advance(2)
    lines = stream.getvalue().splitlines()
    assert len(lines) == 10 and lines[-1].startswith("sweep: 40/40 cases")
    steps = io.StringIO()
    named = Progress(2, "paper", stream=steps, tty=False)
    named.advance(1, "Figure 3")
    named.advance(1, "summary")
    assert [ln.split(" (")[0] for ln in steps.getvalue().splitlines()] == [
        "paper: [1/2] Figure 3", "paper: [2/2] summary"]
    tty = io.StringIO()
    Progress(4, "sweep", "cases", stream=tty, tty=True).advance(4)
    assert "4/4" in tty.getvalue() and "\r" in tty.getvalue() and tty.getvalue().endswith("\n")


BAD = [
    ('[axes]\nmass = [1.0]', "[axes] mass is not an axis"),
    ('[axes]\ninertia_scale = []', "[axes] inertia_scale is an empty list"),
    ('[axes]\ninertia_scale = { from = 1.5, to = 0.8, num = 3 }',
     "[axes] inertia_scale is an empty range"),
    ('[axes]\ninertia_scale = { from = 0.8, to = 1.5 }', "[axes] inertia_scale misses 'num'"),
    ('[axes]\ninertia_scale = ["heavy"]', "[axes] inertia_scale has value 'heavy', expected"),
    ('[axes]\ninertia_scale = [-1.0]', "inertia_scale has value -1.0, expected a number > 0"),
    ('[axes]\nalgorithm = ["alg9"]', "[axes] algorithm has value 'alg9', expected one of"),
    ('[axes]\nnoise_q = [0.01]', "[axes] noise_q needs a sampled base scenario"),
    ('[axes]\npayload_com = [[0.0, 1.0]]', "[axes] payload_com has value [0.0, 1.0]"),
    ('batch = 0\n[axes]\nkp = [81.0]', "key 'batch' is 0"),
    ('[sample]\nmode = "random"\n[axes]\nkp = [81.0]', "[sample] count is None"),
    ('[sample]\nmode = "grid"\ncount = 3\n[axes]\nkp = [81.0]', "[sample] count is not read"),
    ('colour = 1\n[axes]\nkp = [81.0]', "top-level key 'colour' is unknown"),
    ('[axes]\ninertia_scale = [1.0, 1.0]', "[axes] inertia_scale lists 1.0 twice"),
    ('[sample]\nmode = "random"\ncount = 2\ncross = ["kp"]\n[axes]\nkv = [1.0]',
     "[sample] cross names 'kp': expected an axis of [axes]"),
    ('[sample]\nmode = "random"\ncount = 2\ncross = ["kp"]\n[axes]\n'
     'kp = { from = 1.0, to = 2.0 }', "[sample] cross names 'kp'"),
    ('[sample]\nmode = "random"\ncount = 2\ncross = "kp"\n[axes]\nkp = [1.0]',
     "[sample] cross is 'kp', expected a list"),
]


@pytest.mark.parametrize("body,message", BAD)
def test_bad_spec_exits_2_naming_the_key(tmp_path, body, message):
    """One line on stderr naming the key, exit 2, and nothing started or written."""
    head = 'name = "bad"\nscenario = "paper-fig5"\n'
    if body.startswith(("batch", "colour")):
        head, body = head + body.split("\n")[0] + "\n", "\n".join(body.split("\n")[1:])
    file = tmp_path / "bad.toml"
    file.write_text(head + body + "\n")
    out = tmp_path / "never"
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "timescale", "sweep", str(file), "--out",
                        str(out)], capture_output=True, text=True)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: bad.toml: ") and message in lines[0]
    assert not out.exists() and time.perf_counter() - t0 < 30


def test_outputs_checked_before_any_work(tmp_path):
    """--out naming a file, --json into a missing folder: exit 2, one line, at once."""
    spec = _spec(tmp_path)
    a_file = tmp_path / "taken"
    a_file.write_text("")
    for extra, message in ((["--out", str(a_file)], "is a file: expected a folder"),
                           (["--out", str(tmp_path / "o"), "--json",
                             str(tmp_path / "missing" / "x.json")], "does not exist")):
        r = subprocess.run([sys.executable, "-m", "timescale", "sweep", str(spec), *extra],
                           capture_output=True, text=True, timeout=60)
        lines = r.stderr.strip().splitlines()
        assert r.returncode == 2 and len(lines) == 1 and message in lines[0], r.stderr
    assert not (tmp_path / "o").exists()


def test_random_draws_are_cases_of_their_own(tmp_path):
    """Two random draws with the same values are two cases (two keys)."""
    text = SPEC.format(num=1).replace('mode = "grid"', 'mode = "random"\ncount = 9')
    text = text.replace("inertia_scale = { from = 0.9, to = 1.3, num = 1 }",
                        "inertia_scale = [1.0, 1.1]")
    spec = load_sweep_spec(_spec(tmp_path, text=text))
    assert len({tuple(c.items()) for c in spec.cases}) <= 4 < len(set(spec.keys())) == 9


def test_unknown_base_scenario_and_spec(tmp_path):
    file = tmp_path / "s.toml"
    file.write_text('name = "s"\nscenario = "nope"\n[axes]\nkp = [1.0]\n')
    r = subprocess.run([sys.executable, "-m", "timescale", "sweep", str(file)],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "key 'scenario' = 'nope'" in r.stderr
    r = subprocess.run([sys.executable, "-m", "timescale", "sweep", "no-such-spec"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "paper-mass" in r.stderr  # the shipped names


def test_shipped_specs_are_valid():
    from timescale.sweeps.spec import sweep_names

    assert sweep_names() == ["paper-mass", "ur5-payload"]
    paper = load_sweep_spec("paper-mass")
    assert len(paper.cases) == 144 and paper.mode == "grid"
    x = sorted({c["inertia_scale"] for c in paper.cases})
    assert x[0] == pytest.approx(0.8) and x[-1] == pytest.approx(1.5)
    ur5 = load_sweep_spec("ur5-payload")
    assert ur5.mode == "random" and len(ur5.cases) == 240
    assert max(c["payload_mass"] for c in ur5.cases) <= 8.0
    # each of the 60 drawn plants is run by every algorithm
    plants = {}
    for c in ur5.cases:
        plants.setdefault((c["payload_mass"], tuple(c["payload_com"])), []).append(
            c["algorithm"])
    assert len(plants) == 60
    assert all(sorted(a) == ["alg1", "alg2", "alg3", "nominal"] for a in plants.values())


def test_crossed_axes_run_every_draw_with_each_value(tmp_path):
    """``[sample] cross``: the axis is not drawn; every draw runs with each of its values
    (same plant values, one key per case); the other axes' draws are those of a spec
    without that axis."""
    text = (SPEC.format(num=1).replace('mode = "grid"',
                                       'mode = "random"\ncount = 7\nseed = 3\n'
                                       'cross = ["algorithm"]').replace(", num = 1 }", " }"))
    spec = load_sweep_spec(_spec(tmp_path, text=text))
    assert len(spec.cases) == 14 and len(set(spec.keys())) == 14
    assert [c["algorithm"] for c in spec.cases] == ["nominal", "alg2"] * 7
    pairs = [c["inertia_scale"] for c in spec.cases]
    assert pairs[0::2] == pairs[1::2]
    alone = load_sweep_spec(_spec(tmp_path, text=text.replace('\ncross = ["algorithm"]', "")
                                  .replace('algorithm = ["nominal", "alg2"]\n', "")))
    assert [c["inertia_scale"] for c in alone.cases] == pairs[0::2]


def test_cli_sweep_writes_results_summary_and_plots(tmp_path):
    """``timescale sweep`` end to end on its own local cluster (one worker): the JSON
    outcome, the Parquet rows, summary.md and the plot."""
    import json
    import socket

    file = _spec(tmp_path, num=2)
    out = tmp_path / "cli"
    # another cluster's dashboard on Dask's default port: distributed then warned on three
    # lines ("Perhaps you already have a cluster running?") though we ask no dashboard
    holder = socket.socket()
    try:
        holder.bind(("", 8787))
        holder.listen()
    except OSError:        # held already, by something else: the same test
        pass
    try:
        r = subprocess.run([sys.executable, "-m", "timescale", "sweep", str(file), "--out",
                            str(out), "--workers", "1", "--json", "-"],
                           capture_output=True, text=True, timeout=300)
    finally:
        holder.close()
    assert r.returncode == 0, r.stderr
    assert r.stderr == "", r.stderr   # success: nothing on stderr (no notice, no progress)
    outcome = json.loads(r.stdout)
    assert (outcome["cases"], outcome["ran"], outcome["workers"]) == (4, 4, 1)
    assert read_results(out).num_rows == 4
    assert "| alg2 | 2 | 0 |" in (out / "summary.md").read_text()
    assert (out / "plot_inertia_scale.png").stat().st_size > 0
    r = subprocess.run([sys.executable, "-m", "timescale", "sweep", str(file), "--out",
                        str(out)], capture_output=True, text=True)
    assert r.returncode == 2 and "pass --resume" in r.stderr


@pytest.mark.parametrize("mass", [0.0, 5.0])
def test_sweep_time_is_the_certified_plans_within_1e4(mass):
    """The plant minimum time a sweep records (the sweeps' time, not certified between
    nodes) against plan() on ur5 with a payload: never slower, within 1e-4 relative
    (measured 2.6e-5 / 5.4e-5)."""
    from timescale import load_robot
    from timescale.planning.constraints import Limits, PathConstraints
    from timescale.planning.phase_plane import sweep_time
    from timescale.projection import project

    robot = load_robot("ur5", damping=0.5)
    plant = robot.with_payload(mass, com=[0, 0.05, 0]) if mass else robot
    path = load_path("ur5-demo")
    t = sweep_time(PathConstraints(project(plant, path, parametric=True), Limits()), 1000)
    own = plan(plant, path).traversal_time
    assert own * (1 - 1e-4) <= t <= own * (1 + 1e-12)
