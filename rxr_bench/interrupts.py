"""SIGTERM handled as Ctrl-C while a long job runs.

``timeout``, job schedulers and ``kill`` stop a process with SIGTERM, whose default action
ends it on the spot: a run would keep ``running`` in its status, and a tree being grown would
lose the nodes since its last save. Inside :func:`terminate_as_interrupt` SIGTERM raises
``KeyboardInterrupt`` instead, so the job stops the way Ctrl-C stops it: the tree saves its
nodes, the run records ``interrupted`` and says how to resume.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from types import FrameType


def raise_interrupt(signum: int, frame: FrameType | None) -> None:
    """A signal handler that stops the main thread as Ctrl-C does (hardware targets set it
    for SIGTERM while they hold a hand)."""
    raise KeyboardInterrupt


@contextlib.contextmanager
def terminate_as_interrupt() -> Iterator[None]:
    """SIGTERM raises KeyboardInterrupt in the main thread while the block runs (elsewhere,
    or off the main thread, where Python cannot set handlers, nothing changes)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, raise_interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
