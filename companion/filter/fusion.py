"""Several rangefinders into one terrain map (``[ingest] sensors``; issue 20 part 3).

Each DISTANCE_SENSOR id is its own beam with its own :class:`~companion.filter.estimator.TerrainEstimator`:
its own rate (its health timeout counts its own readings), limits (the message's min/max), quality and
variance (the message's covariance, or its model's ``variance_m2``), and its own per-beam detectors -- glitch
filter, stuck, no-return handling (the deferred free air, the clipping at the lowest known ground), the
orientation check and the health streak. Nothing of that is shared: a down beam's readings never reach a
tilted beam's glitch neighbourhoods or its stuck window. All of them read and write ONE
:class:`~companion.terrain.map.TerrainMap` (and the 2-D map with a mission): the gate, the glitch reference
and the no-return checks of every beam see the ground every beam has seen, and each hit goes in with its own
variance (``d^2 x`` the sensor's range variance).

In use / dropped: a beam whose health is ``unhealthy`` (timed out: it stopped sending, or sends nothing
good), ``stuck`` or ``misoriented`` is *dropped*: its detectors go on judging it (it comes back in use after
``healthy_after`` good readings, or once unstuck / consistent again) but it writes nothing into the maps
while dropped. The event log says so, naming it: ``rangefinder 0 dropped (stuck: ...); in use: 1``. Its
hits written before the detector fired stay (a stuck detector needs ``stuck_s`` of frozen range to fire).

The fused health (what the safety sees): healthy while at least one beam is healthy and in use (the newest
good reading of those is its ``last_good_t``); when none is, the health of the beam heard from last (its
state and reason, named), so the mission's failsafes (sensor loss, terrain failsafe) act as with one beam.

``TerrainMap.newest`` -- what the look-ahead decision (:mod:`companion.terrain.lookahead`) and the planners
read as "where the beam lands" -- is, of the newest hits of the beams in use, the one farthest along track:
a 45 deg beam's footprint ahead, not the down beam's under the vehicle (which would read as "no look-ahead");
with the forward beam dropped, the down beam's (the look-ahead rules then follow the ground under it).
"""

from __future__ import annotations

from collections import Counter

from companion.filter.estimator import FilterConfig, TerrainEstimator
from companion.filter.health import SensorHealth
from companion.messages import Attitude, Position, RangeSample, TerrainHit
from companion.terrain.map import TerrainMap
from companion.track import TrackFrame

DROPPED_STATES = ("unhealthy", "stuck", "misoriented")  # a beam in one of these writes nothing


class _Gated:
    """A map as one beam writes it: reads are the map's; ``add_hit`` / ``add_segment`` / ``add_free`` go in
    only while ``on``; ``newest`` is this beam's newest hit written."""

    def __init__(self, target):
        self._target = target
        self.on = True
        self.newest: tuple[float, float] | None = None

    def __getattr__(self, name):
        return getattr(self._target, name)

    def add_hit(self, *args, **kw):
        if not self.on:
            return False
        m = self._target
        before = getattr(m, "hits", None)
        ok = m.add_hit(*args, **kw)
        if before is not None and m.hits != before:
            self.newest = getattr(m, "newest", None)  # the 2-D map keeps none
        return ok

    def add_segment(self, *args, **kw):
        if not self.on:
            return None
        m = self._target
        before = m.hits
        out = m.add_segment(*args, **kw)
        if m.hits != before:
            self.newest = m.newest
        return out

    def add_free(self, *args, **kw):
        return self._target.add_free(*args, **kw) if self.on else 0


class _Beam:
    """One rangefinder: its estimator over gated views of the shared maps."""

    def __init__(self, sensor_id: int, est: TerrainEstimator, gate: _Gated, field_gate: _Gated | None):
        self.id = sensor_id
        self.est = est
        self.gate = gate
        self.field_gate = field_gate
        self.in_use = True
        self.heard_t: float | None = None  # autopilot time of its newest sample

    def set_on(self, on: bool) -> None:
        self.gate.on = on
        if self.field_gate is not None:
            self.field_gate.on = on


class FusedEstimator:
    """The estimator interface of :class:`TerrainEstimator` (``on_range``, ``tick``, ``health``,
    ``pop_events``, ``new_track``, ``reset``, ``counters``) over one estimator per rangefinder (module doc).
    ``sensor_ids``: the ids configured (each judged from the start: one that never sends times out and is
    named); None (``sensors = "all"``): every id heard, from its first sample on."""

    def __init__(
        self,
        cfg: FilterConfig | None,
        terrain: TerrainMap,
        sensor_ids: tuple[int, ...] | None,
        surface: str = "ground",
        stable_floor: bool = False,
        field=None,
        track: TrackFrame | None = None,
    ):
        self.cfg = cfg or FilterConfig()
        self.terrain = terrain
        self.field = field
        self.track = track or TrackFrame()
        self._surface, self._stable_floor = surface, stable_floor
        self.listed = sensor_ids
        self.beams: dict[int, _Beam] = {}
        self.events: list[tuple[float, str]] = []
        self._health_key: tuple | None = None
        self._health: SensorHealth | None = None
        for sid in sensor_ids or ():
            self._add(sid)

    # --- public -------------------------------------------------------------------------------
    def on_range(self, sample: RangeSample, att: Attitude, pos: Position) -> TerrainHit | None:
        beam = self.beams.get(sample.sensor_id)
        if beam is None:
            if self.listed is not None:
                return None  # not configured (ingest rejects these already)
            beam = self._add(sample.sensor_id)
        beam.heard_t = sample.t
        beam.set_on(beam.in_use)
        hit = beam.est.on_range(sample, att, pos)
        self._judge(sample.t)
        self._set_newest()
        return hit

    def tick(self, t: float) -> None:
        for beam in self.beams.values():
            beam.est.tick(t)
        self._judge(t)
        self._set_newest()

    @property
    def health(self) -> SensorHealth:
        parts = tuple((b.id, b.in_use, b.est.health) for b in self.beams.values())
        if parts == self._health_key:
            return self._health
        self._health_key = parts
        ok = [(sid, h) for sid, inuse, h in parts if inuse and h.healthy]
        if ok:
            sid, rep = max(ok, key=lambda p: p[1].last_good_t or float("-inf"))
            ids = ", ".join(str(i) for i, _ in ok)
            self._health = SensorHealth(
                healthy=True,
                glitching=rep.glitching,
                last_good_t=rep.last_good_t,
                state="healthy",
                reason=f"rangefinder{'s' if len(ok) > 1 else ''} {ids} healthy, of {len(parts)}",
                orientation=rep.orientation,
            )
        elif parts:
            heard = [b for b in self.beams.values() if b.heard_t is not None]
            last = max(heard, key=lambda b: b.heard_t) if heard else next(iter(self.beams.values()))
            h = last.est.health
            self._health = SensorHealth(
                healthy=False,
                stuck=h.stuck,
                glitching=h.glitching,
                last_good_t=h.last_good_t,
                state=h.state,
                reason=f"no rangefinder in use; rangefinder {last.id}: {h.reason}",
                orientation=h.orientation,
            )
        else:
            self._health = SensorHealth(healthy=False, reason="no rangefinder heard yet")
        return self._health

    @property
    def counters(self) -> Counter:
        """Every beam's counters summed, and each beam's as ``"<id>.<counter>"``."""
        out: Counter[str] = Counter()
        for b in self.beams.values():
            out.update(b.est.counters)
            out.update({f"{b.id}.{k}": v for k, v in b.est.counters.items()})
        return out

    def pop_events(self) -> list[tuple[float, str]]:
        ev = []
        for b in self.beams.values():
            for t, text in b.est.pop_events():
                # "rangefinder healthy -> unhealthy: ..." -> "rangefinder 1 healthy -> unhealthy: ..."
                if text.startswith("rangefinder "):
                    text = f"rangefinder {b.id} " + text[len("rangefinder ") :]
                ev.append((t, text))
        ev.extend(self.events)
        self.events = []
        ev.sort(key=lambda e: e[0])
        return ev

    def new_track(self, track: TrackFrame) -> None:
        self.track = track
        for b in self.beams.values():
            b.est.new_track(track)
            b.gate.newest = None
            if b.field_gate is not None:
                b.field_gate.newest = None

    def reset(self) -> None:
        for b in self.beams.values():
            b.est.reset()
            b.in_use = True
            b.gate.newest = None
            b.heard_t = None
        self._health_key = None

    # --- internals ----------------------------------------------------------------------------
    def _add(self, sid: int) -> _Beam:
        gate = _Gated(self.terrain)
        field_gate = None if self.field is None else _Gated(self.field)
        est = TerrainEstimator(
            self.cfg, gate, self._surface, self._stable_floor, field=field_gate, track=self.track
        )
        beam = self.beams[sid] = _Beam(sid, est, gate, field_gate)
        return beam

    def _judge(self, t: float) -> None:
        """Drop a beam that went unhealthy, stuck or misoriented; take one back that is healthy again."""
        for b in self.beams.values():
            h = b.est.health
            use = h.state not in DROPPED_STATES
            if use == b.in_use:
                continue
            b.in_use = use
            b.set_on(use)
            others = [o.id for o in self.beams.values() if o.in_use and o.est.health.healthy]
            rest = f"in use: {', '.join(map(str, others))}" if others else (
                "no rangefinder in use: the mission's sensor-loss failsafes act"
            )  # fmt: skip
            if use:
                self.events.append((t, f"rangefinder {b.id} in use again ({h.state}: {h.reason}); {rest}"))
            else:
                self.events.append((t, f"rangefinder {b.id} dropped ({h.state}: {h.reason}); {rest}"))

    def _set_newest(self) -> None:
        """The map's newest hit: the farthest along track of the beams in use (module doc)."""
        best = None
        for b in self.beams.values():
            n = b.gate.newest
            if b.in_use and n is not None and (best is None or n[0] > best[0]):
                best = n
        if best is not None:
            self.terrain.newest = best
