"""A mission's route as the companion flies it: mission items -> waypoints in LOCAL_NED, then legs.

``route_from_items(items, origin)`` keeps what the companion flies of a GCS's mission
(:class:`companion.missionfile.PlanItem`, from a file or downloaded from the autopilot):

* every ``NAV_WAYPOINT`` with a position, in order, turned into LOCAL_NED metres about ``origin`` (the
  lat/lon of the autopilot's LOCAL_NED origin, measured by the app from GLOBAL_POSITION_INT and
  LOCAL_POSITION_NED together) with the flat earth the SITL and the GCS script use (equirectangular about
  the origin, radius 6 378 137 m: well under a millimetre over a field);
* the height: a terrain-frame waypoint's altitude (``MAV_FRAME_GLOBAL_TERRAIN_ALT[_INT]``) is the clearance
  the mission asks for; a waypoint above home or above sea level asks for none (the companion's own
  ``[mission] clearance_m`` flies it: terrain following is what it is for);
* the speed: the first ``DO_CHANGE_SPEED`` before the first waypoint (param2, m/s, if > 0);
* what the companion does not fly as asked (:meth:`Route.not_as_asked`): terrain-frame waypoints at
  different heights (it flies one clearance) and a ``DO_CHANGE_SPEED`` between waypoints that asks another
  speed (it flies one speed) -- ``companion run`` refuses such a file unless ``--clearance`` / ``--speed``
  says what to fly, and says so of a mission downloaded from the autopilot (it flies the configured one);
* ``NAV_TAKEOFF`` is the autopilot's or the pilot's (the companion engages in the air), ``NAV_RTL`` /
  ``NAV_LAND`` end the route: the companion hands back to the autopilot's hold there, as at the end of a
  single line. Other items are not flown (counted in ``skipped``).

A :class:`Route`'s legs: from the engagement point to the first waypoint, then waypoint to waypoint;
waypoints closer than ``MIN_LEG_M`` to the one before are dropped (no direction to fly). Each leg's track
(:class:`companion.track.TrackFrame.leg`) has its origin at the leg's start, so the leg is ``e = 0`` from
``s = 0`` to ``s = length``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from companion.missionfile import (
    DO_CHANGE_SPEED,
    FRAME_GLOBAL_TERRAIN_ALT,
    FRAME_GLOBAL_TERRAIN_ALT_INT,
    NAV_LAND,
    NAV_RTL,
    NAV_TAKEOFF,
    NAV_WAYPOINT,
    PlanItem,
)
from companion.track import TrackFrame

EARTH_RADIUS_M = 6378137.0  # the WGS-84 equatorial radius, as sitl.autopilot.geo
MIN_LEG_M = 0.5  # m, a waypoint this close to the one before is no leg
TERRAIN_FRAMES = (FRAME_GLOBAL_TERRAIN_ALT, FRAME_GLOBAL_TERRAIN_ALT_INT)


class RouteError(ValueError):
    """A mission the companion cannot fly; the message is one line."""


def latlon_to_local(origin: tuple[float, float], lat: float, lon: float) -> tuple[float, float]:
    """(lat, lon) deg -> LOCAL_NED (north, east) m from ``origin`` (lat, lon deg)."""
    lat0, lon0 = origin
    return (
        math.radians(lat - lat0) * EARTH_RADIUS_M,
        math.radians(lon - lon0) * EARTH_RADIUS_M * math.cos(math.radians(lat0)),
    )


def origin_of(lat: float, lon: float, north: float, east: float) -> tuple[float, float]:
    """The lat/lon of the LOCAL_NED origin, from a point's lat/lon and its LOCAL_NED ``north``, ``east``."""
    lat0 = lat - math.degrees(north / EARTH_RADIUS_M)
    lon0 = lon - math.degrees(east / (EARTH_RADIUS_M * math.cos(math.radians(lat0))))
    return lat0, lon0


@dataclass(frozen=True)
class Route:
    points: tuple[tuple[float, float], ...]  # LOCAL_NED (north, east) of the waypoints flown, in order
    seqs: tuple[int, ...]  # each point's mission item index (MISSION_CURRENT reports it)
    clearance_m: float | None  # the terrain-frame waypoints' height (None: none asked)
    speed_mps: float | None  # the mission's speed (None: none asked)
    total: int  # items in the mission (MISSION_CURRENT's total)
    skipped: int = 0  # items not flown (not a waypoint, take-off or end)
    heights: tuple[float, ...] = ()  # the terrain-frame waypoints' heights, each once, in order
    speed_changes: tuple[tuple[int, float], ...] = ()  # (item, m/s) of each DO_CHANGE_SPEED after a waypoint

    def not_as_asked(self) -> list[tuple[str, str]]:
        """What the mission asks that the companion does not fly as asked: ``(option, one line)`` with the
        ``companion run`` option that says what to fly instead (``--clearance``, ``--speed``)."""
        out = []
        if len(self.heights) > 1:
            lo, hi = min(self.heights), max(self.heights)
            out.append(("--clearance", f"terrain-frame waypoints at different heights ({lo:g}..{hi:g} m): "
                                       "the companion flies one clearance"))  # fmt: skip
        for seq, v in self.speed_changes:
            if self.speed_mps is None or abs(v - self.speed_mps) > 1e-6:
                was = "" if self.speed_mps is None else f" (the mission's first: {self.speed_mps:g} m/s)"
                out.append(("--speed", f"item {seq} (DO_CHANGE_SPEED) asks {v:g} m/s after the first waypoint"
                                       f"{was}: the companion flies one speed"))  # fmt: skip
                break
        return out

    def legs(self, start: tuple[float, float], first: int = 0) -> list[tuple[TrackFrame, float, int]]:
        """(track, length m, index of the point it flies to) of every leg from ``start`` (LOCAL_NED) through
        the points from ``first`` on."""
        out, a = [], (float(start[0]), float(start[1]))
        for k in range(first, len(self.points)):
            p = self.points[k]
            length = math.dist(a, p)
            if length < MIN_LEG_M:
                continue
            out.append((TrackFrame.leg(a, p), length, k))
            a = p
        return out


def route_from_items(items, origin: tuple[float, float], name: str = "mission") -> Route:
    """The route of ``items`` (PlanItem, in order) about ``origin``; raises RouteError (one line)."""
    points, seqs, heights = [], [], []
    speed, changes = None, []
    skipped = 0
    for k, it in enumerate(items):
        if not isinstance(it, PlanItem):
            raise RouteError(f"{name}: item {k} is not a mission item")
        if it.command == NAV_WAYPOINT:
            if not (math.isfinite(it.lat) and math.isfinite(it.lon)) or (it.lat == 0.0 and it.lon == 0.0):
                raise RouteError(f"{name}: waypoint {k} has no position (lat {it.lat}, lon {it.lon})")
            points.append(latlon_to_local(origin, it.lat, it.lon))
            seqs.append(k)
            if it.frame in TERRAIN_FRAMES:
                heights.append(it.alt)
        elif it.command == DO_CHANGE_SPEED:
            if math.isfinite(it.param2) and it.param2 > 0:
                if points:
                    changes.append((k, float(it.param2)))
                elif speed is None:
                    speed = float(it.param2)
        elif it.command in (NAV_RTL, NAV_LAND):
            break
        elif it.command != NAV_TAKEOFF:
            skipped += 1
    if not points:
        raise RouteError(f"{name}: no waypoint to fly (NAV_WAYPOINT items with a position)")
    if heights and not all(math.isfinite(h) and h > 0 for h in heights):
        raise RouteError(f"{name}: a terrain-frame waypoint's height must be > 0, got {min(heights)}")
    distinct = []
    for h in heights:
        if all(abs(h - d) > 1e-6 for d in distinct):
            distinct.append(float(h))
    clearance = distinct[0] if len(distinct) == 1 else None
    return Route(tuple(points), tuple(seqs), clearance, speed, len(items), skipped, tuple(distinct),
                 tuple(changes))  # fmt: skip


__all__ = ["MIN_LEG_M", "Route", "RouteError", "latlon_to_local", "origin_of", "route_from_items"]
