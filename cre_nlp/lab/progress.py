"""The progress line of a study on stderr: runs done / total, errors, elapsed time and ETA."""
from __future__ import annotations

import math
import sys
import time
from typing import TextIO


def _fmt(sec):
    if not math.isfinite(sec):
        return "?"
    sec = round(sec)
    h, rem = divmod(sec, 3600)
    m, s = divmod(rem, 60)
    return f"{h}h{m:02d}m" if h else f"{m}m{s:02d}s" if m else f"{s}s"


class Progress:
    """The progress line of ``total`` runs, ``already`` of them finished before, on ``stream``
    (default stderr), redrawn at most every ``every`` seconds."""

    def __init__(self, total: int, already: int, stream: TextIO | None = None, every: float = 0.5):
        self.total, self.already, self.done, self.errors = total, already, 0, 0
        self.t0 = time.perf_counter()
        self.stream = sys.stderr if stream is None else stream
        self.every, self._last = every, 0.0

    def line(self) -> str:
        """The line: a bar, runs done / total, errors, elapsed time and ETA."""
        n = self.already + self.done
        el = time.perf_counter() - self.t0
        left = self.total - n
        eta = el / self.done * left if self.done else float("nan")
        width = 24
        fill = int(width * n / max(self.total, 1))
        return (f"[{'#' * fill}{'.' * (width - fill)}] {n}/{self.total} runs"
                + (f" ({self.already} from before)" if self.already else "")
                + (f", {self.errors} errors" if self.errors else "")
                + f", elapsed {_fmt(el)}, ETA {_fmt(eta) if left else '0s'}")

    def update(self, row: dict | None = None, force: bool = False) -> None:
        """Count ``row`` (a finished run) and redraw the line when due (or ``force``)."""
        if row is not None:
            self.done += 1
            self.errors += str(row.get("status", "")).startswith("error")
        now = time.perf_counter()
        if force or now - self._last >= self.every or self.already + self.done == self.total:
            self._last = now
            end = "\n" if self.already + self.done == self.total or force else ""
            try:
                self.stream.write("\r" + self.line() + end)
                self.stream.flush()
            except (OSError, ValueError):
                pass

