"""The companion process: link -> ingest -> filter/terrain -> planner -> safety -> controller -> link.

``Companion(cfg, link)`` is non-blocking: ``spin_once()`` processes every pending message and
returns how many; ``run()`` loops until ``done``. Every message is handled the same way, one at a
time, in ``feed(msg)``: the link updates what it knows (mode, armed, acks), ingest decodes it, the
state machine steps, and a LOCAL_POSITION_NED (the cycle clock, autopilot time) runs one control
cycle when setpoints are streaming. Replay feeds recorded messages through the same ``feed``.

States::

    waiting_autopilot -> [auto_takeoff: takeoff] -> waiting_for_pilot -> engaged -> holding -> done
    engaged --(pilot changes mode / disarms)--> waiting_for_pilot   (hand back: stop sending)
    engaged --(safety hold/land)--> failsafe -> done
    any --(no heartbeat 3 s)--> link_lost --(heartbeat)--> waiting_autopilot
    any --(reboot: time_boot_ms back)--> waiting_autopilot
    error (a refused take-off step, GUID_OPTIONS not settable): done, ``status`` says why

Without ``mission.auto_takeoff`` it never arms or takes off: it waits for the pilot to put the
vehicle in GUIDED (ArduPilot) / OFFBOARD (PX4) in the air. PX4 refuses OFFBOARD without a setpoint
stream, so on PX4 the companion streams "hold here" setpoints while it waits.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections import Counter

from companion.config import CompanionConfig, ConfigError
from companion.cycletime import CycleTimes
from companion.link import encode
from companion.link.connection import Link, Op
from companion.link.encode import Flavor
from companion.messages import Attitude, Plan, Position, RangeSample, VehicleState

log = logging.getLogger(__name__)

MAV_LANDED_STATE_IN_AIR = 2
IN_AIR_ALT_M = 1.0  # without EXTENDED_SYS_STATE: "in the air" = this far above the origin
TAKEOFF_VZ_TOL_MPS = 0.5  # m/s, the take-off is done only once the climb has stopped
TAKEOFF_TOL_M = 1.0  # take-off done within this of the take-off altitude
PX4_PRESTREAM_S = 0.5  # stream setpoints this long (autopilot time) before asking for OFFBOARD
PX4_MIN_STREAM_HZ = 2.0


class StartCheckError(ValueError):
    """The configuration cannot be flown (e.g. clearance beyond the rangefinder's range)."""


class Companion:
    def __init__(
        self,
        cfg: CompanionConfig,
        link,
        log_path=None,
        *,
        clock=time.monotonic,
        replay: bool = False,
        engage_at: list[int] | None = None,
        record_setpoints: bool = False,
        keep_topics: tuple[str, ...] = (),
    ):
        """``link``: a pymavlink connection string or an open ``mavfile`` (e.g. a memory PipeEnd).

        ``log_path`` overrides ``cfg.log.path``. ``replay``: no autopilot to talk to (a sink link):
        no stream requests or parameter checks; engage at the inbound message indices ``engage_at``
        (from the log's /state) or, without them, when the recorded vehicle is in GUIDED/OFFBOARD in the air.
        ``keep_topics``: log topics also kept in memory (``self.log.mcap.kept(topic)``, after a flush).
        Raises ConfigError (bad stage params), StartCheckError, LogPathError (unwritable log) at once.
        """
        self.cfg = cfg
        self.replay = replay
        self.record_setpoints = record_setpoints or replay
        self._forced = engage_at is not None  # replay engages only where the log did
        self._engage_at = sorted(engage_at or [])
        self.log = None
        path = log_path if log_path is not None else cfg.log.path
        if path:
            from companion.log.topics import CompanionLog

            self.log = CompanionLog(path, cfg.log.every_message, keep=keep_topics)
        try:
            self._build_stages()
            problems = self.safety.start_check()
            if problems:
                raise StartCheckError("start check failed: " + "; ".join(problems))
            self.state = "connecting"
            self.status = "connecting"
            self.done = False
            self.counters: Counter[str] = Counter()
            self.cycle_times = CycleTimes()
            self.setpoints: list = []  # every SET_* message sent, in order (when record_setpoints)
            self._att: Attitude | None = None
            self._pos: Position | None = None
            self._range: RangeSample | None = None
            self._gen = 0
            self._op: Op | None = None
            self._step = ""
            self._stream_since: float | None = None
            self._stream_count = 0
            self._guid_op: Op | None = None
            self._hold_op: Op | None = None
            self._x0 = 0.0
            self._y_hold = 0.0
            self._failsafe_reason = ""
            self._last_cmd = None
            self.engaged_t: float | None = None  # autopilot time of the first engagement (s)
            self._first: tuple[float, float] | None = None  # (autopilot s, wall s) of the first message
            self._logged_safety: tuple | None = None
            self._logged_health: tuple | None = None
            if self.log is not None:
                self.log.config(0.0, cfg)
            lc = cfg.link
            self.link = Link(
                link,
                baud=lc.baud,
                sysid=lc.sysid,
                heartbeat_hz=lc.heartbeat_hz,
                link_timeout_s=lc.link_timeout_s,
                streams=self._streams(),
                clock=clock,
                on_send=self._on_send,
                on_recv=self._on_recv,
                request_streams=not replay,
            )
        except BaseException:
            if self.log is not None:
                self.log.close()
            raise
        self._transition(
            "waiting_autopilot", f"connected on {link if isinstance(link, str) else 'a mavfile'}"
        )

    # --- construction ------------------------------------------------------------------------------
    def _streams(self) -> dict[int, float]:
        m = encode.mavlink
        hz = self.cfg.link.stream_hz
        return {
            m.MAVLINK_MSG_ID_ATTITUDE: hz,
            m.MAVLINK_MSG_ID_LOCAL_POSITION_NED: hz,
            m.MAVLINK_MSG_ID_DISTANCE_SENSOR: hz,
        }

    def _build_stages(self) -> None:
        import companion.control  # noqa: F401 - registers the controllers
        import companion.planner  # noqa: F401 - registers the planners
        from companion.control.base import CONTROLLERS
        from companion.filter import TerrainEstimator
        from companion.ingest import Ingest
        from companion.planner.base import PLANNERS, PlannerContext
        from companion.registry import UnknownNameError
        from companion.safety import Safety
        from companion.terrain import TerrainMap

        cfg, m, s = self.cfg, self.cfg.mission, self.cfg.safety
        self.dt = 1.0 / cfg.link.stream_hz
        ctx = PlannerContext(
            clearance_m=m.clearance_m,
            speed_mps=m.speed_mps,
            tilt_rad=m.tilt_rad,
            max_range_m=m.max_range_m,
            dt_s=self.dt,
            max_climb_mps=s.max_climb_mps,
            max_descent_mps=s.max_descent_mps,
            min_clearance_m=s.min_clearance_m,
            max_vert_accel_mps2=cfg.vehicle.max_vert_accel_mps2,  # the airframe's comfort limits
            max_accel_mps2=cfg.vehicle.max_accel_mps2,
            max_tilt_rad=cfg.vehicle.max_pitch_rad,
        )
        try:
            self.planner = PLANNERS.create(cfg.planner.name, ctx=ctx, **cfg.planner.params)
        except (TypeError, ValueError, UnknownNameError) as e:
            raise ConfigError(f"[planner.{cfg.planner.name}] {e}") from e
        try:
            self.controller = CONTROLLERS.create(
                cfg.controller.name,
                vehicle=cfg.vehicle,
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
        t = cfg.terrain
        self.terrain = TerrainMap(t.cell_m, t.ahead_m, t.behind_m)
        self.estimator = TerrainEstimator(cfg.filter, self.terrain)
        self.safety = Safety(s, m.clearance_m, m.tilt_rad, m.max_range_m)
        self.ingest = Ingest(cfg.ingest_config(cfg.link.sysid or 1))
        self._make_stage_fresh = (TerrainMap, TerrainEstimator, Ingest)

    def _reinit(self) -> None:
        """New autopilot or reboot: fresh ingest (its sysid), filter and map; stages reset."""
        TerrainMap, TerrainEstimator, Ingest = self._make_stage_fresh
        t = self.cfg.terrain
        self.terrain = TerrainMap(t.cell_m, t.ahead_m, t.behind_m)
        self.estimator = TerrainEstimator(self.cfg.filter, self.terrain)
        self.ingest = Ingest(self.cfg.ingest_config(self.link.target_system))
        self._att = self._pos = self._range = None
        self.planner.reset()
        self.controller.reset()
        self.safety.reset()
        self._op = None
        self._stream_since = None
        self._guid_op = None
        if (
            not self.replay
            and self.cfg.controller.mode == "attitude"
            and self.link.flavor is Flavor.ARDUPILOT
        ):
            # ArduPilot reads SET_ATTITUDE_TARGET thrust as a climb rate unless GUID_OPTIONS bit 3 is set.
            self._guid_op = self.link.ensure_param_bits("GUID_OPTIONS", encode.GUID_OPTIONS_THRUST_BIT)

    # --- logging hooks ------------------------------------------------------------------------------
    def _on_send(self, t: float, msg) -> None:
        if self.log is not None:
            self.log.mavlink("out", t, msg, self.link.counters["in"] if hasattr(self, "link") else 0)

    def _on_recv(self, t: float, msg) -> None:
        if self.log is not None:
            self.log.mavlink("in", t, msg, self.link.counters["in"])

    def _event(
        self,
        text: str,
        source: str = "companion",
        statustext: bool = True,
        severity: int = encode.mavlink.MAV_SEVERITY_INFO,
    ) -> None:
        t = self._t()
        log.info("[%s] %s", source, text)
        if self.log is not None:
            self.log.event(t, source, text)
        if statustext and not self.replay and getattr(self, "link", None) is not None:
            self.link.statustext(text[:200], severity)

    def _t(self) -> float:
        link = getattr(self, "link", None)
        return (link.t if link is not None else None) or 0.0

    def _transition(self, state: str, reason: str, severity: int = encode.mavlink.MAV_SEVERITY_INFO) -> None:
        prev, self.state = self.state, state
        self.status = f"{state}: {reason}" if reason else state
        if self.log is not None:
            self.log.write(
                "/state",
                self._t(),
                {
                    "state": state,
                    "previous": prev,
                    "reason": reason,
                    "n_in": self.link.counters["in"] if hasattr(self, "link") else 0,
                },
            )
        self._event(f"{state}: {reason}" if reason else state, severity=severity)
        if state in ("done", "error"):
            self.done = True

    # --- the loop ---------------------------------------------------------------------------------------
    def spin_once(self, max_messages: int = 200) -> int:
        """Process the pending messages (non-blocking, at most ``max_messages``). Returns how many.

        The cap matters in lockstep: every answer releases the next period, so the queue is never
        empty, and the own heartbeat and link-loss checks below must still run.
        """
        n = 0
        while not self.done and n < max_messages:
            try:
                msg = self.link.mav.recv_msg()
            except Exception as e:  # a broken read: counted, the loop goes on
                self.counters["read_errors"] += 1
                log.warning("link read failed: %s", e)
                break
            if msg is None:
                break
            n += 1
            if msg.get_type() == "BAD_DATA":
                self.link.counters["bad_data"] += 1
                continue
            self.feed(msg)
        self.tick()
        if self.log is not None:
            self.log.flush()  # after the answer went out: the autopilot computes meanwhile
        return n

    def tick(self) -> None:
        """Time-driven work without a message: own heartbeat, link loss."""
        self.link.tick()
        self._drain_link_events()
        if self.link.state == "link_lost" and self.state not in ("link_lost", "done", "error"):
            self._transition(
                "link_lost", "no autopilot heartbeat: stop sending", encode.mavlink.MAV_SEVERITY_WARNING
            )

    def run(self, max_wall_s: float | None = None, idle_wait_s: float = 0.01, on_tick=None) -> str:
        """Block until ``done`` (or ``max_wall_s`` of wall time). Returns the final status.

        With nothing to read it waits for the link's input (pymavlink's ``select`` on its current file
        descriptor, which a tcpin link changes on accept; at most ``idle_wait_s``, so the own heartbeat
        and the link-loss check still run): a message is handled the moment it arrives, which is what
        lets a lockstep SITL run many times faster than real time. A link without a descriptor (an
        in-memory pipe) is polled every millisecond instead.
        """
        end = None if max_wall_s is None else time.monotonic() + max_wall_s
        mav = self.link.mav
        while not self.done:
            if end is not None and time.monotonic() >= end:
                break
            if self.spin_once() == 0:
                mav.select(idle_wait_s if getattr(mav, "fd", None) is not None else 0.001)
            if on_tick is not None:
                on_tick(self)
        return self.status

    def feed(self, msg) -> None:
        """Handle one inbound message (live or replayed)."""
        try:
            self.link.handle(msg)
            self._process(msg)
        except Exception:  # never crash on one message: count it, log it, go on
            self.counters["errors"] += 1
            if self.counters["errors"] <= 10:
                log.exception("error processing %s", msg.get_type())

    def _process(self, msg) -> None:
        link = self.link
        if self._first is None and link.t is not None:
            self._first = (link.t, time.perf_counter())
        self._drain_link_events()
        if link.generation != self._gen:
            was = self.state
            self._gen = link.generation
            self._reinit()
            if was not in ("connecting", "waiting_autopilot"):
                self._transition("waiting_autopilot", "autopilot rebooted: re-initialising")
        if self.state == "link_lost" and link.state == "connected":
            self._transition("waiting_autopilot", "link regained")
        out = self.ingest.decode(msg)
        if self.ingest.pop_reboot():
            self.counters["ingest_reboots"] += 1
        if isinstance(out, Attitude):
            self._att = out
        elif isinstance(out, Position):
            self._pos = out
        elif isinstance(out, RangeSample):
            self._range = out
            if self._att is not None and self._pos is not None:
                hit = self.estimator.on_range(out, self._att, self._pos)
                self._log_range(out, hit)
        if self.done:
            return
        self._step_state()
        if isinstance(out, Position) and not self.done:
            self._on_cycle_clock(out)

    def _drain_link_events(self) -> None:
        for _t, text in self.link.pop_events():
            self._event(text, source="link", statustext=False)

    # --- state machine ------------------------------------------------------------------------------------
    @property
    def _offboard_mode(self) -> str:
        return self.link.intent_mode("offboard")

    def _in_air(self) -> bool:
        ls = self.link.landed_state
        if ls:  # 0 = undefined
            return ls == MAV_LANDED_STATE_IN_AIR
        return self._pos is not None and self._pos.alt > IN_AIR_ALT_M

    def _pilot_ready(self) -> bool:
        return self.link.in_mode(self._offboard_mode) and self.link.armed and self._in_air()

    def _step_state(self) -> None:
        st = self.state
        if self.replay and self._engage_at and st in ("waiting_autopilot", "waiting_for_pilot"):
            if self.link.counters["in"] >= self._engage_at[0] and self._pos is not None:
                while self._engage_at and self._engage_at[0] <= self.link.counters["in"]:
                    self._engage_at.pop(0)
                self._engage("as recorded")
            elif st == "waiting_autopilot":
                self._wait_autopilot()
            return
        if st == "waiting_autopilot":
            self._wait_autopilot()
        elif st == "takeoff":
            self._takeoff_step()
        elif st == "waiting_for_pilot":
            if self._pilot_ready() and not self._forced:
                self._engage(f"vehicle in {self.link.mode}, armed, in the air")
        elif st == "engaged":
            if not self.link.armed:
                self._hand_back("vehicle disarmed")
            elif not self.link.in_mode(self._offboard_mode):
                self._hand_back(f"pilot switched to {self.link.mode}")
        elif st in ("holding", "failsafe"):
            op = self._hold_op
            if op is not None and not op.pending:
                if op.ok or self.replay:
                    self._transition("done", self._failsafe_reason or f"holding in {self.link.mode}")
                else:
                    self._transition(
                        "done",
                        f"{op.name} refused ({op.error}); stopped sending",
                        encode.mavlink.MAV_SEVERITY_WARNING,
                    )

    def _wait_autopilot(self) -> None:
        if self.link.flavor is None or self._att is None or self._pos is None:
            return
        if self._guid_op is not None:
            if self._guid_op.pending:
                return
            if not self._guid_op.ok:
                self._transition(
                    "error",
                    f"attitude mode needs GUID_OPTIONS bit 3 (thrust as thrust): {self._guid_op.error}",
                    encode.mavlink.MAV_SEVERITY_ERROR,
                )
                return
        if self.cfg.mission.auto_takeoff and not self.replay:
            if self._pilot_ready():
                self._engage(f"already flying in {self.link.mode}")
            else:
                self._step = ""
                self._transition("takeoff", f"auto take-off to {self.cfg.mission.takeoff_alt:g} m")
                self._takeoff_step()
        else:
            self._transition(
                "waiting_for_pilot",
                f"waiting for the pilot to switch to {self._offboard_mode} in the air (never arms by itself)",
            )

    def _takeoff_step(self) -> None:
        link, alt = self.link, self.cfg.mission.takeoff_alt
        if self._op is not None:
            if self._op.pending:
                return
            if not self._op.ok:
                self._transition(
                    "error",
                    f"take-off: {self._op.name} failed: {self._op.error}",
                    encode.mavlink.MAV_SEVERITY_ERROR,
                )
                return
            self._op = None
        px4 = link.flavor is not Flavor.ARDUPILOT
        if not link.in_mode(self._offboard_mode):
            if px4 and not self._prestreamed():
                return  # _on_cycle_clock streams the take-off setpoint meanwhile
            self._op = link.set_mode(self._offboard_mode)
        elif not link.armed:
            self._op = link.arm()
        elif not px4 and self._step != "takeoff_sent" and not self._in_air():
            self._step = "takeoff_sent"
            self._op = link.takeoff(alt)
        elif (
            self._pos is not None
            and abs(self._pos.alt - alt) <= TAKEOFF_TOL_M
            and abs(self._pos.vz_up) <= TAKEOFF_VZ_TOL_MPS  # not still climbing through the target
        ):
            self._engage(f"take-off done at {self._pos.alt:.1f} m")
            return
        if self._op is not None and not self._op.pending:
            self._takeoff_step()  # already satisfied (mode/armed): next step now

    def _prestreamed(self) -> bool:
        if self._stream_since is None or self.link.t is None:
            return False
        span = self.link.t - self._stream_since
        return span >= PX4_PRESTREAM_S and self._stream_count / max(span, 1e-9) > PX4_MIN_STREAM_HZ

    def _engage(self, reason: str) -> None:
        pos = self._pos
        self.planner.reset()
        self.controller.reset()
        self.safety.reset()
        self._x0 = pos.x if pos is not None else 0.0
        self._y_hold = pos.y if pos is not None else 0.0
        if self.engaged_t is None:
            self.engaged_t = self._t()
        m, c = self.cfg.mission, self.cfg.controller
        dist = "forever" if m.distance_m is None else f"{m.distance_m:g} m"
        self._transition(
            "engaged",
            f"{reason}; following terrain at {m.clearance_m:g} m, {m.speed_mps:g} m/s "
            f"for {dist} ({self.cfg.planner.name} + {c.name}, {c.mode} mode)",
        )

    def _hand_back(self, reason: str) -> None:
        self._stream_since = None
        self._transition(
            "waiting_for_pilot",
            f"{reason}: handing back, stopped sending",
            encode.mavlink.MAV_SEVERITY_WARNING,
        )

    def _request_mode(self, intent: str) -> None:
        mode = self.link.intent_mode(intent)
        self._hold_op = self.link.set_mode(mode)

    # --- the control cycle ----------------------------------------------------------------------------------
    def _streaming(self) -> bool:
        if self.state in ("engaged", "holding", "failsafe"):
            return True
        px4 = self.link.flavor is not None and self.link.flavor is not Flavor.ARDUPILOT
        return px4 and not self.replay and self.state in ("takeoff", "waiting_for_pilot")

    def _on_cycle_clock(self, pos: Position) -> None:
        if not self._streaming():
            self._stream_since = None
            if self.cfg.link.lockstep and not self.replay:
                self.link.send_timesync(pos.t)  # the lockstep answer when no setpoint is due
            return
        if self._stream_since is None:
            self._stream_since, self._stream_count = pos.t, 0
        self._stream_count += 1
        if self.state in ("takeoff", "waiting_for_pilot"):
            alt = self.cfg.mission.takeoff_alt if self.state == "takeoff" else pos.alt
            self._send_setpoint_position(pos.t, alt, 0.0, 0.0, pos.x)
            return
        self._cycle(pos)

    def _vehicle_state(self, pos: Position) -> VehicleState:
        att = self._att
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

    def _cycle(self, pos: Position) -> None:
        t0 = time.perf_counter()
        t = pos.t
        vs = self._vehicle_state(pos)
        self.terrain.follow(pos.x)
        self.estimator.tick(t)
        plan = self.planner.plan(t, vs, self.terrain)
        health = self.estimator.health
        decision = self.safety.check(t, vs, plan, health, self.terrain)
        scale = 0.0 if self.state in ("holding", "failsafe") else decision.speed_scale
        fly = dataclasses.replace(decision.plan, speed_ref=decision.plan.speed_ref * scale)
        cmd = self.controller.update(t, vs, fly)
        self._send_command(t, cmd, pos)
        compute = time.perf_counter() - t0
        self.counters["cycles"] += 1
        self.cycle_times.add(compute)
        if self.log is not None:
            self.log.plan(t, fly, pos.x)
            self.log.command(t, cmd, scale, compute, self.counters["cycles"])
            safety = (decision.state, decision.action, decision.speed_scale)
            if safety != self._logged_safety:  # a state topic: written when it changes
                self._logged_safety = safety
                state, action, speed_scale = safety
                self.log.write("/safety", t, {"state": state, "action": action, "speed_scale": speed_scale})
            key = (health.healthy, health.stuck, health.glitching, health.state, health.reason)
            if key != self._logged_health:
                self._logged_health = key
                self.log.write("/health", t, dataclasses.asdict(health))
        for text in decision.events:
            self._event(text, source="safety", severity=encode.mavlink.MAV_SEVERITY_WARNING)
        for _t, text in self.estimator.pop_events():
            self._event(text, source="filter", severity=encode.mavlink.MAV_SEVERITY_NOTICE)
        if decision.action in ("hold", "land") and self.state == "engaged":
            self._failsafe_reason = f"safety {decision.action}: {decision.state}"
            self._request_mode(decision.action)
            self._transition(
                "failsafe",
                f"asking the autopilot for {self.link.intent_mode(decision.action)} ({decision.state})",
                encode.mavlink.MAV_SEVERITY_CRITICAL,
            )
            return
        d = self.cfg.mission.distance_m
        if self.state == "engaged" and d is not None and pos.x - self._x0 >= d:
            self._request_mode("hold")
            self._transition(
                "holding",
                f"flew {pos.x - self._x0:.1f} m of {d:g} m; asking for {self.link.intent_mode('hold')}",
            )

    def _send_command(self, t: float, cmd, pos: Position) -> None:
        self._last_cmd = cmd
        if cmd.mode == "attitude":
            yaw = self._att.yaw if self._att is not None else 0.0
            msg = self.link.send_attitude_target(
                t,
                float(cmd.pitch),
                float(cmd.thrust_n),
                self.cfg.vehicle.thrust_max_n,
                yaw,
                clamp=self.cfg.controller.thrust_limits,
            )
            self._record(msg)
        else:
            x = cmd.x if cmd.x is not None else pos.x
            self._send_setpoint_position(
                t, float(cmd.alt), float(cmd.climb or 0.0), float(cmd.vx or 0.0), float(x)
            )

    def _send_setpoint_position(self, t: float, alt: float, climb: float, vx: float, x: float) -> None:
        msg = self.link.send_position_target(t, alt, climb, vx, x, self._y_hold)
        self._record(msg)

    def _record(self, msg) -> None:
        self.counters["setpoints"] += 1
        if self.record_setpoints:
            self.setpoints.append(msg)

    def _log_range(self, sample: RangeSample, hit) -> None:
        if self.log is None:
            return
        t = sample.t
        self.log.write(
            "/range",
            t,
            {
                "distance_m": sample.distance_m,
                "min_m": sample.min_m,
                "max_m": sample.max_m,
                "quality": sample.quality,
                "hit_s": hit.s if hit else None,
                "hit_h": hit.h if hit else None,
                "variance": hit.variance if hit else None,
                "accepted": hit is not None,
            },
        )

    # --- reporting ---------------------------------------------------------------------------
    def progress(self) -> dict:
        """A snapshot for progress lines: state, time, distance flown, clearance below (m)."""
        pos = self._pos
        clearance = None
        if pos is not None:
            h = self.terrain.height_at(pos.x)
            clearance = None if h is None or not math.isfinite(h) else pos.alt - h
        flown = (
            (pos.x - self._x0)
            if (pos is not None and self.state in ("engaged", "holding", "failsafe", "done"))
            else 0.0
        )
        return {
            "state": self.state,
            "t": self.link.t,
            "x": pos.x if pos else None,
            "alt": pos.alt if pos else None,
            "flown_m": flown,
            "clearance_m": clearance,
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
        cyc = self.cycle_times.summary_ms()
        return {
            "status": self.status,
            "state": self.state,
            "cycle_ms": cyc,
            "pace": self.pace(),
            "link": dict(self.link.counters),
            "reboots": self.link.reboots,
            "companion": dict(self.counters),
            "ingest_accepted": dict(self.ingest.accepted),
            "ingest_rejected": dict(self.ingest.rejected),
            "filter": dict(self.estimator.counters),
        }

    def close(self) -> None:
        if getattr(self, "_closed", False):
            return
        self._closed = True
        try:
            if self.log is not None:
                self.log.write(
                    "/state",
                    self._t(),
                    {
                        "state": "closed",
                        "previous": self.state,
                        "reason": self.status,
                        "n_in": self.link.counters["in"],
                    },
                )
        finally:
            self.link.close()
            if self.log is not None:
                self.log.close()

    def __enter__(self) -> Companion:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


__all__ = ["Companion", "StartCheckError", "Plan"]
