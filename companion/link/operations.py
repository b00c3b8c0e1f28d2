"""The link's operations: commands, mode switches, arming, take-off, parameters, stream requests.

One op per key in flight at a time (COMMAND_ACK names only the command); each is driven by the
messages and heartbeats the link feeds it.
"""

from __future__ import annotations

import math
import time

from companion.link.connection import LinkError
from companion.link.ops import ArmOp, CommandOp, ModeOp, Op, ParamBitOp, ParamReadOp, ParamRestoreOp, mavlink
from companion.link.port import LinkPort

DEFAULT_STREAMS = {
    mavlink.MAVLINK_MSG_ID_ATTITUDE: 100.0,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 100.0,
    mavlink.MAVLINK_MSG_ID_DISTANCE_SENSOR: 100.0,
}


class Operations:
    def __init__(self, link: LinkPort, streams: dict[int, float] | None = None, request_streams: bool = True):
        """``streams``: message id -> rate (Hz), requested with SET_MESSAGE_INTERVAL on every (re)connect."""
        self.link = link
        self.streams = dict(streams) if streams is not None else dict(DEFAULT_STREAMS)
        self.optional_streams = {mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 2.0}
        self.request_streams = request_streams
        self.interval_ops: list[Op] = []
        self._ops: list[Op] = []

    # --- driven by the link ---------------------------------------------------------------------
    def reinit(self) -> None:
        """After the first heartbeat or a reboot: drop the old stream requests, request the streams again."""
        self._ops = [op for op in self._ops if op.pending and op not in self.interval_ops]
        self.interval_ops = []
        if self.request_streams:
            for msgid, hz in self.streams.items():
                self.interval_ops.append(self.submit(_interval_op(msgid, hz, required=True)))
            for msgid, hz in self.optional_streams.items():
                self.interval_ops.append(self.submit(_interval_op(msgid, hz, required=False)))

    def on_heartbeat(self) -> None:
        for op in list(self._ops):
            if op.started and op.pending:
                op.on_heartbeat(self.link)

    def on_message(self, msg) -> None:
        for op in list(self._ops):
            if op.started and op.pending:
                op.on_message(self.link, msg)
        self._start()

    @property
    def streams_ready(self) -> bool:
        return all(op.ok for op in self.interval_ops if not getattr(op, "accept_any", False))

    # --- requests -------------------------------------------------------------------------------
    def submit(self, op: Op) -> Op:
        """Queue an operation; it starts when no other op with the same key is in flight."""
        self._ops.append(op)
        self._start()
        return op

    def _start(self) -> None:
        if self.link.flavor is None:
            return
        busy = {op.key() for op in self._ops if op.started and op.pending}
        for op in self._ops:
            if not op.started and op.key() not in busy:
                busy.add(op.key())
                op.start(self.link)
        self._ops = [op for op in self._ops if op.pending]

    def command(self, command: int, *params, name: str | None = None, **kw) -> CommandOp:
        return self.submit(CommandOp(command, params, name=name, **kw))

    def set_mode(self, mode: str) -> ModeOp:
        """Switch flight mode by name (``GUIDED``, ``LOITER``, ``OFFBOARD``, ``AUTO.LOITER`` ...)."""
        if self.link.flavor is None:
            raise LinkError("no autopilot yet: cannot set a mode")
        return self.submit(ModeOp(self.link.flavor, mode))

    def arm(self) -> ArmOp:
        return self.submit(ArmOp(True))

    def disarm(self) -> ArmOp:
        return self.submit(ArmOp(False))

    def takeoff(self, alt_m: float) -> CommandOp:
        """NAV_TAKEOFF to ``alt_m`` above home (ArduPilot GUIDED)."""
        return self.submit(
            CommandOp(
                mavlink.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, math.nan, 0, 0, alt_m), name=f"takeoff to {alt_m:g} m"
            )
        )

    def ensure_param_bits(self, param: str, mask: int) -> ParamBitOp:
        return self.submit(ParamBitOp(param, mask))

    def restore_param(self, param: str, expect: int, value: int) -> ParamRestoreOp:
        """Put ``param`` back to ``value`` if it is still ``expect`` (``ops.ParamRestoreOp``)."""
        return self.submit(ParamRestoreOp(param, expect, value))

    def read_param(self, param: str, max_tries: int | None = None) -> ParamReadOp:
        """Read a parameter's value (``op.value``, float) from the autopilot; ``max_tries``
        PARAM_REQUEST_READs two heartbeats apart (None: the op's default) before it fails."""
        return self.submit(ParamReadOp(param) if max_tries is None else ParamReadOp(param, max_tries))

    def wait(self, op: Op, timeout_s: float = 10.0, sleep_s: float = 0.01) -> Op:
        """Block until ``op`` is no longer pending (or ``timeout_s`` of local time); for scripts."""
        end = time.monotonic() + timeout_s
        while op.pending and time.monotonic() < end:
            if not self.link.poll():
                time.sleep(sleep_s)
        return op


def _interval_op(msgid: int, hz: float, required: bool) -> CommandOp:
    name = mavlink.mavlink_map[msgid].msgname if msgid in mavlink.mavlink_map else str(msgid)
    us = 1e6 / hz if hz > 0 else -1.0
    # Retry until acked: the autopilot may not be ready to stream right after boot.
    return CommandOp(
        mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
        (msgid, us),
        name=f"stream {name} at {hz:g} Hz",
        max_tries=None if required else 5,
        accept_any=not required,
        retry_results=(
            mavlink.MAV_RESULT_TEMPORARILY_REJECTED,
            mavlink.MAV_RESULT_FAILED,
            mavlink.MAV_RESULT_DENIED,
            mavlink.MAV_RESULT_UNSUPPORTED,
        ),
    )


__all__ = ["DEFAULT_STREAMS", "Operations"]
