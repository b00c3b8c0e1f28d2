"""Rangefinder faults on a schedule: what real sensors and their drivers do, deterministic per seed.

A fault is ``KIND@START+DURATION[:VALUE]`` (seconds of simulated time), e.g. ``dropout@20+2``:

==================  ========================================================================  =============
kind                what the sensor does while it lasts                                       VALUE
==================  ========================================================================  =============
``dropout``         sends nothing at all (a silent driver, a loose cable)                     --
``no_return``       reports "no return" every sample (max + 1, quality 1: sky, water, glass)  --
``spike``           every sample is off by up to +-VALUE m (seeded)                          m (20)
``stuck``           repeats the value it read when the fault began                           --
``bad_fields``      fields a sane driver never sends, one kind per sample (seeded): NaN/inf  --
                    quaternion, current > max (65535 cm), min > max, orientation 255,
                    signal quality 255
``wrong_orientation`` reports an orientation that is not the mounted one: straight down       deg (none)
                    (PITCH_270, no quaternion), or with VALUE a custom quaternion tilted
                    VALUE deg toward the nose, while the beam stays where it is mounted
``rate``            samples at VALUE Hz instead of the configured rate                       Hz (10)
==================  ========================================================================  =============

``random_faults(seed, ...)`` draws a schedule; the same seed gives the same faults and the same per-sample
choices (their own random stream: a fault never changes the sensor's noise sequence). Every start and end
is an event (``FaultInjector.events``) the SITL writes to its truth log (topic ``/faults``).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

FAULT_KINDS = ("dropout", "no_return", "spike", "stuck", "bad_fields", "wrong_orientation", "rate")
DEFAULT_VALUE = {"spike": 20.0, "rate": 10.0}
_SPEC = re.compile(
    r"^(?P<kind>[a-z_]+)@(?P<start>[0-9.eE+-]+?)\+(?P<dur>[0-9.eE+-]+?)(?::(?P<value>[0-9.eE+-]+))?$"
)
# DISTANCE_SENSOR field overrides of ``bad_fields``: (current_cm, min_cm, max_cm, orientation, quaternion,
# quality);
# None keeps the honest value
NAN, INF = float("nan"), float("inf")
BAD_FIELDS = (
    (None, None, None, None, (NAN, NAN, NAN, NAN), None),
    (None, None, None, None, (INF, 0.0, -INF, 0.0), None),
    (65535, None, None, None, None, None),
    (None, 8000, 20, None, None, None),
    (None, None, None, 255, None, None),
    (None, None, None, None, None, 255),
)
PITCH_270 = 25
CUSTOM = 100  # MAV_SENSOR_ROTATION_CUSTOM: the quaternion says
WRONG_ORIENTATION = (None, None, None, PITCH_270, (0.0, 0.0, 0.0, 0.0), None)


def wrong_orientation(tilt_deg: float | None) -> tuple:
    """``bad_fields``-style overrides reporting the beam straight down (None) or tilted ``tilt_deg``."""
    if tilt_deg is None:
        return WRONG_ORIENTATION
    from sitl.rangefinder import sensor_quaternion

    return (None, None, None, CUSTOM, sensor_quaternion(math.radians(tilt_deg)), None)


class FaultSpecError(ValueError):
    """A fault specification that cannot be used; the message names it."""


@dataclass(frozen=True, slots=True)
class Fault:
    kind: str
    start_s: float
    duration_s: float
    value: float | None = None

    def __post_init__(self):
        if self.kind not in FAULT_KINDS:
            raise FaultSpecError(f"rangefinder fault {self.kind!r}: choose one of {', '.join(FAULT_KINDS)}")
        if not (math.isfinite(self.start_s) and self.start_s >= 0):
            raise FaultSpecError(f"rangefinder fault {self.kind}: start must be >= 0 s, got {self.start_s}")
        if not (math.isfinite(self.duration_s) and self.duration_s > 0):
            raise FaultSpecError(
                f"rangefinder fault {self.kind}: duration must be > 0 s, got {self.duration_s}"
            )
        if self.value is not None and not (math.isfinite(self.value) and self.value > 0):
            raise FaultSpecError(f"rangefinder fault {self.kind}: value must be > 0, got {self.value}")
        if self.kind == "wrong_orientation" and self.value is not None and not self.value < 80.0:
            raise FaultSpecError(
                f"rangefinder fault wrong_orientation: the reported tilt must be below 80 deg, "
                f"got {self.value}"
            )

    @property
    def end_s(self) -> float:
        return self.start_s + self.duration_s

    @property
    def param(self) -> float | None:
        return self.value if self.value is not None else DEFAULT_VALUE.get(self.kind)

    def spec(self) -> str:
        v = "" if self.value is None else f":{self.value:g}"
        return f"{self.kind}@{self.start_s:g}+{self.duration_s:g}{v}"


def parse_fault(text: str) -> Fault:
    """``"dropout@20+2"``, ``"spike@30+1:15"`` -> Fault; raises FaultSpecError naming ``text``."""
    m = _SPEC.match(text.strip())
    if m is None:
        raise FaultSpecError(
            f"rangefinder fault {text!r}: expected KIND@START+DURATION[:VALUE], e.g. dropout@20+2"
        )
    try:
        value = None if m.group("value") is None else float(m.group("value"))
        return Fault(m.group("kind"), float(m.group("start")), float(m.group("dur")), value)
    except FaultSpecError:
        raise
    except ValueError as e:
        raise FaultSpecError(f"rangefinder fault {text!r}: {e}") from None


def random_faults(
    seed: int, n: int, t0: float, t1: float, kinds=FAULT_KINDS, min_s: float = 0.1, max_s: float = 10.0
) -> list[Fault]:
    """``n`` faults of ``kinds`` starting in [t0, t1), lasting [min_s, max_s] (log-uniform), sorted."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        kind = kinds[int(rng.integers(0, len(kinds)))]
        start = float(rng.uniform(t0, t1))
        dur = float(math.exp(rng.uniform(math.log(min_s), math.log(max_s))))
        out.append(Fault(kind, round(start, 2), round(dur, 2)))
    return sorted(out, key=lambda f: f.start_s)


class FaultInjector:
    """Applies a schedule of faults to the rangefinder's samples (``sitl.rangefinder.Rangefinder``)."""

    def __init__(self, faults=(), seed: int = 0):
        self.faults = tuple(faults)
        self._rng = np.random.default_rng([seed, 0x0FA17])  # its own stream: the noise is unchanged
        self._on: set[int] = set()
        self._stuck: dict[int, float | None] = {}
        self.events: list[tuple[float, str, str, str]] = []  # (t, "start" | "end", kind, spec)

    def active(self, t: float) -> list[tuple[int, Fault]]:
        """(index, fault) of the faults active at ``t``; notes every start and end in ``events``."""
        out = []
        for i, f in enumerate(self.faults):
            on = f.start_s <= t < f.end_s
            if on != (i in self._on):
                (self._on.add if on else self._on.discard)(i)
                self.events.append((t, "start" if on else "end", f.kind, f.spec()))
                if not on:
                    self._stuck.pop(i, None)
            if on:
                out.append((i, f))
        return out

    def silent(self, t: float) -> bool:
        """The sensor sends nothing now (``dropout``)."""
        return any(f.kind == "dropout" for _, f in self.active(t))

    def rate_hz(self, t: float, base_hz: float) -> float:
        for _, f in self.active(t):
            if f.kind == "rate":
                return f.param
        return base_hz

    def apply(self, t: float, distance_m: float | None) -> tuple[float | None, str | None, tuple | None]:
        """(reported distance, active fault kind, DISTANCE_SENSOR field overrides) for one sample."""
        kind, fields = None, None
        for i, f in self.active(t):
            if f.kind == "no_return":
                distance_m, kind = None, f.kind
            elif f.kind == "spike":
                u = float(self._rng.random())
                if distance_m is not None:
                    distance_m = max(distance_m + f.param * (2.0 * u - 1.0), 0.0)
                kind = f.kind
            elif f.kind == "stuck":
                if i not in self._stuck:
                    self._stuck[i] = distance_m
                distance_m, kind = self._stuck[i], f.kind
            elif f.kind == "bad_fields":
                fields, kind = BAD_FIELDS[int(self._rng.integers(0, len(BAD_FIELDS)))], f.kind
            elif f.kind == "wrong_orientation":
                fields, kind = wrong_orientation(f.value), f.kind
            elif f.kind == "rate":
                kind = kind or f.kind
        return distance_m, kind, fields


def _spec(text: str) -> str:
    try:
        return parse_fault(text).spec()
    except FaultSpecError as e:
        import argparse

        raise argparse.ArgumentTypeError(str(e)) from None


def add_arguments(parser) -> None:
    """``sitl``'s fault flag; a bad spec is a usage error (exit 2) naming it."""
    parser.add_argument(
        "--rf-fault",
        action="append",
        default=[],
        type=_spec,
        metavar="KIND@START+DUR[:VALUE]",
        help=f"rangefinder fault, repeatable ({', '.join(FAULT_KINDS)}); e.g. dropout@20+2, rate@10+5:2",
    )


__all__ = [
    "FAULT_KINDS",
    "Fault",
    "FaultInjector",
    "FaultSpecError",
    "add_arguments",
    "parse_fault",
    "random_faults",
]
