"""An in-memory MAVLink byte pipe: two pymavlink ``mavfile`` ends joined back to back.

Still real MAVLink: every message is encoded to bytes on one side and parsed
on the other, exactly as over UDP. Used for in-process flights and tests.
"""

from __future__ import annotations

import os
from collections import deque

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402


class PipeEnd(mavutil.mavfile):
    """One end of a pipe. ``write`` appends to the peer's inbox; ``recv`` drains ours, one datagram (one
    ``write``) at a time, as a UDP socket does."""

    datagrams = True  # a frame never spans two reads (companion.link.connection.is_datagram_link)

    def __init__(self, name: str, source_system: int = 255, source_component: int = 0):
        self._inbox: deque[bytes] = deque()
        self.peer: PipeEnd | None = None
        self.bytes_sent = 0
        mavutil.mavfile.__init__(
            self, None, name, source_system=source_system, source_component=source_component, input=False
        )

    def recv(self, n=None) -> bytes:
        if not self._inbox:
            return b""
        return self._inbox.popleft()

    def write(self, buf) -> None:
        if self.peer is not None:
            self.peer._inbox.append(bytes(buf))
            self.bytes_sent += len(buf)

    def pending(self) -> int:
        """Number of unread datagrams waiting at this end."""
        return len(self._inbox)

    def close(self) -> None:
        self._inbox.clear()


def pipe_pair(
    a_system: int = 1, a_component: int = 1, b_system: int = 1, b_component: int = 191
) -> tuple[PipeEnd, PipeEnd]:
    """Two connected ends: ``a`` (the autopilot side by default) and ``b`` (the companion side)."""
    a = PipeEnd("pipe:a", a_system, a_component)
    b = PipeEnd("pipe:b", b_system, b_component)
    a.peer, b.peer = b, a
    return a, b
