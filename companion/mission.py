"""The mission state machine: when to take off, engage, hand back, hold, give up.

States::

    waiting_autopilot -> [auto take-off: takeoff] -> waiting_for_pilot -> engaged -> holding -> done
    engaged --(pilot changes mode / disarms)--> waiting_for_pilot   (hand back: stop sending)
    engaged --(stale data)--> stale --(fresh data for reengage_s)--> engaged
    engaged --(safety hold/land)--> failsafe -> done
    any --(no heartbeat 3 s)--> link_lost --(heartbeat)--> waiting_autopilot
    any --(reboot: time_boot_ms back)--> waiting_autopilot (decides on the new boot's first heartbeat)
    waiting_autopilot --(took off or engaged before; now not in GUIDED/OFFBOARD)--> waiting_for_pilot
    error (a refused take-off step, GUID_OPTIONS not settable): done, ``status`` says why
    any --(leave: the run ends, however)--> leaving -> left   (:meth:`Mission.leave`)

Leaving (every exit: done, Ctrl-C, SIGTERM, --max-wall, a fatal error, a link loss): if the companion
still has the vehicle (armed in GUIDED/OFFBOARD after it engaged or took off) it asks for the hold that
holds without a pilot (``Snapshot.hold``: ``companion.handover``), answering every position report with
"hold here" meanwhile, and waits for the heartbeat to show it; a vehicle a pilot (or the autopilot's
failsafe) has put in another mode is left alone. Then every parameter it changed (GUID_OPTIONS) goes
back to the value first read, if it is still the one the companion set. ``left`` is one line of what
took and what did not, ``left_ok`` whether the vehicle is held (or needed no hold) and the parameters
are back. The caller bounds the time (:meth:`Mission.leave_timeout`).

Live, ``waiting_autopilot`` first reads the autopilot's calibration parameters (hover throttle, tilt
and climb limits: ``companion.control.calibration``; each read times out after ``CAL_TRIES`` tries, its
number then comes from the airframe file) and, in attitude mode, its hold time; then a
:class:`Calibrate` action carries what was read and the bounded-authority band (narrowed to the hold
time when the config left it to the airframe). Nothing is taken off or engaged before that.

The machine does no I/O: it reads a :class:`Snapshot` of what the link and the stages know and answers
with :class:`Action` values (announce a state, set a mode, arm, take off, set a parameter's bits,
reset the stages). Whoever runs an action that starts an operation hands the operation back with
:meth:`Mission.started`; the machine watches it in the next snapshots. Without auto take-off it never
arms or takes off: it waits for the pilot to put the vehicle in GUIDED (ArduPilot) / OFFBOARD (PX4)
in the air. PX4 refuses OFFBOARD without a setpoint stream, so on PX4 it streams "hold here" setpoints
while it waits (:meth:`Mission.on_position`).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from companion.config import CompanionConfig
from companion.control.calibration import PARAMS as CAL_PARAMS
from companion.control.calibration import param_names
from companion.link.connection import LinkState
from companion.link.encode import GUID_OPTIONS_THRUST_BIT, INTENT_MODES, Flavor, mavlink
from companion.messages import CommandMode, Position
from companion.policy import Engagement, LivePolicy
from companion.safety.authority import narrowed_band
from companion.track import wrap_pi

MAV_LANDED_STATE_IN_AIR = 2
IN_AIR_ALT_M = 1.0  # without EXTENDED_SYS_STATE: "in the air" = this far above the origin
TAKEOFF_VZ_TOL_MPS = 0.5  # m/s, the take-off is done only once the climb has stopped
TAKEOFF_TOL_M = 1.0  # take-off done within this of the take-off altitude
TAKEOFF_CLIMB_M = 0.5  # m, the climb a take-off must show within [mission] takeoff_check_s
PX4_PRESTREAM_S = 0.5  # stream setpoints this long (autopilot time) before asking for OFFBOARD
PX4_MIN_STREAM_HZ = 2.0
STALE_MEMORY_S = 30.0  # s of autopilot time: stale episodes this recent make re-engaging wait longer
STALE_BACKOFF_MAX = 4  # at most 2**4 x reengage_s
# a route's corner: the vehicle holds the corner at the altitude it reached it with until it faces the new leg
# this closely (the beam looks along the leg then); yawing in place it looked aside, saw nothing of the leg,
# and the envelope planner climbed at its limit meanwhile (5.6 m in 2.5 s on the survey flight)
TURN_ALIGN_RAD = 0.26  # 15 deg
# ... and (position output) until it is this close to the new leg's line and its speed across it below
# TURN_CROSS_MPS: turned before the corner (companion.pipeline.Pipeline._turn_early) it arrives at the corner
# speed across the new leg; released at once it overshot the new line by 1.4 m in the survey's crosswind and
# flew the line 0.3 m off (the hold used to settle it while it yawed); attitude output, which turns at the
# corner, is held to the same since its sweep (below)
TURN_CROSS_M = 0.5
TURN_CROSS_MPS = 0.3
# ... and (attitude output, which turns at the corner: an attitude target's pitch and roll are about its
# yaw) at the start of a leg shorter than the beam's reach ``clearance tan(tilt)`` (a survey's connector)
# it first looks toward the point of the leg after it at that reach (the sweep), to within TURN_SWEEP_RAD,
# then faces its own leg: the beam's free space then bounds that next leg's first metres from this corner,
# far lower than from its own corner, where they lie under the beam within ``min_clearance`` of the
# vehicle's height and the envelope planner crept over them for 20 s and more (docs/missions.md)
TURN_SWEEP_RAD = 0.1

INFO, WARNING = mavlink.MAV_SEVERITY_INFO, mavlink.MAV_SEVERITY_WARNING
ERROR, CRITICAL = mavlink.MAV_SEVERITY_ERROR, mavlink.MAV_SEVERITY_CRITICAL


class State(enum.StrEnum):
    CONNECTING = "connecting"
    WAITING_AUTOPILOT = "waiting_autopilot"
    TAKEOFF = "takeoff"
    WAITING_FOR_PILOT = "waiting_for_pilot"
    ENGAGED = "engaged"
    STALE = "stale"  # data too old to command attitude: the autopilot holds until fresh data
    HOLDING = "holding"
    FAILSAFE = "failsafe"
    LINK_LOST = "link_lost"
    DONE = "done"
    ERROR = "error"
    LEAVING = "leaving"  # the run ends: the hold asked for, the parameters restored
    LEFT = "left"


FLYING = (State.ENGAGED, State.HOLDING, State.FAILSAFE)  # the plan is streamed
OVER = (State.DONE, State.ERROR, State.LEAVING, State.LEFT)


class Output(enum.Enum):
    """What one position report is answered with."""

    IDLE = "idle"  # nothing due (lockstep: a TIMESYNC tick)
    HOLD_HERE = "hold_here"  # a position setpoint holding ``alt`` at ``x`` (take-off, pre-streaming, stale)
    CYCLE = "cycle"  # a control cycle


@dataclass(frozen=True, slots=True)
class Answer:
    output: Output
    alt: float = 0.0  # m, HOLD_HERE
    x: float = 0.0  # m, HOLD_HERE (along track)
    y: float | None = None  # m, HOLD_HERE cross-track; None = the mission's line (y_hold)
    yaw: float | None = None  # rad from north, HOLD_HERE; None = the track's heading


@dataclass(frozen=True, slots=True)
class Freshness:
    """The safety's verdict on the state being answered (:mod:`companion.safety.freshness`)."""

    stale: str | None = None  # why it is stale, None = fresh
    fresh_for_s: float = 0.0  # s of fresh data without a break


@dataclass(frozen=True, slots=True)
class Snapshot:
    """What the mission decides on; the app builds one from the link and the stages."""

    t: float | None = None  # autopilot time (s)
    flavor: Flavor | None = None
    mode: str = "UNKNOWN"
    offboard: bool = False  # in the flavor's offboard mode (GUIDED / OFFBOARD)
    armed: bool = False
    landed_state: int | None = None
    link: LinkState = LinkState.WAITING_AUTOPILOT
    n_in: int = 0  # inbound messages handled
    pos: Position | None = None
    ned: tuple[float, float] | None = None  # LOCAL_NED (north, east) of ``pos``, with a route (else None)
    have_attitude: bool = False
    yaw: float | None = None  # rad, the newest attitude's yaw relative to the track (with a route; else None)
    silent_s: float = 0.0  # autopilot time since the companion's last answer (s)
    hold: str | None = None  # the hold that holds without a pilot (companion.handover); None: the flavor's
    hold_why: str = ""  # why that hold

    @property
    def px4(self) -> bool:
        return self.flavor is not None and self.flavor is not Flavor.ARDUPILOT

    @property
    def in_air(self) -> bool:
        if self.landed_state:  # 0 = undefined
            return self.landed_state == MAV_LANDED_STATE_IN_AIR
        return self.pos is not None and self.pos.alt > IN_AIR_ALT_M

    def intent_mode(self, intent: str) -> str:
        if intent == "hold" and self.hold is not None:
            return self.hold
        return INTENT_MODES[self.flavor or Flavor.GENERIC][intent]

    def hold_text(self) -> str:
        """The hold asked for, with why (``"BRAKE (no RC input: ...)"``)."""
        hold = self.intent_mode("hold")
        return f"{hold} ({self.hold_why})" if self.hold_why else hold


# --- actions --------------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class Announce:
    """A state change: log it (/state, /events) and say it (STATUSTEXT)."""

    state: State
    previous: State
    reason: str
    severity: int = INFO


@dataclass(frozen=True, slots=True)
class SetMode:
    mode: str
    slot: str


@dataclass(frozen=True, slots=True)
class Arm:
    slot: str


@dataclass(frozen=True, slots=True)
class TakeOff:
    alt_m: float
    slot: str


@dataclass(frozen=True, slots=True)
class EnsureParamBits:
    param: str
    mask: int
    slot: str


@dataclass(frozen=True, slots=True)
class ReadParam:
    param: str
    slot: str
    tries: int | None = None  # PARAM_REQUEST_READ attempts (2 heartbeats apart); None = the link's default


@dataclass(frozen=True, slots=True)
class Calibrate:
    """Calibrate the vehicle model from the autopilot's parameters (``companion.control.calibration``):
    ``params`` the values read, ``unread`` why the others were not (they come from the airframe file)."""

    flavor: str
    params: dict[str, float]
    unread: dict[str, str]
    band: tuple[float, float]  # m/s^2 (up, down): the bounded-authority band flown
    band_note: str = ""  # why the band is not the config's (narrowed to the autopilot's hold time)
    hold_s: float | None = None  # s the autopilot flies a held target (GUID_TIMEOUT / COM_OF_LOSS_T read)


@dataclass(frozen=True, slots=True)
class ResetStages:
    """Planner, controller and safety start over (engagement)."""


@dataclass(frozen=True, slots=True)
class RestoreParam:
    """Put ``param`` back to ``value`` if it is still ``expect`` (what the companion set)."""

    param: str
    expect: int
    value: int
    slot: str


@dataclass(frozen=True, slots=True)
class SetTrack:
    """A route's next leg (:mod:`companion.route`): the stages fly ``track`` from now on
    (:meth:`companion.pipeline.Pipeline.set_track`); ``seq`` the mission item it flies to (MISSION_CURRENT),
    ``leg`` / ``legs`` its number and how many the route has left at engagement."""

    track: object  # companion.track.TrackFrame
    seq: int
    total: int
    leg: int
    legs: int
    length_m: float
    next_heading_rad: float | None = None  # the heading of the leg after this one (None: the last)
    swept: bool = False  # attitude output: the beam swept this leg's first metres from the last leg's start


Action = (
    Announce | SetMode | Arm | TakeOff | EnsureParamBits | ReadParam | Calibrate | ResetStages | RestoreParam
    | SetTrack
)  # fmt: skip
# how long each flavor flies a held setpoint before its own failsafe (attitude mode checks them)
HOLD_PARAMS = {Flavor.ARDUPILOT: ("GUID_TIMEOUT",), Flavor.PX4: ("COM_OF_LOSS_T", "COM_OBL_RC_ACT")}
PX4_SAFE_LOSS_ACTIONS = {0: "position/return", 3: "return", 4: "land", 5: "hold"}  # COM_OBL_RC_ACT
# operation slots: the take-off / re-engage step, GUID_OPTIONS, the final hold, the stale hold
STEP, GUID, HOLD, STALE_HOLD = "step", "guid", "hold", "stale_hold"
CAL = "cal:"  # + parameter name: the calibration's reads
# PARAM_REQUEST_READ attempts per calibration parameter: 2 heartbeats apart, so an autopilot that does not
# answer one costs about 4 s before it is "not read, from the airframe file"
CAL_TRIES = 2


class Mission:
    def __init__(self, cfg: CompanionConfig, policy: LivePolicy | None = None):
        self.cfg = cfg
        self.policy = policy or LivePolicy()
        self.state = State.CONNECTING
        self.status = "connecting"
        self.done = False
        self.x0 = 0.0  # along-track s at engagement (m, track frame): distance is counted from here
        self.y_hold = 0.0  # cross-track e at engagement (m, track frame): the line flown
        self.engaged_t: float | None = None  # autopilot time of the first engagement (s)
        self._ops: dict[str, object] = {}
        self._takeoff_sent = False
        self._took_off = False  # an auto take-off was started (once per run: never a second one)
        self._climb_from: tuple[float, float] | None = None  # (t, alt) the take-off climb is timed from
        self._takeoff_failed = ""  # why the take-off was given up (waiting for the land request's verdict)
        self._stream_since: float | None = None
        self._stream_count = 0
        self._failsafe_reason = ""
        self.failsafe_where = ""  # how far the mission got when a failsafe ended it ("at 23.4 m of 100 m")
        self.flown = False  # the mission's distance was flown (a hold asked for at its end, not a failsafe)
        self._stale_at: tuple[float, float] = (0.0, 0.0)  # (alt, x) held while stale (position mode)
        self._stale_times: list[float] = []  # autopilot times of the recent stale episodes
        self._calibrated = False  # this autopilot's parameters were read (or not) and calibrated from
        sc = cfg.safety
        self.band = (sc.max_accel_up_mps2, sc.max_accel_down_mps2)  # bounded authority, m/s^2 (up, down)
        self._out: list[Action] = []
        self._hold_why = ""  # why the hold asked for is the one it is (companion.handover)
        self.changed: dict[str, tuple[int, int]] = {}  # parameter -> (value first read, value set)
        self.left = ""  # one line: what the leaving did (the hold, the parameters)
        self.outcome = ""  # the run's own end: ``status`` when leaving began
        self.left_ok = False
        self._leave_at: tuple[float, float] | None = None  # (alt, x) held while leaving
        self._leave_hold = ""  # what became of the hold ("holding in BRAKE (...)", "left alone: ...")
        self._leave_hold_ok = True
        self._restoring = False
        self._held_here = False  # a "hold here" position target went out while leaving
        # a route ([mission] plan): the app sets it once it knows where the waypoints are (companion.route)
        self.route = None  # companion.route.Route
        self.legs: list = []  # the legs left at the last engagement: (track, length, point index)
        self.leg_i = 0  # the leg flown, in ``legs``
        self._next_point = 0  # the route's point flown to (a re-engagement flies on to it)
        self.done_m = 0.0  # m flown on the legs before this one (the mission's distance)
        self.legs_flown = 0
        self._said_no_route = False
        self.turn_alt: float | None = None  # m: holding the corner at this altitude while turning onto a leg
        self.turn_sweep: float | None = (
            None  # rad from the leg's heading: looked toward first (TURN_SWEEP_RAD)
        )
        self._swept_for: int | None = (
            None  # the leg (in ``legs``) whose first metres the last sweep looked at
        )

    # --- entry points ------------------------------------------------------------------------------
    def started(self, action: Action, op) -> None:
        """The operation that ``action`` started (a link Op: ``pending``, ``ok``, ``error``, ``name``)."""
        self._ops[action.slot] = op

    def connected(self, where: str) -> list[Action]:
        self._go(State.WAITING_AUTOPILOT, f"connected on {where}")
        return self._flush()

    def reinit(self, snap: Snapshot) -> list[Action]:
        """A new autopilot or a reboot: operations forgotten; ArduPilot attitude mode checks GUID_OPTIONS.
        While leaving nothing is set up again: the parameters are put back on this boot too."""
        was = self.state
        if was in (State.LEAVING, State.LEFT):
            for slot in [k for k in self._ops if k.startswith("restore:")]:
                del self._ops[slot]
            if was == State.LEAVING:
                self._restoring = False
                self._leave_step(snap)
            return self._flush()
        for slot in [k for k in self._ops if k != HOLD]:
            del self._ops[slot]
        self._stream_since = None
        self._calibrated = False
        if self.policy.talks_to_autopilot and snap.flavor is not None and snap.flavor.value in CAL_PARAMS:
            for name in param_names(snap.flavor.value):
                self._out.append(ReadParam(name, CAL + name, CAL_TRIES))
        if self.policy.talks_to_autopilot and self._attitude:
            if snap.flavor is Flavor.ARDUPILOT:
                # ArduPilot reads SET_ATTITUDE_TARGET thrust as a climb rate unless GUID_OPTIONS bit 3 is set.
                self._out.append(EnsureParamBits("GUID_OPTIONS", GUID_OPTIONS_THRUST_BIT, GUID))
            for name in HOLD_PARAMS.get(snap.flavor, ()):
                self._out.append(ReadParam(name, "param:" + name))
        if was not in (State.CONNECTING, State.WAITING_AUTOPILOT):
            self._go(State.WAITING_AUTOPILOT, "autopilot rebooted: re-initialising")
        return self._flush()

    def on_link(self, snap: Snapshot) -> list[Action]:
        if snap.link == LinkState.LINK_LOST and self.state not in (State.LINK_LOST, *OVER):
            self._go(State.LINK_LOST, "no autopilot heartbeat: stop sending", WARNING)
        elif self.state == State.LINK_LOST and snap.link == LinkState.CONNECTED:
            self._go(State.WAITING_AUTOPILOT, "link regained")
        return self._flush()

    def transition(self, snap: Snapshot) -> list[Action]:
        """One step on a new message."""
        if self.done and self.state != State.LEAVING:
            return []
        st = self.state
        if st in (State.WAITING_AUTOPILOT, State.WAITING_FOR_PILOT):
            rec = self.policy.recorded_engagement(snap.n_in, snap.pos is not None)
            if rec is Engagement.NOW:
                self._engage(snap, "as recorded")
                return self._flush()
            if rec is Engagement.WAIT:
                if st == State.WAITING_AUTOPILOT:
                    self._wait_autopilot(snap)
                return self._flush()
        if st == State.WAITING_AUTOPILOT:
            self._wait_autopilot(snap)
        elif st == State.TAKEOFF:
            self._takeoff_step(snap)
        elif st == State.WAITING_FOR_PILOT:
            if self._pilot_ready(snap) and self.policy.pilot_may_engage:
                self._engage(snap, f"vehicle in {snap.mode}, armed, in the air")
        elif st == State.ENGAGED:
            if not snap.armed:
                self._hand_back("vehicle disarmed")
            elif not snap.offboard and snap.silent_s > self.cfg.safety.stale_s:
                # not the pilot: the autopilot's own failsafe, after the companion went silent
                self._go_stale(
                    snap, f"autopilot switched to {snap.mode} after {snap.silent_s:.2f} s without setpoints"
                )
            elif not snap.offboard:
                self._hand_back(f"pilot switched to {snap.mode}")
        elif st == State.STALE:
            if not snap.armed:
                self._hand_back("vehicle disarmed")
        elif st in (State.HOLDING, State.FAILSAFE):
            op = self._ops.get(HOLD)
            if op is not None and not op.pending:
                if self.policy.hold_confirmed(op):
                    held = f"holding in {snap.mode}" + (f" ({self._hold_why})" if self._hold_why else "")
                    self._go(State.DONE, self._failsafe_reason or held)
                else:
                    self._go(State.DONE, f"{op.name} refused ({op.error}); stopped sending", WARNING)
        elif st == State.LEAVING:
            self._leave_step(snap)
        return self._flush()

    def on_position(self, snap: Snapshot, fresh: Freshness = Freshness()) -> tuple[Answer, list[Action]]:
        """What the newest position report is answered with, given how fresh it is."""
        pos = snap.pos
        if self.state == State.LEAVING:  # "hold here" while the vehicle is still in the offboard mode
            if self._leave_at is None or not snap.offboard or not self.policy.talks_to_autopilot:
                return Answer(Output.IDLE), self._flush()
            if not self._restoring:  # no attitude target flies any more: the parameters may go back
                self._held_here = True
                self._leave_step(snap)
            # the altitude where leaving began, the position reached: a brake, never a way back
            return Answer(Output.HOLD_HERE, self._leave_at[0], pos.x), self._flush()
        if self.state == State.ENGAGED and fresh.stale:
            self._go_stale(snap, fresh.stale)
        elif self.state == State.STALE and not fresh.stale:
            self._stale_step(snap, fresh.fresh_for_s)
        if not self._streaming(snap):
            self._stream_since = None
            return Answer(Output.IDLE), self._flush()
        if self._stream_since is None:
            self._stream_since, self._stream_count = pos.t, 0
        self._stream_count += 1
        if self.state == State.TAKEOFF:
            return Answer(Output.HOLD_HERE, self.cfg.mission.takeoff_alt, pos.x), self._flush()
        if self.state == State.WAITING_FOR_PILOT:
            return Answer(Output.HOLD_HERE, pos.alt, pos.x, pos.y), self._flush()  # here, not on a line
        if self.state == State.STALE:  # position mode: where it was detected; attitude (PX4): here
            alt, x = self._stale_at if not self._attitude else (pos.alt, pos.x)
            return Answer(Output.HOLD_HERE, alt, x), self._flush()
        if self.turn_alt is not None and self.state == State.ENGAGED:
            if self.turn_sweep is not None and snap.yaw is not None:
                if abs(wrap_pi(snap.yaw - self.turn_sweep)) > TURN_SWEEP_RAD:  # the sweep: look there first
                    yaw = self.legs[self.leg_i][0].heading_rad + self.turn_sweep
                    return Answer(Output.HOLD_HERE, self.turn_alt, 0.0, yaw=yaw), self._flush()
                self.turn_sweep = None
            settled = abs(pos.y - self.y_hold) <= TURN_CROSS_M and abs(pos.vy) <= TURN_CROSS_MPS
            if snap.yaw is not None and (abs(snap.yaw) > TURN_ALIGN_RAD or not settled):
                return Answer(Output.HOLD_HERE, self.turn_alt, 0.0), self._flush()  # the leg's start
            self.turn_alt = None
        return Answer(Output.CYCLE), self._flush()

    def after_cycle(self, snap: Snapshot, safety_action: str | None, safety_state: str) -> list[Action]:
        """The cycle's outcome: a safety hold/land request, or the distance flown."""
        pos = snap.pos
        if safety_action in ("hold", "land") and self.state == State.ENGAGED:
            self._failsafe_reason = f"safety {safety_action}: {safety_state}"
            d = self.cfg.mission.distance_m
            if self.route is not None and self.legs:
                self.failsafe_where = f"on leg {self.leg_i + 1} of {len(self.legs)}"
            elif d is not None:
                self.failsafe_where = f"at {pos.x - self.x0:.1f} m of {d:g} m"
            self._request(snap, safety_action)
            self._go(
                State.FAILSAFE,
                f"asking the autopilot for {snap.intent_mode(safety_action)} ({safety_state})",
                CRITICAL,
            )
            return self._flush()
        if self.route is not None:
            if self.state == State.ENGAGED and self.legs and pos.x >= self.legs[self.leg_i][1]:
                self._next_leg(snap)
            return self._flush()
        d = self.cfg.mission.distance_m
        if self.state == State.ENGAGED and d is not None and pos.x - self.x0 >= d:
            self._request(snap, "hold")
            self.flown = True
            self._go(State.HOLDING, f"flew {pos.x - self.x0:.1f} m of {d:g} m; asking for {snap.hold_text()}")
        return self._flush()

    def no_route(self, reason: str) -> list[Action]:
        """The route cannot be had (the download failed, a mission that cannot be flown): the run ends with
        an error (leaving asks for the hold if the companion has the vehicle)."""
        if self.state not in OVER:
            self._go(State.ERROR, reason, ERROR)
        return self._flush()

    def distance(self, pos: Position) -> float:
        """m of the mission flown at ``pos``: along the track from the engagement (a route: the legs done
        plus this one's)."""
        return self.done_m + pos.x - self.x0

    def _next_leg(self, snap: Snapshot) -> None:
        track, length, k = self.legs[self.leg_i]
        self.done_m += length
        self.legs_flown += 1
        self._next_point = k + 1
        if self.leg_i + 1 < len(self.legs):
            self.leg_i += 1
            self._start_leg(snap)
            return
        self._request(snap, "hold")
        self.flown = True
        n = len(self.route.points)
        self._go(
            State.HOLDING,
            f"flew the route's {n} waypoints ({self.done_m:.1f} m); asking for {snap.hold_text()}",
        )

    def _start_leg(self, snap: Snapshot) -> None:
        track, length, k = self.legs[self.leg_i]
        r = self.route
        self.turn_alt = snap.pos.alt if snap.pos is not None else None
        swept, self._swept_for = self._swept_for == self.leg_i, None
        self.turn_sweep = self._sweep() if self._attitude else None
        if self.turn_sweep is not None:
            self._swept_for = self.leg_i + 1
        self.x0 = self.y_hold = 0.0  # a leg's frame starts at its start, on its line
        nxt = self.legs[self.leg_i + 1][0].heading_rad if self.leg_i + 1 < len(self.legs) else None
        self._out.append(
            SetTrack(track, r.seqs[k], r.total, self.leg_i + 1, len(self.legs), length, nxt, swept)
        )

    def _sweep(self) -> float | None:
        """The bearing (rad from this leg's heading) from the leg's start to the point of the next leg at the
        beam's reach ``clearance tan(tilt)`` from there; None when this leg is not shorter than that reach
        (its end is where the beam lands or beyond) or no leg follows. A survey's 6 m connector before a
        line at 90 deg, 10 m above the ground with the 45 deg beam: 8 m along the line, 53 deg past it."""
        if self.leg_i + 1 >= len(self.legs):
            return None
        track, length, _k = self.legs[self.leg_i]
        m = self.cfg.mission
        reach = m.clearance_m * math.tan(m.tilt_rad)
        if not length < reach:
            return None
        rel = wrap_pi(self.legs[self.leg_i + 1][0].heading_rad - track.heading_rad)
        b = length * math.cos(rel)  # the next leg from this one's end (length, 0) along (cos rel, sin rel)
        t = -b + math.sqrt(b * b + reach * reach - length * length)
        return math.atan2(t * math.sin(rel), length + t * math.cos(rel))

    @property
    def failsafe_reason(self) -> str:
        """The safety hold/land that ended the mission ("safety hold: no_ground"), "" when none did."""
        return self._failsafe_reason

    @property
    def holding(self) -> bool:
        """The vehicle waits in place for the autopilot's hold (no forward speed)."""
        return self.state in (State.HOLDING, State.FAILSAFE)

    # --- internals ---------------------------------------------------------------------------------
    def _flush(self) -> list[Action]:
        out, self._out = self._out, []
        return out

    def _go(self, state: State, reason: str, severity: int = INFO) -> None:
        prev, self.state = self.state, state
        self.status = f"{state}: {reason}" if reason else str(state)
        self._out.append(Announce(state, prev, reason, severity))
        if state in OVER:
            self.done = True

    def _pilot_ready(self, snap: Snapshot) -> bool:
        return snap.offboard and snap.armed and snap.in_air

    def _streaming(self, snap: Snapshot) -> bool:
        if self.state in FLYING:
            return True
        if self.state == State.STALE:  # position mode: a hold target; PX4: the stream OFFBOARD needs
            return not self._attitude or (snap.px4 and self.policy.talks_to_autopilot)
        return (
            not self._takeoff_failed
            and snap.px4
            and self.policy.talks_to_autopilot
            and self.state in (State.TAKEOFF, State.WAITING_FOR_PILOT)
        )

    def _wait_autopilot(self, snap: Snapshot) -> None:
        if snap.flavor is None or not snap.have_attitude or snap.pos is None or snap.mode == "UNKNOWN":
            return  # UNKNOWN: no heartbeat of this boot yet (after a reboot the old mode is forgotten)
        guid = self._ops.get(GUID)
        if guid is not None:
            if guid.pending:
                return
            if not guid.ok:
                self._go(
                    State.ERROR,
                    f"attitude mode needs GUID_OPTIONS bit 3 (thrust as thrust): {guid.error}",
                    ERROR,
                )
                return
            if getattr(guid, "changed", False):  # the first value read is kept across reboots
                self.changed.setdefault(guid.param, (guid.before, guid.value))
        if not self._calibration_step(snap):
            return
        if self.policy.talks_to_autopilot and self._attitude and self.cfg.safety.bounded_authority:
            why = self._hold_params_check(snap)
            if why == "pending":
                return
            if why is not None:
                self._go(State.ERROR, f"attitude mode refused: {why}", ERROR)
                return
        if self.policy.may_take_off(bool(self.cfg.mission.auto_takeoff)):
            hold = self._ops.get(HOLD)
            if (self.flown or self._failsafe_reason) and hold is not None and snap.mode == hold.mode:
                # the mission had ended and its hold (or land) was asked for when the link dropped (or the
                # streams stopped): the vehicle is in it -- the hold took, the mission is over as it would
                # have been (the real ArduCopter CI flight of 2026-12-22 waited 240 s "for the pilot")
                self._go(
                    State.DONE,
                    self._failsafe_reason
                    or f"{self._held(hold.mode)}, asked for before the link was interrupted",
                )
            elif self._pilot_ready(snap):
                self._engage(snap, f"already flying in {snap.mode}")
            elif self._took_off or self.engaged_t is not None:
                # the link came back (or the autopilot rebooted) and the vehicle is no longer in the offboard
                # mode: the autopilot's own failsafe or hold, or a pilot, has it -- never taken back by itself
                what = "armed" if snap.armed else "disarmed"
                self._go(
                    State.WAITING_FOR_PILOT,
                    f"the vehicle is in {snap.mode}, {what}: left to the autopilot (never re-taken); waiting "
                    f"for the pilot to switch to {snap.intent_mode('offboard')}",
                    WARNING,
                )
            else:
                self._took_off = True
                self._takeoff_sent = False
                self._climb_from, self._takeoff_failed = None, ""
                self._go(State.TAKEOFF, f"auto take-off to {self.cfg.mission.takeoff_alt:g} m")
                self._takeoff_step(snap)
        else:
            self._go(
                State.WAITING_FOR_PILOT,
                f"waiting for the pilot to switch to {snap.intent_mode('offboard')} in the air "
                "(never arms by itself)",
            )

    def _calibration_step(self, snap: Snapshot) -> bool:
        """Whether the calibration is done. Live, once every calibration read (and, attitude mode, every
        hold-time read) finished: a Calibrate action with what was read (a read that failed or timed out is
        "not read": the airframe file's number) and the bounded-authority band."""
        if self._calibrated or not self.policy.talks_to_autopilot:
            return True
        ops = {slot[len(CAL) :]: op for slot, op in self._ops.items() if slot.startswith(CAL)}
        hold = [op for slot, op in self._ops.items() if slot.startswith("param:")]
        if any(op.pending for op in (*ops.values(), *hold)):
            return False
        self._calibrated = True
        if ops:
            params = {n: op.value for n, op in ops.items() if op.ok}
            unread = {n: op.error or "not answered" for n, op in ops.items() if not op.ok}
            note = self._narrow_band()
            self._out.append(Calibrate(snap.flavor.value, params, unread, self.band, note, self._hold_s()))
        return True

    def _hold_s(self) -> float | None:
        """The autopilot's hold time read (GUID_TIMEOUT / COM_OF_LOSS_T), None when not read."""
        for name in ("GUID_TIMEOUT", "COM_OF_LOSS_T"):
            op = self._ops.get("param:" + name)
            if op is not None and op.ok and op.value > 0:
                return float(op.value)
        return None

    def _narrow_band(self) -> str:
        """A band the config did not set (it came from the airframe) is narrowed to what the autopilot's
        hold time allows: a target held GUID_TIMEOUT / COM_OF_LOSS_T builds at most safe_hold_vz_mps."""
        sc = self.cfg.safety
        derived = all(self.cfg.is_derived("safety", k) for k in ("max_accel_up_mps2", "max_accel_down_mps2"))
        if not (self._attitude and sc.bounded_authority and derived):
            return ""
        for name in ("GUID_TIMEOUT", "COM_OF_LOSS_T"):
            op = self._ops.get("param:" + name)
            if op is None or not op.ok or not op.value > 0:
                continue
            was, self.band = self.band, narrowed_band(self.band, sc.safe_hold_vz_mps, op.value)
            if self.band != was:
                return (
                    f"bounded authority +{self.band[0]:.2f}/-{self.band[1]:.2f} m/s^2, not the airframe's "
                    f"+{was[0]:g}/-{was[1]:g}: a target held {name} {op.value:g} s builds at most "
                    f"{sc.safe_hold_vz_mps:g} m/s"
                )
        return ""

    def _hold_params_check(self, snap: Snapshot) -> str | None:
        """Why a held attitude target could outlive the airframe's safe hold time ("pending": not read)."""
        from companion.safety.authority import hold_check

        values = {}
        for name in HOLD_PARAMS.get(snap.flavor, ()):
            op = self._ops.get("param:" + name)
            if op is None:
                continue
            if op.pending:
                return "pending"
            if not op.ok:
                return f"cannot read {name} ({op.error})"
            values[name] = op.value
        limits = (*self.band, self.cfg.safety.safe_hold_vz_mps)
        for name in ("GUID_TIMEOUT", "COM_OF_LOSS_T"):
            if name in values:
                why = hold_check(values[name], name, *limits)
                if why is not None:
                    return why
        act = values.get("COM_OBL_RC_ACT")
        if act is not None and int(act) not in PX4_SAFE_LOSS_ACTIONS:
            return (
                f"COM_OBL_RC_ACT = {int(act)}: after an offboard loss PX4 would neither hold, land nor "
                "return; set COM_OBL_RC_ACT to 5 (hold) or 4 (land)"
            )
        return None

    def _takeoff_step(self, snap: Snapshot) -> None:
        alt = self.cfg.mission.takeoff_alt
        if self._takeoff_failed:
            land = self._ops.get(HOLD)
            if land is not None and land.pending:
                return
            verdict = "" if land is None or land.ok else f" ({land.name} refused: {land.error})"
            self._go(State.ERROR, f"{self._takeoff_failed}{verdict}", ERROR)
            return
        op = self._ops.get(STEP)
        if op is not None:
            if op.pending:
                return
            if not op.ok:
                self._go(State.ERROR, f"take-off: {op.name} failed: {op.error}", ERROR)
                return
            del self._ops[STEP]
        pos = snap.pos
        if not snap.offboard:
            if snap.px4 and not self._prestreamed(snap):
                return  # on_position streams the take-off setpoint meanwhile
            self._out.append(SetMode(snap.intent_mode("offboard"), STEP))
        elif not snap.armed:
            self._out.append(Arm(STEP))
        elif not snap.px4 and not self._takeoff_sent and not snap.in_air:
            self._takeoff_sent = True
            self._out.append(TakeOff(alt, STEP))
        elif (
            pos is not None
            and abs(pos.alt - alt) <= TAKEOFF_TOL_M
            and abs(pos.vz_up) <= TAKEOFF_VZ_TOL_MPS  # not still climbing through the target
        ):
            self._engage(snap, f"take-off done at {pos.alt:.1f} m")
        else:
            self._takeoff_progress(snap)

    def _takeoff_progress(self, snap: Snapshot) -> None:
        """Armed in the offboard mode with the take-off under way (PX4: its setpoint streamed; ArduPilot:
        NAV_TAKEOFF accepted): no climb within ``takeoff_check_s`` means the autopilot is not flying it (a
        setpoint it refuses, a motor problem): ask it to land, stop streaming, and end with an error."""
        pos = snap.pos
        if pos is None or snap.t is None:
            return
        if self._climb_from is None:
            self._climb_from = (snap.t, pos.alt)
            return
        t0, alt0 = self._climb_from
        waited, climbed = snap.t - t0, pos.alt - alt0
        if climbed >= TAKEOFF_CLIMB_M or waited < self.cfg.mission.takeoff_check_s:
            return
        land = snap.intent_mode("land")
        self._takeoff_failed = (
            f"take-off not flown: armed in {snap.mode} for {waited:.1f} s, climbed {climbed:.2f} m of "
            f"{self.cfg.mission.takeoff_alt:g} m (does the autopilot refuse the setpoints?); "
            f"handed back to the autopilot ({land})"
        )
        self._stream_since = None
        self._out.append(SetMode(land, HOLD))
        self._go(State.TAKEOFF, f"take-off not flown after {waited:.1f} s: asking for {land}", CRITICAL)

    def _prestreamed(self, snap: Snapshot) -> bool:
        if self._stream_since is None or snap.t is None:
            return False
        span = snap.t - self._stream_since
        return span >= PX4_PRESTREAM_S and self._stream_count / max(span, 1e-9) > PX4_MIN_STREAM_HZ

    def _engage(self, snap: Snapshot, reason: str) -> None:
        pos = snap.pos
        if self.cfg.mission.plan and (self.route is None or snap.ned is None):
            if not self._said_no_route:  # the route's waypoints are not placed yet (no origin)
                self._said_no_route = True
                self._go(self.state, f"{reason}; waiting for the route (the mission download, the origin)")
            return
        self._out.append(ResetStages())
        self.x0 = pos.x if pos is not None else 0.0
        self.y_hold = pos.y if pos is not None else 0.0
        if self.engaged_t is None:
            self.engaged_t = snap.t or 0.0
        m, c = self.cfg.mission, self.cfg.controller
        dist = "forever" if m.distance_m is None else f"{m.distance_m:g} m"
        if self.route is not None:
            self.legs, self.leg_i = self.route.legs(snap.ned, self._next_point), 0
            self._swept_for = None  # a new set of legs: no sweep looked at any of them yet
            left = len(self.route.points) - self._next_point
            dist = f"{len(self.legs)} legs to the route's {left} waypoints left"
        self._go(
            State.ENGAGED,
            f"{reason}; following terrain at {m.clearance_m:g} m, {m.speed_mps:g} m/s "
            f"for {dist} ({self.cfg.planner.name} + {c.name}, {c.mode} mode)",
        )
        if self.route is not None:
            if self.legs:
                self._start_leg(snap)
            else:  # at the last waypoint already
                self._next_point = len(self.route.points)
                self._request(snap, "hold")
                self.flown = True
                self._go(State.HOLDING, f"the route is flown; asking for {snap.hold_text()}")

    @property
    def _attitude(self) -> bool:
        return self.cfg.controller.mode == CommandMode.ATTITUDE

    def _go_stale(self, snap: Snapshot, why: str) -> None:
        pos = snap.pos
        self._stale_at = (pos.alt, pos.x)
        self._stale_times = [t for t in self._stale_times if pos.t - t < STALE_MEMORY_S] + [pos.t]
        self._ops.pop(STEP, None)
        self._ops.pop(STALE_HOLD, None)
        if not snap.offboard:
            text = f"{why}: stopped commanding, the autopilot flies {snap.mode}"
        elif self._attitude:
            self._hold_why = snap.hold_why
            self._out.append(SetMode(snap.intent_mode("hold"), STALE_HOLD))
            text = f"{why}: stopped commanding attitude, asking for {snap.hold_text()}"
        else:
            text = f"{why}: holding position at {pos.x:.1f} m, {pos.alt:.1f} m"
        self._go(State.STALE, text, CRITICAL)

    def _stale_step(self, snap: Snapshot, fresh_for_s: float) -> None:
        """Fresh again: after ``reengage_s``, back to the offboard mode (if the autopilot left it: our hold
        request, or its own failsafe into its hold mode) and engaged."""
        if fresh_for_s < self.reengage_after_s:
            return
        why = f"data fresh for {fresh_for_s:.2f} s: re-engaged"
        hold = self._ops.get(STALE_HOLD)
        if hold is not None and hold.pending:
            return
        if snap.offboard:
            self._resume(snap, why)
            return
        if snap.mode != snap.intent_mode("hold"):
            self._hand_back(f"autopilot in {snap.mode}, not {snap.intent_mode('hold')}")
            return
        step = self._ops.get(STEP)
        if step is not None:
            if step.pending:
                return
            if not step.ok:
                self._hand_back(f"could not re-engage ({step.name}: {step.error})")
                return
        if snap.px4 and not self._prestreamed(snap):
            return
        self._out.append(SetMode(snap.intent_mode("offboard"), STEP))

    @property
    def reengage_after_s(self) -> float:
        """Fresh data needed to re-engage: ``reengage_s``, doubled for every other stale episode of the last
        ``STALE_MEMORY_S`` (a companion too slow for the stream stays in the hold longer each time instead
        of switching modes every few seconds), at most ``2**STALE_BACKOFF_MAX`` times."""
        n = len(self._stale_times)
        return self.cfg.safety.reengage_s * 2.0 ** min(max(n - 1, 0), STALE_BACKOFF_MAX)

    def _resume(self, snap: Snapshot, reason: str) -> None:
        """Engaged again after a stale hold: the same mission (distance from the same start)."""
        self._ops.pop(STEP, None)
        self._out.append(ResetStages())
        self._go(State.ENGAGED, f"{reason} (flown {snap.pos.x - self.x0:.1f} m)", WARNING)

    def _hand_back(self, reason: str) -> None:
        self._stream_since = None
        self._go(State.WAITING_FOR_PILOT, f"{reason}: handing back, stopped sending", WARNING)

    def _request(self, snap: Snapshot, intent: str) -> None:
        self._hold_why = snap.hold_why if intent == "hold" else ""
        self._out.append(SetMode(snap.intent_mode(intent), HOLD))

    # --- leaving -----------------------------------------------------------------------------------
    def has_vehicle(self, snap: Snapshot) -> bool:
        """The companion still has the vehicle: armed in the offboard mode after it engaged or took off."""
        return (self.engaged_t is not None or self._took_off) and snap.offboard and snap.armed

    def leave(self, snap: Snapshot, why: str) -> list[Action]:
        """The run ends (``why``): hand the vehicle to a hold that holds, then restore the parameters.
        ``outcome`` keeps the run's own end (``status`` before leaving)."""
        if self.state in (State.LEAVING, State.LEFT):
            return []
        was, op = self.state, self._ops.get(HOLD)
        if self.state == State.STALE and STALE_HOLD in self._ops:  # the stale hold is the one asked for
            op = self._ops[HOLD] = self._ops.pop(STALE_HOLD)
        self.outcome = self.status
        ask = ""
        if op is not None and op.pending:  # the hold (or land) asked for is under way: wait for its verdict
            self._leave_hold, ask = "", f"waiting for {op.mode}"
        elif self.has_vehicle(snap) and self.policy.talks_to_autopilot:
            self._request(snap, "hold")
            self._leave_hold, ask = "", f"asking for {snap.hold_text()}"
        elif op is not None and snap.mode == op.mode:  # the heartbeat shows it (even if its ack was lost)
            self._leave_hold = self._held(op.mode)
        elif snap.mode == "UNKNOWN":
            self._leave_hold = "no autopilot heard: nothing to hold"
        elif not snap.armed:
            self._leave_hold = f"no hold needed: the vehicle is disarmed ({snap.mode})"
        elif snap.offboard:
            self._leave_hold = f"left alone in {snap.mode}: the companion never flew it"
        else:
            self._leave_hold = f"left alone in {snap.mode}: the pilot or the autopilot has it"
        pos = snap.pos
        self._leave_at = None if pos is None else (pos.alt, pos.x)
        self._stream_since = None
        self._go(State.LEAVING, f"{why} (was {was}); {self._leave_hold or ask}")
        self._leave_step(snap)
        return self._flush()

    def _held(self, mode: str) -> str:
        if mode in (INTENT_MODES[f]["land"] for f in INTENT_MODES):
            return f"landing in {mode}"
        return f"holding in {mode}" + (f" ({self._hold_why})" if self._hold_why else "")

    def _leave_step(self, snap: Snapshot) -> None:
        """The hold's verdict, and the parameters restored: once the hold is decided or a "hold here"
        position target replaced the attitude targets (GUID_OPTIONS bit 3 only changes how those read)."""
        if not self._leave_hold:
            op = self._ops.get(HOLD)
            if op is None or op.pending:
                if self._held_here and not self._restoring:
                    self._start_restoring()
                return
            if self.policy.hold_confirmed(op) or snap.mode == op.mode:
                self._leave_hold = self._held(op.mode)
            else:
                self._leave_hold_ok = False
                self._leave_hold = f"hold NOT confirmed: {op.name} failed ({op.error})"
        if not self._restoring:
            self._start_restoring()
        ops = [(n, self._ops.get("restore:" + n)) for n in self.changed if self.policy.talks_to_autopilot]
        if any(op is None or op.pending for _, op in ops):
            return
        self._finish(ops)

    def _start_restoring(self) -> None:
        self._restoring = True
        if self.policy.talks_to_autopilot:
            for name, (before, now) in self.changed.items():
                self._out.append(RestoreParam(name, now, before, "restore:" + name))

    def leave_timeout(self, waited_s: float) -> list[Action]:
        """The caller's bound on the leaving passed: report what did not take."""
        if self.state != State.LEAVING:
            return []
        if not self._leave_hold:
            op = self._ops.get(HOLD)
            self._leave_hold_ok = False
            what = f"{op.name} not confirmed" if op is not None else "no hold asked for"
            self._leave_hold = f"hold NOT confirmed: {what} after {waited_s:.1f} s"
        ops = [(n, self._ops.get("restore:" + n)) for n in self.changed if self.policy.talks_to_autopilot]
        self._finish(ops, waited_s)
        return self._flush()

    def _finish(self, ops, waited_s: float | None = None) -> None:
        parts, ok = [self._leave_hold], self._leave_hold_ok
        for name, op in ops:
            before, _now = self.changed[name]
            if op is not None and op.ok:
                parts.append(op.note or f"{name} restored to {before}")
            else:
                ok = False
                err = (
                    op.error if op is not None and op.error else f"not answered within {waited_s or 0:.1f} s"
                )
                parts.append(f"{name} NOT restored to {before} ({err})")
        self.left, self.left_ok = "; ".join(parts), ok
        self._go(State.LEFT, self.left, INFO if ok else ERROR)


__all__ = [
    "Action", "Announce", "Answer", "Arm", "CAL_TRIES", "Calibrate", "EnsureParamBits", "FLYING", "Freshness",
    "Mission", "Output", "ReadParam", "ResetStages", "RestoreParam", "SetMode", "SetTrack", "Snapshot",
    "State", "TakeOff",
]  # fmt: skip
