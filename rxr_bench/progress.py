"""Progress displays for long stages, with a rate and an ETA, on a terminal or not.

On a terminal a stage shows a tqdm bar. When stderr is not a terminal (CI logs, ``nohup``,
a sweep's cell log) a bar would be one endless line of carriage returns, so the stage prints
one plain line every :data:`LOG_INTERVAL` seconds instead, and one when it ends::

    rxr-bench: train 65,536/250,000 steps (26%), 812 steps/s, ETA 3m47s
"""

from __future__ import annotations

import sys
import time
from typing import Any, TextIO

LOG_INTERVAL = 5.0
"""Seconds between plain progress lines when output is not a terminal."""


def format_seconds(seconds: float) -> str:
    seconds = max(0, round(seconds))
    hours, rest = divmod(seconds, 3600)
    minutes, secs = divmod(rest, 60)
    if hours:
        return f"{hours}h{minutes:02d}m"
    return f"{minutes}m{secs:02d}s" if minutes else f"{secs}s"


class Progress:
    """Progress of one stage: ``update_to(n, key=value, ...)``, then ``close()``.

    ``enabled=False`` shows nothing. ``terminal`` forces one form (default: whether
    ``stream`` is a terminal)."""

    def __init__(
        self,
        total: int,
        desc: str,
        unit: str,
        *,
        initial: int = 0,
        enabled: bool = True,
        stream: TextIO | None = None,
        terminal: bool | None = None,
    ) -> None:
        self.total, self.desc, self.unit = max(int(total), 0), desc, unit
        self.n = self.initial = int(initial)
        self.enabled = enabled
        self.stream = stream if stream is not None else sys.stderr
        self.started = time.monotonic()
        self.last_line = self.started
        self.postfix: dict[str, Any] = {}
        self.bar = None
        if not enabled:
            return
        if terminal is None:
            terminal = bool(getattr(self.stream, "isatty", lambda: False)())
        if terminal:
            from tqdm import tqdm

            self.bar = tqdm(
                total=self.total,
                initial=self.initial,
                desc=desc,
                unit=unit,
                leave=False,
                file=self.stream,
            )

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def update_to(self, n: int, **postfix: Any) -> None:
        self.n = int(n)
        self.postfix = postfix
        if not self.enabled:
            return
        if self.bar is not None:
            self.bar.n = min(self.n, self.total)
            if postfix:
                self.bar.set_postfix(**postfix, refresh=False)
            self.bar.refresh()
            return
        now = time.monotonic()
        if now - self.last_line >= LOG_INTERVAL:
            self.last_line = now
            self._line(now)

    def update(self, count: int = 1, **postfix: Any) -> None:
        self.update_to(self.n + count, **postfix)

    def line(self, now: float | None = None) -> str:
        """The plain progress line (what a non-terminal sees)."""
        now = time.monotonic() if now is None else now
        elapsed = max(now - self.started, 1e-9)
        done = self.n - self.initial
        rate = done / elapsed
        share = f" ({100 * self.n / self.total:.0f}%)" if self.total else ""
        text = f"rxr-bench: {self.desc} {self.n:,}/{self.total:,} {self.unit}s{share}"
        text += f", {rate:,.1f} {self.unit}s/s"
        if 0 < self.n < self.total and rate > 0:
            text += f", ETA {format_seconds((self.total - self.n) / rate)}"
        elif self.n >= self.total:
            text += f", done in {format_seconds(elapsed)}"
        extra = ", ".join(f"{k}={v}" for k, v in self.postfix.items())
        return text + (f" [{extra}]" if extra else "")

    def _line(self, now: float) -> None:
        print(self.line(now), file=self.stream, flush=True)

    def close(self) -> None:
        if not self.enabled:
            return
        if self.bar is not None:
            self.bar.close()
            self.bar = None
        elif self.n > self.initial:
            self._line(time.monotonic())
        self.enabled = False
