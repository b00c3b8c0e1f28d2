"""Smoothers for the earth-frame terrain height of consecutive beam hits.

The thesis "low pass" (B.1, FilterMode 3) is ``lpf = filter([1 0.88], 1, r)`` applied to a
*single* new sample ``r`` with fresh (zero) initial conditions each time: y[0] = 1*r[0] + 0.88*r[-1]
with r[-1] = 0, so it returns ``r`` unchanged -- it does nothing (and the FIR [1, 0.88] would have a
DC gain of 1.88 if it did run on a sequence). :class:`LowPass` here is a real first-order low-pass
with a cutoff in Hz, discretised exactly for the actual (irregular) sample times passed in.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Protocol


class Smoother(Protocol):
    def update(self, t: float, x: float) -> float: ...

    def reset(self) -> None: ...


class NoFilter:
    """Pass-through (``kind = "none"``)."""

    def update(self, t: float, x: float) -> float:
        return x

    def reset(self) -> None:
        pass


class LowPass:
    """First-order low-pass, y' = (x - y) / RC with RC = 1 / (2 pi cutoff_hz).

    Zero-order-hold exact update: y += (1 - exp(-dt/RC)) (x - y), so the step response is
    1 - exp(-t/RC) whatever the sample spacing (63.2 % at t = 1/(2 pi fc)). The first sample
    (or the first after :meth:`reset`) initialises the output.
    """

    def __init__(self, cutoff_hz: float):
        if not cutoff_hz > 0:
            raise ValueError(f"LowPass: cutoff_hz must be > 0, got {cutoff_hz}")
        self.rc = 1.0 / (2.0 * math.pi * cutoff_hz)  # s
        self.reset()

    def reset(self) -> None:
        self._y: float | None = None
        self._t: float | None = None

    def update(self, t: float, x: float) -> float:
        if self._y is None or self._t is None:
            self._y, self._t = x, t
            return x
        dt = max(t - self._t, 0.0)
        self._y += (1.0 - math.exp(-dt / self.rc)) * (x - self._y)
        self._t = t
        return self._y


class Median:
    """Running median of the last ``window`` samples (fewer right after a reset)."""

    def __init__(self, window: int = 5):
        if window < 1:
            raise ValueError(f"Median: window must be >= 1, got {window}")
        self.window = window
        self._buf: deque[float] = deque(maxlen=window)

    def reset(self) -> None:
        self._buf.clear()

    def update(self, t: float, x: float) -> float:
        self._buf.append(x)
        v = sorted(self._buf)
        n = len(v)
        return v[n // 2] if n % 2 else 0.5 * (v[n // 2 - 1] + v[n // 2])


def make_smoother(kind: str, cutoff_hz: float = 5.0, window: int = 5) -> Smoother:
    if kind == "none":
        return NoFilter()
    if kind == "lowpass":
        return LowPass(cutoff_hz)
    if kind == "median":
        return Median(window)
    raise ValueError(f"filter kind must be 'none', 'lowpass' or 'median', got {kind!r}")
