"""Read MCAP logs written by McapLog, tolerating a truncated tail (a killed process).

A file cut mid-chunk is read up to its last complete record; the caller is
told through ``LogReadResult.truncated`` / ``error`` instead of an exception.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field

from mcap.records import Channel, Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk


class LogFormatError(ValueError):
    """The file is not an MCAP log at all."""


@dataclass
class LogReadResult:
    messages: list[tuple[str, float, bytes]] = field(default_factory=list)  # (topic, t seconds, payload)
    truncated: bool = False
    error: str | None = None


def iter_records(
    path: str | os.PathLike, topics: Iterable[str] | None = None
) -> Iterator[tuple[str, float, bytes]]:
    """Yield (topic, t_s, payload) in file order; raises on a damaged tail (see ``read_log``)."""
    wanted = set(topics) if topics is not None else None
    channels: dict[int, Channel] = {}
    with open(path, "rb") as fh:
        reader = StreamReader(fh, skip_magic=False, emit_chunks=True)
        for record in reader.records:
            batch = breakup_chunk(record, validate_crc=True) if isinstance(record, Chunk) else [record]
            for rec in batch:
                if isinstance(rec, Channel):
                    channels[rec.id] = rec
                elif isinstance(rec, Message):
                    ch = channels.get(rec.channel_id)
                    if ch is not None and (wanted is None or ch.topic in wanted):
                        yield ch.topic, rec.log_time / 1e9, rec.data


def read_log(path: str | os.PathLike, topics: Iterable[str] | None = None) -> LogReadResult:
    """Everything readable in ``path``. A truncated or corrupt tail sets ``truncated``/``error``."""
    out = LogReadResult()
    try:
        for item in iter_records(path, topics):
            out.messages.append(item)
    except FileNotFoundError:
        raise
    except Exception as e:  # the mcap reader raises several types on a damaged tail
        if not out.messages and _bad_magic(path):
            raise LogFormatError(f"{path}: not an MCAP file") from e
        out.truncated = True
        out.error = f"{path}: log damaged after {len(out.messages)} messages ({type(e).__name__}: {e})"
    return out


def json_row(payload: bytes, t: float) -> dict:
    """One JSON message as the tools read it: its fields plus ``_t`` (log time, s) unless it has one."""
    d = json.loads(payload)
    d.setdefault("_t", t)
    return d


def read_json_topic(path: str | os.PathLike, topic: str) -> list[dict]:
    """Decoded JSON payloads of one topic, with ``_t`` (log time, s) added."""
    return [json_row(data, t) for _, t, data in read_log(path, [topic]).messages]


def _bad_magic(path) -> bool:
    with open(path, "rb") as fh:
        return fh.read(8) != b"\x89MCAP0\r\n"
