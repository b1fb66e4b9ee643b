"""Progress of a long job on stderr: a tqdm bar on a terminal, plain lines in a log.

One class for ``timescale paper`` (its steps, by name) and ``timescale sweep`` (cases
finished of the total), and :func:`elapsed` for a job of unknown length (a compilation).
On a terminal the bar is tqdm's (elapsed, rate, time left); elsewhere - a CI log, a
file, a pipe - a bar redrawn with carriage returns would be unreadable, so each named
step is one line, and counted work one line at each tenth.
"""

from __future__ import annotations

import contextlib
import io
import os
import sys
import threading
import time
from collections.abc import Iterator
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


@contextlib.contextmanager
def elapsed(label: str, after: float = 3.0, stream: TextIO | None = None,
            tty: bool | None = None, tick: float = 0.5) -> Iterator[None]:
    """The time a job of unknown length has taken, once it takes longer than ``after``
    seconds (nothing before: most are quick): on a terminal a tqdm line counting the
    seconds since the start (redrawn every ``tick`` s, left with the total); elsewhere one line
    at ``after``, 2 ``after``, 4 ``after``, ... seconds, and one with the total.

    Args:
        label: what runs ("compiling ..."), first on the line.
        after: seconds of silence before anything shows.
        stream: where to write (default stderr).
        tty: draw a bar (default: whether ``stream`` is a terminal).
        tick: seconds between redraws of the bar.
    """
    out = sys.stderr if stream is None else stream
    bar_mode = (hasattr(out, "isatty") and out.isatty()) if tty is None else tty
    stop, t0 = threading.Event(), time.perf_counter()
    shown: list[object] = []

    def watch() -> None:
        if stop.wait(after):
            return
        if bar_mode:
            from tqdm import tqdm

            try:   # (a pty opened without a size has 0 x 0: tqdm would hide its line)
                size = os.get_terminal_size(out.fileno())
            except (AttributeError, OSError, ValueError, io.UnsupportedOperation):
                size = os.terminal_size((0, 0))
            bar = tqdm(total=None, desc=f"{label}: {time.perf_counter() - t0:.1f} s",
                       file=out, bar_format="{desc}", leave=True,
                       ncols=size.columns or 80, nrows=size.lines or 24)
            shown.append(bar)
            while True:
                bar.set_description_str(f"{label}: {time.perf_counter() - t0:.1f} s")
                if stop.wait(tick):
                    return
        mark = after
        while True:
            out.write(f"{label}: {time.perf_counter() - t0:.0f} s so far\n")
            out.flush()
            shown.append(mark)
            mark *= 2
            if stop.wait(max(mark - (time.perf_counter() - t0), 0.0)):
                return

    thread = threading.Thread(target=watch, name="timescale-elapsed", daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join()
        if shown and bar_mode:
            shown[0].set_description_str(f"{label}: {time.perf_counter() - t0:.1f} s")
            shown[0].close()
        elif shown:
            out.write(f"{label}: done in {time.perf_counter() - t0:.1f} s\n")
            out.flush()
