"""Terrain profiles ``h(x)`` along track as polylines (vertical faces allowed) with an exact ray cast."""

from __future__ import annotations

from sitl.terrain.csvfile import TerrainFileError, load_csv
from sitl.terrain.polyline import Terrain
from sitl.terrain.profiles import PROFILES, build_profile


def make_terrain(spec: str, seed: int = 0, **overrides) -> Terrain:
    """A profile by name (``step``, ``double_step``, ...; parameters overridable) or ``file:PATH`` (CSV)."""
    if spec.startswith("file:"):
        if overrides:
            raise ValueError(f"terrain {spec!r}: a file terrain takes no parameters, got {sorted(overrides)}")
        return load_csv(spec[len("file:") :])
    return build_profile(spec, seed=seed, **overrides)


def list_terrains() -> list[tuple[str, str]]:
    """``(name, one-line description with its parameters)`` for every profile, then ``file:PATH``."""
    out = [(p.name, p.description) for p in PROFILES.values()]
    out.append(
        (
            "file:PATH",
            "CSV with header distance_m,elevation_m; linear interpolation, equal consecutive "
            "distances = vertical face, flat beyond the ends",
        )
    )
    return out


__all__ = [
    "PROFILES",
    "Terrain",
    "TerrainFileError",
    "build_profile",
    "list_terrains",
    "load_csv",
    "make_terrain",
]
