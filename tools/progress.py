"""A one-line progress bar on stderr for long batch work (thesis tables, sweeps, envelopes); stdlib only.

    bar = Progress(len(jobs), "flights")      # or: for x in track(items, "flights"): ...
    for job in jobs:
        ...
        bar.update(ok)
    bar.close()

Drawn only on a terminal: ``enabled=None`` (the default) draws when the stream is a TTY, so logs, pipes
and CI stay clean; the CLIs pass ``enabled=False`` for ``-q``. Redraws at most every ``min_interval`` s
(the last step is always drawn), then ends the line.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Iterable, Iterator
from typing import TextIO, TypeVar

T = TypeVar("T")
WIDTH = 30  # characters of the bar


def is_tty(stream: TextIO) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # closed or not a file
        return False


def render(done: int, total: int, label: str, elapsed_s: float, failed: int = 0) -> str:
    """The line: ``[#####-----] 12/40 flights   31s eta   72s 1 failed``."""
    frac = min(done / total, 1.0) if total > 0 else 1.0
    n = int(WIDTH * frac)
    eta = elapsed_s / done * (total - done) if done else math.nan
    eta_s = f"{eta:4.0f}s" if math.isfinite(eta) else "   ?s"
    fail = f" {failed} failed" if failed else ""
    return f"[{'#' * n}{'-' * (WIDTH - n)}] {done}/{total} {label} {elapsed_s:5.0f}s eta {eta_s}{fail}"


class Progress:
    """Counts finished items (``update``) and redraws one line on ``stream`` (default stderr)."""

    def __init__(
        self,
        total: int,
        label: str = "items",
        stream: TextIO | None = None,
        enabled: bool | None = None,
        min_interval: float = 0.2,
    ):
        self.total, self.label, self.done, self.failed = int(total), label, 0, 0
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = is_tty(self.stream) if enabled is None else bool(enabled)
        self.min_interval = min_interval
        self.t0 = time.monotonic()
        self._last = -math.inf
        self._closed = False
        self._draw(force=True)

    def update(self, ok: bool = True, n: int = 1) -> None:
        self.done += n
        self.failed += 0 if ok else n
        if self.done >= self.total:
            self.close()
        else:
            self._draw()

    def close(self) -> None:
        """End the line (once); further updates still count but draw nothing."""
        if self._closed:
            return
        if self.enabled:
            self._draw(force=True)
            self.stream.write("\n")
            self.stream.flush()
        self._closed = True

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _draw(self, force: bool = False) -> None:
        if not self.enabled or self._closed:
            return
        now = time.monotonic()
        if not force and now - self._last < self.min_interval:
            return
        self._last = now
        self.stream.write("\r" + render(self.done, self.total, self.label, now - self.t0, self.failed) + " ")
        self.stream.flush()


def track(
    items: Iterable[T],
    label: str = "items",
    total: int | None = None,
    stream: TextIO | None = None,
    enabled: bool | None = None,
) -> Iterator[T]:
    """Yield ``items`` while drawing a bar (``total`` defaults to ``len(items)``)."""
    if total is None:
        total = len(items)  # type: ignore[arg-type]
    with Progress(total, label, stream, enabled) as bar:
        for x in items:
            yield x
            bar.update()
