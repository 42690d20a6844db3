"""A one-line progress bar on stderr for long calls (tuning runs): on a
terminal only, redrawn at most ten times a second, cleared at the end."""

from __future__ import annotations

import sys
import time
from typing import Any, Callable, Optional


def enabled(progress: Optional[bool]) -> bool:
    """Whether to draw: ``progress`` if given (True or False), else whether
    stderr is a terminal."""
    if progress is None:
        return sys.stderr.isatty()
    if not isinstance(progress, bool):
        raise TypeError(f"progress: expected True, False or None, got {progress!r}")
    return progress


class Bar:
    """``bar(p)`` with a :class:`gantry_rs.optim.Progress` redraws the line:
    evaluations (or iterations) against ``total``, the best fitness, the
    time so far and left. Returns True (go on), so it can be a ``tune``
    callback; ``close()`` clears the line."""

    def __init__(self, label: str, total: int, enabled: bool, by: str = "evaluations") -> None:
        self.label, self.total, self.enabled, self.by = label, max(int(total), 1), enabled, by
        self.t0 = time.perf_counter()
        self.last = 0.0
        self.width = 0

    def __call__(self, p: Any) -> bool:
        if not self.enabled:
            return True
        now = time.perf_counter()
        n = min(int(getattr(p, self.by)), self.total)
        if now - self.last < 0.1 and n < self.total:
            return True
        self.last = now
        el = now - self.t0
        frac = n / self.total
        left = el * (1 - frac) / frac if frac > 0 else float("nan")
        eta = "" if left != left else f", {left:.0f} s left"
        fill = int(30 * frac)
        line = (
            f"\r  {self.label} [{'=' * fill}{' ' * (30 - fill)}] {n}/{self.total} {self.by}, "
            f"best {p.best:.6g} ({el:.1f} s{eta})"
        )
        self.width = max(self.width, len(line))
        sys.stderr.write(line.ljust(self.width))
        sys.stderr.flush()
        return True

    def close(self) -> None:
        if self.enabled and self.width:
            sys.stderr.write("\r" + " " * self.width + "\r")
            sys.stderr.flush()


def chain(bar: Bar, callback: Optional[Callable[[Any], Any]]) -> Callable[[Any], Any]:
    """A callback that draws ``bar`` and then calls ``callback`` (whose
    answer, False to stop, is the result)."""

    def cb(p: Any) -> Any:
        bar(p)
        return True if callback is None else callback(p)

    return cb
