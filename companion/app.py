"""The companion process: a short loop over its parts.

* ``self.link`` (:mod:`companion.link.facade`) -- the MAVLink link and what it knows of the autopilot;
* ``self.pipeline`` (:mod:`companion.pipeline`) -- the stages, one pure control cycle per ``step``;
* ``self.mission`` (:mod:`companion.mission`) -- the state machine (take off, engage, hand back, hold);
* ``self.policy`` (:mod:`companion.policy`) -- live or replay;
* ``self.telemetry`` (:mod:`companion.telemetry`) -- every log write;
* ``self.calibrator`` (:mod:`companion.calibrator`) -- the vehicle model from the autopilot and in flight.

``spin_once()`` handles every pending message (the link's one read path) and returns how many;
``run()`` loops until ``done``. Each message: the link updates what it knows, ingest decodes it (a
range sample goes into the map), the mission steps, and a LOCAL_POSITION_NED (the cycle clock,
autopilot time) is answered: with a control cycle when the plan is streamed. Replay feeds recorded
messages through the same ``feed``.

Calibration: the mission's :class:`~companion.mission.Calibrate` goes to ``self.calibrator``
(:mod:`companion.calibrator`), which rebuilds the stages with the calibrated model.
"""

from __future__ import annotations

import gc
import logging
import math
import time
from collections import Counter

from companion.calibrator import Calibrator
from companion.config import CompanionConfig
from companion.control.track import CrossTrack, CrossTrackI
from companion.cycletime import CycleTimes
from companion.handover import RC_STREAM_HZ, Pilot
from companion.link import encode
from companion.link.facade import Link
from companion.messages import Attitude, CommandMode, Plan, Position, RangeSample
from companion.mission import (
    FLYING,
    Announce,
    Arm,
    Calibrate,
    EnsureParamBits,
    Freshness,
    Mission,
    Output,
    ReadParam,
    ResetStages,
    RestoreParam,
    SetMode,
    SetTrack,
    Snapshot,
    State,
    TakeOff,
)
from companion.pipeline import CycleInputs, Pipeline, StartCheckError, vehicle_state
from companion.policy import LivePolicy
from companion.safety.follow import FollowCheck
from companion.safety.freshness import Freshness as FreshnessMonitor
from companion.telemetry import Telemetry
from companion.verdict import VERDICT_BELOW_M, Verdict

log = logging.getLogger(__name__)
SEV = encode.mavlink
ORIGIN_HZ = 2.0  # GLOBAL_POSITION_INT with a route: the LOCAL_NED origin's lat/lon (it does not move)
MISSION_STATE_ACTIVE, MISSION_STATE_COMPLETE = 3, 5  # MISSION_CURRENT.mission_state
# s of the companion's clock (wall time live) the leaving may take: the hold asked for and seen in a
# heartbeat (the mode request retried every 2 autopilot heartbeats), then the parameters restored
LEAVE_BOUND_S = 5.0


def settle_heap() -> None:
    """Once, before a companion process's flight loop: a full collection, then every object alive now (the
    modules, pymavlink's dialect, the stages) moved out of the cyclic collector's sight (``gc.freeze``),
    so a full collection in flight scans only what the flight allocated since. Measured here (python_loop_s
    0.051): with a Companion built on the headroom flight's config (62 977 tracked objects), gc.collect()
    took 15.1 ms (best of 5), after the freeze 0.00 ms; a Pi 4-class core would pause ~4 x that."""
    gc.collect()
    gc.freeze()


class Companion:
    def __init__(
        self,
        cfg: CompanionConfig,
        link,
        log_path=None,
        *,
        clock=time.monotonic,
        policy: LivePolicy | None = None,
        record_setpoints: bool = False,
        keep_topics: tuple[str, ...] = (),
        mission_items=None,
    ):
        """``link``: a pymavlink connection string or an open ``mavfile`` (e.g. a memory PipeEnd).

        ``log_path`` overrides ``cfg.log.path``. ``policy``: :class:`~companion.policy.LivePolicy` (default)
        or :class:`~companion.policy.ReplayPolicy`. ``keep_topics``: log topics also kept in memory
        (``self.log.mcap.kept(topic)``, after a flush). ``mission_items``: with ``[mission] plan`` a file,
        its items (``companion.missionfile.PlanItem``): the route is placed once the position's origin is
        known (GLOBAL_POSITION_INT with LOCAL_POSITION_NED). Raises ConfigError (bad stage params),
        StartCheckError, LogPathError (unwritable log) at once.
        """
        self.cfg = cfg
        self.policy = policy or LivePolicy()
        self.record_setpoints = record_setpoints or self.policy.record_setpoints
        path = log_path if log_path is not None else cfg.log.path
        self.telemetry = Telemetry(path, cfg.log.every_message, keep=keep_topics)
        self.log = self.telemetry.log
        try:
            self.pipeline = Pipeline(cfg)
            self.mission = Mission(cfg, self.policy)
            self.freshness = FreshnessMonitor(cfg.safety.stale_s, cfg.safety.reengage_s)
            self.counters: Counter[str] = Counter()
            self.cycle_times = CycleTimes()
            self.setpoints: list = []  # every SET_* message sent, in order (when record_setpoints)
            self._att: Attitude | None = None
            self._pos: Position | None = None
            self._range: RangeSample | None = None
            self._unanswered: Position | None = None  # the newest position report, not answered yet
            self._cross_track: tuple | None = None  # (the vehicle model, its CrossTrackI loop)
            # (pitch, roll) rad of the newest attitude target
            self._sent_att: tuple[float, float] | None = None
            self.follow: FollowCheck | None = None  # does the vehicle follow it? (attitude mode, engaged)
            # (s, rad, rad): the longest not-followed run, its largest error, the largest error of any cycle
            self.follow_worst = (0.0, 0.0, 0.0)
            self._gen = 0
            self._first: tuple[float, float] | None = None  # (autopilot s, wall s) of the first message
            self._clock = clock
            self.verdict: Verdict | None = None  # the mission's verdict, from the first engaged cycle on
            self._verdict_leg: tuple | None = None  # the route's leg flown: what Verdict.leg is told
            self.drained = False  # the last spin_once read the link until it had nothing more
            self._mode_key: tuple | None = None  # (flavor, custom_mode, base_mode) of self._mode
            self._mode: tuple[str, bool, bool] = ("UNKNOWN", False, False)  # mode, offboard, armed
            self.pilot = Pilot()  # RC_CHANNELS and the RC parameters: which hold holds (companion.handover)
            self.leave_bound_s = LEAVE_BOUND_S
            self._leave_t0: float | None = None
            self.telemetry.config(cfg)
            lc = cfg.link
            self.link = Link(
                link,
                baud=lc.baud,
                sysid=lc.vehicle_sysid,
                heartbeat_hz=lc.heartbeat_hz,
                link_timeout_s=lc.link_timeout_s,
                streams=self._streams(),
                clock=clock,
                on_send=lambda t, msg, n_in: self.telemetry.mavlink("out", t, msg, n_in),
                on_recv=lambda t, msg, n_in: self.telemetry.mavlink("in", t, msg, n_in),
                request_streams=self.policy.talks_to_autopilot,
            )
            self.link.ops.optional_streams[encode.mavlink.MAVLINK_MSG_ID_RC_CHANNELS] = RC_STREAM_HZ
            self.mission_items = None if mission_items is None else tuple(mission_items)
            self.origin: tuple[float, float] | None = None  # lat/lon of LOCAL_NED's origin (a route's)
            self.download = None  # companion.link.mission_download.Download ([mission] plan = autopilot)
            if cfg.mission.plan:  # the origin comes from the global position beside the local one
                self.link.ops.optional_streams[encode.mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT] = ORIGIN_HZ
            self.calibrator = Calibrator(
                cfg,
                self.pipeline,
                self.telemetry,
                say=lambda text: self._event(text, "calibration"),
                now=self._t,
                n_in=lambda: self.link.counters["in"],
            )
        except BaseException:
            self.telemetry.close()
            raise
        self._run(self.mission.connected(link if isinstance(link, str) else "a mavfile"))

    def _streams(self) -> dict[int, float]:
        m = encode.mavlink
        hz = self.cfg.link.stream_hz
        return {
            m.MAVLINK_MSG_ID_ATTITUDE: hz,
            m.MAVLINK_MSG_ID_LOCAL_POSITION_NED: hz,
            m.MAVLINK_MSG_ID_DISTANCE_SENSOR: hz,
        }

    # --- the mission's view ----------------------------------------------------------------------
    state = property(lambda self: self.mission.state)
    status = property(lambda self: self.mission.status)
    engaged_t = property(lambda self: self.mission.engaged_t)

    @property
    def done(self) -> bool:
        return self.mission.done

    @done.setter
    def done(self, value: bool) -> None:  # the CLI ends the run (e.g. on link loss)
        self.mission.done = value

    def _snapshot(self) -> Snapshot:
        """Built twice per message: the mode, offboard and armed (pure functions of the heartbeat's flavor,
        custom_mode and base_mode) are worked out again only when those change -- 14.6 of the replayed
        headroom flight's 124 us per message went to building it (each part timed over a replay of that
        flight's log, on this machine under load)."""
        link, last = self.link, self.freshness.last_t
        ap, conn = link.autopilot, link.conn
        t, flavor = ap.t, ap.flavor
        key = (flavor, ap.custom_mode, ap.base_mode)
        if key != self._mode_key:
            self._mode_key = key
            self._mode = (ap.mode, ap.in_mode(ap.intent_mode("offboard")), ap.armed)
        mode, offboard, armed = self._mode
        hold = self.pilot.hold(flavor, t)
        return Snapshot(
            t=t,
            flavor=flavor,
            mode=mode,
            offboard=offboard,
            armed=armed,
            landed_state=ap.landed_state,
            link=conn.state,
            n_in=conn.counters["in"],
            pos=self._pos,
            ned=self._ned(),
            have_attitude=self._att is not None,
            yaw=self._att.yaw if self._att is not None and self.mission.route is not None else None,
            silent_s=0.0 if last is None or t is None else t - last,
            hold=hold.mode,
            hold_why=hold.why,
        )

    def _ned(self) -> tuple[float, float] | None:
        """LOCAL_NED (north, east) of the newest position, with a route (else None: not needed)."""
        pos = self._pos
        if pos is None or self.mission.route is None:
            return None
        return self.pipeline.ingest.track.point_to_ned(pos.x, pos.y)

    def _set_track(self, a: SetTrack) -> None:
        """A route's next leg: the stages fly it; the newest position and attitude are in its frame now;
        MISSION_CURRENT says the item flown to, a STATUSTEXT the leg."""
        seeded = self.pipeline.set_track(a.track, a.length_m, a.next_heading_rad, a.swept)
        # the verdict judges a route by its legs (companion.verdict); the first one's is given when it is made
        self._verdict_leg = (a.length_m, a.track.heading_rad, self.mission.done_m, a.leg, a.legs)
        if self.verdict is not None:
            self.verdict.leg(*self._verdict_leg)
        ing = self.pipeline.ingest
        if self._pos is not None:
            self._pos = ing.position
        if self._att is not None:
            self._att = ing.attitude
        self.counters["legs"] += 1
        if self._cross_track is not None:
            self._cross_track[1].reset()
        self._event(
            f"leg {a.leg}/{a.legs} to item {a.seq}: {a.length_m:.1f} m at "
            f"{math.degrees(a.track.heading_rad) % 360.0:.1f} deg ({seeded} cells seen before)"
        )
        if self.policy.talks_to_autopilot:
            self.link.send(SEV.MAVLink_mission_current_message(a.seq, a.total, MISSION_STATE_ACTIVE))

    def _download_step(self, msg=None) -> None:
        """``[mission] plan = autopilot``: the mission downloaded once the autopilot is known; its items are
        the route's (placed like a file's); a download that fails ends the run with an error."""
        from companion.link.mission_download import Download

        link = self.link
        t = link.t
        if t is None or link.flavor is None or not link.target_system or self.mission_items is not None:
            return
        d = self.download
        if d is None:
            self.download = d = Download(
                (link.target_system, link.target_component or 1), link.flavor is encode.Flavor.ARDUPILOT
            )
            out = d.start(t)
        elif msg is not None and msg.get_type() in ("MISSION_COUNT", "MISSION_ITEM_INT"):
            out = d.on_message(t, msg)
        else:
            out = d.tick(t)
        for m in out:
            link.send(m)
        if d.error:
            self._run(self.mission.no_route(d.error))
        elif d.done:
            self.mission_items = tuple(d.items)
            self._event(f"mission downloaded from the autopilot: {len(self.mission_items)} items")
            from companion.route import RouteError, route_from_items

            first = next((it for it in self.mission_items if it.lat or it.lon), None)
            try:  # checked now (a mission the companion cannot fly is refused before any flying)
                r = route_from_items(
                    self.mission_items, (first.lat, first.lon) if first else (0, 0), "mission"
                )
            except RouteError as e:
                self._run(self.mission.no_route(str(e)))
                return
            m = self.cfg.mission
            if r.clearance_m is not None and abs(r.clearance_m - m.clearance_m) > 1e-6:
                self._event(f"the mission asks for {r.clearance_m:g} m above the ground: flying the "
                            f"configured {m.clearance_m:g} m (give --clearance {r.clearance_m:g})",
                            severity=SEV.MAV_SEVERITY_WARNING)  # fmt: skip
            flying = {"--clearance": f"{m.clearance_m:g} m", "--speed": f"{m.speed_mps:g} m/s"}
            for opt, what in r.not_as_asked():
                self._event(f"the mission: {what}: flying the configured {flying[opt]} ({opt})",
                            severity=SEV.MAV_SEVERITY_WARNING)  # fmt: skip

    def _on_global_position(self, msg) -> None:
        """With a route to place: the origin of LOCAL_NED from this global position and the local one
        beside it (moved on by its velocity to the global one's time), then the route about it."""
        pos = self._pos
        if self.origin is not None or pos is None or self.mission_items is None:
            return
        from companion.route import RouteError, origin_of, route_from_items

        dt = msg.time_boot_ms * 1e-3 - pos.t
        if abs(dt) > 0.5:
            return
        x, y = self.pipeline.ingest.track.point_to_ned(pos.x + pos.vx * dt, pos.y + pos.vy * dt)
        self.origin = origin_of(msg.lat * 1e-7, msg.lon * 1e-7, x, y)
        try:
            self.mission.route = route_from_items(self.mission_items, self.origin, self.cfg.mission.plan)
        except RouteError as e:
            self.mission.route = None
            self._run(self.mission.no_route(str(e)))
            return
        r = self.mission.route
        lat, lon = self.origin
        self._event(f"route placed: {len(r.points)} waypoints about the origin {lat:.7f} {lon:.7f}")

    def _run(self, actions) -> None:
        """Carry out the mission's actions."""
        ops = self.link.ops
        for a in actions:
            if isinstance(a, Announce):
                text = f"{a.state}: {a.reason}" if a.reason else str(a.state)
                self.telemetry.state(self._t(), a.state, a.previous, a.reason, self.link.counters["in"])
                self._event(text, severity=a.severity)
            elif isinstance(a, ResetStages):
                self.pipeline.reset()
                self.follow = None
            elif isinstance(a, SetMode):
                self.mission.started(a, ops.set_mode(a.mode))
            elif isinstance(a, Arm):
                self.mission.started(a, ops.arm())
            elif isinstance(a, TakeOff):
                self.mission.started(a, ops.takeoff(a.alt_m))
            elif isinstance(a, EnsureParamBits):
                self.mission.started(a, ops.ensure_param_bits(a.param, a.mask))
            elif isinstance(a, ReadParam):
                self.mission.started(a, ops.read_param(a.param, a.tries))
            elif isinstance(a, RestoreParam):
                self.mission.started(a, ops.restore_param(a.param, a.expect, a.value))
            elif isinstance(a, Calibrate):
                self.calibrator.apply(a)
            elif isinstance(a, SetTrack):
                self._set_track(a)
            else:
                raise TypeError(f"unknown mission action {a!r}")

    def _event(self, text: str, source: str = "companion", severity: int = SEV.MAV_SEVERITY_INFO) -> None:
        self.telemetry.event(self._t(), source, text)
        if self.policy.talks_to_autopilot:
            self.link.statustext(text[:200], severity)

    def _t(self) -> float:
        return self.link.t or 0.0

    # --- the loop --------------------------------------------------------------------------------
    def spin_once(self, max_messages: int = 100_000) -> int:
        """Handle everything the link has (non-blocking), then answer the newest position report once.
        Returns how many messages were handled.

        Every message updates what is known (every range sample goes into the map); only the newest
        state is flown, so a backlog can never build: a wake after a stall or under load runs one
        control cycle, not one per queued report. A companion that reads slower than the messages
        come would never end its wake: after ``stale_s`` of local time with a position report at hand
        it answers that one (its age says how far behind it is) and reads on in the next wake.
        """
        n = 0
        self.drained = False
        if self.active:
            clock = self.link.conn.clock
            start = clock()
            drained = True
            for msg in self.link.receive(max_messages):
                n += 1
                self._safely(msg)
                if not self.active:
                    drained = False
                    break
                if self._unanswered is not None and clock() - start > self.cfg.safety.stale_s:
                    drained = False
                    break
            self.drained = drained and n < max_messages
            self.answer()
        self.tick()
        self.telemetry.handover()  # after the answer went out: the autopilot computes meanwhile
        return n

    def tick(self) -> None:
        """Time-driven work without a message: own heartbeat, link loss."""
        self.link.tick()
        self._drain_link_events()
        self._run(self.mission.on_link(self._snapshot()))
        if self.leaving and self._clock() - self._leave_t0 >= self.leave_bound_s:
            self._run(self.mission.leave_timeout(self._clock() - self._leave_t0))

    # --- leaving the vehicle ---------------------------------------------------------------------
    @property
    def leaving(self) -> bool:
        return self.state == State.LEAVING

    @property
    def active(self) -> bool:
        """Messages are handled: the run is on, or it is leaving the vehicle."""
        return not self.done or self.leaving

    def leave(self, why: str) -> None:
        """Start leaving the vehicle (``Mission.leave``): the hold that holds, verified, the parameters
        restored; ``spin_once()`` carries it on, bounded by ``leave_bound_s`` of the companion's clock."""
        if self._leave_t0 is None:
            self._leave_t0 = self._clock()
            self._run(self.mission.leave(self._snapshot(), why))

    def finish_leaving(self, idle_wait_s: float = 0.01, on_tick=None) -> str:
        """Block until the leaving is over (at most ``leave_bound_s``); returns its one line."""
        mav = self.link.mav
        while self.leaving:
            if self.spin_once() == 0:
                mav.select(idle_wait_s if getattr(mav, "fd", None) is not None else 0.001)
            if on_tick is not None:
                on_tick(self)
        return self.mission.left

    def run(self, max_wall_s: float | None = None, idle_wait_s: float = 0.01, on_tick=None) -> str:
        """Block until ``done`` (or ``max_wall_s`` of the companion's clock: wall time live). Returns the
        final status.

        With nothing to read it waits for the link's input (pymavlink's ``select`` on its current file
        descriptor, which a tcpin link changes on accept; at most ``idle_wait_s``, so the own heartbeat
        and the link-loss check still run): a message is handled the moment it arrives, which is what
        lets a lockstep SITL run many times faster than real time. A link without a descriptor (an
        in-memory pipe) is polled every millisecond instead.
        """
        end = None if max_wall_s is None else self._clock() + max_wall_s
        mav = self.link.mav
        while not self.done:
            if end is not None and self._clock() >= end:
                break
            # a wake that read the link dry waits at once (select returns at once if more came meanwhile):
            # spinning again to find nothing cost a second spin_once per 100 Hz report
            n = self.spin_once()
            has_fd = getattr(mav, "fd", None) is not None
            if n == 0 or (has_fd and self.drained):
                mav.select(idle_wait_s if has_fd else 0.001)
            if on_tick is not None:
                on_tick(self)
        return self.status

    def answer(self) -> None:
        """Answer the newest position report (if one arrived since the last answer)."""
        pos, self._unanswered = self._unanswered, None
        if pos is None or not self.active:
            return
        try:
            self._on_cycle_clock(pos)
        except Exception:  # never crash on one cycle: count it, log it, go on
            self.counters["errors"] += 1
            if self.counters["errors"] <= 10:
                log.exception("error in the control cycle at t=%.3f s", pos.t)

    def feed(self, msg) -> None:
        """Handle one inbound message that arrived by other means (replay; ``answer()`` is separate)."""
        try:
            self.link.handle(msg)
        except Exception:
            self._count_error(msg)
            return
        self._safely(msg)

    def _safely(self, msg) -> None:
        try:
            self._process(msg)
        except Exception:  # never crash on one message: count it, log it, go on
            self._count_error(msg)

    def _count_error(self, msg) -> None:
        self.counters["errors"] += 1
        if self.counters["errors"] <= 10:
            log.exception("error processing %s", msg.get_type())

    def _process(self, msg) -> None:
        link = self.link
        if self._first is None and link.t is not None:
            self._first = (link.t, time.perf_counter())
        for row in self.policy.recorded_calibrations(link.counters["in"]):
            self.calibrator.apply_recorded(row)
        self._drain_link_events()
        if link.generation != self._gen:
            self._gen = link.generation
            self.pipeline.reinit(link.target_system)
            self._att = self._pos = self._range = self._unanswered = None
            self.freshness.reset()
            self.follow = None
            self._run(self.mission.reinit(self._snapshot()))
        self._run(self.mission.on_link(self._snapshot()))
        out = self.pipeline.decode(msg)
        if self.pipeline.ingest.pop_reboot():
            self.counters["ingest_reboots"] += 1
        if isinstance(out, Attitude):
            self._att = out
        elif isinstance(out, Position):
            self._pos = self._unanswered = out
        elif isinstance(out, RangeSample):
            self._range = out
            if self._att is not None and self._pos is not None:
                self.telemetry.range(out, self.pipeline.on_range(out, self._att, self._pos))
        elif self.mission_items is not None and msg.get_type() == "GLOBAL_POSITION_INT":
            self._on_global_position(msg)
        elif self.cfg.mission.plan == "autopilot" and self.policy.talks_to_autopilot:
            self._download_step(msg)
        self.pilot.on_message(msg, link.t)
        if link.flavor is encode.Flavor.ARDUPILOT and self.policy.talks_to_autopilot:
            for name in self.pilot.wanted():  # the RC parameters LOITER reads (none once asked)
                link.ops.read_param(name)
        if not self.active:
            return
        self._run(self.mission.transition(self._snapshot()))

    def _drain_link_events(self) -> None:
        for _t, text in self.link.pop_events():
            self.telemetry.event(self._t(), "link", text)

    # --- the answer to a position report ----------------------------------------------------------
    def _on_cycle_clock(self, pos: Position) -> None:
        # in lockstep the autopilot waits for the answer: only the companion's own gaps make data stale
        age = 0.0 if self.cfg.link.lockstep else self.link.clock.age(pos.t)
        why = self.freshness.check(pos.t, age)
        snap = self._snapshot()
        answer, actions = self.mission.on_position(snap, Freshness(why, self.freshness.fresh_for(pos.t)))
        self._run(actions)
        if answer.output is not Output.CYCLE and self.follow is not None:
            self.follow.reset()  # no attitude target answers this report: the model starts again
        if answer.output is Output.IDLE:
            if self.policy.lockstep_ticks(self.cfg.link.lockstep):
                self.link.setpoints.timesync(pos.t)  # the lockstep answer when no setpoint is due
        elif answer.output is Output.HOLD_HERE:
            self._send_position(pos.t, answer.alt, 0.0, 0.0, answer.x, answer.y, yaw=answer.yaw)
        else:
            self._cycle(pos, snap)

    def _cycle(self, pos: Position, snap: Snapshot) -> None:
        t0 = time.perf_counter()
        t = pos.t
        vs = vehicle_state(pos, self._att)
        res = self.pipeline.step(t, CycleInputs(vs, holding=self.mission.holding))
        self._send_command(t, res.command, pos)
        compute = time.perf_counter() - t0
        self.counters["cycles"] += 1
        self.cycle_times.add(compute)
        self.telemetry.cycle(t, res, pos.x, compute, self.counters["cycles"])
        for source, text in res.events:
            sev = SEV.MAV_SEVERITY_WARNING if source == "safety" else SEV.MAV_SEVERITY_NOTICE
            self._event(text, source=source, severity=sev)
        if self.mission.state == State.ENGAGED:  # the mission's own verdict: what the companion measured
            if self.verdict is None:
                m = self.cfg.mission
                self.verdict = Verdict(
                    m.clearance_m,
                    self.cfg.safety.min_clearance_m,
                    m.speed_mps,
                    self.pipeline.vehicle.max_accel_mps2,
                    self.calibrator.autopilot_tilt_rad,
                )
                if self.mission.route is not None and self._verdict_leg is not None:
                    self.verdict.leg(*self._verdict_leg)
            ground = self.pipeline.terrain.mean_height(pos.x - VERDICT_BELOW_M, pos.x + VERDICT_BELOW_M)
            tilt = math.acos(max(-1.0, min(1.0, math.cos(vs.roll) * math.cos(vs.pitch))))
            clear = None if ground is None else vs.alt - ground
            self.verdict.add(t, self.mission.distance(pos), clear, vs.vx, tilt)
        action, why = res.decision.action, res.decision.state
        if action is None and res.command.mode == CommandMode.ATTITUDE:
            verdict = self._follow_cycle(t, vs)
            if verdict is not None:
                action, why = "hold", verdict.text()
        self._run(self.mission.after_cycle(snap, action, why))
        if self.state in FLYING:
            self.calibrator.after_cycle(t, res.command, vs)

    def _follow_cycle(self, t: float, vs):
        """The follow check (``companion.safety.follow``) on this engaged attitude cycle; its verdict once."""
        s = self.cfg.safety
        if not s.follow_check or self.mission.state != State.ENGAGED or self._att is None:
            self.follow = None
            return None
        if self.follow is None:
            tilt = self.calibrator.autopilot_tilt_rad
            lim = self.pipeline.vehicle.max_pitch_rad
            tol = math.radians(s.follow_tol_deg)
            self.follow = FollowCheck(s.attitude_tau_s, tol, s.follow_window_s, lim, tilt)
        f = self.follow
        verdict = f.cycle(t, vs.pitch, vs.roll, vs.yaw, self._sent_att)
        w = self.follow_worst
        self.follow_worst = (max(w[0], f.worst_s), max(w[1], f.worst_error), max(w[2], f.max_error))
        return verdict

    def _send_command(self, t: float, cmd, pos: Position) -> None:
        """The cycle's command to the autopilot. ``pos`` is in the track frame (ingest): an attitude target
        flies the track's heading and rolls by the cross-track loop toward the mission's line."""
        if cmd.mode == CommandMode.ATTITUDE:
            vehicle = self.pipeline.vehicle  # the calibrated model
            if self._cross_track is None or self._cross_track[0] is not vehicle:
                loop = CrossTrackI(CrossTrack.for_vehicle(vehicle))
                if self._cross_track is not None:  # a new thrust model in flight: the loop flies on
                    loop.carry(self._cross_track[1])
                self._cross_track = (vehicle, loop)
            track = self.pipeline.ingest.track
            roll = self._cross_track[1].roll(t, pos.y - self.mission.y_hold, pos.vy)
            msg = self.link.setpoints.attitude(
                t,
                float(cmd.pitch),
                float(cmd.thrust_n),
                vehicle.thrust_max_n,
                track.heading_rad,
                clamp=self.cfg.controller.thrust_limits,
                vertical=self.calibrator.vertical_throttle,
                roll=roll,
            )
            self._sent_att = (float(cmd.pitch), roll)
            self._record(msg)
        else:
            x = cmd.x if cmd.x is not None else pos.x
            yaw = self.pipeline.yaw_rad  # None: the track's heading; else a route's next leg, turning early
            self._send_position(
                t, float(cmd.alt), float(cmd.climb or 0.0), float(cmd.vx or 0.0), float(x), yaw=yaw
            )

    def _send_position(
        self, t: float, alt: float, climb: float, speed: float, along: float, cross: float | None = None,
        yaw: float | None = None,
    ) -> None:  # fmt: skip
        """A position target at the along-track carrot on ``cross`` (None: the mission's line), in the track
        frame: encode turns it into LOCAL_NED; ``yaw`` (rad from north, None: the track's heading)."""
        cross = self.mission.y_hold if cross is None else cross
        track = self.pipeline.ingest.track
        self._record(self.link.setpoints.position(t, alt, climb, speed, along, cross, track, yaw))

    def _record(self, msg) -> None:
        self.counters["setpoints"] += 1
        if self.record_setpoints:
            self.setpoints.append(msg)

    # --- reporting -------------------------------------------------------------------------------
    def progress(self) -> dict:
        """A snapshot for progress lines: state, time, distance flown along the track (s from the engagement
        point), cross-track error (m right of the line), and the clearance (m) from the ground actually seen
        -- the newest hit, ``seen_ahead_m`` ahead of the vehicle (negative: behind: a downward beam);
        ``look_ahead``: None while the beam sees ahead, else what the companion assumes."""
        pos = self._pos
        clearance = seen_ahead = None
        newest = self.pipeline.terrain.newest
        if pos is not None and newest is not None and math.isfinite(newest[1]):
            clearance, seen_ahead = pos.alt - newest[1], newest[0] - pos.x
        seen = self.pipeline.seen
        flying = self.state in FLYING or self.state == State.DONE
        flown = self.mission.distance(pos) if (pos is not None and flying) else 0.0
        cross = (pos.y - self.mission.y_hold) if (pos is not None and flying) else None
        return {
            "state": self.state,
            "t": self.link.t,
            "x": pos.x if pos else None,
            "alt": pos.alt if pos else None,
            "flown_m": flown,
            "cross_m": cross,
            "clearance_m": clearance,
            "seen_ahead_m": seen_ahead,
            "look_ahead": None if seen is None else seen.text(),
            "mode": self.link.mode,
        }

    def pace(self) -> dict:
        """Autopilot seconds handled since the first message, the wall seconds that took, and the ratio."""
        if self._first is None or self.link.t is None:
            return {"sim_s": 0.0, "wall_s": 0.0, "x_real_time": None}
        sim, wall = self.link.t - self._first[0], time.perf_counter() - self._first[1]
        return {"sim_s": sim, "wall_s": wall, "x_real_time": sim / wall if wall > 0 else None}

    def metrics(self) -> dict:
        """cycle_ms (median, p99, max, n), the pace (``pace()``) and every counter."""
        return {
            "status": self.status,
            "state": str(self.state),
            "cycle_ms": self.cycle_times.summary_ms(),
            "pace": self.pace(),
            "link": dict(self.link.counters),
            "reboots": self.link.reboots,
            "companion": dict(self.counters),
            "ingest_accepted": dict(self.pipeline.ingest.accepted),
            "ingest_rejected": dict(self.pipeline.ingest.rejected),
            "filter": dict(self.pipeline.estimator.counters),
            "calibration": None if (c := self.calibrator.calibration) is None else list(c.notes),
            "verdict": None
            if self.verdict is None
            else {"failure": self.verdict.failure(), "reasons": self.verdict.reasons()}
            | self.verdict.summary(),
        }

    @property
    def not_as_asked(self) -> str | None:
        """Why the mission flown to its end was not the one asked (:mod:`companion.verdict`, from what the
        companion measured); None when it was, or it was not flown to its end (a failsafe, a stop: those
        say so themselves)."""
        return None if self.verdict is None or not self.mission.flown else self.verdict.failure()

    @property
    def ended_by_failsafe(self) -> str | None:
        """The safety hold or land that ended the mission before its end ("safety hold: terrain_failsafe";
        for the ``no_ground`` hand-over its why: the beam's range, the seconds, the distance flown) -- the
        mission was not flown, a failure: the final line and the exit code say it; None when none did."""
        reason = self.mission.failsafe_reason
        if not reason:
            return None
        why = getattr(self.pipeline.safety, "no_ground_why", None)
        if why is not None and reason.endswith("no_ground"):
            return why
        return f"{reason} {self.mission.failsafe_where}".rstrip()

    @property
    def judged_status(self) -> str:
        """``status``, with the mission's verdict when it was not flown as asked (as the final line says)."""
        if self.ended_by_failsafe:
            return self.status + f"; not flown: {self.ended_by_failsafe}"
        return self.status + (f"; not flown as asked: {self.not_as_asked}" if self.not_as_asked else "")

    def close(self) -> None:
        if getattr(self, "_closed", False):
            return
        self._closed = True
        try:
            self.telemetry.state(self._t(), "closed", self.state, self.status, self.link.counters["in"])
        finally:
            self.link.close()
            self.telemetry.close()

    def __enter__(self) -> Companion:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


__all__ = ["Companion", "Plan", "StartCheckError"]
