"""The track frame: along-track ``s`` and cross-track ``e`` from LOCAL_NED ``x, y``, and back.

A track is a straight line at ``heading_rad`` (from north toward east, 0 = north). The frame is LOCAL_NED
turned about the local origin by the heading, so ``s = x cos h + y sin h`` (m along the track) and
``e = -x sin h + y cos h`` (m to the right of it); the line the mission flies is ``e = e0``, through the
engagement point. Ingest decodes LOCAL_POSITION_NED and ATTITUDE into this frame (yaw relative to the track),
so the stages downstream -- the terrain map ``h(s)``, the planner, the controllers, the mission's distance --
stay one-dimensional; :mod:`companion.link.encode` turns targets back into LOCAL_NED. At heading 0 both
rotations are the identity, exactly (``cos 0 = 1``, ``sin 0 = 0``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field


def wrap_pi(a: float) -> float:
    """``a`` (rad) in [-pi, pi]; unchanged (bit for bit) when it already is."""
    return a if -math.pi <= a <= math.pi else math.remainder(a, math.tau)


@dataclass(frozen=True, slots=True)
class TrackFrame:
    heading_rad: float = 0.0  # rad, the track's direction from north toward east
    _c: float = field(init=False, repr=False, compare=False)
    _s: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not math.isfinite(self.heading_rad):
            raise ValueError(f"track heading must be finite, got {self.heading_rad}")
        object.__setattr__(self, "_c", math.cos(self.heading_rad))
        object.__setattr__(self, "_s", math.sin(self.heading_rad))

    @classmethod
    def from_deg(cls, heading_deg: float) -> TrackFrame:
        return cls(math.radians(heading_deg))

    def to_track(self, x: float, y: float) -> tuple[float, float]:
        """LOCAL_NED (north, east) -> (along, cross); the same for velocities."""
        c, s = self._c, self._s
        return x * c + y * s, y * c - x * s

    def to_ned(self, along: float, cross: float) -> tuple[float, float]:
        """(along, cross) -> LOCAL_NED (north, east); the same for velocities."""
        c, s = self._c, self._s
        return along * c - cross * s, along * s + cross * c

    def yaw_to_track(self, yaw: float) -> float:
        """A LOCAL_NED yaw (rad) -> the yaw relative to the track, in [-pi, pi]."""
        return wrap_pi(yaw - self.heading_rad)

    def yaw_to_ned(self, yaw: float) -> float:
        """A yaw relative to the track -> the LOCAL_NED yaw, in [-pi, pi]."""
        return wrap_pi(yaw + self.heading_rad)


NORTH = TrackFrame(0.0)

__all__ = ["NORTH", "TrackFrame", "wrap_pi"]
