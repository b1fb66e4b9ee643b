"""A corrupt or truncated Parquet part on ``sweep --resume`` (issue 21 item 6): one warning
each, the part moved aside to ``OUT/corrupt/`` (its bytes kept), its cases run again,
every case exactly once with the numbers of the first run; reading a folder that holds
such a part is a clean error."""

from __future__ import annotations

import json
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

from timescale.errors import SweepError
from timescale.sweeps.campaign import CORRUPT_DIR, read_results, run_sweep
from timescale.sweeps.spec import load_sweep_spec

SPEC = """
name = "corrupt"
scenario = "paper-fig5"
batch = 2
[sample]
mode = "grid"
[axes]
inertia_scale = { from = 0.9, to = 1.3, num = 3 }
algorithm = ["nominal", "alg2"]
"""


def _parts(out: Path) -> list[Path]:
    return sorted((out / "results").glob("part-*.parquet"))


def _keys_in(part: Path) -> list[str]:
    import pyarrow.parquet as pq

    return pq.read_table(part, columns=["case_key"]).column(0).to_pylist()


def test_corrupt_parts_are_set_aside_and_their_cases_run_again(tmp_path, client):
    file = tmp_path / "corrupt.toml"
    file.write_text(SPEC)
    spec = load_sweep_spec(file)
    out = tmp_path / "out"
    assert run_sweep(spec, out, client=client, progress=False).ran == 6
    first = {r["case_key"]: r for r in read_results(out).to_pylist()}
    parts = _parts(out)
    assert len(parts) == 3 and sorted(first) == sorted(spec.keys())
    lost = _keys_in(parts[0]) + _keys_in(parts[2])        # (read before the damage)
    data = parts[0].read_bytes()
    parts[0].write_bytes(data[:len(data) // 2])           # truncated: a full disk
    parts[2].write_bytes(b"")                             # empty: a power loss
    damaged = {parts[0].name: parts[0].read_bytes(), parts[2].name: b""}
    with pytest.raises(SweepError, match="is corrupt or truncated") as err:
        read_results(out)                                 # a clean error, not ArrowInvalid
    assert parts[0].name in str(err.value) and "--resume" in err.value.hint
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        outcome = run_sweep(spec, out, client=client, progress=False, resume=True)
    said = [str(w.message) for w in caught if issubclass(w.category, RuntimeWarning)]
    assert len(said) == 2, said
    for name, text in zip(sorted(damaged), sorted(said)):
        assert name in text and "corrupt or truncated" in text and "run again" in text
        assert f"moved to '{out / CORRUPT_DIR / name}'" in text
    assert (outcome.ran, outcome.skipped, outcome.unfinished) == (len(lost), 2, 0) == (4, 2, 0)
    kept = {p.name: p.read_bytes() for p in (out / CORRUPT_DIR).iterdir()}
    assert kept == damaged                                 # moved, not deleted
    rows = read_results(out).to_pylist()
    keys = [r["case_key"] for r in rows]
    assert len(keys) == len(set(keys)) == 6 and sorted(keys) == sorted(spec.keys())
    for r in rows:                                         # the same numbers as the first run
        for key in ("max_path_error", "end_error", "traversal_time", "plant_min_time"):
            assert r[key] == first[r["case_key"]][key], key
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert run_sweep(spec, out, client=client, progress=False, resume=True).ran == 0

    # the command line: one 'warning:' line, the cases of the part run again, exit 0
    victim = _parts(out)[1]
    victim.write_bytes(b"PAR1 not parquet PAR1")
    res = subprocess.run([sys.executable, "-m", "timescale", "sweep", str(file), "--out",
                          str(out), "--resume", "--workers", "1", "--json", "-"],
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    # (Dask may add its own lines: "Port 8787 is already in use" when another cluster runs)
    lines = [ln for ln in res.stderr.splitlines() if "results part" in ln]
    assert len(lines) == 1 and lines[0].startswith("warning: results part"), res.stderr
    assert victim.name in lines[0] and "moved to" in lines[0]
    assert "Traceback" not in res.stderr and "error" not in res.stderr.lower(), res.stderr
    assert json.loads(res.stdout)["ran"] == 2
    keys = read_results(out).column("case_key").to_pylist()
    assert len(keys) == len(set(keys)) == 6
    assert (out / CORRUPT_DIR / f"{victim.name}").read_bytes() == b"PAR1 not parquet PAR1"


def test_a_copied_part_is_set_aside_and_a_stray_file_is_named(tmp_path, client):
    """A part copied beside the others (a user's backup) gave every one of its cases twice
    to a Parquet reader of the folder, and a stray notes.txt made the folder unreadable,
    both with exit 0 and nothing said (the second audit): on --resume the copy is moved
    aside with a warning and the folder reads every case once; the stray file is named."""
    import pyarrow.parquet as pq

    file = tmp_path / "copied.toml"
    file.write_text(SPEC)
    spec = load_sweep_spec(file)
    out = tmp_path / "out"
    run_sweep(spec, out, client=client, progress=False)
    parts = _parts(out)
    copy = parts[1].with_name(parts[1].name.replace("part-", "part-9"))
    copy.write_bytes(parts[1].read_bytes())
    (parts[0].parent / "notes.txt").write_text("my notes\n")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        outcome = run_sweep(spec, out, client=client, progress=False, resume=True)
    said = sorted(str(w.message) for w in caught if issubclass(w.category, RuntimeWarning))
    assert len(said) == 2 and outcome.ran == 0, said
    assert "holds notes.txt, not results parts" in said[0]
    assert copy.name in said[1] and "holds only cases of other parts" in said[1]
    assert (out / CORRUPT_DIR / copy.name).is_file() and not copy.exists()
    (parts[0].parent / "notes.txt").unlink()
    keys = pq.read_table(parts[0].parent).column("case_key").to_pylist()
    assert sorted(keys) == sorted(spec.keys())             # every case once
