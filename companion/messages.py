"""The messages passed between pipeline stages.

Frozen dataclasses, SI units, every one stamped with ``t`` (seconds of autopilot
time, from ``time_boot_ms``/``time_usec``; never the wall clock). Positions are in the track frame
(:mod:`companion.track`: LOCAL_NED turned by the track's heading; x along the track, y to its right, z
down; ingest does the turn); ``alt = -z``. Body frame is FRD; ``Attitude.yaw`` is relative to the track.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np


@dataclass(frozen=True, slots=True)
class Attitude:
    t: float  # s
    roll: float  # rad
    pitch: float  # rad, positive nose up
    yaw: float  # rad
    roll_rate: float = 0.0  # rad/s
    pitch_rate: float = 0.0  # rad/s
    yaw_rate: float = 0.0  # rad/s


@dataclass(frozen=True, slots=True)
class Position:
    """LOCAL_POSITION_NED in metres and m/s, in the track frame (x along, y right of the track)."""

    t: float  # s
    x: float  # m along the track (north at heading 0)
    y: float  # m right of the track (east at heading 0)
    z: float  # m down
    vx: float  # m/s
    vy: float  # m/s
    vz: float  # m/s down

    @property
    def alt(self) -> float:
        return -self.z

    @property
    def vz_up(self) -> float:
        return -self.vz


@dataclass(frozen=True, slots=True)
class RangeSample:
    """One DISTANCE_SENSOR reading, decoded.

    ``beam_body`` is the unit beam direction in the body frame (FRD): a beam
    tilted ``a`` from straight down toward the nose is ``(sin a, 0, cos a)``.
    ``distance_m`` is None when the sensor reported no return.
    """

    t: float  # s
    distance_m: float | None  # m, None = no return
    min_m: float  # m
    max_m: float  # m
    beam_body: tuple[float, float, float]  # unit vector, FRD
    sensor_id: int = 0
    quality: int = 0  # signal_quality %: 0 unknown, 1 invalid, 100 perfect
    variance: float = 0.0833  # m^2 (uniform +-0.5 m -> 1/12)


@dataclass(frozen=True, slots=True)
class VehicleState:
    """The fused vehicle snapshot planners and controllers see."""

    t: float  # s
    x: float  # m along track
    alt: float  # m up, above the local origin
    vx: float  # m/s along track
    vz_up: float  # m/s up
    pitch: float = 0.0  # rad, positive nose up
    roll: float = 0.0  # rad
    yaw: float = 0.0  # rad
    pitch_rate: float = 0.0  # rad/s


@dataclass(frozen=True, slots=True)
class TerrainHit:
    """A beam hit in the earth frame: terrain height ``h`` at along-track ``s``."""

    t: float  # s
    s: float  # m along track
    h: float  # m up
    variance: float  # m^2


@dataclass(frozen=True, slots=True)
class Plan:
    """The planner's output: the altitude reference now and the planned profile ahead.

    ``s`` and ``alt`` (same length, may be empty) are the planned altitude
    along track, for logging, plots and look-ahead controllers.
    """

    t: float  # s
    alt_ref: float  # m up
    climb_ref: float = 0.0  # m/s up (feed-forward)
    speed_ref: float = 10.0  # m/s along track
    s: np.ndarray = field(default_factory=lambda: np.empty(0))  # m
    alt: np.ndarray = field(default_factory=lambda: np.empty(0))  # m
    planner: str = ""


class CommandMode(StrEnum):
    """How the companion commands the autopilot: attitude + thrust, or a position/velocity target."""

    ATTITUDE = "attitude"
    POSITION = "position"


@dataclass(frozen=True, slots=True)
class Command:
    """What the controller wants the autopilot to do this cycle.

    ``mode == "attitude"``: ``thrust_n`` (N) and ``pitch`` (rad) are set.
    ``mode == "position"``: ``alt`` (m), ``climb`` (m/s up), ``vx`` (m/s) and
    ``x`` (m, the along-track carrot for autopilots that need a full position) are set.
    """

    t: float  # s
    mode: str  # "attitude" | "position"
    thrust_n: float | None = None  # N
    pitch: float | None = None  # rad
    alt: float | None = None  # m up
    climb: float | None = None  # m/s up
    vx: float | None = None  # m/s
    x: float | None = None  # m
    controller: str = ""
