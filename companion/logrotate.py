"""Size-based rotation of the companion's MCAP log, without a gap.

``companion run --log logs/companion.mcap`` with ``[log] rotate_mb = 64`` writes
``logs/companion-00001.mcap``, ``-00002.mcap``, ...: when a file has reached ``rotate_mb`` on disk
(MCAP writes 256 KiB chunks, so a file ends up to one chunk larger) the next record goes to a new
file, in the same thread, between two records -- nothing is lost or written twice. Every file is a
complete MCAP (schemas, channels, summary) that opens with ``/config``, so each one can be opened in
Foxglove or replayed on its own. Numbering continues from the files already in the directory, so a
restarted service never overwrites a log; ``keep_files`` (> 0) deletes the oldest files beyond that
many.
"""

from __future__ import annotations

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
        super().__init__(self._path(self.index), every_message)
        self._opened()

    def _path(self, index: int) -> Path:
        return self.base.with_name(f"{self.base.stem}-{index:05d}{self.base.suffix or '.mcap'}")

    @staticmethod
    def _index_of(p: Path) -> int:
        return int(p.stem.rsplit("-", 1)[1])

    def _opened(self) -> None:
        self.files.append(self.mcap.path)
        if self._cfg is not None:
            self.config(self._last_t, self._cfg)  # each file replays on its own
        self._prune()

    def write(self, topic: str, t: float, data: dict) -> None:
        self._last_t = t
        super().write(topic, t, data)

    def flush(self) -> None:
        super().flush()
        if not self.mcap.closed and self.mcap._fh.tell() >= self.rotate_bytes:
            self._rotate()

    def _rotate(self) -> None:
        old = self.mcap
        self.index += 1
        new = McapLog(self._path(self.index))  # LogPathError if the disk is gone: the caller's problem
        for topic, schema in SCHEMAS.items():
            new.channel(topic, schema)
        self.mcap, self.path = new, new.path
        old.close()
        log.info("log rotated: %s -> %s", old.path, new.path)
        self._opened()
        super().flush()  # the /config record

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
