"""A small MCAP writer: JSON topics with JSON schemas (Foxglove opens them) and raw MAVLink bytes.

The file on disk is a complete (summary-less) MCAP file after every chunk, so a process killed
with SIGKILL leaves a file that ``mcap.reader.make_reader(f).iter_messages()`` and Foxglove read up
to its last complete chunk; a clean close adds the summary.
"""

from __future__ import annotations

import dataclasses
import enum
import json
import logging
import math
import os
import shutil
import struct
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
from mcap._chunk_builder import ChunkBuilder
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import DataEnd, Footer, MessageIndex
from mcap.writer import MCAP0_MAGIC, CompressionType, Writer

log = logging.getLogger(__name__)


class LogPathError(OSError):
    """The log path cannot be written (reported before take-off)."""


def jsonable(value: Any) -> Any:
    """``value`` as plain JSON types, in one pass: dataclasses and dicts -> objects, sequences and
    numpy arrays -> lists, numpy scalars -> numbers, enums -> their value, bytes -> text, bytearrays ->
    lists of byte values, anything else -> its ``str``, and NaN/inf -> null (JSON has none; every
    reader can then parse the file)."""
    t = type(value)
    if t is float:
        return value if math.isfinite(value) else None
    if t is int or t is str or t is bool or value is None:
        return value
    if t is dict:
        return {str(k): jsonable(v) for k, v in value.items()}
    if t is list or t is tuple:
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, np.generic):
        return jsonable(value.item())
    if isinstance(value, enum.Enum):
        return jsonable(value.value)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: jsonable(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, bytes):
        return value.decode("ascii", "replace")
    if isinstance(value, (bytearray, memoryview)):  # e.g. MAVLink_unknown.data: a frame of an unknown id
        return list(bytes(value))
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    return str(value)  # anything else: its text, never an encoder error out of the control loop


# allow_nan=False: NaN/inf raise instead of being written as the non-JSON tokens NaN/Infinity
_ENCODER = json.JSONEncoder(separators=(",", ":"), allow_nan=False)


def encode_json(data) -> bytes:
    """``data`` as compact JSON bytes; anything JSON has no type for is converted (``jsonable``)."""
    try:  # plain dicts of finite floats, ints, strings (nearly every message): the C encoder alone
        text = _ENCODER.encode(data)
    except (TypeError, ValueError):  # numpy values, dataclasses, NaN/inf: convert, then encode
        text = _ENCODER.encode(jsonable(data))
    return text.encode()


def _end_records() -> bytes:
    """DataEnd + a Footer without a summary (summary_start 0) + the closing magic: what makes the bytes
    before them a complete MCAP file that ``mcap.reader.make_reader`` reads linearly."""
    b = RecordBuilder()
    DataEnd(0).write(b)
    Footer(0, 0, 0).write(b)
    return bytes(b.end()) + MCAP0_MAGIC


_TAIL = _end_records()


class _ValidFile:
    """The MCAP writer's output stream: the file on disk is a complete MCAP file after every commit.

    The writer's bytes wait in memory until ``commit()``; each commit writes them where the previous
    provisional end (DataEnd + Footer + magic, ``_TAIL``) stood, followed by a new provisional end, in
    three positioned writes ordered so that a process killed between (or inside) any two leaves a file
    the standard reader opens:

    1. the new end, past where the new bytes will end (the old end still closes the file before it;
       the seeking reader finds a Footer at the end of the file, with no summary, and reads linearly);
    2. the new bytes beyond the old end's extent;
    3. the new bytes' first ``len(_TAIL)`` bytes, over the old end (a write of a few dozen bytes).

    The final commit (``final=True``, after ``Writer.finish``) writes the summary and footer in place of
    the provisional end and truncates the file there.
    """

    def __init__(self, fd: int):
        self._fd = fd
        self._committed = 0  # bytes before the provisional end: final
        self._pending = bytearray()
        self._tail_len = 0  # length of the provisional end on disk
        self.commits = 0

    @property
    def pending(self) -> int:
        return len(self._pending)

    def write(self, data) -> int:
        self._pending += data
        return len(data)

    def tell(self) -> int:
        return self._committed + len(self._pending)

    def flush(self) -> None:
        pass

    def _pwrite(self, data, offset: int) -> None:
        view = memoryview(data)
        while view:
            n = os.pwrite(self._fd, view, offset)
            view, offset = view[n:], offset + n

    def commit(self, final: bool = False) -> None:
        body = bytes(self._pending)
        self._pending.clear()
        t, k = self._committed, self._tail_len
        new = body if final else body + _TAIL
        if final or len(body) < k:  # the closing summary (or a tiny body): one write, then cut the file
            self._pwrite(new, t)
            if final:
                os.ftruncate(self._fd, t + len(new))
        else:
            end = len(new) - len(_TAIL)
            self._pwrite(new[end:], t + end)  # 1. the new end
            if end > k:
                self._pwrite(new[k:end], t + k)  # 2. beyond the old end
            self._pwrite(new[:k], t)  # 3. over the old end
        self._committed = t + len(body)
        self._tail_len = 0 if final else len(_TAIL)
        self.commits += 1


# A Message record's fixed part: opcode, record length, channel id, sequence, log time, publish time
_MESSAGE_HEAD = struct.Struct("<BQHIQQ")
_MESSAGE_FIXED = 2 + 4 + 8 + 8


class _FastChunkBuilder(ChunkBuilder):
    """``mcap``'s ``ChunkBuilder`` with the Message record written in two writes (its fixed part packed at
    once) instead of ``Message.write``'s seven writes and two seeks, and (:meth:`McapLog.write_bytes`)
    without the ``Message`` object and ``Writer.add_message``'s calls around it: the same bytes, the same
    message index and statistics (``tests/companion/test_mcap_fast.py`` compares whole files with the
    library's own writer). Measured: ``McapLog.write_bytes`` took 21.6 us a record in the default
    in-process flight (33 648 records: the companion's log and the SITL's truth log; wrapper timing,
    process CPU)."""

    def add_message(self, message) -> None:
        self.add(message.channel_id, message.log_time, message.data, message.publish_time, message.sequence)

    def add(self, cid: int, lt: int, data: bytes, pt: int, seq: int) -> None:
        """``ChunkBuilder.add_message`` of ``Message(cid, lt, data, pt, seq)``."""
        if self.num_messages == 0:
            self.message_start_time = lt
        else:
            self.message_start_time = min(self.message_start_time, lt)
        self.message_end_time = max(self.message_end_time, lt)
        index = self.message_indices.get(cid)
        if not index:
            index = self.message_indices[cid] = MessageIndex(channel_id=cid, records=[])
        buf = self.record_writer._buffer
        index.records.append((lt, buf.tell()))
        self.num_messages += 1
        buf.write(_MESSAGE_HEAD.pack(Opcode.MESSAGE, _MESSAGE_FIXED + len(data), cid, seq, lt, pt))
        buf.write(data)


_WRITER_PARTS = (
    "_Writer__chunk_builder",
    "_Writer__statistics",
    "_Writer__chunk_size",
    "_Writer__finalize_chunk",
)


def _use_fast_chunks(writer: Writer) -> _FastChunkBuilder | None:
    """Give ``writer`` the fast chunk builder where this ``mcap`` has the writer it was written against
    (1.x: ``Writer.__chunk_builder``, a ``ChunkBuilder`` with a ``RecordBuilder`` over a ``BytesIO``, its
    statistics, chunk size and ``__finalize_chunk``); returns it, or None: the library's own stays."""
    if not all(hasattr(writer, k) for k in _WRITER_PARTS):
        return None
    cb = writer._Writer__chunk_builder
    rw = getattr(cb, "record_writer", None)
    if type(cb) is not ChunkBuilder or type(rw) is not RecordBuilder or not hasattr(rw, "_buffer"):
        return None
    fast = writer._Writer__chunk_builder = _FastChunkBuilder()
    return fast


class McapLog:
    """Write JSON messages on named topics. ``t`` is simulated/autopilot time in seconds.

    The file is a complete MCAP file after every chunk (see ``_ValidFile``): a chunk is closed when it
    reaches ``chunk_size`` bytes or spans ``chunk_s`` seconds of log time, so a killed process loses at
    most that. ``min_free_bytes``: refuse to start (``LogPathError``) on a disk with less free space.

    ``fast_chunks``: Message records written by :class:`_FastChunkBuilder` (the same bytes; False: by
    ``mcap``'s own builder, as the test that compares them writes).

    ``keep``: topics whose messages are also kept in memory, as ``kept(topic)`` returns them -- what
    ``companion.log.reader.read_json_topic`` would read back from the file, without reading it (the
    in-process flight runner's metrics).
    """

    def __init__(
        self,
        path: str | os.PathLike,
        chunk_size: int = 256 * 1024,
        keep: Iterable[str] = (),
        chunk_s: float = 1.0,
        min_free_bytes: int = 0,
        fast_chunks: bool = True,
    ):
        self.path = Path(path)
        self._fd = None
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            if min_free_bytes > 0:
                free = shutil.disk_usage(self.path.parent).free
                if free < min_free_bytes:
                    raise LogPathError(
                        f"cannot write log {self.path}: {free / 1e6:.1f} MB free on its disk, "
                        f"need at least {min_free_bytes / 1e6:.0f} MB"
                    )
            self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
            self._out = _ValidFile(self._fd)
            self._writer = Writer(self._out, chunk_size=chunk_size, compression=CompressionType.NONE)
            self._fast = _use_fast_chunks(self._writer) if fast_chunks else None
            self.fast_chunks = self._fast is not None
            self._writer.start(profile="", library="terrain-lookahead")
            self._out.commit()  # a valid empty file on disk now: a full disk shows before take-off
        except LogPathError:
            self._close_fd()
            raise
        except OSError as e:
            self._close_fd()
            raise LogPathError(f"cannot write log {self.path}: {e.strerror or e}") from e
        self._chunk_ns = int(chunk_s * 1e9)
        self._chunk_t0: int | None = None  # log time of the first message of the open chunk
        self._channels: dict[str, int] = {}
        self._seq = 0
        self._kept: dict[str, list[tuple[int, bytes]]] = {topic: [] for topic in keep}
        self.closed = False

    @property
    def size_bytes(self) -> int:
        """The file's length so far: written chunks plus the open chunk's buffered bytes (rotation)."""
        return self._out.tell()

    def _close_fd(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def channel(self, topic: str, schema: dict | None = None, encoding: str = "json") -> int:
        """Register ``topic`` (idempotent). ``schema`` is a JSON schema dict."""
        if topic in self._channels:
            return self._channels[topic]
        schema = schema or {"type": "object"}
        name = schema.get("title", topic.strip("/").replace("/", "."))
        sid = self._writer.register_schema(name=name, encoding="jsonschema", data=json.dumps(schema).encode())
        cid = self._writer.register_channel(topic=topic, message_encoding=encoding, schema_id=sid)
        self._channels[topic] = cid
        return cid

    def write(self, topic: str, t: float, data: dict) -> None:
        self.write_bytes(topic, t, encode_json(data))

    def write_bytes(self, topic: str, t: float, payload: bytes) -> None:
        if self.closed:
            return
        cid = self._channels.get(topic)
        if cid is None:
            cid = self.channel(topic)
        ns = int(round(max(t, 0.0) * 1e9))
        out = self._out
        if self._chunk_t0 is not None and ns - self._chunk_t0 >= self._chunk_ns:
            self._writer.flush()  # close the chunk: at most chunk_s of log time is ever unwritten
            self._chunk_t0 = None
            if out.pending:
                out.commit()
        fast = self._fast
        if fast is not None:  # Writer.add_message, the same statistics and bytes (_FastChunkBuilder)
            w = self._writer
            st = w._Writer__statistics
            if st.message_count == 0:
                st.message_start_time = ns
            else:
                st.message_start_time = min(ns, st.message_start_time)
            st.message_end_time = max(ns, st.message_end_time)
            st.channel_message_counts[cid] += 1
            st.message_count += 1
            fast.add(cid, ns, payload, ns, self._seq)
            if fast.count > w._Writer__chunk_size:
                w._Writer__finalize_chunk()
        else:
            self._writer.add_message(
                channel_id=cid, log_time=ns, publish_time=ns, data=payload, sequence=self._seq
            )
        self._seq += 1
        if out.pending:  # the writer closed a full chunk: put it on disk, the file complete again
            out.commit()
            self._chunk_t0 = None
        elif self._chunk_t0 is None:
            self._chunk_t0 = ns
        kept = self._kept.get(topic)
        if kept is not None:
            kept.append((ns, payload))

    def kept(self, topic: str) -> list[dict]:
        """The decoded JSON messages of a ``keep`` topic so far, with ``_t`` (log time, s) as read back."""
        from companion.log.reader import json_row

        return [json_row(payload, ns / 1e9) for ns, payload in self._kept[topic]]

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        try:
            self._writer.flush()
            if self._out.pending:
                self._out.commit()  # the last chunk, complete on its own
            self._writer.finish()
            self._out.commit(final=True)  # the summary: indexed readers seek instead of scanning
        finally:
            self._close_fd()

    def __enter__(self) -> McapLog:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
