"""The compile cache through faults (issue 21 item 2): a truncated, empty, changed or
unloadable library is built again with one warning, never loaded (a truncated shared
object kills the process that maps it with a bus error); concurrent first runs under
``umask 000``; a build killed with SIGKILL, then a rerun; a cache folder this user cannot
write to; the notice and progress a compilation prints on stderr (item 8).

Every run that could crash runs in its own process, so a regression fails a test rather
than killing pytest."""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from timescale.codegen import cache
from timescale.progress import elapsed

SCRIPT = textwrap.dedent("""
    import casadi as ca, json, sys
    from timescale.codegen import compile as tc
    x = ca.SX.sym("x", 3); y = ca.SX.sym("y")
    fn = ca.Function("f_fault", [x, y], [ca.sin(x) * y + x[0] ** 3], ["x", "y"], ["a"])
    out = tc.compile_function(fn, directory=sys.argv[1])
    print(json.dumps({**tc.stats, "value": float(out([1, 2, 3], 2)[0])}))
""")
VALUE = float(np.sin(1.0) * 2 + 1)   # f_fault(x=[1, 2, 3], y=2)[0], by hand


def _env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != cache.NOTICE_ENV}
    env[cache.NOTICE_ENV] = "0"
    env.update(extra)
    return env


def _start(folder: Path, **kw) -> subprocess.Popen:
    env = kw.pop("env", None) or _env()
    return subprocess.Popen([sys.executable, "-c", SCRIPT, str(folder)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def _run(folder: Path, **kw) -> tuple[subprocess.Popen, str, str]:
    proc = _start(folder, **kw)
    out, err = proc.communicate(timeout=300)
    return proc, out, err


def _stats(out: str) -> dict:
    return json.loads(out.strip().splitlines()[-1])


def _library(folder: Path) -> Path:
    (lib,) = folder.glob("f_fault_*.so")
    return lib


def _warnings(err: str) -> list[str]:
    return [ln for ln in err.splitlines() if "Warning:" in ln]


def _damage_truncate(lib: Path) -> str:
    # past the ELF headers, inside the mapped segments: the code before this test died
    # of SIGBUS here (exit 135) on every later run
    with open(lib, "r+b") as fh:
        fh.truncate(4000)
    return "is truncated or changed (4000 bytes"


def _damage_empty(lib: Path) -> str:
    lib.write_bytes(b"")
    return "is empty"


def _damage_record(lib: Path) -> str:
    record = lib.with_name(lib.name + cache.RECORD)
    size = lib.stat().st_size
    record.write_text(f"{'0' * 64} {size}\n")
    return "does not match the SHA-256 recorded"


def _damage_byte(lib: Path) -> str:
    data = bytearray(lib.read_bytes())
    data[len(data) // 2] ^= 0xFF
    lib.write_bytes(bytes(data))
    return "does not match the SHA-256 recorded"


def _damage_unloadable(lib: Path) -> str:
    # not a shared object, but recorded as the build's: the check passes, the load fails
    junk = b"not an ELF file\n" * 100
    lib.write_bytes(junk)
    import hashlib

    lib.with_name(lib.name + cache.RECORD).write_text(
        f"{hashlib.sha256(junk).hexdigest()} {len(junk)}\n")
    return "could not be loaded"


@pytest.mark.parametrize("damage", [_damage_truncate, _damage_empty, _damage_record,
                                    _damage_byte, _damage_unloadable],
                         ids=["truncated", "empty", "wrong-hash", "changed-byte",
                              "unloadable"])
def test_a_damaged_library_is_rebuilt_with_one_warning(tmp_path, damage):
    proc, out, err = _run(tmp_path)
    assert proc.returncode == 0, err
    lib = _library(tmp_path)
    good = lib.read_bytes()
    says = damage(lib)
    proc, out, err = _run(tmp_path)
    assert proc.returncode == 0, (proc.returncode, err)    # not -7 (SIGBUS), not 1
    stats = _stats(out)
    assert (stats["compiled"], stats.get("rebuilt"), stats["loaded_from_cache"]) == (1, 1, 0)
    assert stats["value"] == pytest.approx(VALUE, rel=1e-15)
    (warning,) = _warnings(err)
    assert says in warning and "it is not loaded, and built again" in warning, err
    assert lib.stat().st_size == len(good) and cache.problem(lib) is None
    proc, out, err = _run(tmp_path)     # and the rebuilt library is loaded as it is
    assert proc.returncode == 0 and _stats(out)["loaded_from_cache"] == 1 and not err


def test_four_concurrent_first_runs_under_umask_000(tmp_path):
    """gcc writes 0777 under umask 000: the library is made 0600 before it is renamed
    into place, so it is not judged another's and rebuilt on every run; four first runs
    at once build it once, none fails, and nothing is left behind."""
    procs = [_start(tmp_path, umask=0) for _ in range(4)]
    results = [(p, *p.communicate(timeout=300)) for p in procs]
    assert all(p.returncode == 0 for p, _, _ in results), [e for _, _, e in results]
    assert all(not _warnings(err) for _, _, err in results), [e for _, _, e in results]
    stats = [_stats(out) for _, out, _ in results]
    assert sum(s["compiled"] for s in stats) == 1
    assert sum(s["loaded_from_cache"] for s in stats) == 3
    assert all(s["value"] == pytest.approx(VALUE, rel=1e-15) for s in stats)
    lib = _library(tmp_path)
    record = lib.with_name(lib.name + cache.RECORD)
    assert lib.stat().st_mode & 0o777 == 0o600 and record.stat().st_mode & 0o777 == 0o600
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([lib.name, record.name])
    again = [_run(tmp_path, umask=0) for _ in range(2)]
    assert all(p.returncode == 0 and not _warnings(e) for p, _, e in again)
    assert all(_stats(o)["compiled"] == 0 for _, o, _ in again)


def test_four_concurrent_runs_on_a_truncated_library(tmp_path):
    """Four processes find the same truncated library: one builds it again (one warning),
    the others wait for it and load it; none maps the truncated file."""
    proc, _, err = _run(tmp_path)
    assert proc.returncode == 0, err
    _damage_truncate(_library(tmp_path))
    procs = [_start(tmp_path) for _ in range(4)]
    results = [(p, *p.communicate(timeout=300)) for p in procs]
    assert all(p.returncode == 0 for p, _, _ in results), [(p.returncode, e)
                                                          for p, _, e in results]
    stats = [_stats(out) for _, out, _ in results]
    assert sum(s["compiled"] for s in stats) == 1 and sum(s.get("rebuilt", 0) for s in stats) == 1
    assert sum(len(_warnings(err)) for _, _, err in results) == 1
    assert cache.problem(_library(tmp_path)) is None


HANGING_CC = """#!/bin/sh
# a compiler that, while TS_TEST_HANG names a file, writes part of its output, touches
# that file and hangs (a build to kill); otherwise gcc
out=""; prev=""
for a in "$@"; do [ "$prev" = "-o" ] && out="$a"; prev="$a"; done
if [ -n "$TS_TEST_HANG" ]; then
  head -c 3000 "$(command -v gcc)" > "$out"; touch "$TS_TEST_HANG"; sleep 120; exit 1
fi
if [ -n "$TS_TEST_SLOW" ]; then sleep "$TS_TEST_SLOW"; fi
exec gcc "$@"
"""


def _compiler(tmp_path: Path) -> Path:
    cc = tmp_path / "cc-wrapper"
    cc.write_text(HANGING_CC)
    cc.chmod(0o755)
    return cc


def test_a_build_killed_with_sigkill_then_a_rerun(tmp_path):
    """SIGKILL to a build's process group in the middle of compiling leaves a lock file,
    a partial library and the build's source folder; the rerun builds the library, loads
    it, and removes them all."""
    cc, folder, marker = _compiler(tmp_path), tmp_path / "cache", tmp_path / "hanging"
    proc = _start(folder, env=_env(CC=str(cc), TS_TEST_HANG=str(marker)),
                  start_new_session=True)
    deadline = time.monotonic() + 120
    while not marker.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert marker.exists(), proc.communicate()
    os.killpg(proc.pid, signal.SIGKILL)
    proc.communicate()
    left = sorted(p.name for p in folder.iterdir())
    assert any(n.endswith(".lock") for n in left) and any(n.endswith(".tmp") for n in left)
    assert not list(folder.glob("*.so")), left
    proc, out, err = _run(folder, env=_env(CC=str(cc)))
    assert proc.returncode == 0, err
    assert _stats(out)["compiled"] == 1 and _stats(out)["value"] == pytest.approx(VALUE)
    lib = _library(folder)
    assert sorted(p.name for p in folder.iterdir()) == sorted([lib.name,
                                                               lib.name + cache.RECORD])


def test_leftovers_of_other_libraries_go_unless_their_build_runs(tmp_path):
    """A build removes the lock and partial files of any library whose lock no one
    holds (a killed build's), and leaves those of a library being built."""
    folder = tmp_path / "cache"
    folder.mkdir(mode=0o700)
    stale = [folder / "old_0123.so.lock", folder / ".old_0123.so.999.tmp",
             folder / ".gone_4567.so.998.record.tmp"]
    for p in stale:
        p.write_text("left by a killed build")
    (folder / ".old_0123.so.999.x1y2.tmp").mkdir()
    busy = folder / ".busy_89ab.so.997.tmp"
    with cache.locked(folder / "busy_89ab.so") as held:
        assert held
        busy.write_text("being written")
        proc, out, err = _run(folder)
        assert proc.returncode == 0, err
        assert busy.exists() and (folder / "busy_89ab.so.lock").exists()
    lib = _library(folder)
    assert sorted(p.name for p in folder.iterdir()) == sorted(
        [lib.name, lib.name + cache.RECORD, busy.name])


def _drop_root_powers():
    """A function for the child, before exec (preexec_fn), that drops the capabilities
    that let root write anywhere (CAP_DAC_OVERRIDE, CAP_DAC_READ_SEARCH) from the bounding
    set: the program then runs as root under the file modes, as any user does.  Made in
    the parent (no import after the fork); the child exits 97 if the kernel refuses."""
    import ctypes

    prctl = ctypes.CDLL(None, use_errno=True).prctl

    def drop() -> None:
        for cap in (1, 2):                  # CAP_DAC_OVERRIDE, CAP_DAC_READ_SEARCH
            if prctl(24, cap, 0, 0, 0):     # PR_CAPBSET_DROP
                os._exit(97)
    return drop


def _as_a_user() -> dict:
    return {"preexec_fn": _drop_root_powers()} if os.getuid() == 0 else {}


def test_a_cache_folder_of_mode_0500(tmp_path):
    """A cache folder of one's own that one cannot write to: one warning, and the
    libraries are built in the private fallback folder (before: PermissionError, exit 1,
    a traceback)."""
    folder, home = tmp_path / "cache", tmp_path / "home"
    folder.mkdir()
    folder.chmod(0o500)
    kw = _as_a_user()
    proc, out, err = _run(folder, env=_env(HOME=str(home)), **kw)
    if proc.returncode == 97:
        pytest.skip("root here cannot drop CAP_DAC_OVERRIDE: every folder is writable")
    assert proc.returncode == 0, err
    assert _stats(out)["value"] == pytest.approx(VALUE)
    (warning,) = _warnings(err)
    assert "is not writable by you: no library can be built there (mode 0o500)" in warning
    private = home / ".cache" / f"timescale-private-{os.getuid()}"
    assert str(private) in warning and _library(private) and not list(folder.iterdir())


def test_no_writable_cache_folder_at_all_is_a_clean_error(tmp_path):
    """The private fallback folder itself of mode 0500: ``timescale plan`` exits 2 with
    one line that names the folder, its mode and what to do (before: exit 1, "internal
    error", PermissionError)."""
    home = tmp_path / "home"
    private = home / ".cache" / f"timescale-private-{os.getuid()}"
    private.mkdir(parents=True)
    private.chmod(0o500)
    kw = _as_a_user()
    res = subprocess.run([sys.executable, "-m", "timescale", "plan", "--robot", "ur5",
                          "--path", "ur5-demo"], capture_output=True, text=True,
                         env=_env(HOME=str(home), TIMESCALE_CACHE_DIR=str(private)),
                         timeout=300, **kw)
    if res.returncode == 97:
        pytest.skip("root here cannot drop CAP_DAC_OVERRIDE: every folder is writable")
    assert res.returncode == 2, res.stderr
    (line,) = res.stderr.strip().splitlines()
    assert line.startswith(f"error: cache folder '{private}' is not writable by you")
    assert "(mode 0o500); hint: chmod 700 it, or set TIMESCALE_CACHE_DIR" in line


def test_compiling_prints_one_line_and_loading_none(tmp_path):
    """The first run says on stderr what it compiles and that it is cached; a run that
    loads it from the cache prints nothing."""
    env = {k: v for k, v in os.environ.items() if k != cache.NOTICE_ENV}
    proc, out, err = _run(tmp_path, env=env)
    assert proc.returncode == 0, err
    assert err.splitlines() == [f"timescale: compiling f_fault to C, once: later runs load "
                                f"it from {tmp_path}/"]
    proc, out, err = _run(tmp_path, env=env)
    assert proc.returncode == 0 and _stats(out)["loaded_from_cache"] == 1 and err == ""


def test_a_slow_compilation_shows_its_progress(tmp_path):
    """A compilation that takes longer than cache.PROGRESS_AFTER seconds (here a
    compiler that first sleeps that long and 1.5 s more) shows its elapsed time: in a log,
    a line when it passes that and one with the total; with TIMESCALE_COMPILE_NOTICE=0,
    nothing."""
    env = {k: v for k, v in os.environ.items() if k != cache.NOTICE_ENV}
    env.update(CC=str(_compiler(tmp_path)), TS_TEST_SLOW=str(cache.PROGRESS_AFTER + 1.5))
    t0 = time.perf_counter()
    proc, out, err = _run(tmp_path / "cache", env=env)
    took = time.perf_counter() - t0
    assert proc.returncode == 0, err
    lines = err.splitlines()
    assert len(lines) == 3 and lines[0].startswith("timescale: compiling f_fault to C")
    assert lines[1] == f"timescale: compiling f_fault: {cache.PROGRESS_AFTER:.0f} s so far"
    total = float(lines[2].removeprefix("timescale: compiling f_fault: done in ")
                  .removesuffix(" s"))
    assert cache.PROGRESS_AFTER + 1.5 <= total <= took
    env[cache.NOTICE_ENV] = "0"     # off: neither the notice nor the progress
    proc, out, err = _run(tmp_path / "other", env=env)
    assert proc.returncode == 0 and _stats(out)["compiled"] == 1 and err == "", err


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_elapsed_draws_a_bar_on_a_terminal_and_nothing_for_a_quick_job():
    """On a terminal: nothing for ``after`` seconds, then one line redrawn (carriage
    returns) with the seconds since the start, left with the total; nothing at all for a
    job shorter than ``after``, on a terminal or in a log."""
    term = _Terminal()
    t0 = time.perf_counter()
    with elapsed("compiling x", after=0.2, stream=term, tick=0.05):
        time.sleep(0.7)
    took = time.perf_counter() - t0
    draws = term.getvalue().rstrip("\n").split("\r")
    assert draws[0] == "" and len(draws) >= 5, draws      # redrawn, every tick
    seconds = [float(d.removeprefix("compiling x: ").removesuffix(" s")) for d in draws[1:]]
    assert 0.2 <= seconds[0] <= 0.3 and seconds == sorted(seconds)
    assert 0.7 <= seconds[-1] <= took + 0.05 and term.getvalue().endswith("\n")
    log, term = io.StringIO(), _Terminal()
    for stream in (log, term):
        with elapsed("compiling y", after=1.0, stream=stream):
            time.sleep(0.1)
        assert stream.getvalue() == ""
