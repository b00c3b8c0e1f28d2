"""A pymavlink/MAVProxy-style telemetry log (``.tlog``) of the link, both directions.

The format is what ``mavutil.mavfile.setup_logfile`` and MAVProxy write: every frame is preceded by
its receive time as a big-endian uint64 of microseconds since the Unix epoch. MAVProxy marks the
direction in the two low bits of the stamp (0 = from the vehicle, 1 = from a ground-station output);
this writer does the same, so MAVProxy, MAVExplorer, QGroundControl and ``companion replay`` read it.
"""

from __future__ import annotations

import logging
import struct
import time
from pathlib import Path

from companion.log.mcap_log import LogPathError

log = logging.getLogger(__name__)


class TlogWriter:
    """Append every MAVLink frame the link receives (``inbound``) and sends (``outbound``)."""

    def __init__(self, path, clock=time.time):
        self.path = Path(path)
        self._clock = clock
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fh = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        except OSError as e:
            raise LogPathError(f"cannot write tlog {self.path}: {e.strerror or e}") from e
        self.frames = 0

    def _write(self, msg, link_bits: int) -> None:
        if self._fh.closed or msg.get_type() == "BAD_DATA":
            return
        try:
            buf = bytes(msg.get_msgbuf())
        except Exception:  # a message never packed has no frame
            return
        usec = (int(self._clock() * 1e6) & ~3) | link_bits
        self._fh.write(struct.pack(">Q", usec) + buf)
        self.frames += 1

    def inbound(self, _t: float, msg) -> None:
        self._write(msg, 0)

    def outbound(self, _t: float, msg) -> None:
        self._write(msg, 1)

    def close(self) -> None:
        if not self._fh.closed:
            self._fh.close()


def attach(link, path) -> TlogWriter:
    """Log ``link`` (a ``companion.link.facade.Link``) to ``path``: every message its connection sends and
    every message it receives, chained before the existing hooks (whatever their arguments)."""
    tlog = TlogWriter(path)
    for owner, attr, write in ((link.conn, "on_send", tlog.outbound), (link, "on_recv", tlog.inbound)):
        prev = getattr(owner, attr)

        def hook(t, msg, *rest, prev=prev, write=write):
            write(t, msg)
            if prev is not None:
                prev(t, msg, *rest)

        setattr(owner, attr, hook)
    return tlog


__all__ = ["TlogWriter", "attach"]
