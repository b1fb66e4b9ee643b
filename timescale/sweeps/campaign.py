"""``timescale sweep``: the cases of a spec run on Dask distributed, the results in Parquet.

* **Where it runs.**  A ``LocalCluster`` of worker processes (one thread each) by
  default - nothing to start; or an existing scheduler by address (``dask scheduler``
  on one machine, ``dask worker ADDRESS`` on each machine with timescale installed).
  Each task runs one batch of cases (:func:`timescale.sweeps.case.run_batch`).
* **Nothing lost.**  The driver writes each finished batch as one Parquet file of the
  dataset ``OUT/results/`` (written to a hidden temporary file, then renamed: a part is
  whole or absent), one row per case.  ``--resume`` reads the case keys already there
  and runs only the others; an ``OUT`` that holds results is never overwritten
  without it.  A worker that dies takes its batch with it; the scheduler runs the batch
  again on another worker, and the driver writes each batch once: every case exactly
  once.
* **What it shows.**  A progress bar on a terminal (plain lines otherwise), then the
  summary table (:mod:`timescale.sweeps.report`) and its PNG plots in ``OUT``.

Dask distributed is used, not a pool of ours: it reschedules the work of a dead
worker, runs unchanged on a real cluster, and scales past one machine.  pyarrow
writes Parquet: columnar, typed, readable by pandas, polars, DuckDB and Spark.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import SweepError, SweepIncomplete
from ..progress import Progress
from .case import RESULT_KEYS, run_batch
from .spec import AXES, SweepSpec

RESULTS_DIR = "results"
META_FILE = "sweep.json"
#: where ``--resume`` moves a results part it cannot read (kept for a look, not read)
CORRUPT_DIR = "corrupt"


@dataclass
class SweepOutcome:
    """What a sweep did: cases in the spec, run now, found finished, left unfinished."""

    out: Path
    total: int
    ran: int
    skipped: int
    unfinished: int
    wall_time: float
    workers: int


# -- the dataset ---------------------------------------------------------------------
def schema(spec: SweepSpec):
    """The Parquet schema of a spec's rows (one type per column, whatever a batch holds)."""
    import pyarrow as pa

    kinds = {"number": pa.float64(), "bool": pa.bool_(), "choice": pa.string(),
             "vector3": pa.list_(pa.float64())}
    fields = [("case_key", pa.string()), ("case_index", pa.int64())]
    fields += [(axis, kinds[AXES[axis][0]]) for axis in spec.axes]
    fields += [("seed", pa.int64())]
    metric_types = {"reached_end": pa.bool_(), "end_reason": pa.string()}
    fields += [(k, metric_types.get(k, pa.float64())) for k in RESULT_KEYS]
    fields += [("error", pa.string()), ("wall_time", pa.float64()), ("worker", pa.string())]
    fields += [(f"version_{k}", pa.string())
               for k in ("timescale", "casadi", "pinocchio", "numpy")]
    return pa.schema(fields)


def results_dir(out: str | Path) -> Path:
    return Path(out) / RESULTS_DIR


def _read_part(part: Path):
    """One part as a pyarrow Table, read whole; :class:`_CorruptPart` where it cannot be
    (truncated, corrupt, not Parquet) or lacks the case keys every part has."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(part)
    except (pa.ArrowException, OSError) as exc:
        text = str(exc).strip().splitlines()
        raise _CorruptPart(f"{type(exc).__name__}: {text[0][:160] if text else ''}") from exc
    missing = [c for c in ("case_key", "case_index") if c not in table.column_names]
    if missing:
        raise _CorruptPart(f"no {missing[0]} column")
    if table.column("case_key").null_count or table.column("case_index").null_count:
        raise _CorruptPart("a row without its case key or index")
    return table


class _CorruptPart(Exception):
    """A results part that cannot be read (truncated, corrupt, not Parquet)."""


def _set_aside(out: Path, part: Path) -> Path:
    """Move ``part`` to ``OUT/corrupt/`` (a new name if one is there): kept, not read."""
    folder = Path(out) / CORRUPT_DIR
    folder.mkdir(exist_ok=True)
    target, n = folder / part.name, 1
    while target.exists():
        target, n = folder / f"{part.name}.{n}", n + 1
    os.replace(part, target)
    return target


def finished_keys(out: str | Path) -> set[str]:
    """Case keys of every row already written under ``out``.  A part that cannot be read
    whole (truncated, corrupt) is moved to ``OUT/corrupt/`` with one warning, and its
    cases count as not finished (``--resume`` runs them again)."""
    keys: set[str] = set()
    folder = results_dir(out)
    if folder.is_dir():
        for part in sorted(folder.glob("part-*.parquet")):
            try:
                found = _read_part(part).column("case_key").to_pylist()
            except _CorruptPart as exc:
                moved = _set_aside(Path(out), part)
                warnings.warn(f"results part {str(part)!r} is corrupt or truncated ({exc}): "
                              f"moved to {str(moved)!r}; its cases run again",
                              RuntimeWarning, stacklevel=3)
                continue
            if found and keys.issuperset(found):   # a copy of parts read already
                moved = _set_aside(Path(out), part)
                warnings.warn(f"results part {str(part)!r} holds only cases of other parts: "
                              f"moved to {str(moved)!r} (every case once in the results)",
                              RuntimeWarning, stacklevel=3)
                continue
            keys.update(found)
        others = sorted(p.name for p in folder.iterdir() if not (
            (p.name.startswith("part-") and p.suffix == ".parquet")
            or p.name.startswith((".", "_"))))      # hidden: Parquet readers skip them
        if others:
            warnings.warn(f"{str(folder)!r} holds {', '.join(others)}, not results parts: "
                          "a Parquet reader of the folder (pyarrow, pandas) fails on them; "
                          "move them out", RuntimeWarning, stacklevel=3)
    return keys


def read_results(out: str | Path):
    """The dataset under ``out`` as a pyarrow Table (one row per case; a case found in
    two parts - two drivers on one folder - is kept once)."""
    import pyarrow as pa

    folder = results_dir(out)
    parts = sorted(folder.glob("part-*.parquet")) if folder.is_dir() else []
    if not parts:
        raise SweepError(f"{str(folder)!r} holds no results: run 'timescale sweep' first")
    tables = []
    for part in parts:
        try:
            tables.append(_read_part(part))
        except _CorruptPart as exc:
            raise SweepError(f"results part {str(part)!r} is corrupt or truncated ({exc})",
                             hint="run the sweep again with --resume: the part is moved "
                             "aside and its cases run again") from exc
    try:
        table = pa.concat_tables(tables, promote_options="default")
    except pa.ArrowException as exc:
        raise SweepError(f"the results parts in {str(folder)!r} do not share one schema "
                         f"({exc})", hint="results of another timescale version or spec: "
                         "move them away, or choose another --out") from exc
    keys = table.column("case_key").to_pylist()
    seen: set[str] = set()
    keep = [i for i, k in enumerate(keys) if not (k in seen or seen.add(k))]
    table = table.take(keep) if len(keep) < len(keys) else table
    order = sorted(range(table.num_rows), key=table.column("case_index").to_pylist().__getitem__)
    return table.take(order)


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _write_part(out: Path, spec: SweepSpec, rows: list[dict[str, Any]]) -> Path:
    import pyarrow as pa
    import pyarrow.parquet as pq

    folder = results_dir(out)
    sch = schema(spec)
    table = pa.Table.from_pylist([{f.name: r.get(f.name) for f in sch} for r in rows],
                                 schema=sch)
    digest = hashlib.sha256("".join(r["case_key"] for r in rows).encode()).hexdigest()[:12]
    name = f"part-{rows[0]['case_index']:07d}-{digest}.parquet"
    tmp = folder / f".{name}.tmp"
    pq.write_table(table, tmp)
    _fsync(tmp)        # the part's bytes on disk before its name,
    os.replace(tmp, folder / name)
    _fsync(folder)     # and its name too (a power loss leaves it whole or absent)
    return folder / name


def _spec_digest(spec: SweepSpec) -> str:
    return hashlib.sha256("\n".join(spec.keys()).encode()).hexdigest()[:16]


def _prepare(out: Path, spec: SweepSpec, resume: bool) -> set[str]:
    """Create ``out`` (or check that it holds this spec's results when resuming)."""
    meta_file = out / META_FILE
    meta = {"spec": spec.name, "source": spec.source, "cases": len(spec.cases),
            "digest": _spec_digest(spec)}
    done: set[str] = set()
    if out.exists() and not out.is_dir():
        raise SweepError(f"--out {str(out)!r} is a file: expected a folder (new or of "
                         "this sweep)")
    parts = list(results_dir(out).glob("part-*.parquet")) if results_dir(out).is_dir() else []
    if parts:
        if not resume:
            raise SweepError(f"{str(out)!r} already holds sweep results: pass --resume to "
                             "finish them, or choose another --out")
        old = json.loads(meta_file.read_text()) if meta_file.is_file() else {}
        if old.get("digest") not in (None, meta["digest"]):
            raise SweepError(f"{str(out)!r} holds the results of other cases (spec "
                             f"{old.get('spec')!r} with {old.get('cases')} cases; this "
                             f"spec {spec.name!r} has {len(spec.cases)}, or other values "
                             "or base scenario): choose another --out")
        done = finished_keys(out) & set(spec.keys())
    elif resume:
        warnings.warn(f"--resume: {str(out)!r} holds no results of this sweep yet; every "
                      "case runs", RuntimeWarning, stacklevel=3)
    try:
        results_dir(out).mkdir(parents=True, exist_ok=True)
        meta_file.write_text(json.dumps(meta, indent=2) + "\n")
    except OSError as exc:
        raise SweepError(f"--out {str(out)!r}: cannot write there ({exc.strerror})") from exc
    return done


# -- running -------------------------------------------------------------------------
def _client(scheduler: str | None, workers: int | None):
    """A Dask client: of a new LocalCluster of processes, or of the scheduler at
    ``scheduler``; and the cluster to close (None for an outside scheduler)."""
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            return Client(scheduler, timeout="10s"), None
        except (OSError, TimeoutError, ValueError) as exc:
            raise SweepError(f"no Dask scheduler answers at {scheduler!r}: {exc}",
                             hint="an address is tcp://HOST:PORT, as 'dask scheduler' "
                             "prints it") from exc
    n = workers or os.cpu_count() or 1
    # the scheduler serves HTTP whatever dashboard_address says (None binds the default
    # 8787 and warns when another cluster holds it): any free port, on this machine only
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                           dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR)
    return Client(cluster), cluster


def run_sweep(spec: SweepSpec, out: str | Path, *, scheduler: str | None = None,
              workers: int | None = None, resume: bool = False, client=None,
              progress: Progress | bool = True,
              on_part: Callable[[Path], None] | None = None) -> SweepOutcome:
    """Run every case of ``spec`` not yet in ``out`` and write the results there.

    Args:
        spec: a validated spec (:func:`timescale.sweeps.spec.load_sweep_spec`).
        out: the output folder (``results/`` Parquet dataset, ``sweep.json``).
        scheduler: address of a running Dask scheduler (default: a LocalCluster).
        workers: LocalCluster worker processes (default: the number of cores).
        resume: finish the sweep in ``out`` (skip cases already written).
        client: an existing ``distributed.Client`` (then ``scheduler``, ``workers`` are
            not read, and the client is left open).
        progress: show progress on stderr (or a :class:`Progress` to report to).
        on_part: called with each Parquet file once it is written.

    Raises:
        SweepError: ``out`` holds other results, or no scheduler answers.
        SweepIncomplete: batches failed (their cases stay unfinished: run again with
            ``resume``).
    """
    from distributed import as_completed

    t0 = time.perf_counter()
    out = Path(out)
    own_cluster = None
    if client is None:  # (first: a scheduler that does not answer leaves no folder behind)
        client, own_cluster = _client(scheduler, workers)
    failed: list[str] = []
    try:
        done = _prepare(out, spec, resume)
        keys = spec.keys()
        pending = [(k, i, c) for i, (k, c) in enumerate(zip(keys, spec.cases))
                   if k not in done]
        batches = [pending[i:i + spec.batch] for i in range(0, len(pending), spec.batch)]
        bar = progress if isinstance(progress, Progress) else \
            Progress(len(pending), "sweep", "cases", quiet=not progress)
        n_workers = len(client.scheduler_info().get("workers", {}))
        futures = client.map(run_batch, [spec.scenario] * len(batches), batches, pure=False)
        written = 0
        for future in as_completed(futures):
            try:
                rows = future.result()
            except Exception as exc:  # noqa: BLE001 - a batch the cluster could not run
                failed.append(f"{type(exc).__name__}: {exc}")
                continue
            part = _write_part(out, spec, rows)
            written += len(rows)
            bar.advance(len(rows))
            if on_part is not None:
                on_part(part)
    finally:
        if own_cluster is not None:
            client.close()
            own_cluster.close()
    unfinished = len(pending) - written  # (each batch's rows are written once, above)
    outcome = SweepOutcome(out, len(keys), written, len(done), unfinished,
                           time.perf_counter() - t0, n_workers)
    if failed:
        raise SweepIncomplete(f"{len(failed)} batch(es) could not be run ({failed[0]}); "
                              f"{unfinished} case(s) unfinished: run again with --resume")
    return outcome
