"""Range samples -> earth-frame terrain heights -> terrain map, with health, gating and glitch handling.

Per sample (:meth:`TerrainEstimator.on_range`):

1. no return -> information, not loss: the beam, out to the sensor's max range, crossed free
   air, so every cell under it gets a free-space bound (``TerrainMap.add_free``) and the reading
   counts as good for health ("no_return") -- but only as far as the beam stays above the lowest
   ground the map knows ("no_return_clipped" past it): a lost sample reads as no return as well, and
   beyond that point the beam would have hit ground like the ground already seen. With 20 % of the
   samples lost, taking off 20 m before a 7.5 m wall at 3.5 m, the 70 m beams of the lost ones had bounded
   the ground out to 65 m ahead at up to 45 m under it: the ``envelope`` planner saw no wall, flew 9 m/s
   into it. Nor is a no-return amid returns: its free air waits until no-returns have lasted
   ``no_return_confirm_s`` (``_confirmed_free``): the lowest known ground is the floor of a hollow or the foot
   of a face, and lost samples still bounded the rising ground under them up to 19.6 m below the truth
   (docs/lost-samples.md). Unless the beam would have passed through ground the map
   already knows (more than ``NO_RETURN_TOL_M`` below a known cell): that is invalid data
   ("no_return_through_ground"), it breaks the health streak and writes nothing. Nor when the surface
   may be closer than the sensor's minimum range, which most rangefinders (and the SITL's) report as no
   return as well: right after a reading within ``NEAR_M`` of the minimum range (the newest one, or the
   newest the glitch filter let through: after a long spike it is the ground's range that tells), or
   before any such reading while the vehicle is within ``NEAR_M`` + the minimum range of the take-off
   height (standing on the ground) -- the beam is blocked, it proves no free air ("no_return_near": good
   for health, nothing written). Taking off in front of a face, the landed beam's no-returns had bounded
   the ground 30 m ahead 30 m below the pad: the ``envelope`` planner saw no wall there and flew into it;
   taking off under a crest, a no-return right after an 18.5 m spike bounded the ground out to 49 m;
2. geometry: attitude-compensated hit ``(s, h)`` (:func:`companion.terrain.geometry.beam_hit`),
   the vehicle position first moved to the sample's time with its velocity (<= ``max_extrapolate_s``);
3. gate: a hit more than ``gate_m`` below the mean of a *confident* map cell (>= ``gate_min_count``
   samples) at the same ``s``, or more than ``gate_m`` above the highest sample it holds, is rejected
   ("gated") -- a single-sample cell is never trusted to veto. The highest, not the mean, above: a vertical
   face puts every height from its foot to its top in one cell, and a vehicle stopped in front of it
   climbing slides the beam up the face -- over a 17 m face the cell's mean lagged the new hits by more
   than 8 m and the gate rejected the face for 1 s: "unhealthy", sensor loss;
4. health: a good reading; the stuck detector sees the raw range and the ground height it implies; the
   orientation detector (before the gate: it needs no map) the beam's vertical component against the
   altitude, judged only where the rays hit the same ground (a beam near straight down climbing or
   descending in place; see :class:`~companion.filter.health.OrientationDetector`), "unknown" elsewhere --
   a misoriented sensor's heights are all wrong, none is written; an unknown verdict changes nothing;
5. glitch hold / re-base per along-track neighbourhood (:class:`~companion.filter.glitch.GlitchFilter`);
6. smoothing (none / lowpass / median) of the terrain HEIGHT in the earth frame, not the raw
   range. The smoother runs along one continuous stretch of terrain: it is reset on every
   re-base (the first hits, the ground seen past a crest, a new roof), so heights of two different
   surfaces are not averaged; a jump within the glitch neighbourhood (a small spike, noise moving
   the hit back and forth along the beam) is smoothed, not passed raw. (The thesis B.1 low pass,
   ``filter([1 0.88],1,r)`` on a single sample, returns ``r``: it does nothing. Ours is a real
   one; see ``smoothing``.)
7. map write: a hit within ``fill_gap_m`` along track of the previous written one is joined to
   it with ``add_segment``; farther apart (occlusion) the gap is left unknown -- but bounded: the
   beam of every accepted hit crossed free air up to ``FREE_MARGIN_M`` short of its end, and the
   beams that see the ground beyond a crest pass over the occluded cells. The free air is written
   with the hit: a held hit's when it is released, a dropped one's never (a long spike's beam "crossed"
   ground that is there).

The 2-D map (:class:`~companion.terrain.field.FieldMap`, when given): every hit written and every free-space
beam also goes in at its ground position (LOCAL_NED, from the hit's along- and cross-track position in
``track``), so a mission's next leg starts with the ground seen so far. It is only written here; nothing
of this estimator reads it. With it, the along-track map is the profile of the line ``e = 0`` (a leg): a hit
more than ``OFF_TRACK_M`` to its side (a turn's roll, a crosswind's lean) and a free-space beam ending that
far off go into the 2-D map only -- on a hillside sloping across the track, ground seen 7 m to the side in a
turn's 34 deg roll was 2.3 m below the line's (measured on the survey flight) and the vehicle followed it.

Order note: glitch classification runs on the raw height *before* smoothing so that the
smoother never mixes a spike or the ground behind a crest into the terrain it is following.
"""

from __future__ import annotations

import logging
from collections import Counter
from dataclasses import dataclass

import numpy as np

from companion.filter.glitch import GlitchFilter
from companion.filter.health import HealthMonitor, OrientationDetector, SensorHealth, StuckDetector
from companion.filter.smoothing import make_smoother
from companion.filter.surface import StableFloor
from companion.messages import Attitude, Position, RangeSample, TerrainHit
from companion.terrain.geometry import beam_world
from companion.terrain.map import TerrainMap
from companion.track import TrackFrame

log = logging.getLogger(__name__)
OFF_TRACK_M = 3.0  # m, with the 2-D map: a hit this far to the side of the leg is not the leg's profile
KINDS = ("none", "lowpass", "median")
FREE_MARGIN_M = 1.0  # m along the beam: its free space ends this short of its end (range noise)
NO_RETURN_TOL_M = 2.0  # m; a no-return whose beam passes this far below known ground is invalid
NO_RETURN_CONFIRM_N = 5  # distinct samples a streak of no-returns needs too (with no_return_confirm_s)
NEAR_M = (
    2.0  # m; a no-return this close to the minimum range (the last reading, or the pad) may be "too close"
)


@dataclass(frozen=True, slots=True)
class FilterConfig:
    kind: str = "median"  # "none" | "lowpass" | "median"
    cutoff_hz: float = 5.0  # Hz, lowpass cutoff
    window: int = 5  # samples, median window
    gate_m: float = 8.0  # m; reject a height this far from a confident map cell at that s
    gate_min_count: int = 3  # samples a cell needs before it may gate
    glitch_m: float = 2.0  # m (SURFTRAK_GLDST)
    glitch_samples: int = 3  # consecutive consistent glitches to re-base (SURFTRAK_GLSAM)
    glitch_radius_m: float = 2.0  # m along track: the neighbourhood a new hit is compared with
    healthy_after: int = 3  # good readings in a row to become healthy
    timeout_s: float = 1.0  # s without a good reading -> unhealthy
    stuck_s: float = 3.0  # s; <= 0 disables the stuck detector
    stuck_tol_m: float = 0.02  # m
    stuck_motion_m: float = 1.0  # m; frozen range while the ground it implies moved this much = stuck
    orientation_window_s: float = 4.0  # s; <= 0 disables the wrong-orientation detector
    orientation_tol: float = 0.2  # |beam vertical change / altitude change - 1| beyond this = wrong
    fill_gap_m: float = 0.5  # m; consecutive hits closer than this along track are joined
    min_beam_down: float = 0.05  # beam's world down component below this cannot see terrain
    max_extrapolate_s: float = 0.2  # s; the position is moved to the range sample's time up to this
    # s; a no-return's free air is written only once no-returns have lasted this long without a return in
    # between (and over NO_RETURN_CONFIRM_N samples): a lost sample among returns proves no free air. 0: at
    # once, as before
    no_return_confirm_s: float = 0.5

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"FilterConfig.kind must be one of {KINDS}, got {self.kind!r}")
        if self.gate_m <= 0 or self.fill_gap_m < 0:
            raise ValueError("FilterConfig: gate_m must be > 0 and fill_gap_m >= 0")
        if not self.no_return_confirm_s >= 0:
            raise ValueError(
                f"FilterConfig: no_return_confirm_s must be >= 0, got {self.no_return_confirm_s}"
            )


class TerrainEstimator:
    def __init__(
        self,
        cfg: FilterConfig | None,
        terrain: TerrainMap,
        surface: str = "ground",
        stable_floor: bool = False,
        field=None,
        track: TrackFrame | None = None,
    ):
        """``surface`` (``[terrain] surface``): ``canopy`` holds the clearance above a canopy's top through
        the stable floor (:class:`~companion.filter.surface.StableFloor`); ``ground`` with ``stable_floor``
        keeps the lower level of two; ``ground`` alone (the default) writes every return, as always.
        ``field``: the 2-D map (companion.terrain.field.FieldMap) or None; ``track``: the frame of the
        positions it is given (the field's LOCAL_NED)."""
        self.cfg = cfg = cfg or FilterConfig()
        self.terrain = terrain
        use = surface == "canopy" or stable_floor
        self.floor = StableFloor(surface) if use else None  # None: today's estimator, bit for bit
        self.field = field  # the 2-D map (companion.terrain.field.FieldMap) or None
        self.track = track or TrackFrame()  # the frame of the positions it is given (the field's LOCAL_NED)
        self._y = 0.0  # m, the vehicle's cross-track position at the sample's time
        self._be = 0.0  # the beam's cross-track component
        self.smoother = make_smoother(cfg.kind, cfg.cutoff_hz, cfg.window)
        self.monitor = HealthMonitor(cfg.healthy_after, cfg.timeout_s)
        self.stuck = StuckDetector(cfg.stuck_s, cfg.stuck_tol_m, cfg.stuck_motion_m, cfg.timeout_s)
        self.orientation = OrientationDetector(cfg.orientation_window_s, tol=cfg.orientation_tol)
        self.glitch = GlitchFilter(cfg.glitch_m, cfg.glitch_samples, cfg.glitch_radius_m)
        self._beams: dict[int, tuple] = {}  # id(hit) -> (hit, its beam): free air waits for the verdict
        self.counters: Counter[str] = Counter()
        self.events: list[tuple[float, str]] = []
        self._last: TerrainHit | None = None  # last hit written to the map (smoothed)
        self._was_stuck = False
        self._stuck_t: float | None = None  # the sensor time of the last sample the stuck detector saw
        self._was_wrong = False
        self._said_unknown = False  # the "orientation unknown" event was given for this reported beam
        self._last_r: float | None = None  # m, the newest range with a return (any: gated or not)
        # m, the newest range the glitch filter let through: a no-return right after a spike (an outlier
        # far longer than the ground) is judged by the ground's range, not the spike's
        self._good_r: float | None = None
        self._health_key: tuple | None = None
        self._health: SensorHealth | None = None
        # the no-returns since the last return, their free air not yet written (``no_return_confirm_s``):
        # (sample time, the beam's _free arguments); ``_nr_t0`` the streak's first sample time (None: none)
        self._nr_pending: list[tuple[float, tuple]] = []
        self._nr_t0: float | None = None
        self._nr_n = 0  # distinct sample times in the streak
        self._nr_last_t: float | None = None

    # --- public -------------------------------------------------------------------------------
    def on_range(self, sample: RangeSample, att: Attitude, pos: Position) -> TerrainHit | None:
        t = sample.t
        self.terrain.follow(pos.x)
        n, be, d = beam_world(att, sample.beam_body)
        if self.field is not None:
            dt = t - pos.t
            self._y = pos.y + pos.vy * dt if 0.0 < abs(dt) <= self.cfg.max_extrapolate_s else pos.y
            self._be = be
        if d < self.cfg.min_beam_down:
            self.counters["beam_not_down"] += 1
            self.monitor.bad(t, "beam not pointing down")
            self._collect()
            return None
        x, z = self._propagate(pos, t)
        if sample.distance_m is None:
            self._no_return(t, sample, x, z, n, d)
            self._collect()
            return None
        r = self._last_r = sample.distance_m
        self._nr_break()
        s, h = x + r * n, -(z + r * d)
        if self._misoriented(t, x, -z, r * d, n / d, sample.beam_body):
            self.counters["misoriented"] += 1  # its heights are wrong: none goes into the map
            self.monitor.good(t)  # the stream is alive; the health says misoriented
            self._collect()
            return None
        hit = TerrainHit(t=t, s=s, h=h, variance=d * d * sample.variance)
        if self.floor is not None:
            return self._floored(hit, t, r, h, x, z, n, d)
        if self._gated(hit):
            self.counters["gated"] += 1
            self.monitor.bad(t, "gated against the map")
            self._collect()
            return None
        self.monitor.good(t)
        self._stuck(t, r, h)
        self._beams[id(hit)] = (hit, (x, z, n, d, r, self._y, self._be))
        written = self._through_glitch(hit)
        self._forget_dropped()
        self._collect()
        return written

    def _through_glitch(self, hit: TerrainHit) -> TerrainHit | None:
        """``hit`` through the glitch filter; what it lets through is written, each with its beam's free
        air. Returns the last hit written (None: none)."""
        dropped0 = self.glitch.dropped
        out, status = self.glitch.update(hit, self.terrain)
        self.counters["glitch_dropped"] += self.glitch.dropped - dropped0
        if status == "held":
            self.counters["glitch_held"] += 1
        elif status == "rebased":
            self.counters["glitch_rebased"] += 1
            self.smoother.reset()
        written = None
        for one in out:
            self._free_of(one)
            written = self._write(one)
        return written

    def _floored(self, hit: TerrainHit, t: float, r: float, h: float, x: float, z: float, n: float,
                 d: float) -> TerrainHit | None:  # fmt: skip
        """``on_range`` from step 3 on with the stable floor first: a hit of the other level ("other") or
        one held as maybe spray is a good reading that writes nothing -- no free air either (the beam
        through a gap crossed the canopy's level: the map's surface); the hits it passes go on as any."""
        floor = self.floor
        spray0 = floor.spray
        out, status = floor.update(hit)
        self.counters["floor_" + status] += 1
        self.counters["floor_spray_dropped"] += floor.spray - spray0
        if not out:
            self.monitor.good(t)
            self._stuck(t, r, h)
            self._collect()
            return None
        written = None
        for one in out:
            if self._gated(one):
                self.counters["gated"] += 1
                self.monitor.bad(one.t, "gated against the map")
                continue
            self.monitor.good(one.t)
            if one is hit:
                self._stuck(t, r, h)
                self._beams[id(one)] = (one, (x, z, n, d, r, self._y, self._be))
            written = self._through_glitch(one) or written
        self._forget_dropped()
        self._collect()
        return written

    def tick(self, t: float) -> None:
        """Advance health timeouts with autopilot time ``t`` (s)."""
        self.monitor.tick(t)
        self._collect()

    @property
    def health(self) -> SensorHealth:
        m = self.monitor
        stuck, wrong = self.stuck.stuck, self.orientation.wrong
        orientation = self.orientation.verdict
        key = (m.state, m.reason, m.last_good_t, stuck, wrong, bool(self.glitch.held), orientation)
        if key == self._health_key:  # asked every cycle, changes a few times per flight
            return self._health
        state, reason = m.state, m.reason
        if wrong and m.state == "healthy":
            state, reason = "misoriented", self._wrong_why()
        elif stuck and m.state == "healthy":
            state, reason = "stuck", "range frozen while the vehicle moved vertically or pitched"
        self._health_key = key
        self._health = SensorHealth(
            healthy=m.healthy and not stuck and not wrong,
            stuck=stuck,
            glitching=self.glitch.holding,
            last_good_t=m.last_good_t,
            state=state,
            reason=reason,
            orientation=orientation,
        )
        return self._health

    def pop_events(self) -> list[tuple[float, str]]:
        ev, self.events = self.events, []
        return ev

    def new_track(self, track: TrackFrame) -> None:
        """The positions come in a new track frame (a mission's next leg): what is kept along the old one's
        ``s`` -- the last written hit, the smoother's stretch, the glitch neighbourhoods -- starts over; the
        health does not (the sensor is the same)."""
        self.track = track
        self.smoother.reset()
        self.glitch.reset()
        self._beams.clear()
        self._last = None
        self._nr_break()  # the streak's beams are in the old frame

    def reset(self) -> None:
        """Forget filter/health state (autopilot reboot); the map is the caller's."""
        self.smoother.reset()
        self.monitor.reset()
        self.stuck.reset()
        self.orientation.reset()
        self.glitch.reset()
        self._beams.clear()
        if self.floor is not None:
            self.floor.reset()
        self._last = None
        self._was_stuck = False
        self._stuck_t = None
        self._was_wrong = False
        self._said_unknown = False
        self._last_r = None
        self._good_r = None
        self._nr_break()

    # --- internals ----------------------------------------------------------------------------
    def _free_of(self, hit: TerrainHit) -> None:
        """The free air of an accepted hit's beam, written as the hit is: a hit the glitch filter holds
        writes none until it is released, and one it drops (a long spike: its beam ran through ground
        that is there) never -- on a take-off from a hollow a 20.5 m spike held and dropped had bounded
        the rising slope 10 m below the truth out to 14 m ahead, and ``envelope`` flew into it at 5 m/s."""
        entry = self._beams.pop(id(hit), None)
        if entry is not None and entry[0] is hit:
            self._good_r = entry[1][4]
            self._free(*entry[1])

    def _forget_dropped(self) -> None:
        """The beams of hits no longer held (dropped, or released and written) are forgotten."""
        if not self.glitch.held:
            self._beams.clear()

    def _free(
        self, x: float, z: float, n: float, d: float, r: float, y: float = 0.0, be: float = 0.0
    ) -> None:
        """Free air along the beam from the vehicle to ``FREE_MARGIN_M`` short of range ``r`` (``y``,
        ``be``: the vehicle's cross-track position and the beam's cross-track component then)."""
        reach = r - FREE_MARGIN_M
        if reach <= 0:
            return
        s0, z0, s1, z1 = x, -z, x + reach * n, -(z + reach * d)
        if self.field is not None:
            tr = self.track
            e1 = y + reach * be
            xa, ya = tr.point_to_ned(s0, y)
            xb, yb = tr.point_to_ned(s1, e1)
            self.field.add_free(xa, ya, z0, xb, yb, z1)
            if abs(e1) > OFF_TRACK_M or abs(y) > OFF_TRACK_M:
                self.counters["free_off_track"] += 1
                return
        if s1 < s0:
            s0, z0, s1, z1 = s1, z1, s0, z0
        self.terrain.add_free(s0, z0, s1, z1)

    def _no_return(self, t: float, sample: RangeSample, x: float, z: float, n: float, d: float) -> None:
        near = sample.min_m + NEAR_M
        raw, good = self._last_r, self._good_r
        # near: the newest range was short, or the newest the glitch filter let through (a long spike
        # held since proves nothing), or there is none yet and the vehicle is still by the ground
        if (raw is not None and raw < near) or (good < near if good is not None else -z < near):
            self.counters["no_return_near"] += 1  # maybe a surface too close to measure: no free air
            self.monitor.good(t)
            return
        reach = sample.max_m - FREE_MARGIN_M
        s1 = x + reach * n
        lo, hi = (x, s1) if s1 >= x else (s1, x)
        win = self.terrain.window(lo, hi)
        if win.known.any():
            beam = -z + (win.s[win.known] - x) * (-d / n if abs(n) > 1e-9 else 0.0)
            if np.any(beam < win.h[win.known] - NO_RETURN_TOL_M):
                self.counters["no_return_through_ground"] += 1
                self.monitor.bad(t, "no return through known ground")
                self._nr_break()
                return
        self.counters["no_return"] += 1
        self.monitor.good(t)
        r = sample.max_m
        low = self.terrain.lowest_known()
        if low is not None and d > 1e-9:
            # as far as the beam stays above the lowest ground the map knows: past it the ground it
            # should have hit was there to be hit (a lost sample reads as no return too), so no free air
            r = min(r, (-z - low) / d)
            if r < sample.max_m:
                self.counters["no_return_clipped"] += 1
        self._confirmed_free(t, (x, z, n, d, r, self._y, self._be))

    def _confirmed_free(self, t: float, beam: tuple) -> None:
        """A no-return's free air, written once the streak of no-returns it is part of has lasted
        ``no_return_confirm_s`` over ``NO_RETURN_CONFIRM_N`` samples (then all of the streak's at once, and
        each later one as it comes); a return first drops them ("no_return_unconfirmed"). A sensor that
        loses samples at random reads as no return amid its returns: taking off in a hollow with 5 % of them
        lost, three lost ones bounded the rising ground 8-12 m below the truth out to 35 m ahead and the
        ``envelope`` planner flew into it at 7 m/s; before a 19 m face with 20 % lost, the lost ones
        bounded the face's cells at 0.3 m, 19 m under its top (measured: docs/envelope.md)."""
        confirm = self.cfg.no_return_confirm_s
        if confirm <= 0:
            self._free(*beam)
            return
        if self._nr_t0 is None:
            self._nr_t0 = t
        if t != self._nr_last_t:
            self._nr_n += 1
            self._nr_last_t = t
        self._nr_pending.append((t, beam))
        if t - self._nr_t0 >= confirm and self._nr_n >= NO_RETURN_CONFIRM_N:
            for _, one in self._nr_pending:
                self._free(*one)
            self.counters["no_return_confirmed"] += len(self._nr_pending)
            self._nr_pending.clear()

    def _nr_break(self) -> None:
        """A return (or invalid data) ends the streak of no-returns: the unconfirmed ones write nothing."""
        if self._nr_pending:
            self.counters["no_return_unconfirmed"] += len(self._nr_pending)
            self._nr_pending.clear()
        self._nr_t0 = self._nr_last_t = None
        self._nr_n = 0

    def _propagate(self, pos: Position, t: float) -> tuple[float, float]:
        """Vehicle (x, z) at the range sample's time: LOCAL_POSITION_NED and DISTANCE_SENSOR are
        separate streams, and 20 ms at 10 m/s is 0.2 m (two cells) along track."""
        dt = t - pos.t
        if 0.0 < abs(dt) <= self.cfg.max_extrapolate_s:
            return pos.x + pos.vx * dt, pos.z + pos.vz * dt
        return pos.x, pos.z

    def _gated(self, hit: TerrainHit) -> bool:
        if self.terrain.count_at(hit.s) < self.cfg.gate_min_count:
            return False
        known = self.terrain.height_at(hit.s)
        if known is None:
            return False
        top = self.terrain.highest(hit.s, hit.s)
        return not known - self.cfg.gate_m <= hit.h <= max(known, top or known) + self.cfg.gate_m

    def _stuck(self, t: float, r: float, h: float) -> None:
        # a repeat of the last measurement (same sensor time: a 20 Hz LiDAR sent at the 100 Hz stream rate, as
        # ArduPilot sends its latest reading) is not a new one: judged with the attitude of 50 ms later it
        # implies ground that moved while the range did not (an SF11/C over flat ground, pitching up after 3 s
        # of a constant true range, was called stuck)
        if t == self._stuck_t:
            return
        self._stuck_t = t
        stuck = self.stuck.update(t, r, h)
        if stuck != self._was_stuck:
            what = (
                f"range within {self.cfg.stuck_tol_m} m for {self.cfg.stuck_s} s while the vehicle's "
                f"motion and attitude moved the ground it implies by more than {self.cfg.stuck_motion_m} m"
                if stuck
                else "range varies again"
            )
            self.events.append((t, f"rangefinder {'stuck' if stuck else 'unstuck'}: {what}"))
            self._was_stuck = stuck

    def _wrong_why(self) -> str:
        return (
            f"wrong orientation: the beam's vertical component changed {self.orientation.ratio:.2f} x the "
            "altitude in a climb or descent in place (1.00 for the orientation reported)"
        )

    def _misoriented(
        self, t: float, x: float, alt: float, vertical_m: float, tan_m: float, beam: tuple
    ) -> bool:
        det = self.orientation
        if beam != det._beam:
            self._said_unknown = False
        wrong = det.update(t, x, alt, vertical_m, beam, tan_m)
        if wrong != self._was_wrong:
            ratio = det.ratio
            what = (
                self._wrong_why()
                if wrong
                else "the reported orientation changed: judged again"
                if ratio is None
                else f"consistent again (ratio {ratio:.2f})"
            )
            self.events.append((t, f"rangefinder {'misoriented' if wrong else 'orientation ok'}: {what}"))
            self._was_wrong = wrong
        elif det.verdict == "unknown" and det.spread_m is not None and not self._said_unknown:
            self._said_unknown = True
            self.events.append(
                (
                    t,
                    f"rangefinder orientation unknown: the rays of a climb or descent were "
                    f"{det.spread_m:.1f} m apart along track, not on the same ground (a tilted beam cannot "
                    "tell its orientation from a slope); not judged",
                )
            )
        return wrong

    def _write(self, hit: TerrainHit) -> TerrainHit:
        if self.field is not None:
            r = self._last_r or 0.0
            e = self._y + r * self._be
            xg, yg = self.track.point_to_ned(hit.s, e)
            if abs(e) > OFF_TRACK_M:  # ground beside the leg: the 2-D map's, not the leg's profile
                self.field.add_hit(xg, yg, hit.h, hit.variance)
                self.counters["off_track"] += 1
                self.counters["accepted"] += 1
                return hit
        last = self._last
        joined = last is not None and abs(hit.s - last.s) <= self.cfg.fill_gap_m
        hf = self.smoother.update(hit.t, hit.h)
        if joined:
            self.terrain.add_segment(last.s, last.h, hit.s, hf, hit.variance, include_start=False)
        else:
            self.terrain.add_hit(hit.s, hf, hit.variance)
        self._last = TerrainHit(t=hit.t, s=hit.s, h=hf, variance=hit.variance)
        if self.field is not None:
            self.field.add_hit(xg, yg, hf, hit.variance)
        self.counters["accepted"] += 1
        return self._last

    def _collect(self) -> None:
        if self.monitor.events:
            self.events.extend(self.monitor.events)
            self.monitor.events.clear()
