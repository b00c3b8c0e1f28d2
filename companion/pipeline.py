"""The stages wired in order, without I/O: ingest -> filter/terrain -> planner -> safety -> controller.

``Pipeline.step(t, inputs) -> CycleResult`` is one control cycle on the newest vehicle state: pure
apart from the stages' own memory (no link, no log, no wall clock), so it is tested on its own and
replay runs exactly the same code.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from companion.config import AUTHORITY_MARGIN, CompanionConfig, ConfigError
from companion.control.base import VehicleParams
from companion.filter.health import SensorHealth
from companion.messages import (
    Attitude,
    Command,
    CommandMode,
    Plan,
    Position,
    RangeSample,
    TerrainHit,
    VehicleState,
)
from companion.safety import SafetyDecision, speed_to_fly
from companion.safety.authority import (
    DEFAULT_HOLD_S,
    HANDOVER_S,
    bound_thrust,
    held_band,
    level_band,
    thrust_bounds,
)
from companion.terrain.lookahead import ground_seen_ctx
from companion.track import TrackFrame

SAY_AFTER_S = 1.0  # s a look-ahead decision holds before the log says it
# a route's corners (Pipeline.set_track with a length): the speed a leg's end is reached with, m/s, and the
# fraction of the vehicle's comfort acceleration the slow-down to it plans with
CORNER_SPEED_MPS = 1.5
# m either side of a new leg's line whose ground (the 2-D map's) seeds its profile, on the high side
# (companion.terrain.field.FieldMap.band_profile)
SEED_BAND_M = 2.0
CORNER_ACCEL_FRACTION = 0.75


def corner_speed(to_go_m: float, accel_mps2: float) -> float:
    """The highest speed (m/s) from which braking at ``accel_mps2`` reaches the leg's end ``to_go_m`` ahead
    at ``CORNER_SPEED_MPS``."""
    return math.sqrt(CORNER_SPEED_MPS**2 + 2.0 * accel_mps2 * max(to_go_m, 0.0))


class StartCheckError(ValueError):
    """The configuration cannot be flown (e.g. clearance beyond the rangefinder's range)."""


@dataclass(frozen=True, slots=True)
class CycleInputs:
    state: VehicleState  # the newest vehicle state
    holding: bool = False  # the mission is over / a failsafe asked for a hold: fly no forward speed


@dataclass(frozen=True, slots=True)
class CycleResult:
    plan: Plan  # what is flown (after safety and the hold)
    decision: SafetyDecision
    command: Command
    speed_scale: float  # the forward-speed factor flown
    health: SensorHealth
    events: tuple[tuple[str, str], ...]  # (source, text): safety transitions, then filter events


def vehicle_state(pos: Position, att: Attitude | None) -> VehicleState:
    return VehicleState(
        t=pos.t,
        x=pos.x,
        alt=pos.alt,
        vx=pos.vx,
        vz_up=pos.vz_up,
        pitch=att.pitch if att else 0.0,
        roll=att.roll if att else 0.0,
        yaw=att.yaw if att else 0.0,
        pitch_rate=att.pitch_rate if att else 0.0,
    )


class Pipeline:
    def __init__(self, cfg: CompanionConfig, sysid: int | None = None):
        """Builds every stage from ``cfg``; raises ConfigError (bad stage params), StartCheckError."""
        import companion.control  # noqa: F401 - registers the controllers
        import companion.planner  # noqa: F401 - registers the planners

        self.cfg = cfg
        self.dt = 1.0 / cfg.link.stream_hz
        s = cfg.safety
        self.band = (s.max_accel_up_mps2, s.max_accel_down_mps2)  # bounded authority, m/s^2 up, down
        self.hold_s = DEFAULT_HOLD_S  # s the autopilot flies a held target (its GUID_TIMEOUT / COM_OF_LOSS_T)
        self._engaged_t: float | None = None  # the first cycle since the last reset (the hand-over ramp)
        self.seen = None  # this cycle's look-ahead decision (terrain.lookahead): None = the beam sees ahead
        self._said, self._since = True, None  # what the log last said (True: sees ahead); since when not
        self._noted = False  # the planner's note on the mission (e.g. the speed its beam allows) said
        self.set_vehicle(cfg.vehicle)
        self._fresh(sysid if sysid is not None else (cfg.link.sysid or 1))

    def set_vehicle(
        self,
        vehicle: VehicleParams,
        band: tuple[float, float] | None = None,
        controller_only: bool = False,
        hold_s: float | None = None,
    ) -> None:
        """(Re)build the stages that depend on the vehicle model: the planner's and the safety's climb and
        descent limits are the config's, capped where a calibration made the model's tighter than the file,
        the controller flies the model within the bounded-authority ``band`` (up, down m/s^2; None = as
        before); ``hold_s``: the autopilot's hold time read (None = as before). ``controller_only``: a new
        thrust model in flight (hover measured): the planner and the safety keep their state. Raises
        ConfigError, StartCheckError."""  # fmt: skip
        from companion.safety import Safety

        cfg = self.cfg
        self.vehicle = vehicle
        if band is not None:
            self.band = band
        if hold_s is not None and hold_s > 0:
            self.hold_s = hold_s
        m, s = cfg.mission, cfg.safety
        tighter = {  # what a calibration tightened below the airframe file caps the config's limit too
            k: min(getattr(s, k), getattr(vehicle, k))
            for k in ("max_climb_mps", "max_descent_mps")
            if getattr(vehicle, k) < getattr(cfg.vehicle, k)
        }
        s = dataclasses.replace(s, **tighter)
        old = self.controller if controller_only else None
        self._build_controller(vehicle)
        if controller_only:
            # a thrust model learnt in flight: the controller continues its flight (its speed loop's integral
            # -- 0.4 rad of pitch on PX4 SIH at 5 m/s -- and last thrust), it does not start again: rebuilt
            # from rest each time the hover moved, it dropped the pitch to level in one cycle (-0.39 -> +0.02
            # rad, the real PX4 attitude flight of 2026-12-22, three times) and lost 1 m/s each time
            carry = getattr(self.controller, "carry_state", None)
            if carry is not None and type(old) is type(self.controller):
                carry(old)
            return
        self._build_planner(vehicle, s)
        self.safety = Safety(s, m.clearance_m, m.tilt_rad, m.max_range_m, m.speed_mps)
        problems = self.safety.start_check()
        if problems:
            raise StartCheckError("start check failed: " + "; ".join(problems))

    def _build_planner(self, vehicle: VehicleParams, s) -> None:
        from companion.planner.base import PLANNERS, PlannerContext
        from companion.registry import UnknownNameError

        cfg, m = self.cfg, self.cfg.mission
        accel = vehicle.max_vert_accel_mps2
        band_up = band_down = None
        if self.bounded:  # plan what a held target may do, the controller's margin kept
            up, down = self.level_band()
            band_up = min(accel, up / AUTHORITY_MARGIN)
            band_down = min(accel, down / AUTHORITY_MARGIN)
            accel = min(accel, min(up, down) / AUTHORITY_MARGIN)
        ctx = PlannerContext(
            clearance_m=m.clearance_m,
            speed_mps=m.speed_mps,
            tilt_rad=m.tilt_rad,
            max_range_m=m.max_range_m,
            dt_s=self.dt,
            max_climb_mps=s.max_climb_mps,
            max_descent_mps=s.max_descent_mps,
            min_clearance_m=s.min_clearance_m,
            max_vert_accel_mps2=accel,  # the airframe's comfort limits
            max_accel_mps2=vehicle.max_accel_mps2,
            max_tilt_rad=vehicle.max_pitch_rad,
            band_up_mps2=band_up,
            band_down_mps2=band_down,
        )
        self.ctx = ctx  # the look-ahead decision's limits (terrain.lookahead), the planner's
        try:
            self.planner = PLANNERS.create(cfg.planner.name, ctx=ctx, **cfg.planner.params)
        except (TypeError, ValueError, UnknownNameError) as e:
            raise ConfigError(f"[planner.{cfg.planner.name}] {e}") from e

    def _build_controller(self, vehicle: VehicleParams) -> None:
        from companion.control.base import CONTROLLERS
        from companion.registry import UnknownNameError

        cfg = self.cfg
        self.bounded = (
            cfg.controller.mode == CommandMode.ATTITUDE
            and cfg.controller.thrust_limits
            and cfg.safety.bounded_authority
        )
        if self.bounded:
            # bounded authority: the controller plans within hover +- the vertical-acceleration limits, as
            # far as a target held in level flight at the clearance allows (``held_band`` each cycle)
            v = vehicle
            lo, hi = thrust_bounds(v.mass_kg, v.g, 0.0, *self.level_band())
            lo, hi = max(v.thrust_min_n, lo), min(v.thrust_max_n, hi)
            vehicle = dataclasses.replace(v, thrust_min_n=lo, thrust_max_n=hi)
        try:
            self.controller = CONTROLLERS.create(
                cfg.controller.name,
                vehicle=vehicle,
                dt=self.dt,
                thrust_limits=cfg.controller.thrust_limits,
                **cfg.controller.params,
            )
        except (TypeError, ValueError, UnknownNameError) as e:
            raise ConfigError(f"[controller.{cfg.controller.name}] {e}") from e
        if getattr(self.controller, "mode", cfg.controller.mode) != cfg.controller.mode:
            raise ConfigError(
                f"[controller] mode {cfg.controller.mode!r} but controller {cfg.controller.name!r} "
                f"is a {self.controller.mode}-mode controller"
            )

    def reinit(self, sysid: int) -> None:
        """A new autopilot or a reboot: fresh ingest (its sysid), filter and map; every stage reset."""
        self._fresh(sysid)
        self.reset()

    def _fresh(self, sysid: int) -> None:
        from companion.filter import TerrainEstimator
        from companion.ingest import Ingest
        from companion.terrain import TerrainMap
        from companion.terrain.field import FieldMap

        t = self.cfg.terrain
        self.ingest = Ingest(self.cfg.ingest_config(sysid))
        # several rangefinders ([ingest] sensors): each hit weighs by its own variance (filter.fusion)
        self.terrain = TerrainMap(t.cell_m, t.ahead_m, t.behind_m, weighted=self.ingest.fused)
        # the 2-D map only for a mission (its legs need it): a single line's flight writes nothing more
        self.field = FieldMap(t.field_cell_m, t.field_radius_m) if self.cfg.mission.plan else None
        self._followed: tuple[float, float] | None = None  # where the field map last dropped far tiles
        self.leg_end_m: float | None = None  # s of the leg's end (a route's corner), None: a single line
        self.next_heading_rad: float | None = None  # the next leg's heading (a route's corner ahead)
        self.yaw_rad: float | None = None  # this cycle's yaw target: None = the track's heading
        if self.ingest.fused:  # [ingest] sensors: one estimator per rangefinder, one map (filter.fusion)
            from companion.filter.fusion import FusedEstimator

            specs = self.ingest.sensor_specs
            self.estimator = FusedEstimator(
                self.cfg.filter,
                self.terrain,
                None if specs is None else tuple(sp.sensor_id for sp in specs),
                t.surface,
                t.stable_floor,
                field=self.field,
                track=self.ingest.track,
            )
            return
        self.estimator = TerrainEstimator(
            self.cfg.filter,
            self.terrain,
            t.surface,
            t.stable_floor,
            field=self.field,
            track=self.ingest.track,
        )

    def set_track(
        self, track: TrackFrame, length_m: float | None = None, next_heading_rad: float | None = None,
        swept: bool = False,
    ) -> int:  # fmt: skip
        """The one entry point to change the track (a mission's next leg): ingest decodes into ``track`` from
        now on (the newest position and attitude it holds are turned into it), the along-track map starts
        over along the new line, seeded from the 2-D map (the ground seen so far under the new line and
        ``SEED_BAND_M`` either side, the highest), the estimator's along-track memory starts over, and the
        planner and the controller start from the vehicle's state again (their along-track state was the
        old line's). The safety and the sensor's health carry on. ``length_m``: the leg ends there (a
        corner): the speed flown is held to what brakes to ``CORNER_SPEED_MPS`` at its end
        (:func:`corner_speed`); ``next_heading_rad``: the next leg's heading, turned to before the corner in
        position output (:meth:`_turn_early`); ``swept``: (attitude output) the beam swept this leg's first
        metres before (the mission's sweep at the previous leg's start): the altitude plan keeps the speed's
        margin on it, as position output's does on every leg. Returns the cells seeded."""
        import numpy as np

        self.ingest.set_track(track)
        pos = self.ingest.position
        s_v = pos.x if pos is not None else 0.0
        i0, i1 = self.terrain.restart(s_v)
        s = np.arange(i0, i1 + 1, dtype=np.float64) * self.terrain.cell_m
        xs, ys = track.point_to_ned(s, np.zeros_like(s))
        seeded = 0
        if self.field is not None:
            nx, ny = track.to_ned(0.0, 1.0)
            seeded = self.terrain.load(i0, *self.field.band_profile(xs, ys, nx, ny, SEED_BAND_M))
        self.estimator.new_track(track)
        self.leg_end_m = length_m
        self.next_heading_rad = next_heading_rad if length_m is not None else None
        self.yaw_rad = None
        if hasattr(self.planner, "margin_floor"):  # a route's leg: the altitude plan keeps the speed's margin
            # position output, which turns before the corner (_turn_early), and attitude output on a leg whose
            # first metres the beam swept from the start of the short leg before it (``swept``,
            # companion.mission TURN_SWEEP_RAD). Yawing at the corner without either, the wedge of free space
            # from the corner stood ~3 m over its own height; climbing over it at each corner ratcheted the
            # still-air attitude survey up to +10 m on its third line (docs/missions.md)
            position = self.cfg.controller.mode == CommandMode.POSITION
            self.planner.margin_floor = length_m is not None and (position or swept)
        self.planner.reset()
        self.controller.reset()
        self.seen = None
        self._said, self._since = True, None
        return seeded

    def _follow_field(self) -> None:
        """Drop the field map's far tiles, once the vehicle has moved a quarter tile since the last time."""
        pos = self.ingest.position
        if pos is None or self.field is None:
            return
        x, y = self.ingest.track.point_to_ned(pos.x, pos.y)
        last = self._followed
        if last is None or abs(x - last[0]) + abs(y - last[1]) > 0.25 * self.field.tile_m:
            self._followed = (x, y)
            self.field.follow(x, y)

    def reset(self) -> None:
        """Planner, controller and safety start over (engagement); the map is kept."""
        self.planner.reset()
        self.controller.reset()
        self.safety.reset()
        self._engaged_t = None
        self.seen = None
        self._said, self._since = True, None
        self._noted = False

    def decode(self, msg):
        return self.ingest.decode(msg)

    def on_range(self, sample: RangeSample, att: Attitude, pos: Position) -> TerrainHit | None:
        """A range sample into the map (every one, between cycles too)."""
        return self.estimator.on_range(sample, att, pos)

    def step(self, t: float, inputs: CycleInputs) -> CycleResult:
        vs = inputs.state
        self.terrain.follow(vs.x)
        self._follow_field()
        self.estimator.tick(t)
        plan = self.planner.plan(t, vs, self.terrain)
        health = self.estimator.health
        self.seen = seen = ground_seen_ctx(self.terrain, vs.x, max(vs.vx, 0.0), self.ctx)
        look = self._look_ahead_event(t, seen, vs.x)
        decision = self.safety.check(t, vs, plan, health, self.terrain, seen)
        scale = speed_to_fly(decision, inputs.holding)
        fly = dataclasses.replace(decision.plan, speed_ref=decision.plan.speed_ref * scale)
        if self.leg_end_m is not None:  # a route's corner ahead: arrive at it slowly
            vmax = corner_speed(self.leg_end_m - vs.x, CORNER_ACCEL_FRACTION * self.vehicle.max_accel_mps2)
            if fly.speed_ref > vmax:
                fly = dataclasses.replace(fly, speed_ref=vmax)
        self.yaw_rad = self._turn_early(vs)
        cmd = self.controller.update(t, vs, fly)
        if self.bounded and cmd.mode == CommandMode.ATTITUDE:
            v = self.vehicle
            cmd = bound_thrust(cmd, v.mass_kg, v.g, *self.held_band(t, vs, float(cmd.pitch or 0.0)))
        if not self._noted:  # once per engagement: what the planner can promise for this mission
            self._noted = True
            note = getattr(self.planner, "sight_note", lambda: None)()
            look = look + ((("planner", note),) if note else ())
        events = (
            tuple(("safety", text) for text in decision.events)
            + tuple(("filter", text) for _t, text in self.estimator.pop_events())
            + look
        )
        return CycleResult(fly, decision, cmd, scale, health, events)

    def _turn_early(self, vs: VehicleState) -> float | None:
        """The next leg's heading when the vehicle may face it before the corner, else None (the leg's own).

        Position output only (an attitude target's pitch and roll are about its yaw), on a route's leg with a
        leg after it, from where the slow-down to the corner begins (:func:`corner_speed` below the asked
        speed: up to there the beam looks along the leg, as on a single line), while the beam sees ahead
        (``self.seen`` None) and once the along-track map holds no
        unknown cell from the vehicle to the corner and the envelope planner's stop beyond it (its reaction
        time and stop margin at ``CORNER_SPEED_MPS``): the rest of the leg is then bounded ground the planner
        flies without another beam, its wall (the first unknown cell) stays where it is, and the beam, turned
        early, sweeps the next leg's first metres from short of the corner. Yawing at the corner instead, the
        45 deg beam bounds them only from the corner itself (free space ``clearance - s`` at ``s`` along the
        new leg), which the floor reads as ground within ``min_clearance`` of the vehicle's own height, and
        the vehicle waited for the yaw (``TURN_ALIGN_RAD``) at each corner."""
        if (
            self.next_heading_rad is None
            or self.leg_end_m is None
            or self.seen is not None
            or self.cfg.controller.mode != CommandMode.POSITION
        ):
            return None
        to_go = self.leg_end_m - vs.x
        if corner_speed(to_go, CORNER_ACCEL_FRACTION * self.vehicle.max_accel_mps2) >= self.ctx.speed_mps:
            return None
        p = self.planner
        t_r, stop, a_brk = (getattr(p, k, None) for k in ("t_r", "stop_margin", "a_brk"))
        if t_r is None or stop is None or not a_brk:
            return None
        v = CORNER_SPEED_MPS
        beyond = v * t_r + v * v / (2.0 * a_brk) + stop
        win = self.terrain.window(vs.x, self.leg_end_m + beyond)
        bounded = win.known if win.free is None else (win.known | (win.free < math.inf))
        return self.next_heading_rad if bool(bounded.all()) else None

    def _look_ahead_event(self, t: float, seen, x: float) -> tuple[tuple[str, str], ...]:
        """("terrain", text) once the beam has stopped or started seeing ahead (``terrain.lookahead``) for
        ``SAY_AFTER_S``: a footprint that hovers about the distance needed is said once, not every cycle."""
        sees = seen is None
        if sees == self._said:
            self._since = None
            return ()
        if self._since is None:
            self._since = t
        if t - self._since < SAY_AFTER_S:
            return ()
        self._said, self._since = sees, None
        if seen is not None:
            return (("terrain", seen.text()),)
        return (("terrain", f"look-ahead: the beam sees {self.terrain.newest[0] - x:.1f} m ahead"),)

    def level_band(self) -> tuple[float, float]:
        """(up, down) m/s^2: the band as far as a target held in level flight at the clearance allows
        (what the controller and the planner plan within; :meth:`held_band` bounds each cycle)."""
        return level_band(self.cfg.safety, self.cfg.mission.clearance_m, self.hold_s, self.band)

    def held_band(self, t: float, vs: VehicleState, pitch: float) -> tuple[float, float]:
        """(up, down) m/s^2 this cycle's attitude target may command: the band, ramped from hover over
        ``HANDOVER_S`` after an engagement, and narrowed so that the target held for the autopilot's
        ``hold_s`` (pitch held: the vehicle moves on) and then stopped at ``hold_decel_mps2`` neither comes
        below the floor over the highest known ground it can reach nor above the ceiling."""
        s, h = self.safety.cfg, self.hold_s
        if self._engaged_t is None:
            self._engaged_t = t
        ramp = min(1.0, (t - self._engaged_t) / HANDOVER_S)
        reach = max(0.0, vs.vx * h - 0.5 * self.vehicle.g * pitch * h * h)  # x'' = -g theta
        ground = self.terrain.highest(vs.x - s.below_m, vs.x + reach + s.below_m)
        if ground is None:  # nothing known: the clearance the mission flies
            below = self.cfg.mission.clearance_m - s.min_clearance_m
            ceiling = s.ceiling_m
        else:
            below = vs.alt - ground - s.min_clearance_m
            ceiling = min(s.ceiling_m, ground + s.ceiling_agl_m)
        up, down = self.band
        return held_band(vs.vz_up, below, ceiling - vs.alt, h, s.hold_decel_mps2, up, down, ramp)


__all__ = ["CycleInputs", "CycleResult", "Pipeline", "StartCheckError", "vehicle_state"]
