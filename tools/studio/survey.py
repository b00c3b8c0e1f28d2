"""The studio's field: a lawnmower pattern over one of the SITL's 2-D field families, flown in process by the
companion or by the autopilot's own AUTO exactly as ``tools.survey_flight`` flies it, and what the page
draws of it -- a top-down height map of the field with the pattern, the flown path and the beam's
footprints, beside the profile along the current leg.

* ``SurveyScenario`` / ``survey_from(req)``: the page's choices, validated (one line naming what was wrong).
* ``height_map(field, pattern)``: the field's heights on a regular grid over the pattern and home.
* ``leg_profiles(field, pattern)``: the ground along every line of the pattern (s from the line's start).
* ``leg_of(pattern, x, y)``: which line the vehicle is on (the nearest within half a spacing).
* ``LiveSurvey``: one flight, stepped period by period (``tools.survey_flight``'s builders and loop
  conditions, so its numbers are ``fly_companion`` / ``fly_auto``'s), feeding a ``FieldTrack``.
* ``FieldTrack``: the flown path (x, y, alt), the footprints (x, y, z), the beam and the vehicle now, sent to
  the page as deltas like ``tools.studio.track.Track``'s.

A footprint is where the beam leaves the vehicle's pose at the end of a control period that brought a new
rangefinder sample and meets the ground: the SITL's own exact cast (``Field.cast``) along the SITL's own
beam direction (``sitl.rangefinder.beam_direction_world``), so it lies on the field at the beam's range.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass

from tools.mission import Pattern, lawnmower_pattern
from tools.studio.options import RequestError
from tools.survey_flight import (
    auto_result,
    auto_running,
    auto_setup,
    companion_result,
    companion_running,
    companion_setup,
    mission_metrics,
)

PATH_DT_S = 0.05  # s of flight between path points sent to the page
FOOT_DT_S = 0.1  # s of flight between footprints sent to the page
MAP_CELLS = 160  # at most this many cells along the height map's longer side
MAP_MARGIN_M = 20.0  # m of field shown around the pattern and home
PROFILE_MARGIN_M = 15.0  # m of ground before a line's start and after its end in its profile
MAX_S = 400.0  # s of simulated time a survey may take at least (tools.survey_flight's default) ...
MAX_S_PER_S = 3.0  # ... or this many times the pattern's length over its speed, plus MAX_S_PLUS_S
MAX_S_PLUS_S = 120.0
START = (10.0, 0.0)  # m north, east of home: the first line's start (tools.survey_flight.pattern_for's)

# numeric controls: (min, max, step, unit, label)
SURVEY_NUMBERS = {
    "lines": (1, 12, 1, "", "Lines"),
    "spacing_m": (2.0, 50.0, 1.0, "m", "Line spacing"),
    "length_m": (10.0, 400.0, 5.0, "m", "Line length"),
    "heading_deg": (0.0, 359.0, 1.0, "deg", "Heading of the lines (from north)"),
    "height_m": (2.0, 30.0, 0.5, "m", "Height above the ground"),
    "speed_mps": (1.0, 15.0, 0.5, "m/s", "Speed"),
    "wind_mps": (0.0, 15.0, 0.5, "m/s", "Wind"),
    "wind_from_deg": (0.0, 359.0, 1.0, "deg", "Wind from (deg from north)"),
    "tilt_deg": (0.0, 60.0, 1.0, "deg", "Beam angle (the companion's)"),
    "seed": (0, 2**31 - 1, 1, "", "Field seed"),
}
WHO = {
    "companion": "the companion flies the pattern (look-ahead terrain following)",
    "auto": "the autopilot's own AUTO flies it (terrain-frame waypoints, downward rangefinder)",
}
FLAVORS = ("ardupilot", "px4")
MODES = ("position", "attitude")
_INTS = ("lines", "seed")


@dataclass(frozen=True)
class SurveyScenario:
    """One survey in the studio; the defaults are ``python -m tools.survey_flight``'s."""

    field: str = "hillside"
    who: str = "companion"
    flavor: str = "ardupilot"
    mode: str = "position"
    lines: int = 6
    spacing_m: float = 10.0
    length_m: float = 40.0
    heading_deg: float = 0.0
    height_m: float = 10.0
    speed_mps: float = 7.0
    wind_mps: float = 7.0
    wind_from_deg: float = 270.0
    turbulence: bool = False
    tilt_deg: float = 45.0
    seed: int = 1

    def label(self) -> str:
        if self.who == "auto":
            return f"AUTO ({self.flavor})"
        return f"companion ({self.mode}, {self.flavor})"

    def pattern(self) -> Pattern:
        return lawnmower_pattern(self.lines, self.heading_deg, self.spacing_m, self.length_m, self.height_m,
                                 self.speed_mps, terrain=True, start=START)  # fmt: skip

    def max_s(self) -> float:
        """The simulated time the survey may take: survey_flight's 400 s, more for a long slow pattern."""
        p = self.pattern()
        pts = [(0.0, 0.0)] + [q for ln in p.lines for q in ln] + [(0.0, 0.0)]
        length = sum(math.dist(a, b) for a, b in zip(pts[:-1], pts[1:], strict=True))
        return max(MAX_S, MAX_S_PER_S * length / self.speed_mps + MAX_S_PLUS_S)

    def wind_spec(self) -> str:
        if self.wind_mps == 0.0:
            return ""
        return f"{self.wind_mps:g}@{self.wind_from_deg:g}" + (",dryden" if self.turbulence else "")


def families() -> list[dict]:
    """The SITL's 2-D field families (``sitl --list-fields``), with their descriptions."""
    from sitl.terrain.surfaces import SURFACES

    return [{"name": s.name, "doc": s.description} for s in SURFACES.values()]


def survey_options() -> dict:
    d = SurveyScenario()
    return {
        "field": families(),
        "who": [{"name": k, "doc": v} for k, v in WHO.items()],
        "flavor": [{"name": f, "doc": ""} for f in FLAVORS],
        "mode": [{"name": m, "doc": ""} for m in MODES],
        "numbers": {
            k: {"min": lo, "max": hi, "step": st, "unit": u, "label": lab}
            for k, (lo, hi, st, u, lab) in SURVEY_NUMBERS.items()
        },  # fmt: skip
        "defaults": dataclasses.asdict(d),
    }


def survey_from(req) -> SurveyScenario:
    """A validated SurveyScenario from the page's JSON (unknown keys, names, out-of-range numbers refused)."""
    if not isinstance(req, dict):
        raise RequestError("the survey must be a JSON object")
    fields = {f.name for f in dataclasses.fields(SurveyScenario)}
    unknown = sorted(set(req) - fields)
    if unknown:
        raise RequestError(
            f"unknown survey setting(s) {', '.join(unknown)}; known: {', '.join(sorted(fields))}"
        )
    kw: dict = {}
    for key, names in (("field", [f["name"] for f in families()]), ("who", list(WHO)),
                       ("flavor", list(FLAVORS)), ("mode", list(MODES))):  # fmt: skip
        if key in req:
            if not isinstance(req[key], str) or req[key] not in names:
                raise RequestError(f"unknown {key} {req[key]!r}; choose one of: {', '.join(names)}")
            kw[key] = req[key]
    for key, (lo, hi, _st, unit, label) in SURVEY_NUMBERS.items():
        if key not in req:
            continue
        v = req[key]
        is_int = key in _INTS
        ok = isinstance(v, int) if is_int else isinstance(v, (int, float))
        if isinstance(v, bool) or not ok or not math.isfinite(v):
            raise RequestError(f"{label} ({key}) must be a{'n integer' if is_int else ' number'}, got {v!r}")
        if not lo <= v <= hi:
            unit = f" {unit}" if unit else ""
            raise RequestError(f"{label} ({key}) must be in [{lo:g}, {hi:g}]{unit}, got {v:g}")
        kw[key] = int(v) if is_int else float(v)
    if "turbulence" in req:
        if not isinstance(req["turbulence"], bool):
            raise RequestError(f"turbulence must be true or false, got {req['turbulence']!r}")
        kw["turbulence"] = req["turbulence"]
    return dataclasses.replace(SurveyScenario(), **kw)


# ---------------------------------------------------------------- geometry for the page
def _box(pattern: Pattern, margin: float) -> tuple[float, float, float, float]:
    pts = [(0.0, 0.0)] + [p for ln in pattern.lines for p in ln]
    xs, ys = [p[0] for p in pts], [p[1] for p in pts]
    return min(xs) - margin, max(xs) + margin, min(ys) - margin, max(ys) + margin


def height_map(field, pattern: Pattern, cells: int = MAP_CELLS, margin: float = MAP_MARGIN_M) -> dict:
    """The field's height at the centres of square cells over the pattern, home and ``margin`` around them:
    ``h[i][j]`` at x (north) ``x0 + (i + 0.5) cell``, y (east) ``y0 + (j + 0.5) cell``."""
    import numpy as np

    x0, x1, y0, y1 = _box(pattern, margin)
    cell = max(0.5, max(x1 - x0, y1 - y0) / cells)
    nx, ny = max(1, math.ceil((x1 - x0) / cell)), max(1, math.ceil((y1 - y0) / cell))
    xs = x0 + (np.arange(nx) + 0.5) * cell
    ys = y0 + (np.arange(ny) + 0.5) * cell
    h = np.asarray(field.heights(xs[:, None], ys[None, :]), dtype=float).reshape(nx, ny)
    return {"x0": x0, "y0": y0, "cell": cell, "nx": nx, "ny": ny, "lo": float(h.min()), "hi": float(h.max()),
            "h": np.round(h, 3).tolist()}  # fmt: skip


def leg_profiles(field, pattern: Pattern, margin: float = PROFILE_MARGIN_M) -> list[dict]:
    """Per line: its ends ``a``, ``b`` and the ground along it, ``s`` from ``a`` (``-margin`` to its length
    + ``margin``), ``h`` the field's height there."""
    import numpy as np

    out = []
    for a, b in pattern.lines:
        length = math.hypot(b[0] - a[0], b[1] - a[1])
        ux, uy = (b[0] - a[0]) / length, (b[1] - a[1]) / length
        ds = max(0.25, (length + 2 * margin) / 400)
        s = np.arange(-margin, length + margin + 0.5 * ds, ds)
        h = np.asarray(field.heights(a[0] + s * ux, a[1] + s * uy), dtype=float)
        out.append({"a": list(a), "b": list(b), "s": np.round(s, 3).tolist(), "h": np.round(h, 3).tolist()})
    return out


def leg_of(pattern: Pattern, x: float, y: float, last: int = 0) -> tuple[int, float, float]:
    """``(line index, s along it from its start, e to its right)`` for the point (x, y): the line it is beside
    (s within the line, |e| under half a spacing; of several, the nearest across); beside none: ``last``."""
    best, k_best = math.inf, None
    frames = []
    for k, (a, b) in enumerate(pattern.lines):
        length = math.hypot(b[0] - a[0], b[1] - a[1])
        ux, uy = (b[0] - a[0]) / length, (b[1] - a[1]) / length
        s = (x - a[0]) * ux + (y - a[1]) * uy
        e = -(x - a[0]) * uy + (y - a[1]) * ux
        frames.append((s, e))
        if 0.0 <= s <= length and abs(e) < 0.5 * pattern.spacing_m and abs(e) < best:
            best, k_best = abs(e), k
    k = last if k_best is None else k_best
    return k, frames[k][0], frames[k][1]


def summary(metrics: dict, rows: list) -> dict:
    """The survey strip's numbers from ``mission_metrics`` (the total) and the samples (distance flown)."""
    t = metrics["total"]
    dist = sum(math.hypot(b[1] - a[1], b[2] - a[2]) for a, b in zip(rows[:-1], rows[1:], strict=True))
    flown = sum(1 for ln in metrics["lines"] if ln["samples"])
    return {
        "clearance_rms_m": t["clearance_rms_m"],
        "clearance_err_min_m": t["clearance_err_min_m"],
        "clearance_err_max_m": t["clearance_err_max_m"],
        "lowest_clearance_m": t["lowest_clearance_m"],
        "ground_contact": t["ground_contact"],
        "cross_track_rms_m": t["cross_track_rms_m"],
        "cross_track_max_m": t["cross_track_max_m"],
        "within_band": t["within_band"],
        "mean_speed_mps": t["mean_speed_mps"],
        "time_s": t["time_s"],
        "distance_m": dist,
        "lines_flown": flown,
        "lines": len(metrics["lines"]),
    }


# ---------------------------------------------------------------- the flight
class FieldTrack:
    """What one survey has shown so far, and what is new since the last ``delta()``."""

    def __init__(self, label: str, pattern: Pattern):
        self.label, self.pattern = label, pattern
        self.status = ""
        self.now: dict = {}
        self.beam: list | None = None  # [x0, y0, alt0, x1, y1, z1, hit]
        self.leg = 0
        self.path: list = []  # every point sent: [t, x, y, alt]
        # every footprint sent: [t, x0, y0, alt0 (the vehicle), x, y, z, range, roll, pitch, yaw]
        self.feet: list = []
        self._path: list = []
        self._feet: list = []
        self._last_path_t = -math.inf
        self._last_foot_t = -math.inf
        self._changed = False

    def pose(self, t: float, x: float, y: float, alt: float, ground: float, yaw: float, speed: float) -> None:
        self.leg, s, e = leg_of(self.pattern, x, y, self.leg)
        self.now = {"t": t, "x": x, "y": y, "alt": alt, "terrain": ground, "clearance": alt - ground,
                    "yaw": yaw, "speed": speed, "leg": self.leg, "s": s, "e": e}  # fmt: skip
        if t - self._last_path_t >= PATH_DT_S:
            self._last_path_t = t
            p = [round(t, 3), round(x, 3), round(y, 3), round(alt, 3)]
            self.path.append(p)
            self._path.append(p[1:])
        self._changed = True

    def footprint(self, t: float, origin, direction, rng: float | None, max_range: float, att=()) -> None:
        """The beam from ``origin`` along the unit ``direction`` (north, east, up), its hit at ``rng`` (None:
        nothing within ``max_range``); ``att``: the vehicle's (roll, pitch, yaw) then, kept with it."""
        r = max_range if rng is None else rng
        end = [origin[k] + r * direction[k] for k in range(3)]
        self.beam = [round(v, 3) for v in (*origin, *end)] + [rng is not None]
        if rng is not None and t - self._last_foot_t >= FOOT_DT_S:
            self._last_foot_t = t
            self.feet.append([t, *origin, *end, rng, *att])
            self._feet.append([round(v, 3) for v in end])

    def set_status(self, text: str) -> None:
        if text != self.status:
            self.status = text
            self._changed = True

    def delta(self) -> dict | None:
        if not (self._changed or self._path or self._feet):
            return None
        out = {"label": self.label, "status": self.status, "path": self._path, "feet": self._feet,
               "beam": self.beam, "now": dict(self.now) if self.now else None}  # fmt: skip
        self._path, self._feet, self._changed = [], [], False
        return out


class LiveSurvey:
    """One survey flight in this thread: ``tools.survey_flight``'s SITL and companion (or AUTO and its GCS
    script), stepped one control period at a time as its ``fly_companion`` / ``fly_auto`` loop steps them."""

    def __init__(self, sc: SurveyScenario):
        self.sc, self.pattern, self.limit = sc, sc.pattern(), sc.max_s()
        self.rows: list = []  # (t, x, y, clearance): the samples survey_flight measures
        self.track = FieldTrack(sc.label(), self.pattern)
        self.finished, self.started = False, True
        self.comp = self.gcs = None
        self._on = [False]
        kw = {"flavor": sc.flavor, "field_spec": sc.field, "wind": sc.wind_spec(), "seed": sc.seed}
        if sc.who == "companion":
            self.sim, self.comp = companion_setup(self.pattern, mode=sc.mode, tilt_deg=sc.tilt_deg, **kw)
        else:
            self.sim = None
            self.sim, self.gcs, self.started = auto_setup(self.pattern, on_period=self._record, **kw)
            self._on[0] = self.started
        rf = self.sim.rangefinder.config
        self.tilt, self.max_range = rf.tilt_rad, rf.max_m
        self._reading_t = None
        self._observe()

    @property
    def t(self) -> float:
        return self.sim.t

    def _record(self) -> None:  # fly_auto's recorder: every period once AUTO has started
        if self._on[0]:
            sim = self.sim
            tr = sim.truth
            self.rows.append((sim.t, tr.x, tr.y, tr.alt - sim.terrain_h))

    def step(self) -> bool:
        """One control period; False once the flight is over (fly_companion's / fly_auto's end)."""
        sim = self.sim
        if self.comp is not None:
            if not companion_running(sim, self.comp, self.limit) or sim.crashed:
                return False
            sim.step_period()
            self.comp.spin_once()
            if self.comp.state == "engaged":
                tr = sim.truth
                self.rows.append((sim.t, tr.x, tr.y, tr.alt - sim.terrain_h))
        else:
            if not (self.started and auto_running(sim, self.gcs, self.limit)):
                return False
            self.gcs.wait(("NONE",), 0.5 * sim.period_dt)  # one period: the messages read, the sim pumped
        self._observe()
        return True

    def _observe(self) -> None:
        from sitl.rangefinder import beam_direction_world

        sim, tr = self.sim, self.track
        truth = sim.truth
        speed = math.hypot(truth.vx, getattr(truth, "vy", 0.0))
        tr.pose(sim.t, truth.x, truth.y, truth.alt, sim.terrain_h, truth.yaw, speed)
        r = sim.reading
        if r is not None and r.t != self._reading_t:
            self._reading_t = r.t
            origin = (truth.x, truth.y, truth.alt)
            d = beam_direction_world(truth, self.tilt)
            rng = sim.terrain.cast(origin, d, self.max_range)
            tr.footprint(sim.t, origin, d, rng, self.max_range, (truth.roll, truth.pitch, truth.yaw))
        if self.comp is not None:
            tr.set_status(self.comp.status)
        else:
            tr.set_status(f"{sim.mode_name}{'' if sim.armed else ' (disarmed)'}")

    def live(self) -> dict | None:
        if len(self.rows) < 2:
            return None
        return summary(mission_metrics(self.rows, self.pattern, self.pattern.alt_m), self.rows)

    def finish(self, stopped: str | None) -> dict:
        """Close the flight and judge it as ``tools.survey_flight`` does (a stopped one is failed)."""
        if not self.finished:
            self.finished = True
            try:
                if self.comp is not None:
                    self.comp.close()
            finally:
                self.sim.close()
        if self.comp is not None:
            f = companion_result(self.sim, self.comp, self.rows, self.pattern)
        else:
            f = auto_result(self.sim, self.started, self.rows, self.pattern)
        problems = ([stopped] if stopped else []) + list(f.metrics["failed"])
        if f.crashed or f.metrics["total"]["ground_contact"]:
            problems.append("ground contact")
        out = {"label": self.sc.label(), "status": f.status, "complete": f.complete, "sim_s": self.sim.t,
               "metrics": f.metrics, "summary": summary(f.metrics, f.samples) if f.samples else None,
               "problems": problems, "ok": not problems}  # fmt: skip
        return out


def surface_of(field, x: float, y: float, z: float, tol: float = 1e-6) -> str | None:
    """Where the point (x, y, z) is on the ground: "top" (at h(x, y)), "face" (on a vertical face: between
    the heights just either side of it, e.g. a building's wall or the field's edge), None: neither."""
    if abs(z - field.height(x, y)) <= tol:
        return "top"
    near = [field.height(x + dx, y + dy) for dx, dy in ((tol, 0), (-tol, 0), (0, tol), (0, -tol))]
    return "face" if min(near) - tol <= z <= max(near) + tol else None


def fly(sc: SurveyScenario) -> tuple[LiveSurvey, dict]:
    """Fly ``sc`` as the studio does (every period stepped, the track fed), at full speed: the flight and
    its end result."""
    flight = LiveSurvey(sc)
    stopped = None
    try:
        while flight.step():
            pass
    except BaseException:
        stopped = "interrupted"
        raise
    finally:
        result = flight.finish(stopped)
    return flight, result


def main(argv=None) -> int:
    """``python -m tools.studio.survey [--field F] [--who W] [--lines N] ...``: fly one survey as the studio's
    field view flies it and print what the page shows (its table's numbers, the map, the footprints)."""
    import argparse
    import sys

    ap = argparse.ArgumentParser(
        prog="python -m tools.studio.survey", description=main.__doc__.split("\n")[0]
    )
    for f in dataclasses.fields(SurveyScenario):
        flag = "--" + f.name.replace("_", "-")
        if isinstance(f.default, bool):
            ap.add_argument(flag, action="store_true", help=f"(default {f.default})")
        else:
            ap.add_argument(flag, type=type(f.default), default=f.default, help=f"(default {f.default})")
    ap.add_argument("--json", action="store_true", help="print the result as JSON")
    a = ap.parse_args(argv)
    req = {f.name: getattr(a, f.name) for f in dataclasses.fields(SurveyScenario)}
    try:
        sc = survey_from(req)
    except RequestError as e:
        print(f"studio survey: {e}", file=sys.stderr)
        return 2
    flight, res = fly(sc)
    field = flight.sim.terrain
    m = height_map(field, flight.pattern)
    feet = flight.track.feet
    where = [surface_of(field, f[4], f[5], f[6]) for f in feet]
    out = {"label": res["label"], "status": res["status"], "ok": res["ok"], "problems": res["problems"],
           "summary": res["summary"], "map": {k: m[k] for k in ("nx", "ny", "cell", "lo", "hi")},
           "path_points": len(flight.track.path), "footprints": len(feet),
           "footprints_on_top": where.count("top"), "footprints_on_faces": where.count("face"),
           "footprints_off_the_ground": where.count(None)}  # fmt: skip
    if a.json:
        print(json.dumps(out, indent=2))
    else:
        s = res["summary"] or {}
        wind = sc.wind_spec() or "none"
        verdict = "completed" if res["ok"] else "FAILED: " + "; ".join(res["problems"])
        print(f"{out['label']} over {sc.field} (seed {sc.seed}), {sc.lines} lines x {sc.length_m:g} m "
              f"at {sc.heading_deg:g} deg, {sc.height_m:g} m, {sc.speed_mps:g} m/s, wind {wind}: "
              f"{verdict}")  # fmt: skip
        if s:
            print(f"  clearance rms {s['clearance_rms_m']:.3f} m (err {s['clearance_err_min_m']:+.2f}.."
                  f"{s['clearance_err_max_m']:+.2f} m, lowest {s['lowest_clearance_m']:.2f} m), "
                  f"cross-track rms {s['cross_track_rms_m']:.3f} m max {s['cross_track_max_m']:.3f} m, "
                  f"within +-0.5 m {100 * s['within_band']:.1f} %, {s['mean_speed_mps']:.2f} m/s on the "
                  f"lines, {s['time_s']:.1f} s, lines {s['lines_flown']} of {s['lines']}")  # fmt: skip
        print(f"  height map {m['nx']} x {m['ny']} cells of {m['cell']:g} m, ground {m['lo']:.2f}.."
              f"{m['hi']:.2f} m; {len(flight.track.path)} path points, {len(feet)} footprints: "
              f"{where.count('top')} on the ground's top, {where.count('face')} on vertical faces, "
              f"{where.count(None)} off the ground")  # fmt: skip
    return 0 if res["ok"] and None not in where else 1


if __name__ == "__main__":
    import sys

    sys.exit(main())
