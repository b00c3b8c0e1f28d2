"""The SITL main loop: links in, autopilot + physics + rangefinder, telemetry out, ground truth to a log.

One control period (``SimConfig.period_s``, 0.01 s) is: read and handle every pending message on every link,
run the autopilot inner loops and the physics at the preset's physics step (0.0025 s) with ground contact,
sample the rangefinder when due, then send every message that is due (all of a period's messages to a link go
out as one write: one UDP datagram). ``run()`` repeats it, paced at ``speedup`` x wall time or in lockstep
with the companion.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field

from companion import rangefinders as rangefinder_models
from companion.link.signing import message_allowed as _allowed
from sitl import links as links_mod
from sitl.autopilot import FLAVORS, Autopilot, AutopilotConfig, Codec
from sitl.autopilot import streams as S
from sitl.autopilot.attfault import parse_attitude_fault
from sitl.autopilot.codec import beam_fields, orientation_number
from sitl.autopilot.reboot import parse_reboot
from sitl.clock import Pacer, VirtualClock
from sitl.dynamics import load_preset, make_model, parse_wind
from sitl.lockstep import FREE_RUN_SPEEDUP, Lockstep
from sitl.rangefinder import Rangefinder, RangefinderConfig, parse_beam, sensor_quaternion
from sitl.terrain import extrude, make_field, make_terrain
from sitl.terrain.cover import make_cover
from sitl.truthlog import TruthRow

log = logging.getLogger(__name__)

CRASH_SPEED_MPS = 2.0  # m/s, touching the terrain faster than this is a crash
FACE_PENETRATION_M = 0.1  # m, deeper than one physics step of a landing can reach: a vertical face was hit
CONTACT_EPS_M = 1e-6  # m, at or below the terrain by this much is contact
CLIENT_POLL_S = 0.2  # s wall, how often a wait for a tcpin: client checks for a stop request
_LPN_ID = S.LOCAL_POSITION_NED
_DS_ID = S.DISTANCE_SENSOR
__all__ = ["FREE_RUN_SPEEDUP", "SimConfig", "Simulator", "open_simulator"]


def _no_torque(dt: float, truth) -> tuple[float, float, float]:
    return 0.0, 0.0, 0.0


@dataclass(frozen=True)
class SimConfig:
    out: tuple[str, ...] = ("udpout:127.0.0.1:14550",)  # connection strings, messages go to all
    flavor: str = "ardupilot"  # "ardupilot" | "px4"
    preset: str = "thesis"  # preset name or .toml path
    terrain: str = "step"  # profile name or file:PATH (a CSV profile)
    # the 2-D ground (sitl.terrain.make_field): FAMILY[:K=V,...] or file:PATH.asc|.tif; "" = ``terrain``
    # extruded across ``heading_deg``
    field_spec: str = ""
    heading_deg: float = 0.0  # deg from north toward east: the track a profile (or a family) is laid along
    wind: str = ""  # sitl.dynamics.wind.parse_wind spec, SPEED[@FROM][,dryden][,gust=T+D:AMP]; "" = none
    tilt_deg: float = 45.0  # deg, beam tilt from body down toward forward
    seed: int = 0  # terrain (random) and rangefinder noise seed
    speedup: float = 1.0  # x wall clock; 0 = as fast as possible
    lockstep: bool = False  # advance a period only when the companion answered (or timeout)
    lockstep_timeout_s: float = 0.05  # s wall, wait for the companion per period
    # x wall clock, lockstep only: the pace while free-running (no setpoint stream); > 0, since an unpaced
    # free run floods a companion that only listens (its UDP receive buffer overflows, datagrams are lost)
    free_run_speedup: float = FREE_RUN_SPEEDUP
    duration_s: float | None = None  # s simulated, then stop
    truth_log: str | None = None  # path of the MCAP truth log
    truth_rate_hz: float = 0.0  # Hz, truth log rows; 0 = every physics step (400 Hz)
    physics: str = "planar"  # "planar" | "full"
    start_x: float = 0.0  # m, start position along track
    start_airborne: bool = False  # start armed, in the air, in GUIDED/OFFBOARD, trimmed (the thesis's start)
    start_alt_m: float = 40.0  # m above the terrain at start_x (start_airborne only)
    start_vx_mps: float = 0.0  # m/s along track at the start (start_airborne only)
    thrust_limits: bool = True  # False: research option, the plant applies any thrust (negative too)
    noise: str = "uniform"  # "uniform" | "gaussian" | "none"
    noise_m: float = 0.5  # m, uniform half-width or gaussian sigma
    dropout: float = 0.0  # probability of a dropped return
    spike: float = 0.0  # probability of an outlier
    range_min_m: float = 0.2  # m
    range_max_m: float = 70.0  # m
    rate_hz: float = 100.0  # Hz, rangefinder sample rate
    orientation: str = "custom"  # "custom" (quaternion) | "pitch270" (enum only)
    no_return_cm: int | None = None  # DISTANCE_SENSOR current_distance of "no return"; None: max + 1
    sysid: int = 1  # MAVLink system id of the vehicle
    ekf_delay_s: float = 1.0  # s simulated before the position estimate is good (arming allowed)
    period_s: float = 0.01  # s, control period (message handling and telemetry granularity)
    terrain_params: dict = field(default_factory=dict)  # overrides for the profile's parameters
    streams_until_asked: bool = False  # ArduPilot flavor: only HEARTBEAT until a client asks (ArduCopter)
    hover_param_scale: float = 1.0  # the hover throttle parameter reported = the true hover x this
    rf_faults: tuple[str, ...] = ()  # rangefinder faults, KIND@START+DUR[:VALUE] (sitl.rangefinder.faults)
    reboot: str = ""  # autopilot reboot mid-flight, T[+D] s (sitl.autopilot.reboot); "" = none
    attitude_fault: str = ""  # attitude targets not followed, KIND@T[+D] (sitl.autopilot.attfault); "" = none
    # a real sensor of companion.rangefinders (docs/rangefinders.md): its range, rate, noise, resolution,
    # beam cone and (ArduPilot flavor) no-return value replace range_min_m/range_max_m/rate_hz/noise/noise_m/
    # no_return_cm; "" = the ideal beam those describe
    rangefinder: str = ""
    # more rangefinders, each MODEL@TILT_DEG (sitl.rangefinder.parse_beam; e.g. "tfmini-s@0" straight down):
    # DISTANCE_SENSOR id 1, 2, ... with the model's limits, rate and no-return and its own quaternion, sent
    # with every reading; the truth log and SYS_STATUS follow the main one (id 0)
    extra_beams: tuple[str, ...] = ()
    # what covers the ground (sitl.terrain.cover, docs/surfaces.md): a canopy FAMILY[:K=V,...] ("" =
    # bare), water ponds[:K=V,...] ("" = none), dust or spray bursts START+DUR[:P]; all empty = today's world
    cover: str = ""
    water: str = ""
    dust: tuple[str, ...] = ()


class Simulator:
    """One simulated vehicle. ``links`` are pymavlink ``mavfile``s (or in-memory pipe ends)."""

    def __init__(
        self,
        cfg: SimConfig,
        links: list,
        truth_log_path: str | None = None,
        wall=time.monotonic,
        sleep=time.sleep,
    ):
        """``wall``/``sleep``: the wall clock and sleep of pacing and lockstep (tests inject them)."""
        if cfg.flavor not in FLAVORS:
            raise ValueError(f"unknown flavor {cfg.flavor!r}; choose one of: {', '.join(FLAVORS)}")
        if cfg.lockstep and not (math.isfinite(cfg.free_run_speedup) and cfg.free_run_speedup > 0):
            raise ValueError(
                f"free_run_speedup must be > 0 in lockstep, got {cfg.free_run_speedup} (an unpaced free run "
                "would flood a listening companion's UDP receive buffer and lose datagrams)"
            )
        self.cfg = cfg
        self.links = list(links)
        self.preset = load_preset(cfg.preset)
        if not math.isfinite(cfg.heading_deg):
            raise ValueError(f"heading_deg must be finite, got {cfg.heading_deg}")
        if cfg.heading_deg and cfg.physics == "planar":
            raise ValueError("a heading needs the full physics (the planar model flies along north only)")
        # the ground, a Field: height(x, y) and the beam's cast (sitl.terrain.field)
        if cfg.field_spec:
            self.terrain = make_field(cfg.field_spec, cfg.seed, cfg.heading_deg, **cfg.terrain_params)
        else:  # the profile laid along the heading: at 0, today's world exactly
            profile = make_terrain(cfg.terrain, seed=cfg.seed, **cfg.terrain_params)
            self.terrain = extrude(profile, cfg.heading_deg)
        self.cover = make_cover(self.terrain, cfg.cover, cfg.water, cfg.dust, cfg.seed, cfg.heading_deg)
        self.wind = parse_wind(cfg.wind, cfg.seed) if cfg.wind else None
        sensor = rangefinder_models.get(cfg.rangefinder) if cfg.rangefinder else None
        self.rf_cfg = RangefinderConfig(
            tilt_rad=math.radians(cfg.tilt_deg),
            min_m=cfg.range_min_m if sensor is None else sensor.min_m,
            max_m=cfg.range_max_m if sensor is None else sensor.max_m,
            rate_hz=cfg.rate_hz if sensor is None else sensor.rate_hz,
            noise=cfg.noise if sensor is None else "none",  # a model draws its own (covariance 0, unknown)
            noise_m=cfg.noise_m if sensor is None else 0.0,
            dropout_prob=cfg.dropout,
            spike_prob=cfg.spike,
            orientation=cfg.orientation,
            model=cfg.rangefinder,
        )
        no_return_cm = cfg.no_return_cm
        if sensor is not None and no_return_cm is None and cfg.flavor == "ardupilot":
            no_return_cm = sensor.no_return_cm()  # what ArduPilot's driver makes of the sensor's no return
        self.rangefinder = Rangefinder(self.rf_cfg, seed=cfg.seed, faults=cfg.rf_faults, cover=self.cover)
        ground = self.terrain.height(cfg.start_x, 0.0)
        self.model = make_model(
            cfg.physics,
            self.preset,
            x=cfg.start_x,
            alt=ground,
            wind=self.wind,
            thrust_limits=cfg.thrust_limits,
        )
        if cfg.heading_deg:  # facing the track (the full model: the planar one refused a heading above)
            st = self.model.state
            self.model.state = (*st[:8], math.radians(cfg.heading_deg), *st[9:])
        if cfg.start_airborne:
            if not (math.isfinite(cfg.start_alt_m) and cfg.start_alt_m > 0):
                raise ValueError(f"start_alt_m must be > 0 above the terrain, got {cfg.start_alt_m}")
            self.model.trim(ground + cfg.start_alt_m, cfg.start_vx_mps)
        self.dt = self.preset.physics_dt_s
        self.substeps = max(1, round(cfg.period_s / self.dt))
        if not (math.isfinite(cfg.truth_rate_hz) and cfg.truth_rate_hz >= 0):
            raise ValueError(f"truth_rate_hz must be >= 0, got {cfg.truth_rate_hz}")
        # physics steps per truth row (the log is the in-process flight's main cost after the companion)
        self._truth_every = max(1, round(1.0 / (cfg.truth_rate_hz * self.dt))) if cfg.truth_rate_hz else 1
        self._truth_n = 0
        self._truth_rows: list[TruthRow] = []  # this period's truth rows, written after its messages
        self.period_dt = self.substeps * self.dt  # s, the control period actually run
        self.clock = VirtualClock(self.dt)
        self.reboot = parse_reboot(cfg.reboot) if cfg.reboot else None
        self.att_fault = parse_attitude_fault(cfg.attitude_fault) if cfg.attitude_fault else None
        self._att_fault_on = False
        self.boot_t = 0.0  # s simulated time of the autopilot's boot (its time_boot_ms counts from here)
        self._back_at: float | None = None  # s simulated time the rebooting autopilot is back
        self._was = (False, "")  # (armed, mode) at the reset: what ArduPilot's persistent data keeps
        self._ap_cfg = AutopilotConfig(
            sysid=cfg.sysid,
            ekf_delay_s=cfg.ekf_delay_s,
            home_alt_m=ground,
            home_x_m=cfg.start_x,
            rangefinder_min_m=self.rf_cfg.min_m,
            rangefinder_max_m=self.rf_cfg.max_m,
            rangefinder_orient=orientation_number(cfg.orientation),
            rangefinder_rate_hz=self.rf_cfg.rate_hz,
            period_s=self.period_dt,
            attitude_thrust_clamp=cfg.thrust_limits,
            streams_until_asked=cfg.streams_until_asked,
            hover_param_scale=cfg.hover_param_scale,
            six_dof=cfg.physics == "full",
        )
        self.autopilot = self._boot()
        self.codec = Codec(
            self.autopilot,
            cfg.sysid,
            self.rf_cfg,
            sensor_quaternion(self.rf_cfg.tilt_rad),
            no_return_cm=no_return_cm,
        )
        self.extra = [self._extra_beam(i, spec) for i, spec in enumerate(cfg.extra_beams, start=1)]
        self._extra_new: list = []  # (BeamFields, Reading) of the other beams since the last emit
        self._extra_latest: dict = {}  # sensor id -> (BeamFields, its latest Reading)
        self.truth = self.model.truth
        self.terrain_h = ground
        self.landed = not cfg.start_airborne
        if cfg.start_airborne:
            self.autopilot.start_in_air(0.0, self.truth)
        self.crashed = False
        self.reading = None  # latest rangefinder Reading
        self._new_readings: list = []
        self.period = 0
        self.pacer = Pacer(0.0 if cfg.lockstep else cfg.speedup, wall=wall, sleep=sleep)
        self.lockstep = Lockstep(cfg.lockstep_timeout_s, cfg.free_run_speedup, wall=wall, sleep=sleep)
        path = truth_log_path if truth_log_path is not None else cfg.truth_log
        self.truth_log = None
        if path:
            from sitl.truthlog import TruthLog

            self.truth_log = TruthLog(path, cfg.flavor, covered=self.cover is not None)
        self._stats = {
            "periods": 0,
            "physics_steps": 0,
            "crashes": 0,
            "messages_out": 0,
            "bytes_out": 0,
            "foreign_source": 0,
            "reboots": 0,
            "dropped_while_rebooting": 0,
        }
        self.signer = None  # sitl.signing.FrameSigner when a signing key is set
        self.allow_sources = ()  # (sysid, compid | None) whose messages are handled; () = all
        self.closed = False

    def _boot(self) -> Autopilot:
        """A booted autopilot: the flavor's boot state, streams and parameters."""
        ap = Autopilot(FLAVORS[self.cfg.flavor], self.preset, self._ap_cfg)
        if self.cfg.lockstep:
            # every period sends the report a lockstep peer answers, from the first one on: whatever the
            # peer sends because of period k then arrives before its answer, so no message lands in a
            # period that nobody waited for (before a 100 Hz request, a 50 Hz default left every other
            # period unsynchronised, and a two-process airborne start was not reproducible)
            ap.streams.set_default(S.LOCAL_POSITION_NED, 1.0 / self.period_dt)
        return ap

    def _rebooting(self, t: float) -> bool:
        """Whether the autopilot is down at ``t`` (``sitl.autopilot.reboot``): starts and ends the reset."""
        rb = self.reboot
        if rb is None:
            return False
        if self._back_at is None:
            if t < rb.at_s - 1e-9:
                return False
            self._back_at = t + rb.gap_s
            self._stats["reboots"] += 1
            log.warning("autopilot reset at t=%.2f s: silent for %.2f s", t, rb.gap_s)
            self._fault(t, "start")
            self._was = (self.autopilot.armed, self.autopilot.mode.name)
            self.boot_t = t  # the new boot's clock counts from the reset
        if t < self._back_at - 1e-9:
            return True
        # back: a new boot
        old = self.autopilot
        ap = self._boot()
        ap.params.update(old.params)  # stored parameters survive (both autopilots save a PARAM_SET)
        ap.home_x, ap.home_alt = old.home_x, old.home_alt  # ArduPilot keeps home in its backup registers
        ap.boot_after_reset(t - self.boot_t, self.truth, *self._was, landed=self.landed)
        self.autopilot = self.codec.ap = ap
        self.codec.boot_t = self.boot_t
        self.codec.mav.seq = 0
        self.lockstep.await_ms = self.lockstep.answered_ms = -1  # the new boot's stamps start again
        self._new_readings.clear()
        self._fault(t, "end")
        log.warning(
            "autopilot back at t=%.2f s (%s, %s)", t, ap.mode.name, "armed" if ap.armed else "disarmed"
        )
        self.reboot = None
        return False

    def _attitude_fault(self, t: float) -> None:
        """The attitude fault (``sitl.autopilot.attfault``) on or off at ``t``, on the truth log."""
        on = self.att_fault.active(t)
        self.autopilot.attitude_frozen = on
        if on != self._att_fault_on:
            self._att_fault_on = on
            log.warning("attitude fault %s at t=%.2f s", "start" if on else "end", t)
            if self.truth_log is not None:
                self.truth_log.fault(t, "start" if on else "end", "attitude", self.att_fault.spec())

    def _fault(self, t: float, phase: str) -> None:
        if self.truth_log is not None:
            self.truth_log.fault(t, phase, "reboot", self.cfg.reboot)

    # -------------------------------------------------------------- properties
    @property
    def t(self) -> float:
        return self.clock.t

    @property
    def armed(self) -> bool:
        return self.autopilot.armed

    @property
    def mode_name(self) -> str:
        return self.autopilot.mode_name

    @property
    def waiting(self) -> bool:
        """Blocked waiting for the lockstep answer (a SIGTERM may interrupt that wait, not a log write)."""
        return self.lockstep.waiting

    @property
    def stats(self) -> dict:
        out = dict(self._stats)
        out["lockstep_timeouts"] = self.lockstep.timeouts
        out.update(self.codec.stats)
        out.update(self.autopilot.stats)
        return out

    def _extra_beam(self, i: int, spec: str):
        """(Rangefinder, BeamFields) of the ``i``-th other beam (DISTANCE_SENSOR id ``i``), seeded apart."""
        name, tilt_deg = parse_beam(spec)
        sensor = rangefinder_models.get(name)
        rc = RangefinderConfig(
            tilt_rad=math.radians(tilt_deg), min_m=sensor.min_m, max_m=sensor.max_m, rate_hz=sensor.rate_hz,
            noise="none", noise_m=0.0, dropout_prob=self.cfg.dropout, spike_prob=self.cfg.spike, model=name,
        )  # fmt: skip
        no_return = sensor.no_return_cm() if self.cfg.flavor == "ardupilot" else None
        fields = beam_fields(rc, sensor_quaternion(rc.tilt_rad), no_return, sensor_id=i)
        cover = None if self.cover is None else self.cover.for_beam(i)  # its own stream of choices
        return Rangefinder(rc, seed=[self.cfg.seed, i], cover=cover), fields

    # -------------------------------------------------------------- one period
    def step_period(self) -> None:
        """Advance one control period (see the module docstring)."""
        t = self.clock.t
        down = self._rebooting(t)
        ap = self.autopilot
        ta = t - self.boot_t  # the autopilot's time since boot
        model, terrain, rf = self.model, self.terrain, self.rangefinder
        dt = self.dt
        tlog = self.truth_log
        every, n = self._truth_every, self._truth_n
        truth = self.truth
        if down:  # a flight controller in reset: reads nothing, drives no motor
            self._stats["dropped_while_rebooting"] += sum(
                1 for link in self.links for _ in links_mod.drain(link)
            )
            u, attitude = 0.0, _no_torque
        else:
            if self.att_fault is not None:
                self._attitude_fault(t)
            self.lockstep.got_answer = self._handle_input(ta)
            ap.reading = self.reading  # AUTO's surface tracking reads the rangefinder
            u, _ = ap.update(ta, self.period_dt, truth, self.landed)
            attitude = ap.attitude
        step, height, due = model.step, terrain.height, rf.due
        row = None if tlog is None else tlog.write
        rows = self._truth_rows
        cover = self.cover
        clock = self.clock
        h = self.terrain_h
        for _ in range(self.substeps):
            tr, tp, ty = attitude(dt, truth)
            step(dt, u, tr, tp, ty)
            t = clock.advance()
            truth = model.truth
            h = height(truth.x, truth.y)
            if truth.alt <= h + CONTACT_EPS_M:
                self._contact(t, truth, h)
                truth = model.truth
            else:
                self.landed = False
            if due(t):
                self.reading = rf.sample(t, truth, terrain)
                self._new_readings.append(self.reading)
            if self.extra:
                for erf, fields in self.extra:
                    if erf.due(t):
                        got = (fields, erf.sample(t, truth, terrain))
                        self._extra_new.append(got)
                        self._extra_latest[fields.sensor_id] = got
            n += 1
            if n >= every and row is not None:
                n = 0
                r = self.reading
                rows.append(TruthRow.of(t, truth, h, r, ap.armed, ap.mode.name, self.crashed, model.wind))
                if cover is not None:  # the canopy's top under the vehicle and what the beam returned from
                    rows[-1] = rows[-1].covered(cover.top_at(truth.x, truth.y))
        if rf.faults is not None and rf.faults.events:  # each fault's start and end, in the truth log
            if tlog is not None:
                for ev in rf.faults.events:
                    tlog.fault(*ev)
            rf.faults.events.clear()
        self.terrain_h = h
        self._truth_n = n
        self.truth = truth
        self._stats["physics_steps"] += self.substeps
        if down:
            self._new_readings.clear()
            self._extra_new.clear()
        else:
            self._emit(t - self.boot_t)
        # the truth rows are written after the period's messages went out: over a link the companion
        # computes its answer meanwhile
        for r in rows:
            row(r)
        rows.clear()
        self.period += 1
        self._stats["periods"] += 1

    def _contact(self, t: float, truth, h: float) -> None:
        speed = (
            math.hypot(truth.vx, truth.vz_up)
            if truth.vy == 0.0
            else math.hypot(truth.vx, truth.vy, truth.vz_up)
        )
        depth = h - truth.alt
        if speed > CRASH_SPEED_MPS or depth > FACE_PENETRATION_M:
            if not self.crashed or self.autopilot.armed:
                log.warning(
                    "crash at t=%.2f s x=%.2f m y=%.2f m: speed %.1f m/s, %.2f m into the terrain",
                    t,
                    truth.x,
                    truth.y,
                    speed,
                    depth,
                )
                self._stats["crashes"] += 1
                self.autopilot.on_crash(t - self.boot_t)
            self.crashed = True
        self.model.set_ground(h)
        self.landed = True

    def _handle_input(self, t: float) -> bool:
        """Handle every pending message; returns whether a lockstep answer arrived (``Lockstep.note``:
        only answers end a lockstep free-run, so a client that heartbeats every period does not make
        every period wait for a timeout)."""
        answered = False
        note = self.lockstep.note
        allow = self.allow_sources
        for link in self.links:
            for msg in links_mod.drain(link):
                if allow and not _allowed(msg, allow):  # not on the allow-list: ignored, counted
                    self._stats["foreign_source"] += 1
                    continue
                self.codec.handle(msg, t)
                if note(msg):
                    answered = True
        return answered

    def _emit(self, t: float) -> None:
        codec, ap = self.codec, self.autopilot
        truth, reading = self.truth, self.reading
        out = codec.flush_outbox(t, truth, reading)
        for mid in ap.streams.due(self.period):
            if mid == _LPN_ID:
                self.lockstep.reported(int(t * 1000.0))  # the codec's stamp: a setpoint this new answers it
            b = codec.encode(mid, t, truth, reading)
            if b is not None:
                out.append(b)
                if (
                    mid == _DS_ID and self._extra_latest
                ):  # every instance, as GCS_MAVLINK::send_distance_sensor
                    out.extend(codec.encode_distance(r, f) for f, r in self._extra_latest.values())
        if self._new_readings:
            if ap.streams.distance_per_reading:
                out.extend(codec.encode_distance(r) for r in self._new_readings)
            self._new_readings.clear()
        if self._extra_new:
            if ap.streams.distance_per_reading:
                out.extend(codec.encode_distance(r, fields) for fields, r in self._extra_new)
            self._extra_new.clear()
        if not out:
            return
        if self.signer is not None:  # sitl.signing.enable: MAVLink 2 signing of every frame sent
            out = self.signer.sign_all(out)
        buf = b"".join(out)
        for link in self.links:
            try:
                link.write(buf)
            except OSError as e:  # a peer went away; keep flying for the others
                log.debug("write failed on %s: %s", getattr(link, "address", link), e)
        self._stats["messages_out"] += len(out)
        self._stats["bytes_out"] += len(buf)

    # -------------------------------------------------------------- loop
    def wait_for_peer(self) -> None:
        """Lockstep: block until the last LOCAL_POSITION_NED is answered (``sitl.lockstep``)."""
        self.lockstep.wait(self.clock.t, self.links, self._handle_input_now)

    def _handle_input_now(self, t: float) -> bool:
        """``_handle_input`` at simulated time ``t``, in the autopilot's time (nothing while it reboots)."""
        if self._back_at is not None and self.reboot is not None:
            self._stats["dropped_while_rebooting"] += sum(
                1 for link in self.links for _ in links_mod.drain(link)
            )
            return False
        return self._handle_input(t - self.boot_t)

    def wait_for_clients(self, stop=None, poll_s: float = CLIENT_POLL_S) -> bool:
        """Before the clock starts: block until a client is connected to every ``tcpin:`` link, as
        ArduPilot SITL waits on 5760 ("Waiting for connection"), so neither a lockstep companion nor a
        ground station misses the start. False if ``stop()`` asked to stop first."""
        waiting = links_mod.waiting_for_client(self.links)
        if waiting:
            log.warning("waiting for a connection on %s", ", ".join(link.address for link in waiting))
        while waiting:
            if stop is not None and stop():
                return False
            links_mod.wait_readable(waiting, poll_s)  # a listening socket is readable on a connection
            waiting = links_mod.waiting_for_client(waiting)
        return True

    def run(self, duration_s: float | None = None, stop=None) -> None:
        """Loop for ``duration_s`` simulated seconds (None: the config's, or forever) or until ``stop()``;
        the clock starts once every ``tcpin:`` link has a client."""
        if not self.wait_for_clients(stop):
            return
        duration = self.cfg.duration_s if duration_s is None else duration_s
        end_t = math.inf if duration is None else self.t + duration
        lockstep = self.cfg.lockstep
        self.pacer.reset(self.t)
        while self.t < end_t - 1e-9:
            self.step_period()
            if lockstep:
                self.wait_for_peer()
            else:
                self.pacer.wait_until(self.t)
            if stop is not None and stop():
                break

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        if self.truth_log is not None:
            self.truth_log.close()
        for link in self.links:
            try:
                link.close()
            except Exception:  # closing must not mask the reason we are shutting down
                log.debug("closing link failed", exc_info=True)

    def __enter__(self) -> Simulator:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def open_simulator(cfg: SimConfig) -> Simulator:
    """Open every ``cfg.out`` link and build the simulator (the CLI's entry)."""
    opened = []
    try:
        for conn in cfg.out:
            opened.append(links_mod.open_link(conn, cfg.sysid, 1))
        return Simulator(cfg, opened)
    except Exception:
        for link in opened:
            link.close()
        raise
