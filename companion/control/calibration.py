"""The controllers' thrust model calibrated against a real autopilot.

In attitude mode the companion sends SET_ATTITUDE_TARGET thrust as ``thrust_n / thrust_max_n``, a throttle
0..1. What that throttle really lifts is the autopilot's business (battery, props, its thrust curve): the
autopilot knows its hover throttle (ArduPilot ``MOT_THST_HOVER``, learnt in flight; PX4 ``MPC_THR_HOVER``).
With the airframe's mass, the model that makes the companion's hover thrust the autopilot's hover throttle is
``thrust_max_n = m g / hover``. The autopilot's tilt and climb limits (ArduPilot ``ANGLE_MAX`` cdeg,
``PILOT_SPEED_UP``/``PILOT_SPEED_DN`` cm/s; PX4 ``MPC_TILTMAX_AIR`` deg, ``MPC_Z_VEL_MAX_UP``/``_DN`` m/s)
cap the airframe file's: the tighter one wins. Whatever the autopilot did not report (or reported out of
range) is taken from the airframe file, and ``calibrate`` says so in its notes (for the log and STATUSTEXT).

Without a hover parameter, ``HoverEstimator`` measures the hover throttle in the first seconds of steady
flight from what the companion commanded (the vertical component of the commanded throttle while the
vehicle neither climbs nor accelerates vertically); ``calibrate(..., measured_hover=...)`` uses it.

Pure: no I/O, no clock.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass

from companion.control.base import VehicleParams

log = logging.getLogger(__name__)

HOVER_RANGE = (0.05, 0.9)  # plausible hover throttles; outside, the parameter is not believed
# (parameter, unit -> SI factor) per flavor and quantity
PARAMS = {
    "ardupilot": {
        "hover": ("MOT_THST_HOVER", 1.0),
        "tilt": ("ANGLE_MAX", math.radians(0.01)),  # cdeg
        "climb": ("PILOT_SPEED_UP", 0.01),  # cm/s
        "descent": ("PILOT_SPEED_DN", 0.01),  # cm/s; 0 = PILOT_SPEED_UP (ArduCopter)
    },
    "px4": {
        "hover": ("MPC_THR_HOVER", 1.0),
        "tilt": ("MPC_TILTMAX_AIR", math.radians(1.0)),  # deg
        "climb": ("MPC_Z_VEL_MAX_UP", 1.0),  # m/s
        "descent": ("MPC_Z_VEL_MAX_DN", 1.0),  # m/s
    },
}
# A parameter within its own resolution of the file's number agrees with the file: the file's number is
# kept exactly (PARAM_VALUE is a float32, ANGLE_MAX and PILOT_SPEED_* whole cdeg / cm/s), so an autopilot
# that reports the airframe's own values flies the airframe's model bit for bit.
FLOAT32_REL = 1e-6
INTEGER_PARAMS = {"ANGLE_MAX", "PILOT_SPEED_UP", "PILOT_SPEED_DN"}  # whole units: +-0.5 of one


def _agrees(name: str, value_si: float, k: float, own: float) -> bool:
    tol = max(FLOAT32_REL * abs(own), 0.5 * k if name in INTEGER_PARAMS else 0.0)
    return abs(value_si - own) <= tol


def param_names(flavor: str) -> tuple[str, ...]:
    """The parameters ``calibrate`` reads from a ``flavor`` autopilot."""
    return tuple(name for name, _ in PARAMS[flavor].values())


@dataclass(frozen=True, slots=True)
class Calibration:
    vehicle: VehicleParams  # the model the controllers, the thrust normalisation and the planner use
    read: tuple[str, ...]  # parameters that were used
    notes: tuple[str, ...]  # one line per quantity: what it is now and where it came from
    # (field, source) per calibrated quantity: "MOT_THST_HOVER 0.36", "airframe thesis", "hover measured ..."
    sources: tuple[tuple[str, str], ...] = ()

    def text(self) -> str:
        return "; ".join(self.notes)


def _value(params: Mapping[str, float], name: str) -> float | None:
    v = params.get(name)
    if v is None or isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        return None
    return float(v)


def calibrate(
    vehicle: VehicleParams,
    params: Mapping[str, float],
    flavor: str,
    measured_hover: float | None = None,
    climb_limits: bool = True,
) -> Calibration:
    """``vehicle`` (from the airframe file) calibrated with the autopilot's ``params`` (name -> value as
    PARAM_VALUE reports it; missing names were not readable) and, failing a hover parameter, a
    ``measured_hover`` throttle (``HoverEstimator``).

    ``climb_limits`` False: the autopilot's climb/descent limits are read and reported but do not cap the
    airframe's (attitude mode: the companion's thrust sets the climb; neither ArduPilot's pilot/position
    limits nor PX4's MPC_Z_VEL_MAX_* act on an attitude target)."""
    if flavor not in PARAMS:
        raise ValueError(f"calibrate: flavor must be one of {', '.join(PARAMS)}, not {flavor!r}")
    names = PARAMS[flavor]
    changes: dict[str, float] = {}
    read: list[str] = []
    notes: list[str] = []
    sources: list[tuple[str, str]] = []
    src = f"airframe {vehicle.airframe}"

    name, k = names["hover"]
    hover = _value(params, name)
    lo, hi = HOVER_RANGE
    if hover is not None and not lo <= hover * k <= hi:
        notes.append(f"{name} {hover:g} outside [{lo:g}, {hi:g}], not used")
        hover = None
    how = name
    if hover is None and measured_hover is not None and lo <= measured_hover <= hi:
        hover, how = measured_hover, "hover measured in flight"
    if hover is None:
        notes.append(
            f"thrust_max_n {vehicle.thrust_max_n:.1f} N from the {src} (no {name}, no hover measured)"
        )
        sources.append(("thrust_max_n", src))
    else:
        if how == name:
            read.append(name)
        own_hover = vehicle.hover_thrust_n / vehicle.thrust_max_n
        if how == name and _agrees(name, hover * k, k, own_hover):
            notes.append(
                f"thrust_max_n {vehicle.thrust_max_n:.1f} N from the {src} ({name} {hover:.4g} agrees)"
            )
        else:
            changes["thrust_max_n"] = vehicle.hover_thrust_n / (hover * k)
            notes.append(
                f"thrust_max_n {changes['thrust_max_n']:.1f} N from {how} {hover:.3f} "
                f"({src}: {vehicle.thrust_max_n:.1f} N)"
            )
        sources.append(("thrust_max_n", f"{how} {hover:.6g}"))

    for qty, field, unit in (
        ("tilt", "max_pitch_rad", "rad"),
        ("climb", "max_climb_mps", "m/s"),
        ("descent", "max_descent_mps", "m/s"),
    ):
        name, k = names[qty]
        v = _value(params, name)
        if qty == "descent" and flavor == "ardupilot" and v == 0.0:
            up = _value(params, names["climb"][0])
            v = up  # ArduCopter: PILOT_SPEED_DN 0 means PILOT_SPEED_UP
        own = getattr(vehicle, field)
        if v is None or v <= 0:
            notes.append(f"{field} {own:.3g} {unit} from the {src} ({name} not reported)")
            sources.append((field, src))
            continue
        read.append(name)
        si = v * k
        if qty == "tilt":
            si = min(si, math.radians(89.0))
        if qty != "tilt" and not climb_limits:
            notes.append(
                f"{field} {own:.3g} {unit} from the {src} ({name} {v:g} does not limit attitude targets)"
            )
            sources.append((field, src))
        elif si < own and not _agrees(name, si, k, own):
            changes[field] = si
            notes.append(f"{field} {si:.3g} {unit} from {name} {v:g} (tighter than the {src}'s {own:.3g})")
            sources.append((field, f"{name} {v:g}"))
        else:
            how = "agrees" if _agrees(name, si, k, own) else "allows more"
            notes.append(f"{field} {own:.3g} {unit} from the {src} ({name} {v:g} {how})")
            sources.append((field, src))
    for note in notes:  # the caller sends them as STATUSTEXT / events too (``Calibration.text``)
        log.info("thrust model: %s", note)
    return Calibration(dataclasses.replace(vehicle, **changes), tuple(read), tuple(notes), tuple(sources))


class HoverEstimator:
    """Hover throttle from the companion's own commands in steady flight (the fallback when the autopilot
    reports no hover parameter).

    ``update(t, throttle, pitch, vz_up)`` once per cycle with the throttle just commanded (0..1) and the
    vehicle's state: a sample counts when the vehicle is near level (``|pitch| <= max_pitch_rad``: an
    autopilot that boosts the throttle by 1/cos(tilt) itself, as ArduCopter does, and one that does not,
    then agree within 3 % at 0.25 rad; the thesis airframe cruises on its 0.2 rad limit), neither climbs
    (``|vz_up| <= max_vz_mps``) nor changes its climb rate faster than ``max_az_mps2``; then the vertical
    component ``throttle cos(pitch)`` is what holds the weight. ``hover`` is their mean once ``min_s``
    seconds of samples are in (None before), taken from the first samples after ``settle_s`` of flight.
    """

    def __init__(
        self,
        settle_s: float = 2.0,
        min_s: float = 2.0,
        max_vz_mps: float = 0.3,
        max_az_mps2: float = 0.5,
        max_pitch_rad: float = 0.25,
    ):
        self.settle_s, self.min_s = settle_s, min_s
        self.max_vz, self.max_az, self.max_pitch = max_vz_mps, max_az_mps2, max_pitch_rad
        self.reset()

    def reset(self) -> None:
        self._t0: float | None = None
        self._last: tuple[float, float] | None = None  # (t, vz_up)
        self._sum = 0.0
        self._span = 0.0
        self._n = 0

    @property
    def hover(self) -> float | None:
        return self._sum / self._n if self._n and self._span >= self.min_s else None

    def update(self, t: float, throttle: float, pitch: float, vz_up: float) -> float | None:
        if self._t0 is None:
            self._t0 = t
        last, self._last = self._last, (t, vz_up)
        if self.hover is not None or last is None or t - self._t0 < self.settle_s or t <= last[0]:
            return self.hover
        dt = t - last[0]
        steady = (
            abs(vz_up) <= self.max_vz
            and abs(vz_up - last[1]) / dt <= self.max_az
            and abs(pitch) <= self.max_pitch
        )
        if steady and math.isfinite(throttle) and 0.0 < throttle < 1.0:
            self._sum += throttle * math.cos(pitch)
            self._n += 1
            self._span += dt
        return self.hover
