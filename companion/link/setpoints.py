"""The setpoints the companion streams: position or attitude targets, and the lockstep TIMESYNC tick."""

from __future__ import annotations

from companion.link import encode
from companion.link.port import LinkPort
from companion.track import NORTH, TrackFrame


class Setpoints:
    def __init__(self, link: LinkPort):
        self.link = link

    def position(
        self, t: float, alt: float, climb: float, speed: float, along: float, cross: float = 0.0,
        track: TrackFrame = NORTH, yaw: float | None = None,
    ):  # fmt: skip
        """A position target in the track frame (see :func:`encode.position_target`)."""
        link = self.link
        msg = encode.position_target(
            t, link.target_system, link.target_component, alt, climb, speed, along, cross, track, yaw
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
        roll: float = 0.0,
    ):
        link = self.link
        msg = encode.attitude_target(
            t,
            link.target_system,
            link.target_component,
            pitch,
            thrust_n,
            thrust_max_n,
            yaw,
            clamp,
            vertical,
            roll,
        )
        link.send(msg)
        return msg

    def timesync(self, t: float) -> None:
        """A TIMESYNC request (tc1 = 0) stamped ts1 = ``t`` in ns: our clock is the autopilot's time."""
        self.link.send(encode.mavlink.MAVLink_timesync_message(0, int(round(t * 1000.0)) * 1_000_000))


__all__ = ["Setpoints"]
