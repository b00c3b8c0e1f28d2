"""Read-only sources for the panels: finished MCAP logs (replay), growing ones (field mode), and MAVLink
heard on a UDP port (field mode). Each feeds a ``Track`` the way a live flight does.

A growing MCAP file is read record by record (opcode, length, body): only complete records are parsed,
so a log that is being written -- the companion's or the SITL's, chunk by chunk -- is read up to its last
complete chunk, and the next poll continues from there.
"""

from __future__ import annotations

import io
import json
import math
import os
import struct

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Message
from mcap.stream_reader import breakup_chunk

from companion.ingest.decode import beam_from_quaternion
from tools.studio.track import Track, beam_line

MAGIC = b"\x89MCAP0\r\n"
_HEAD = struct.Struct("<BQ")


class SourceError(ValueError):
    """A log or link that cannot be read (the message names it)."""


class McapTail:
    """The records of an MCAP file appended since the last ``poll()`` (the file may still be growing)."""

    def __init__(self, path: str | os.PathLike, topics=None):
        self.path = str(path)
        self.topics = set(topics) if topics is not None else None
        self.offset = 0
        self.channels: dict[int, str] = {}
        self.ended = False  # the footer was read: the writer closed the file
        self._file: tuple | None = None  # (inode, device) of the file being read

    def poll(self) -> list[tuple[str, float, bytes]]:
        out: list[tuple[str, float, bytes]] = []
        try:
            fh = open(self.path, "rb")  # noqa: SIM115 - closed below
        except FileNotFoundError:
            return out  # not written yet: the companion or the SITL has not started
        except OSError as e:
            raise SourceError(f"{self.path}: {e.strerror or e}") from None
        with fh:
            st = os.fstat(fh.fileno())
            if (st.st_ino, st.st_dev) != self._file or st.st_size < self.offset:
                # a new file at this path (the flight was restarted): read it from its start
                self._file, self.offset, self.channels, self.ended = (st.st_ino, st.st_dev), 0, {}, False
            if self.offset == 0:
                head = fh.read(len(MAGIC))
                if len(head) < len(MAGIC):
                    return out
                if head != MAGIC:
                    raise SourceError(f"{self.path}: not an MCAP file")
                self.offset = len(MAGIC)
            fh.seek(self.offset)
            while True:
                head = fh.read(_HEAD.size)
                if len(head) < _HEAD.size:
                    break
                opcode, length = _HEAD.unpack(head)
                if opcode == Opcode.DATA_END:
                    # the writer's end of data: provisional while the log grows (a Footer without a
                    # summary follows, and the next chunk is written over both), final when the summary
                    # follows. Stop here either way and read on from here at the next poll.
                    body, nxt = fh.read(length), fh.read(_HEAD.size)
                    if len(body) == length and len(nxt) == _HEAD.size:
                        self.ended = _HEAD.unpack(nxt)[0] != Opcode.FOOTER
                    break
                body = fh.read(length)
                if len(body) < length:
                    break  # the rest of this record is not written yet
                self.offset += _HEAD.size + length
                if opcode == Opcode.FOOTER:
                    self.ended = True
                    break
                self._record(opcode, body, out)
        return out

    def _record(self, opcode: int, body: bytes, out: list) -> None:
        cls = _READERS.get(opcode)
        if cls is None:  # header, indexes, statistics, schemas: nothing the panels use
            return
        try:
            rec = cls.read(ReadDataStream(io.BytesIO(body)))
            batch = breakup_chunk(rec, validate_crc=True) if isinstance(rec, Chunk) else [rec]
        except Exception as e:  # a damaged record: say where
            raise SourceError(f"{self.path}: damaged record before byte {self.offset}: {e}") from None
        for r in batch:
            if isinstance(r, Channel):
                self.channels[r.id] = r.topic
            elif isinstance(r, Message):
                topic = self.channels.get(r.channel_id)
                if topic is not None and (self.topics is None or topic in self.topics):
                    out.append((topic, r.log_time / 1e9, r.data))


_READERS = {Opcode.CHUNK: Chunk, Opcode.CHANNEL: Channel, Opcode.MESSAGE: Message}


class AlignedTails:
    """Several growing logs of one flight (the SITL's, the companion's), each readable up to its last
    complete chunk, released in time order up to the newest time every still-open log has reached, so the
    panels never show one log's plan ahead of the other's vehicle."""

    def __init__(self, tails: list[McapTail]):
        self.tails = tails
        self._pending: list[list] = [[] for _ in tails]
        self._latest: list[float | None] = [None] * len(tails)

    @property
    def ended(self) -> bool:
        return all(t.ended for t in self.tails)

    def poll(self) -> list[tuple[str, float, bytes]]:
        for i, tail in enumerate(self.tails):
            recs = tail.poll()
            if recs:
                self._pending[i].extend(recs)
                self._latest[i] = recs[-1][1]
        open_ = [
            self._latest[i] for i, t in enumerate(self.tails) if not t.ended and self._latest[i] is not None
        ]
        horizon = min(open_) if open_ else math.inf
        out = []
        for i, pend in enumerate(self._pending):
            k = 0
            while k < len(pend) and pend[k][1] <= horizon:
                k += 1
            out.extend(pend[:k])
            self._pending[i] = pend[k:]
        out.sort(key=lambda r: r[1])
        return out


TRUTH_TOPICS = ("/truth",)
COMPANION_TOPICS = ("/config", "/plan", "/range", "/state", "/mavlink/in")


class LogFeeder:
    """Turns log records (the SITL's /truth, the companion's topics) into Track updates."""

    def __init__(self, track: Track, tilt_deg: float = 45.0, max_range_m: float = 70.0, poses: bool = True):
        """``poses=False``: take no poses from the companion's /mavlink/in (another source has them)."""
        self.track = track
        self.poses = poses
        self.tilt = math.radians(tilt_deg)
        self.max_range = max_range_m
        self.has_truth = False
        self._pitch = 0.0
        self._pos: dict | None = None
        self.config: dict | None = None
        self.final_status: str | None = None

    def feed(self, topic: str, t: float, payload: bytes) -> None:
        d = json.loads(payload)
        tr = self.track
        if topic == "/truth":
            self.has_truth = True
            tr.pose({k: d.get(k) for k in ("t", "x", "alt", "vx", "vz_up", "pitch", "thrust", "terrain",
                                           "clearance", "crashed")})  # fmt: skip
            rng = d.get("range_true")
            x1, a1 = beam_line(
                d["x"], d["alt"], d["pitch"], self.tilt, rng if rng is not None else self.max_range
            )
            tr.set_beam(d["x"], d["alt"], x1, a1, rng is not None)
        elif topic == "/config":
            self.config = d.get("config") or {}
            m = self.config.get("mission", {})
            self.tilt = math.radians(m.get("tilt_deg", math.degrees(self.tilt)))
            tr.tilt_deg = math.degrees(self.tilt)
            self.max_range = m.get("max_range_m", self.max_range)
            tr.clearance_m = m.get("clearance_m", tr.clearance_m)
            tr.distance_m = m.get("distance_m", tr.distance_m)
        elif topic == "/plan":
            tr.plan(d.get("x"), d.get("alt_ref"), d.get("s"), d.get("alt"))
        elif topic == "/range":
            if d.get("accepted") and d.get("hit_s") is not None:
                tr.hit(d["hit_s"], d["hit_h"])
                if not self.has_truth and self._pos is not None:
                    tr.set_beam(self._pos["x"], self._pos["alt"], d["hit_s"], d["hit_h"], True)
        elif topic == "/state":
            tr.set_status(f"{d.get('state')}: {d.get('reason', '')}".rstrip(": "))
            if d.get("state") == "closed":  # the companion's last word: its final status
                self.final_status = d.get("reason", "")
            if d.get("state") == "engaged" and tr.engaged_t is None:
                tr.engaged_t = d.get("t", t)
        elif topic == "/mavlink/in" and self.poses and not self.has_truth:
            fields = d.get("fields") or {}
            if d.get("type") == "ATTITUDE":
                self._pitch = fields.get("pitch", 0.0)
            elif d.get("type") == "LOCAL_POSITION_NED":
                self._pos = {"t": fields["time_boot_ms"] / 1e3, "x": fields["x"], "alt": -fields["z"],
                             "vx": fields["vx"], "vz_up": -fields["vz"], "pitch": self._pitch}  # fmt: skip
                tr.pose(dict(self._pos))


class MavlinkFeeder:
    """MAVLink from the autopilot, heard read-only (this end never sends): LOCAL_POSITION_NED, ATTITUDE and
    DISTANCE_SENSOR -> pose, beam and beam hits (the companion's geometry)."""

    def __init__(self, track: Track, poses: bool = True, hits: bool = True):
        """``poses=False``: no poses or beam (a truth log has them, with the terrain below); ``hits=False``:
        no beam hits (the companion log has the map's own)."""
        self.track = track
        self.poses, self.hits = poses, hits
        self._pitch = 0.0
        self._pos: dict | None = None
        self.messages = 0

    def feed(self, msg) -> None:
        kind = msg.get_type()
        tr = self.track
        if kind == "ATTITUDE":
            self._pitch = msg.pitch
        elif kind == "LOCAL_POSITION_NED":
            self._pos = {"t": msg.time_boot_ms / 1e3, "x": msg.x, "alt": -msg.z, "vx": msg.vx,
                         "vz_up": -msg.vz, "pitch": self._pitch}  # fmt: skip
            if self.poses:
                tr.pose(dict(self._pos))
        elif kind == "DISTANCE_SENSOR" and self._pos is not None:
            beam = beam_from_quaternion(getattr(msg, "quaternion", None) or ())
            tilt = math.atan2(beam[0], beam[2]) if beam is not None else math.radians(45.0)
            if self.poses:
                tr.tilt_deg = math.degrees(tilt)
            x, alt = self._pos["x"], self._pos["alt"]
            dist = msg.current_distance / 100.0
            ok = msg.min_distance <= msg.current_distance < msg.max_distance
            x1, a1 = beam_line(x, alt, self._pitch, tilt, dist if ok else msg.max_distance / 100.0)
            if self.poses:
                tr.set_beam(x, alt, x1, a1, ok)
            if ok and self.hits:
                tr.hit(x1, a1)
        elif kind == "HEARTBEAT" and self.hits:  # the companion log, when there is one, has the state
            tr.set_status(f"autopilot heard (sysid {msg.get_srcSystem()})")
        self.messages += 1
