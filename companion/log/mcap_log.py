"""A small MCAP writer: JSON topics with JSON schemas (Foxglove opens them) and raw MAVLink bytes.

Chunks are small and flushed as they fill, so a killed process leaves a file
readable up to its last complete chunk.
"""

from __future__ import annotations

import dataclasses
import enum
import json
import logging
import math
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
from mcap.writer import CompressionType, Writer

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


class _WriteThrough:
    """A file the MCAP writer cannot buffer: each record reaches the OS as it is written."""

    def __init__(self, fh):
        self._fh = fh

    def write(self, data) -> int:
        view = memoryview(data)
        while view:
            view = view[self._fh.write(view) :]
        return len(data)

    def flush(self) -> None:
        pass

    def tell(self) -> int:
        return self._fh.tell()


class McapLog:
    """Write JSON messages on named topics. ``t`` is simulated/autopilot time in seconds.

    ``keep``: topics whose messages are also kept in memory, as ``kept(topic)`` returns them -- what
    ``companion.log.reader.read_json_topic`` would read back from the file, without reading it (the
    in-process flight runner's metrics).
    """

    def __init__(self, path: str | os.PathLike, chunk_size: int = 256 * 1024, keep: Iterable[str] = ()):
        self.path = Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fh = open(self.path, "wb", buffering=0)  # noqa: SIM115 - closed in close()
        except OSError as e:
            raise LogPathError(f"cannot write log {self.path}: {e.strerror or e}") from e
        self._writer = Writer(
            _WriteThrough(self._fh), chunk_size=chunk_size, compression=CompressionType.NONE
        )
        self._writer.start(profile="", library="terrain-lookahead")
        self._channels: dict[str, int] = {}
        self._seq = 0
        self._kept: dict[str, list[tuple[int, bytes]]] = {topic: [] for topic in keep}
        self.closed = False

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
        try:  # plain dicts of finite floats, ints, strings (nearly every message): the C encoder alone
            text = _ENCODER.encode(data)
        except (TypeError, ValueError):  # numpy values, dataclasses, NaN/inf: convert, then encode
            text = _ENCODER.encode(jsonable(data))
        self.write_bytes(topic, t, text.encode())

    def write_bytes(self, topic: str, t: float, payload: bytes) -> None:
        if self.closed:
            return
        cid = self._channels.get(topic)
        if cid is None:
            cid = self.channel(topic)
        ns = int(round(max(t, 0.0) * 1e9))
        self._writer.add_message(
            channel_id=cid, log_time=ns, publish_time=ns, data=payload, sequence=self._seq
        )
        self._seq += 1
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
            self._writer.finish()
        finally:
            self._fh.close()

    def __enter__(self) -> McapLog:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
