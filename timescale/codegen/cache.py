"""The compile cache's files, kept whole through faults (a crash, a power loss, a full
disk, a killed build, concurrent first runs, any umask).

A library ``NAME.so`` of the cache folder is installed by :func:`install`: the compiler's
output (a partial file ``.NAME.so.PID.tmp`` beside it) is flushed to disk, made 0600 (the
umask does not matter), and its SHA-256 and size are recorded in ``NAME.so.sha256``
(written the same way) before the library is renamed into place and the folder's entry is
flushed too.  Before anything loads a library, :func:`problem` checks it: this user's
own file, no one else may write to it, the size and SHA-256 recorded at build time.  A
library that fails a check - truncated, empty, changed, without a record - is never
opened (mapping a truncated shared object can kill the process with a bus error); it is
built again, with one warning (:func:`build_once`).

A build holds a lock (``NAME.so.lock``, :func:`locked`) from the check to the rename;
every file is removed inside it, and a missing file is no error.  A build that was killed
leaves its lock file and partial files: the next build removes those of every library
whose lock no one holds (no process builds it, so they are leftovers), whatever their age.

What this trusts: the owner and mode of the files and of the cache folder
(:func:`timescale.codegen.compile.private_folder`), and the recorded hash.  What it does
not defend against: someone who can write as this user (they can write a library and its
record alike); the hash is a check against faults, not a signature.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import os
import shutil
import stat
import sys
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path

from ..errors import CompilationError
from ..progress import elapsed

#: suffix of the file beside a library that records its SHA-256 and size
RECORD = ".sha256"
#: mode of every library and record: read and write for this user only, whatever the umask
MODE = 0o600
#: seconds a build may take before its progress shows (a bar on a terminal, plain lines
#: elsewhere): "a few seconds", past which a silent wait looks like a hang
PROGRESS_AFTER = 3.0
#: environment variable: set to 0 for no compile notice and no progress on stderr (the
#: test suite does, so that its checks of one-line errors do not depend on what is
#: already cached)
NOTICE_ENV = "TIMESCALE_COMPILE_NOTICE"

_MISSING = "is missing"

#: Counts of what this process did, for tests and reports (also
#: :data:`timescale.codegen.compile.stats`): libraries built, loaded as they were found,
#: functions left to CasADi's virtual machine, and libraries found unfit and built again.
stats = {"compiled": 0, "loaded_from_cache": 0, "virtual_machine": 0, "rebuilt": 0}


def partial_name(lib: Path, kind: str = "") -> Path:
    """A partial file beside ``lib``, this process's own: ``.NAME.so.PID[.kind].tmp``."""
    return lib.with_name(f".{lib.name}.{os.getpid()}{'.' + kind if kind else ''}.tmp")


def sha256_of(path: str | Path) -> str:
    """The SHA-256 of a file's bytes (hex)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _fsync_folder(folder: Path) -> None:
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _seal(path: Path) -> None:
    """Make ``path`` 0600 and flush its bytes to disk."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fchmod(fd, MODE)
        os.fsync(fd)
    finally:
        os.close(fd)


def install(partial: Path, lib: Path) -> None:
    """Move a finished ``partial`` file into place as ``lib``, its hash recorded first
    (a crash between the two renames leaves a record that does not match: rebuilt)."""
    _seal(partial)
    record = partial_name(lib, "record")
    record.write_text(f"{sha256_of(partial)} {partial.stat().st_size}\n")
    _seal(record)
    os.replace(record, lib.with_name(lib.name + RECORD))
    os.replace(partial, lib)
    _fsync_folder(lib.parent)


def _not_private(path: Path) -> str | None:
    st = os.lstat(path)
    if stat.S_ISLNK(st.st_mode) or not stat.S_ISREG(st.st_mode):
        return "is not a regular file"
    if st.st_uid != os.getuid():
        return "is another user's"
    if st.st_mode & 0o022:
        return "is writable by others"
    return None


def problem(lib: Path) -> str | None:
    """Why ``lib`` may not be loaded (a phrase: "is truncated ..."), or None if it may:
    this user's regular file, no one else may write to it or to its record, and its size
    and SHA-256 are those recorded when it was built.  Reads it; never loads it."""
    record = lib.with_name(lib.name + RECORD)
    try:
        why = _not_private(lib)
        if why:
            return why
        size = os.stat(lib).st_size
        if size == 0:
            return "is empty"
        try:
            why = _not_private(record)
            fields = record.read_text().split()
        except FileNotFoundError:
            return "has no recorded SHA-256"
        if why:
            return f"has a record that {why}"
        if len(fields) != 2 or not fields[1].isdigit():
            return "has a malformed record"
        if size != int(fields[1]):
            return f"is truncated or changed ({size} bytes, {fields[1]} when built)"
        if sha256_of(lib) != fields[0]:
            return "does not match the SHA-256 recorded when it was built"
    except FileNotFoundError:
        return _MISSING
    return None


def _same_file(fd: int, path: Path) -> bool:
    try:
        a, b = os.fstat(fd), os.stat(path)
    except FileNotFoundError:
        return False
    return (a.st_dev, a.st_ino) == (b.st_dev, b.st_ino)


@contextlib.contextmanager
def locked(lib: Path, wait: bool = True) -> Iterator[bool]:
    """Hold ``lib``'s lock file (yields True), or yields False if ``wait`` is False and
    another process holds it.  The lock file is removed inside the lock; a process that
    locked a file removed meanwhile opens the new one (so two never hold it at once)."""
    path = lib.with_name(lib.name + ".lock")
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, MODE)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
        except BlockingIOError:
            os.close(fd)
            yield False
            return
        except BaseException:
            os.close(fd)
            raise
        if _same_file(fd, path):
            break
        os.close(fd)
    try:
        yield True
    finally:
        path.unlink(missing_ok=True)
        os.close(fd)


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        path.unlink(missing_ok=True)


def _leftovers(folder: Path, lib_name: str) -> list[Path]:
    return list(folder.glob(f".{lib_name}.*.tmp"))


def clean_stale(lib: Path) -> int:
    """Remove the partial files of ``lib`` (whose lock this process holds) and the lock
    and partial files of every library in its folder whose lock no one holds: what killed
    builds left.  Returns how many were removed."""
    folder, removed = lib.parent, 0
    for path in _leftovers(folder, lib.name):
        _remove(path)
        removed += 1
    others = {p.name[:-len(".lock")] for p in folder.glob("*.so.lock")}
    others |= {p.name[1:p.name.index(".so.") + 3] for p in folder.glob(".*.so.*.tmp")}
    for name in sorted(others - {lib.name}):
        with locked(folder / name, wait=False) as free:
            if free:   # no build of it runs: its partial files are a killed build's
                for path in _leftovers(folder, name):
                    _remove(path)
                    removed += 1
    return removed


def discard(lib: Path) -> None:
    """Remove ``lib`` and its record (call inside its lock; a missing file is no error)."""
    lib.unlink(missing_ok=True)
    lib.with_name(lib.name + RECORD).unlink(missing_ok=True)


def _notice(what: str, lib: Path) -> bool:
    """The line on stderr that says a compilation starts; False where they are off."""
    if os.environ.get(NOTICE_ENV, "1") == "0":
        return False
    sys.stderr.write(f"timescale: compiling {what} to C, once: later runs load it from "
                     f"{lib.parent}/\n")
    sys.stderr.flush()
    return True


def build_once(lib: Path, build: Callable[[], None], what: str, *,
               force: str | None = None) -> bool:
    """Run ``build`` (which puts ``lib`` in place with :func:`install`) unless ``lib``
    passes :func:`problem`, one process at a time.  A library that fails it (or ``force``:
    why it is to be built again) is not loaded: one warning, and it is built again.
    ``what``: what is compiled, for the notice on stderr.  Returns whether this process
    built it."""
    try:
        if force is None and problem(lib) is None:
            return False
        with locked(lib):
            clean_stale(lib)
            why = force or problem(lib)
            if why is None:
                return False   # another process built it while this one waited
            if why != _MISSING:
                warnings.warn(f"library {str(lib)!r} {why}: it is not loaded, and built "
                              "again", RuntimeWarning, stacklevel=5)
                stats["rebuilt"] += 1
            discard(lib)
            shown = _notice(what, lib)
            with elapsed(f"timescale: compiling {what}", after=PROGRESS_AFTER) if shown \
                    else contextlib.nullcontext():
                build()
            stats["compiled"] += 1
            return True
    except OSError as exc:
        raise CompilationError(f"cannot write the library {str(lib)!r} for {what}: "
                               f"{exc.strerror or exc}",
                               hint="check the cache folder (TIMESCALE_CACHE_DIR): free "
                               "space, and that it is yours and writable") from exc


def load_checked(lib: Path, build: Callable[[], None], load: Callable[[], object],
                 what: str) -> tuple[bool, object]:
    """:func:`build_once`, then ``load()`` (which opens ``lib``); a load that fails is one
    warning and one more build.  Returns (built by this process, what ``load`` gave)."""
    built = build_once(lib, build, what)
    try:
        return built, load()
    except (RuntimeError, OSError) as exc:
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:200]
    build_once(lib, build, what, force=f"could not be loaded ({first})")
    try:
        return True, load()
    except (RuntimeError, OSError) as exc:
        raise CompilationError(f"library {str(lib)!r} for {what} does not load, even "
                               f"rebuilt: {str(exc).strip()[:300]}") from exc
