"""What the command line prints: the ``--json`` report, a ``wrote FILE`` line for every
file a command writes (:func:`_report`), and the rounded tables of ``project``
(:func:`project_lines`) and ``simulate`` (:func:`simulate_lines`).  Imports nothing heavy:
the callers hand over what they computed.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from typing import Any

#: the unit of each printed metric of ``simulate`` (None: the joints' own unit, rad, m or
#: the lab robot's V)
SIMULATE_UNITS = {"traversal_time": "s", "reference_arrival_time": "s",
                  "plan_traversal_time": "s", "end_error": None, "max_path_error": None,
                  "rms_path_error": None, "max_tracking_error": None,
                  "saturation_fraction": "of the steps", "min_gamma": "1"}

#: entries of Algorithm 3's final estimate that ``simulate`` prints (all of them: --json),
#: wrapped at this many characters
ESTIMATE_SHOWN, LINE_WIDTH = 6, 100

#: what each coefficient of eq. (2) is, for ``project``'s table
COEFFICIENTS = (("a1", "inertia along the path, M(f) f'"),
                ("a2", "M(f) f'' + Coriolis and centrifugal terms"),
                ("a3", "viscous friction, D f'"), ("a4", "gravity, g(f)"))


def _write_json(obj, target: str) -> None:
    from ..errors import TimescaleError

    text = json.dumps(obj, indent=2)
    if target == "-":
        print(text)
        return
    try:
        with open(target, "w") as fh:
            fh.write(text + "\n")
    except OSError as exc:
        raise TimescaleError(f"--json {target!r}: cannot write: {exc.strerror}") from exc


def _report(args: argparse.Namespace, summary: dict, lines: list[str],
            files: Sequence = ()) -> int:
    """Write ``--json`` if asked; print the human-readable lines unless JSON goes to
    stdout, and a ``wrote FILE`` line for every file written (``files``, then the
    ``--json`` file); the JSON names them too (key ``files``, where any were written)."""
    written = [str(f) for f in files]
    if args.json not in (None, "-"):
        written.append(args.json)
    if written:
        summary = {**summary, "files": written}
    if args.json:
        _write_json(summary, args.json)
    if args.json != "-":
        print("\n".join([*lines, *(f"wrote {f}" for f in written)]))
    return 0


def project_lines(robot: Any, path: Any, sample: Any, static_ratio: float) -> list[str]:
    """``project``'s table: a1..a4 (each (N, n) in ``sample``) at the grid's points, one
    block per coefficient, a column per joint (named in the first line)."""
    n = robot.n
    lines = [f"{robot.name} along {path.name}: {n} joints, s in [{path.s0:g}, {path.sf:g}]; "
             "a1 s'' + a2 s'^2 + a3 s' + a4 = tau (eq. 2); joints "
             + ", ".join(f"{i + 1} = {name}" for i, name in enumerate(robot.joint_names))]
    for a, meaning in COEFFICIENTS:
        lines += ["", f"{a}(s): {meaning}",
                  f"{'s':>9} " + " ".join(f"{f'{a}_{i + 1}':>10}" for i in range(n))]
        values = getattr(sample, a)
        lines += [f"{sample.s[k]:9.4f} " + " ".join(f"{x:10.4g}" for x in values[k])
                  for k in range(sample.s.size)]
    lines += ["", f"largest gravity torque / limit along the path: {static_ratio:.3f}"]
    return lines


def _rounded(value: Any, unit: str) -> str:
    """A metric for the printed table: 4 significant digits (times to the ms), its unit."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return "-" if value is None else str(value)
    if unit == "of the steps":
        return f"{value:.1%} {unit}"
    text = f"{value:.3f}" if unit == "s" else f"{value:.4g}"
    return text if unit in ("", "1") else f"{text} {unit}"


def simulate_lines(result: Any, summary: dict, json_target: str | None) -> list[str]:
    """``simulate``'s table: each metric of ``summary`` rounded, with its unit, and
    Algorithm 3's adaptation in two lines (its whole log goes to ``--json``)."""
    m = result.metrics
    unit = " or ".join(dict.fromkeys(result.config.plant.joint_units))
    lines = [f"{result.scenario} ({m.get('algorithm', result.config.loop.kind)}): "
             f"{m['end_reason']}"]
    lines += [f"  {key:<24} {_rounded(value, SIMULATE_UNITS.get(key, '') or unit)}"
              for key, value in summary.items() if key != "adaptation"]
    adaptation = summary.get("adaptation")  # (a dict of lists: one line of 2,000 characters)
    if adaptation is None:
        return lines
    median, longest = adaptation["replan_wall_median"], adaptation["replan_wall_max"]
    lines.append(f"  {'adaptation':<24} {adaptation['replans']} re-plans"
                 + (f" (wall time median {median * 1e3:.0f} ms, max {longest * 1e3:.0f} ms)"
                    if median is not None else "")
                 + f", {adaptation['replans_kept_previous']} kept the previous profile")
    estimate = list(adaptation["estimate"].items())
    more = len(estimate) - ESTIMATE_SHOWN
    entries = [f"{k} {v:.4g}" for k, v in estimate[:ESTIMATE_SHOWN]]
    entries += [f"and {more} more"] if more > 0 else []
    line = f"  {'final estimate':<24}"
    for k, entry in enumerate(entries):   # wrapped between entries, not inside one
        if k and len(line) + len(entry) + 2 > LINE_WIDTH:
            lines.append(line + ",")
            line = " " * 26
        line += (", " if k and line.strip() else " ") + entry
    lines.append(line)
    if json_target is None:
        lines.append("  (all of the estimate, the raw one and the bounds it reached: --json FILE)")
    return lines
