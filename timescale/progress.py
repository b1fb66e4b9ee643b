"""Progress of a long job on stderr: a tqdm bar on a terminal, plain lines in a log.

One class for ``timescale paper`` (its steps, by name) and ``timescale sweep`` (cases
finished of the total).  On a terminal the bar is tqdm's (elapsed, rate, time left);
elsewhere - a CI log, a file, a pipe - a bar redrawn with carriage returns would be
unreadable, so each named step is one line, and counted work one line at each tenth.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    """``total`` units of work (``unit``: "steps", "cases", ...), reported under ``name``.

    Args:
        total: how many units the job has.
        name: the job's name, first on every plain line.
        unit: what a unit is.
        stream: where to write (default stderr).
        tty: draw a bar (default: whether ``stream`` is a terminal).
        quiet: write nothing.
    """

    def __init__(self, total: int, name: str = "", unit: str = "steps",
                 stream: TextIO | None = None, tty: bool | None = None,
                 quiet: bool = False) -> None:
        self.total, self.done, self.name, self.unit = total, 0, name, unit
        self.stream = sys.stderr if stream is None else stream
        self.tty = (hasattr(self.stream, "isatty") and self.stream.isatty()) if tty is None \
            else tty
        self.quiet, self.t0, self._next_tenth = quiet, time.perf_counter(), 1
        self._bar = None
        if self.tty and not quiet:
            from tqdm import tqdm

            self._bar = tqdm(total=total, desc=name or None, unit=f" {unit}",
                             file=self.stream, dynamic_ncols=True, leave=True)

    def advance(self, units: int = 1, label: str | None = None) -> None:
        """``units`` more are done; ``label``: the step that starts now (one line each)."""
        self.done += units
        if self.quiet:
            return
        if self._bar is not None:
            if label is not None:
                self._bar.set_postfix_str(label, refresh=False)
            self._bar.update(units)
            if self.done >= self.total:
                self.close()
            return
        elapsed = time.perf_counter() - self.t0
        if label is not None:
            self.stream.write(f"{self.name}: [{self.done}/{self.total}] {label} "
                              f"({elapsed:.1f} s)\n")
        elif self.done * 10 >= self._next_tenth * self.total or self.done >= self.total:
            rate = self.done / elapsed if elapsed > 0 else 0.0
            left = f"{(self.total - self.done) / rate:.0f} s" if rate > 0 else "?"
            self.stream.write(f"{self.name}: {self.done}/{self.total} {self.unit}  "
                              f"{rate:.1f}/s  {left} left\n")
            self._next_tenth = self.done * 10 // max(self.total, 1) + 1
        self.stream.flush()

    def close(self) -> None:
        """Finish the bar (a terminal's line ends)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None
