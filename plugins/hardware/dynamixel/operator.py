"""The operator at the keyboard: placing the object, marking the drop, counting revolutions.

Keys are read straight from the terminal's file descriptor (never through Python's line
buffer, which would hide typed lines from ``select``), and every key pressed before the
trial starts is discarded: a double Enter on "place the object" never marks a drop at the
trial's first step.
"""

from __future__ import annotations

import math
import os
import select
import sys
import weakref
from typing import IO

from rxr_bench.errors import UsageError
from rxr_bench.hardware import HandReading, TrialMonitor, TrialResult


class Keys:
    """Lines typed on ``stream``, read without blocking when asked to."""

    def __init__(self, stream: IO[str]) -> None:
        self.stream = stream
        self.pending = b""
        self.ended = False
        """The input has ended (a closed pipe, end of file)."""
        try:
            self.fd: int | None = stream.fileno()
        except (AttributeError, OSError, ValueError):
            self.fd = None  # an in-memory stream: plain readline

    def _fill(self, timeout: float | None) -> int:
        """Read what has arrived, waiting up to ``timeout`` s (None: until something does);
        the bytes read (0: nothing came, or the input ended)."""
        if self.fd is None:
            return 0
        ready, _, _ = select.select([self.fd], [], [], timeout)
        if not ready:
            return 0
        chunk = os.read(self.fd, 4096)
        self.pending += chunk
        self.ended = self.ended or not chunk
        return len(chunk)

    def line(self, timeout: float | None = 0.0) -> str | None:
        """The next whole line, waiting up to ``timeout`` s (None: until one comes); None
        when none came (or the input ended)."""
        if self.fd is None:
            text = self.stream.readline()
            self.ended = not text
            return text.rstrip("\n") if text else None
        while b"\n" not in self.pending:
            if not self._fill(timeout) or timeout is not None:
                break
        if b"\n" not in self.pending:
            return None
        text, _, self.pending = self.pending.partition(b"\n")
        return text.decode(errors="replace")

    def discard(self) -> int:
        """Drop every key typed so far; returns the lines dropped."""
        while self._fill(0.0):
            pass
        dropped = self.pending.count(b"\n")
        self.pending = b""
        return dropped


_KEYS: weakref.WeakKeyDictionary[IO[str], Keys] = weakref.WeakKeyDictionary()


def keys(stream: IO[str]) -> Keys:
    """One reader per stream, shared by the target and its monitor (so neither loses lines
    the other has read ahead)."""
    if stream not in _KEYS:
        _KEYS[stream] = Keys(stream)
    return _KEYS[stream]


class OperatorMonitor(TrialMonitor):
    """The operator watches: Enter during a trial marks the drop; after the trial they type
    the whole revolutions completed (the paper counted them by eye)."""

    def __init__(self, stdin: IO[str] | None = None, stdout: IO[str] | None = None) -> None:
        self.keys = keys(stdin or sys.stdin)
        self.stdout = stdout or sys.stdout
        self.fell = False

    def say(self, text: str) -> None:
        print(text, file=self.stdout, flush=True)

    def begin(self, trial: int) -> None:
        self.fell = False
        self.keys.discard()  # keys from before the trial are not a drop
        self.say(f"trial {trial + 1}: running; press Enter when the object drops")

    def update(self, reading: HandReading) -> bool:
        if not self.fell and self.keys.line(0.0) is not None:
            self.fell = True
        return self.fell

    def finish(self, trial: int, steps: int, seconds: float) -> TrialResult:
        self.say(f"trial {trial + 1}: whole revolutions completed before the drop?")
        wrong = 0
        while wrong < 3:
            text = self.keys.line(None)
            if text is None:
                break
            text = text.strip()
            if not text:
                continue  # a stray Enter: keep waiting for the number
            if text.isdigit():
                return TrialResult(int(text), math.nan, seconds, self.fell, steps)
            wrong += 1
            self.say(f"  {text!r} is not a whole number of revolutions (0, 1, 2, ...)")
        raise UsageError(f"trial {trial + 1}: no valid revolution count from the operator")
