"""Terrain from a CSV transect: header ``distance_m,elevation_m`` (extra columns ignored), a point a line."""

from __future__ import annotations

import csv
import math
from pathlib import Path

from sitl.terrain.polyline import Terrain

COLUMNS = ("distance_m", "elevation_m")


class TerrainFileError(ValueError):
    """A terrain file could not be read; the message names the file, the line and what is wrong."""


def load_csv(path: str | Path) -> Terrain:
    """Linear interpolation between the points; equal consecutive distances make a vertical face."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise TerrainFileError(f"{path}: cannot read terrain file: {exc.strerror or exc}") from None
    rows = [
        (n, line)
        for n, line in enumerate(text.splitlines(), start=1)
        if line.strip() and not line.lstrip().startswith("#")
    ]
    if not rows:
        raise TerrainFileError(f"{path}: empty file, expected a header 'distance_m,elevation_m'")
    header_line, header = rows[0][0], [c.strip() for c in next(csv.reader([rows[0][1]]))]
    for col in COLUMNS:
        if col not in header:
            raise TerrainFileError(f"{path}, line {header_line}: missing column {col!r} in header {header}")
    ix, ih = header.index(COLUMNS[0]), header.index(COLUMNS[1])
    xs: list[float] = []
    hs: list[float] = []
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
