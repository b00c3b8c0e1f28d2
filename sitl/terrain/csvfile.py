"""Terrain from a CSV transect: header ``distance_m,elevation_m`` (extra columns ignored), a point a line.

Hostile files get one clear ``TerrainFileError`` naming the file (and line and column where there is one):
larger than ``MAX_FILE_BYTES``, binary data or text that is not UTF-8, more than ``MAX_POINTS`` points,
wrong types, missing columns or cells, values that are not finite or beyond ``MAX_ABS_M``. The file is
read once, in full, before anything else starts, so nothing is half-built from it.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

from sitl.terrain.polyline import Terrain

COLUMNS = ("distance_m", "elevation_m")
MAX_FILE_BYTES = 64 * 1024 * 1024  # a transect of a million points at 1 m is about 20 MB of CSV
MAX_POINTS = 2_000_000
MAX_ABS_M = 1.0e7  # m: 10 000 km along track; no elevation on Earth comes near it


class TerrainFileError(ValueError):
    """A terrain file could not be read; the message names the file, the line and what is wrong."""


def load_csv(path: str | Path) -> Terrain:
    """Linear interpolation between the points; equal consecutive distances make a vertical face."""
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise TerrainFileError(
                f"{path}: terrain file is {size / 1e6:.1f} MB, larger than the {MAX_FILE_BYTES / 1e6:.0f} MB "
                "a transect may be"
            )
        raw = path.read_bytes()
    except OSError as exc:
        raise TerrainFileError(f"{path}: cannot read terrain file: {exc.strerror or exc}") from None
    nul = raw.find(b"\x00")
    if nul >= 0:
        raise TerrainFileError(f"{path}: binary data (a NUL byte at offset {nul}), not a CSV text file")
    try:
        text = raw.decode("utf-8-sig")  # a spreadsheet's byte-order mark is fine
    except UnicodeDecodeError as exc:
        raise TerrainFileError(
            f"{path}: not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset {exc.start}), not a CSV text file"
        ) from None
    rows = [
        (n, line)
        for n, line in enumerate(text.splitlines(), start=1)
        if line.strip() and not line.lstrip().startswith("#")
    ]
    if not rows:
        raise TerrainFileError(f"{path}: empty file, expected a header 'distance_m,elevation_m'")
    header_line, header = rows[0][0], [c.strip() for c in next(csv.reader([rows[0][1]]))]
    if len(rows) == 1 and not any(col in header for col in COLUMNS):
        raise TerrainFileError(f"{path}: no header 'distance_m,elevation_m' and no points")
    for col in COLUMNS:
        if col not in header:
            raise TerrainFileError(f"{path}, line {header_line}: missing column {col!r} in header {header}")
    ix, ih = header.index(COLUMNS[0]), header.index(COLUMNS[1])
    xs: list[float] = []
    hs: list[float] = []
    if len(rows) - 1 > MAX_POINTS:
        raise TerrainFileError(f"{path}: {len(rows) - 1} points, more than the {MAX_POINTS} allowed")
    for n, line in rows[1:]:
        cells = [c.strip() for c in next(csv.reader([line]))]
        if len(cells) <= max(ix, ih):
            raise TerrainFileError(f"{path}, line {n}: expected {len(header)} columns, got {len(cells)}")
        vals = []
        for col, i in zip(COLUMNS, (ix, ih), strict=True):
            try:
                v = float(cells[i])
            except ValueError:
                raise TerrainFileError(f"{path}, line {n}: {col} {cells[i]!r} is not a number") from None
            if not math.isfinite(v):
                raise TerrainFileError(f"{path}, line {n}: {col} is {cells[i]!r}, must be finite")
            if abs(v) > MAX_ABS_M:
                raise TerrainFileError(f"{path}, line {n}: {col} {cells[i]!r} is beyond +-{MAX_ABS_M:g} m")
            vals.append(v)
        if xs and vals[0] < xs[-1]:
            raise TerrainFileError(
                f"{path}, line {n}: distance_m decreases ({xs[-1]} -> {vals[0]}); "
                "distances must be non-decreasing"
            )
        xs.append(vals[0])
        hs.append(vals[1])
    if len(xs) < 2:
        raise TerrainFileError(f"{path}: needs at least 2 points, got {len(xs)}")
    return Terrain(xs, hs, name=f"file:{path}", params={"path": str(path), "points": len(xs)})
