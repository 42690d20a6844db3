"""Ctrl-C around a study's worker pool: who may handle SIGINT, and a block
in which it is held until the block ends."""

from __future__ import annotations

import contextlib
import signal
import threading
from typing import Iterator, List


def sigint_is_ours() -> bool:
    """Whether this code may install a SIGINT handler: in the main thread, and
    Ctrl-C not ignored (a background job's SIGINT is, and stays so)."""
    return threading.current_thread() is threading.main_thread() and signal.getsignal(
        signal.SIGINT
    ) not in (signal.SIG_IGN, None)


@contextlib.contextmanager
def _sigint_deferred() -> Iterator[None]:
    """Ctrl-C inside is held until the block ends, then raised: a shutdown
    (of the local pool, or a Dask client's) interrupted half-way can leave
    worker processes behind or wait out timeouts (seconds)."""
    if not sigint_is_ours():
        yield
        return
    held: List[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: held.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if held:
        raise KeyboardInterrupt
