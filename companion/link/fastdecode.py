"""A fast path for the one-frame datagrams a 100 Hz link is made of: decoded as pymavlink's parser would.

pymavlink parses byte by byte in Python (``MAVLink.parse_char``, ``decode``): on the companion it was the
largest single cost of the loop (``python -m tools.bench loopcpu`` under cProfile: 1.70 s of the loop's
9.10 s in ``Connection._next``). A datagram holding exactly one whole unsigned MAVLink 2 frame of a
message named in ``ids`` is unpacked here with the dialect's own ``Struct`` and field order and checked
with the same CRC; anything else (several frames, MAVLink 1, signing, a bad CRC, another message) returns
None and goes to pymavlink's parser. ``tests/companion/test_fastdecode.py`` checks, bit for bit, that
both give the same message on random frames of every message it is used for.
"""

from __future__ import annotations

import os
import sys

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.generator import mavcrc  # noqa: E402

_MCRF4XX = getattr(mavcrc, "mcrf4xx", None)  # C CRC-16/MCRF4XX when fastcrc is installed
_fast_specs: dict = {}  # (dialect module, msg id) -> (class, Struct, size, crc_extra byte, field builder)


def _fast_spec(mav, mid: int):
    key = (type(mav).__module__, mid)
    spec = _fast_specs.get(key)
    if spec is None:
        dialect = sys.modules[type(mav).__module__]
        cls = dialect.mavlink_map[mid]
        orders, lengths = cls.orders, cls.lengths
        starts = [sum(lengths[:k]) for k in range(len(lengths))]

        def build(t, orders=orders, lengths=lengths, starts=starts):
            # pymavlink's MAVLink.decode: wire order -> declaration order, arrays as lists
            out = []
            for o in orders:
                k, n = starts[o], lengths[o]
                out.append(t[k] if n == 1 else list(t[k : k + n]))
            return out

        spec = (cls, cls.unpacker, cls.unpacker.size, bytes((cls.crc_extra,)), build, dialect.MAVLink_header)
        _fast_specs[key] = spec
    return spec


def fast_decode(mav, data: bytes, ids):
    """One whole unsigned MAVLink 2 frame of a message whose id is in ``ids`` -> the message pymavlink would
    build; None for anything else (the caller hands it to pymavlink's parser, which also reports bad CRCs)."""
    n = len(data)
    if n < 12 or data[0] != 0xFD or data[2] != 0 or n != data[1] + 12:
        return None
    mid = data[7] | (data[8] << 8) | (data[9] << 16)
    if mid not in ids or mav.signing.secret_key is not None:
        return None
    spec = _fast_spec(mav, mid)
    crc = data[-2] | (data[-1] << 8)
    if _crc(data[1:-2] + spec[3]) != crc:
        return None
    return _build(mav, data, mid, crc, spec)


def fast_decode_frames(mav, data: bytes, ids) -> list | None:
    """A datagram of one or more whole unsigned MAVLink 2 frames, back to back, every one of a message in
    ``ids`` with a good CRC -> the messages pymavlink's parser builds from it, in order; None (and nothing
    counted) for anything else: the caller hands the whole datagram to pymavlink's parser.

    The SITL (and an autopilot's 100 Hz period) sends a period's ATTITUDE, LOCAL_POSITION_NED and
    DISTANCE_SENSOR in one datagram: :func:`fast_decode` alone never matched those, and pymavlink parsed
    all of them byte by byte (``python -m tools.bench inprocess``'s sweep flight: 3 422 of its 3 501
    datagrams, 0.5 s of the companion's 2.0 s of CPU in the parser and ``decode``)."""
    n = len(data)
    if mav.signing.secret_key is not None:
        return None
    frames = []
    i = 0
    while i < n:
        if n - i < 12 or data[i] != 0xFD or data[i + 2] != 0:
            return None
        end = i + data[i + 1] + 12
        if end > n:
            return None
        mid = data[i + 7] | (data[i + 8] << 8) | (data[i + 9] << 16)
        if mid not in ids:
            return None
        spec = _fast_spec(mav, mid)
        crc = data[end - 2] | (data[end - 1] << 8)
        if _crc(data[i + 1 : end - 2] + spec[3]) != crc:
            return None
        frames.append((data[i:end] if i or end != n else data, mid, crc, spec))
        i = end
    if not frames:
        return None
    return [_build(mav, frame, mid, crc, spec) for frame, mid, crc, spec in frames]


def _build(mav, data: bytes, mid: int, crc: int, spec):
    """The message of one checked frame, as pymavlink's ``decode`` builds it; counted as its parser counts."""
    cls, st, size, _extra, build, header = spec
    plen = data[1]
    payload = data[10:-2]
    if plen < size:
        payload += bytes(size - plen)  # MAVLink 2 trailing-zero truncation
    elif plen > size:
        payload = payload[:size]
    m = cls(*build(st.unpack(payload)))
    m._signed = False
    m._msgbuf = bytearray(data)
    m._payload = m._msgbuf[6:-2]
    m._crc = crc
    m._header = header(mid, 0, data[3], plen, data[4], data[5], data[6])
    mav.total_packets_received += 1
    mav.total_bytes_received += len(data)
    return m


def _crc(buf: bytes) -> int:
    if _MCRF4XX is not None:
        return _MCRF4XX(buf, 0xFFFF)
    return mavcrc.x25crc(buf).crc  # pragma: no cover - pymavlink without fastcrc


__all__ = ["fast_decode", "fast_decode_frames"]
