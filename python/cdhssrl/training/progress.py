"""A dependency-free training progress bar on stderr.

On a terminal the line is redrawn in place (``\\r``) at most every ``tty_interval``
seconds; otherwise (a log file, CI) a plain line is printed every ``interval`` seconds.
A line reads::

    train  12000/100000  12.0%  843 steps/s  ETA 1m44s | return 10.21  SR 0.35  switch 0.012  (ep 41)
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Mapping
from typing import Any, TextIO

__all__ = ["ProgressBar", "format_duration"]


def format_duration(seconds: float) -> str:
    """``95`` -> ``"1m35s"``; ``"?"`` when unknown."""
    if not math.isfinite(seconds) or seconds < 0:
        return "?"
    s = int(round(seconds))
    h, rem = divmod(s, 3600)
    m, s = divmod(rem, 60)
    return f"{h}h{m:02d}m" if h else (f"{m}m{s:02d}s" if m else f"{s}s")


def _fmt(v: Any, digits: int) -> str:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return "-"
    return f"{f:.{digits}f}" if math.isfinite(f) else "-"


class ProgressBar:
    """Progress of a run from ``start`` to ``total`` environment steps.

    Args:
        total: the step count at the end.
        start: the step count now (a resumed run's checkpoint step): steps/s and the ETA
            count only the steps made by this process.
        stream: where to write (default ``sys.stderr``).
        interval: seconds between plain lines when the stream is not a terminal.
        tty_interval: seconds between redraws on a terminal.
        enabled: False writes nothing.
    """

    def __init__(self, total: int, *, start: int = 0, stream: TextIO | None = None, interval: float = 10.0,
                 tty_interval: float = 0.25, label: str = "train", enabled: bool = True) -> None:
        self.total = int(total)
        self.start = int(start)
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.interval = tty_interval if self.tty else interval
        self.label = label
        self.enabled = enabled
        self._t0 = time.monotonic()
        self._last = -math.inf
        self._step = self.start
        self._width = 0

    def line(self, step: int, stats: Mapping[str, Any] | None = None, now: float | None = None) -> str:
        """The text for ``step`` with the recent episode ``stats`` (``return``, ``success``,
        ``switch_rate``, ``episodes``)."""
        now = time.monotonic() if now is None else now
        elapsed = max(now - self._t0, 1e-9)
        rate = (step - self.start) / elapsed
        left = self.total - step
        eta = left / rate if rate > 0 else (0.0 if left <= 0 else math.inf)
        pct = 100.0 * step / self.total if self.total > 0 else 100.0
        w = len(str(self.total))
        text = (f"{self.label} {step:>{w}d}/{self.total}  {pct:5.1f}%  {rate:,.0f} steps/s  "
                f"ETA {format_duration(eta)}")
        if stats:
            text += (f" | return {_fmt(stats.get('return'), 2)}  SR {_fmt(stats.get('success'), 2)}  "
                     f"switch {_fmt(stats.get('switch_rate'), 3)}")
            if stats.get("episodes") is not None:
                text += f"  (ep {int(float(stats['episodes']))})"
        return text

    def update(self, step: int, stats: Mapping[str, Any] | None = None, *, force: bool = False) -> None:
        """Shows the progress if ``interval`` has passed since the last line (or ``force``)."""
        self._step = int(step)
        if not self.enabled:
            return
        now = time.monotonic()
        if not force and now - self._last < self.interval:
            return
        self._last = now
        text = self.line(step, stats, now)
        if self.tty:
            pad = max(self._width - len(text), 0)
            self.stream.write("\r" + text + " " * pad)
            self._width = len(text)
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def message(self, text: str) -> None:
        """A line of its own (e.g. an evaluation result) without breaking the bar."""
        if not self.enabled:
            return
        if self.tty and self._width:
            self.stream.write("\r" + " " * self._width + "\r")
            self._width = 0
            self._last = -math.inf
        self.stream.write(text + "\n")
        self.stream.flush()

    def close(self, stats: Mapping[str, Any] | None = None) -> None:
        """Draws the final state and ends the line."""
        if not self.enabled:
            return
        self.update(self._step, stats, force=True)
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()
