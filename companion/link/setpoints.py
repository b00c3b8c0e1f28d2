"""The setpoints the companion streams: position or attitude targets, and the lockstep TIMESYNC tick."""

from __future__ import annotations

from typing import TYPE_CHECKING

from companion.link import encode
from companion.link.encode import Flavor

if TYPE_CHECKING:
    from companion.link.facade import Link


class Setpoints:
    def __init__(self, link: Link):
        self.link = link

    def position(self, t: float, alt: float, climb: float, vx: float, x: float, y: float = 0.0):
        link = self.link
        msg = encode.position_target(
            link.flavor or Flavor.GENERIC, t, link.target_system, link.target_component, alt, climb, vx, x, y
        )
        link.send(msg)
        return msg

    def attitude(
        self,
        t: float,
        pitch: float,
        thrust_n: float,
        thrust_max_n: float,
        yaw: float = 0.0,
        clamp: bool = True,
        vertical: bool = False,
    ):
        link = self.link
        msg = encode.attitude_target(
            t, link.target_system, link.target_component, pitch, thrust_n, thrust_max_n, yaw, clamp, vertical
        )
        link.send(msg)
        return msg

    def timesync(self, t: float) -> None:
        """A TIMESYNC request (tc1 = 0) stamped ts1 = ``t`` in ns: our clock is the autopilot's time."""
        self.link.send(encode.mavlink.MAVLink_timesync_message(0, int(round(t * 1000.0)) * 1_000_000))


__all__ = ["Setpoints"]
