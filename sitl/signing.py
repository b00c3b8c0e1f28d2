"""MAVLink 2 signing on the emulated autopilot's side, as ArduPilot does it with a key set.

Input: every link's parser gets the key through pymavlink's ``setup_signing`` (``companion.link.signing.
apply``): with ``require`` an unsigned or wrongly signed message is rejected by the parser (BAD_DATA,
counted) and never reaches the autopilot. Output: the SITL packs its telemetry by hand (``sitl.autopilot.
codec.Frame``), so ``FrameSigner`` signs those finished frames exactly as pymavlink's ``MAVLink_message.
pack`` signs its own: the signed flag in the header, the CRC again, then link id, a 48-bit timestamp in
10 us units since 2015-01-01 that grows by one per frame, and the first 6 bytes of
SHA-256(key + frame + link id + timestamp).
"""

from __future__ import annotations

import hashlib
import os
import struct
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from companion.link import signing as _signing  # noqa: E402
from companion.link.signing import SigningConfig  # noqa: E402
from sitl.autopilot.codec import _mcrf4xx  # noqa: E402

mavlink = mavutil.mavlink
_EPOCH_2015 = 1420070400
_IFLAG_SIGNED = 0x01


class FrameSigner:
    """Signs finished unsigned MAVLink 2 frames (``sign``) with ``key``; frames of unknown ids pass as they
    are (a receiver requiring signatures drops them, as it should)."""

    def __init__(self, key: bytes, link_id: int = 0, clock=time.time):
        self.key = key
        self.link_id = link_id
        self.timestamp = int(max(clock() - _EPOCH_2015, 0) * 100_000)
        self._extra = {mid: bytes((cls.crc_extra,)) for mid, cls in mavlink.mavlink_map.items()}
        self.signed = 0

    def sign(self, frame: bytes) -> bytes:
        if len(frame) < 12 or frame[0] != 0xFD or frame[2] & _IFLAG_SIGNED:
            return frame
        mid = frame[7] | (frame[8] << 8) | (frame[9] << 16)
        extra = self._extra.get(mid)
        if extra is None:
            return frame
        body = bytearray(frame[:-2])
        body[2] |= _IFLAG_SIGNED
        crc = _mcrf4xx(bytes(body[1:]) + extra, 0xFFFF)
        body += crc.to_bytes(2, "little")
        body += struct.pack("<BQ", self.link_id, self.timestamp)[:7]
        self.timestamp += 1
        body += hashlib.sha256(self.key + body).digest()[:6]
        self.signed += 1
        return bytes(body)

    def sign_all(self, frames: list[bytes]) -> list[bytes]:
        sign = self.sign
        return [sign(f) for f in frames]


def enable(sim, cfg: SigningConfig | None) -> FrameSigner | None:
    """Sign ``sim``'s output and check its input on every link; returns the signer (None: no key)."""
    if cfg is None:
        return None
    for link in sim.links:
        _signing.apply(link, cfg)
    sim.signer = FrameSigner(cfg.key)
    return sim.signer


def counts(sim) -> dict[str, int]:
    """The signing counters summed over ``sim``'s links (see ``companion.link.signing.counts``)."""
    total: dict[str, int] = {}
    for link in sim.links:
        for k, v in _signing.counts(link).items():
            total[k] = total.get(k, 0) + v
    return total


__all__ = ["FrameSigner", "counts", "enable"]
