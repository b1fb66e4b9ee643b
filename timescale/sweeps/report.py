"""What a user looks at after a sweep: a summary table per algorithm and PNG plots of
path error and time ratio against each axis, one line per algorithm.

Both read the Parquet dataset (:func:`timescale.sweeps.campaign.read_results`), never the
workers' memory: what is reported is what was written.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..online.scaling import RUN_ALGORITHMS
from .spec import AXES

#: bins of a random axis in the plots, and the fewest samples per bin (a grid axis is
#: plotted at its own values)
PLOT_BINS = 15
MIN_PER_BIN = 8

def summary_head(unit: str) -> tuple[str, ...]:
    """The summary table's columns, the path error in ``unit`` (:func:`path_error_unit`)."""
    return ("algorithm", "cases", "errors", "arrived", "reached end",
            f"path error median ({unit})", f"path error max ({unit})",
            "arrival / min. time, median", "arrival / min. time, max")


def path_error_unit(spec: Any) -> str:
    """The unit of a sweep's path errors: its robot's joint coordinates' (rad, m, or the
    lab robot's V; ``" or "`` between the kinds of a mixed robot)."""
    from ..robot.load import load_robot

    robot = load_robot(spec.scenario.spec["robot"]["name"])
    return " or ".join(dict.fromkeys(robot.joint_units))


def _algorithms(columns: dict[str, list], default: str) -> list[str]:
    return columns["algorithm"] if "algorithm" in columns else [default] * len(
        columns["case_key"])


def _in_order(algs: np.ndarray) -> list[str]:
    """The algorithms present, in the order nominal, alg1, alg2, alg3."""
    return sorted(set(algs.tolist()), key=RUN_ALGORITHMS.index)


def _num(values: list) -> np.ndarray:
    return np.array([np.nan if v is None else float(v) for v in values])


def summary_rows(table, default_algorithm: str) -> list[list[str]]:
    """One row per algorithm: cases, failed cases, the fraction whose reference arrived at
    ``sf`` and the fraction that reached the end (the robot within the end tolerance),
    median and max of the max path error (the robot's joint unit, :func:`path_error_unit`)
    and of the reference's arrival time over
    the plant's own minimum time (the rows' ``reference_time_ratio``, over the cases that
    arrived; ``time_ratio`` is the robot's traversal time, within the end tolerance,
    over the same)."""
    cols = table.to_pydict()
    algs = np.array(_algorithms(cols, default_algorithm))
    pe, ratio = _num(cols["max_path_error"]), _num(cols["reference_time_ratio"])
    reached = np.array([bool(v) for v in cols["reached_end"]])
    arrived = np.isfinite(_num(cols["reference_arrival_time"]))
    errors = np.array([e is not None for e in cols["error"]])
    rows = []
    for alg in _in_order(algs):
        m = algs == alg

        def stat(x, fn, m=m):
            x = x[m & np.isfinite(x)]
            return f"{fn(x):.4g}" if x.size else "-"
        rows.append([alg, str(int(m.sum())), str(int((m & errors).sum())),
                     f"{arrived[m].mean():.1%}", f"{reached[m].mean():.1%}",
                     stat(pe, np.median), stat(pe, np.max),
                     stat(ratio, np.median), stat(ratio, np.max)])
    return rows


def format_table(head: tuple[str, ...] | list[str], rows: list[list[str]]) -> str:
    """A Markdown table (what the terminal and the README show)."""
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _curve(x: np.ndarray, y: np.ndarray, grid: bool) -> tuple[np.ndarray, np.ndarray]:
    """Median of ``y`` at each value of ``x`` (a grid axis) or in quantile bins of at
    least :data:`MIN_PER_BIN` samples (random samples)."""
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    if x.size == 0:
        return x, y
    bins = min(PLOT_BINS, max(1, x.size // MIN_PER_BIN))
    if grid or np.unique(x).size <= bins:
        ux = np.unique(x)
        return ux, np.array([np.median(y[x == v]) for v in ux])
    edges = np.unique(np.quantile(x, np.linspace(0, 1, bins + 1)))
    idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, edges.size - 2)
    keep = [b for b in range(edges.size - 1) if np.any(idx == b)]
    return (np.array([np.median(x[idx == b]) for b in keep]),
            np.array([np.median(y[idx == b]) for b in keep]))


def plot_axes(table, spec: Any, out: str | Path) -> list[Path]:
    """``plot_<axis>.png`` in ``out`` for each numeric axis (not ``payload_com``,
    ``delay`` or ``algorithm``): max path error (log) and arrival time over the plant's
    minimum time against the axis, the median over the other axes (random samples: in
    bins, with the samples behind), one line per algorithm.  Returns the files written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = table.to_pydict()
    default = spec.scenario.spec["loop"]["algorithm"]
    algs = np.array(_algorithms(cols, default))
    pe, ratio = _num(cols["max_path_error"]), _num(cols["reference_time_ratio"])
    error_unit = path_error_unit(spec)
    files = []
    for axis in spec.axes:
        if AXES[axis][0] != "number":
            continue
        x = _num(cols[axis])
        fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 3.8), constrained_layout=True)
        for alg in _in_order(algs):
            m = algs == alg
            for target, y in ((ax1, pe), (ax2, ratio)):
                cx, cy = _curve(x[m], y[m], spec.mode == "grid")
                line, = target.plot(cx, cy, marker="o", ms=3, label=alg)
                if spec.mode == "random":  # the samples behind the binned medians
                    target.plot(x[m], y[m], ".", ms=2, alpha=0.35, color=line.get_color())
        unit = " (kg)" if axis == "payload_mass" else ""
        ax1.set(xlabel=f"{axis}{unit}", ylabel=f"max path error ({error_unit})", yscale="log",
                title="path error (median over the other axes)")
        ax2.set(xlabel=f"{axis}{unit}", ylabel="arrival time / plant's minimum time",
                title="time ratio (median, runs whose reference arrived)")
        ax2.axhline(1.0, color="0.6", lw=0.8, ls="--")
        for a in (ax1, ax2):
            a.grid(alpha=0.3)
            a.legend(loc="best", fontsize=8)
        fig.suptitle(f"sweep {spec.name}: {len(x)} cases")
        file = Path(out) / f"plot_{axis}.png"
        fig.savefig(file, dpi=110)
        plt.close(fig)
        files.append(file)
    return files


def write_report(spec: Any, out: str | Path,
                 plots: bool = True) -> tuple[str, list[Path]]:
    """Read ``out``'s results; write ``summary.md`` and (``plots``) the plots; return the
    table's text and the files."""
    from .campaign import read_results

    table = read_results(out)
    text = format_table(summary_head(path_error_unit(spec)),
                        summary_rows(table, spec.scenario.spec["loop"]["algorithm"]))
    file = Path(out) / "summary.md"
    file.write_text(f"# sweep {spec.name}: {table.num_rows} cases\n\n{text}\n\n"
                    "arrival / min. time: the reference's arrival at the path's end over "
                    "the plant's own minimum time on the path.\n")
    return text, [file, *(plot_axes(table, spec, out) if plots else [])]
