"""Rangefinder filtering: earth-frame terrain heights, health, glitch handling, map writes.

The thesis "low pass" (B.1: ``filter([1 0.88], 1, r)`` on a single sample ``r``) returns ``r``:
it does nothing. Ours (:class:`LowPass`) is a real first-order low-pass with a cutoff in Hz.
"""

from companion.filter.estimator import FilterConfig, TerrainEstimator
from companion.filter.glitch import GlitchFilter
from companion.filter.health import HealthMonitor, SensorHealth, StuckDetector
from companion.filter.smoothing import LowPass, Median, NoFilter, make_smoother

__all__ = [
    "FilterConfig",
    "GlitchFilter",
    "HealthMonitor",
    "LowPass",
    "Median",
    "NoFilter",
    "SensorHealth",
    "StuckDetector",
    "TerrainEstimator",
    "make_smoother",
]
