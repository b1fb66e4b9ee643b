"""The C file ``export-c`` writes, bounded and written whole: its size estimated from the
plan's tables before any code is generated (:func:`check_estimate`), checked on the text
itself (:func:`checked_text`), both against :data:`~timescale.bounds.EXPORT_MAX_C_BYTES`;
and the files written so that a failure leaves none of them (:func:`write_all`).
"""

from __future__ import annotations

import os
from pathlib import Path

from ..bounds import EXPORT_MAX_C_BYTES
from ..errors import TimescaleError
from ..simulation.loop_config import LoopConfig, _layout
from ..simulation.loop_data import ProfileData, SplineData

#: Bytes of C per double of a table (``repr`` of 17 significant digits and ``", "``: the
#: three example exports measure 19.3 to 19.4).
BYTES_PER_DOUBLE = 20

#: Bytes of C besides the tables (the step's code, the wrapper, the estimator and the
#: re-planner: 22 KB for lab2 with Algorithm 2, 90 KB with Algorithm 3, measured).
CODE_BYTES = 128 * 1024


def estimated_bytes(cfg: LoopConfig, replan_grid: int | None = None) -> int:
    """About how large ``timescale_online.c`` is for ``cfg`` (bytes), from the sizes of
    its tables alone (nothing is generated or allocated): the profile table (8 doubles per
    cell of its capacity), a spline path's segments (``3 + 4 n`` doubles each) and, with a
    re-planner on ``replan_grid`` cells, its grid's nodes."""
    path_cap, prof_cap = _layout(cfg)
    doubles = ProfileData.size(prof_cap) + (replan_grid + 1 if replan_grid else 0)
    if path_cap is not None:
        doubles += SplineData.size(path_cap, cfg.n)
    return BYTES_PER_DOUBLE * doubles + CODE_BYTES


def check_estimate(cfg: LoopConfig, replan_grid: int | None = None) -> None:
    """Refuse (:class:`TimescaleError`, naming the tables) an export whose estimated size
    (:func:`estimated_bytes`) is above :data:`~timescale.bounds.EXPORT_MAX_C_BYTES`."""
    estimate = estimated_bytes(cfg, replan_grid)
    if estimate > EXPORT_MAX_C_BYTES:
        path_cap, prof_cap = _layout(cfg)
        tables = f"a profile table of {prof_cap} cells" + (
            "" if path_cap is None else f", a path of {path_cap} spline segments") + (
            "" if replan_grid is None else f", a re-planner grid of {replan_grid} cells")
        raise TimescaleError(f"export-c: the C file would be about {estimate / 2**20:.0f} MB "
                             f"({tables}): expected at most {EXPORT_MAX_C_BYTES / 2**20:.0f} "
                             "MB (timescale.bounds.EXPORT_MAX_C_BYTES)",
                             hint="plan with a coarser --grid; a profile table of 2^17 cells "
                                  "fits")


def checked_text(text: str) -> bytes:
    """``text`` encoded, refused if it is larger than
    :data:`~timescale.bounds.EXPORT_MAX_C_BYTES` (the estimate's guarantee)."""
    data = text.encode()
    if len(data) > EXPORT_MAX_C_BYTES:
        raise TimescaleError(f"export-c: the C file is {len(data) / 2**20:.1f} MB: expected "
                             f"at most {EXPORT_MAX_C_BYTES / 2**20:.0f} MB "
                             "(timescale.bounds.EXPORT_MAX_C_BYTES)",
                             hint="plan with a coarser --grid")
    return data


def write_all(out: Path, files: dict[str, bytes]) -> None:
    """Write ``files`` (name -> content) into ``out`` (created if need be): each to a
    partial file first, then all renamed, so that a failure while writing (a full disk, a
    folder that cannot be written) leaves neither file nor a half-written one."""
    partial = {name: out / f".{name}.{os.getpid()}.partial" for name in files}
    try:
        out.mkdir(parents=True, exist_ok=True)
        for name, content in files.items():
            partial[name].write_bytes(content)
        for name in files:
            os.replace(partial[name], out / name)
    except OSError as exc:
        raise TimescaleError(f"cannot write into {str(out)!r}: {exc.strerror}") from exc
    finally:
        for file in partial.values():
            try:
                file.unlink(missing_ok=True)
            except OSError:
                pass
