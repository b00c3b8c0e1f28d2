"""Size-based rotation of the companion's MCAP log, without a gap.

``companion run --log logs/companion.mcap`` with ``[log] rotate_mb = 64`` writes
``logs/companion-00001.mcap``, ``-00002.mcap``, ...: when a file has reached ``rotate_mb`` on disk
(MCAP writes 256 KiB chunks, so a file ends up to one chunk larger) the next record goes to a new
file, between two records (the log's writer thread switches files where the control loop queued the
switch) -- nothing is lost or written twice. Every file is a
complete MCAP (schemas, channels, summary) that opens with ``/config`` and the companion's current
``/state``, with its ``n_in`` indices counted from the file's own first inbound message, so each one
opens in Foxglove and replays on its own. Numbering continues from the files already in the
directory, so a restarted service never overwrites a log; ``keep_files`` (> 0) deletes the oldest
files beyond that many.
"""

from __future__ import annotations

import base64
import logging
import re
from pathlib import Path

from companion.log.mcap_log import McapLog
from companion.log.topics import SCHEMAS, CompanionLog

log = logging.getLogger(__name__)


def rotated_paths(base) -> list[Path]:
    """The existing rotated files of ``base`` (``DIR/STEM.mcap``), oldest first."""
    base = Path(base)
    pat = re.compile(rf"^{re.escape(base.stem)}-(\d{{5,}}){re.escape(base.suffix)}$")
    found = []
    if base.parent.is_dir():
        for p in base.parent.iterdir():
            m = pat.match(p.name)
            if m:
                found.append((int(m.group(1)), p))
    return [p for _, p in sorted(found)]


class RotatingCompanionLog(CompanionLog):
    """A :class:`~companion.log.topics.CompanionLog` that moves to a new file every ``rotate_bytes``."""

    def __init__(self, base, every_message: bool, rotate_bytes: int, keep_files: int = 0, config=None):
        if rotate_bytes <= 0:
            raise ValueError("rotate_bytes must be > 0")
        self.base = Path(base)
        self.rotate_bytes = int(rotate_bytes)
        self.keep_files = int(keep_files)
        self._cfg = config
        existing = rotated_paths(self.base)
        self.index = self._index_of(existing[-1]) + 1 if existing else 1
        self.files: list[Path] = []
        self._last_t = 0.0
        self._n_in = 0  # the newest inbound-message index written (counted from the process start)
        self._n_base = 0  # the current file's n_in are counted from here
        self._state: dict | None = None  # the newest /state record: restated at the top of each file
        self._heartbeat = None  # the newest autopilot HEARTBEAT received: restated too (mode, armed)
        self._rotating = False  # a switch to the next file is queued and not yet done
        super().__init__(self._path(self.index), every_message)
        self.files.append(self.mcap.path)
        if self._cfg is not None:
            self.config(self._last_t, self._cfg)
        self._prune()

    def _path(self, index: int) -> Path:
        return self.base.with_name(f"{self.base.stem}-{index:05d}{self.base.suffix or '.mcap'}")

    @staticmethod
    def _index_of(p: Path) -> int:
        return int(p.stem.rsplit("-", 1)[1])

    def write(self, topic: str, t: float, data: dict) -> None:
        self._last_t = t
        if topic == "/state":
            self._state = dict(data)
            if data.get("n_in") is not None:
                self._n_in = max(self._n_in, data["n_in"])
                data = {**data, "n_in": max(0, data["n_in"] - self._n_base)}
        super().write(topic, t, data)

    def mavlink(self, direction: str, t: float, msg, n_in: int | None = None) -> None:
        if direction == "in" and msg.get_type() == "HEARTBEAT" and getattr(msg, "autopilot", 8) != 8:
            self._heartbeat = (t, msg)  # autopilot 8 = MAV_AUTOPILOT_INVALID: not the vehicle
        if n_in is not None:
            self._n_in = max(self._n_in, n_in)
            n_in = max(0, n_in - self._n_base)
        super().mavlink(direction, t, msg, n_in)

    def flush(self) -> None:
        if not self._rotating and not self.mcap.closed and self.mcap.size_bytes >= self.rotate_bytes:
            self._rotate()
        super().flush()

    def _rotate(self) -> None:
        """Queue the switch to the next file between two records, then what opens it. The writer thread
        swaps the files when it reaches the switch (``_next_file``), so the control loop never waits;
        records queued from here on count their ``n_in`` from this file's start."""
        self._rotating = True
        self._n_base = self._n_in
        self._pending.append((self._next_file,))
        if self._cfg is not None:
            self.config(self._last_t, self._cfg)  # /config first: each file replays on its own
        if self._heartbeat is not None:  # the vehicle's mode and armed state, marked "restated"
            _t, msg = self._heartbeat
            CompanionLog.write(
                self,
                "/mavlink/in",
                self._last_t,
                {"msgid": msg.get_msgId(), "type": msg.get_type(), "sysid": msg.get_srcSystem(),
                 "compid": msg.get_srcComponent(),
                 "raw": base64.b64encode(bytes(msg.get_msgbuf())).decode("ascii"), "fields": msg.to_dict(),
                 "n_in": None, "restated": True},
            )  # fmt: skip
        if self._state is not None:  # where the companion is now: replay engages from the file's start
            CompanionLog.write(self, "/state", self._last_t, {**self._state, "n_in": 0})

    def _next_file(self) -> None:
        """In the writer thread: close this file (complete, with its summary) and open the next."""
        old = self.mcap
        self.index += 1
        new = McapLog(self._path(self.index))  # LogPathError (an OSError): the writer counts and stops
        for topic, schema in SCHEMAS.items():
            new.channel(topic, schema)
        self.mcap, self.path = new, new.path
        old.close()
        log.info("log rotated: %s -> %s", old.path, new.path)
        self.files.append(new.path)
        self._prune()
        self._rotating = False

    def _prune(self) -> None:
        if self.keep_files <= 0:
            return
        for p in rotated_paths(self.base)[: -self.keep_files]:
            try:
                p.unlink()
                log.info("log rotation: removed %s", p)
            except OSError as e:
                log.warning("log rotation: cannot remove %s: %s", p, e)


__all__ = ["RotatingCompanionLog", "rotated_paths"]
