"""Decode and validate the autopilot's messages (see the package docstring).

Orientation of the rangefinder
------------------------------
``orientation == 100`` (MAV_SENSOR_ROTATION_CUSTOM): the beam is the body +x axis rotated by
the message's quaternion (w, x, y, z) -- MAVLink: "zero rotation points along body +x". A beam
tilted ``a`` from straight down toward the nose is q = (cos(b/2), 0, sin(b/2), 0) with
b = -(90 deg - a), giving the FRD vector (sin a, 0, cos a).

Enum orientations 0-40 map to fixed body vectors (``ENUM_ORIENTATIONS``, from each value's defined
rotation in ``SENSOR_ROTATIONS``: 25 PITCH_270 -> down (0, 0, 1), 39 PITCH_315 -> 45 deg forward-down,
0 NONE -> forward (1, 0, 0), 24 PITCH_90 -> up (0, 0, -1), 2 YAW_90 -> right (FRD, as the autopilots
use it; MAVLink's own text has left and right the wrong way round)). That is what the autopilot
believes; a tilted sensor is often reported as PITCH_270 because ArduPilot Copter only accepts a
downward rangefinder. With
``IngestConfig.tilt_override`` the configured ``tilt_deg`` replaces whatever orientation the
message reports: beam = (sin tilt, 0, cos tilt). Without it, a reported beam more than
``TILT_TOLERANCE_DEG`` from ``tilt_deg`` (forward or sideways) contradicts the configuration: the
first such sample's description is kept in ``Ingest.orientation_mismatch`` and the sample decoded as
reported; ``IngestConfig.orientation_mismatch`` says what ``companion run`` does about it ("refuse":
it does not start following terrain, exit 2 -- seen while it already does, it says so and never drops
the vehicle in the air; "warn": it flies the reported orientation); ``companion check`` fails or warns
the same way. ArduPilot reports its ``RNGFND1_ORIENT`` (documented values 0-7 horizontal, 24 up, 25
down; ArduCopter 4.7 also takes 39, PITCH_315, a 45 deg forward-down mount, and then reports 39), PX4
SIH 25: a tilted sensor reported as down needs ``tilt_override = true``.

The track frame
---------------
LOCAL_POSITION_NED and ATTITUDE are decoded into the track frame (:mod:`companion.track`,
``IngestConfig.heading_deg``, replaceable as ``Ingest.track``): ``Position.x, y`` are along- and
cross-track (m), ``vx, vy`` their rates, ``Attitude.yaw`` the yaw relative to the track. Roll and pitch
are the body's and need no turn; the beam geometry (:mod:`companion.terrain.geometry`) then puts each hit
at its along-track ``s``. At heading 0 the decoded numbers are the message's, bit for bit.

Time and staleness
------------------
``t`` = ``time_boot_ms`` / 1000. ``t_latest`` is the newest autopilot time seen on any accepted
message. A message older than ``t_latest - stale_s`` is rejected as "stale"; one older than
``t_latest - reboot_back_s`` means the autopilot's clock restarted: ``reboots`` += 1, the
internal state is reset, and :meth:`Ingest.pop_reboot` returns True once.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import re
from collections import Counter
from dataclasses import dataclass

from companion.messages import Attitude, Position, RangeSample
from companion.track import TrackFrame

log = logging.getLogger(__name__)

ORIENTATION_CUSTOM = 100
# MAV_SENSOR_ORIENTATION 0-40: (value, name without MAV_SENSOR_ROTATION_, roll, pitch, yaw in deg) as the
# enum defines them (tests check every name and value against pymavlink's enum). The sensor's zero
# orientation looks along body +x (forward).
SENSOR_ROTATIONS: tuple[tuple[int, str, float, float, float], ...] = (
    (0, "NONE", 0, 0, 0),
    (1, "YAW_45", 0, 0, 45),
    (2, "YAW_90", 0, 0, 90),
    (3, "YAW_135", 0, 0, 135),
    (4, "YAW_180", 0, 0, 180),
    (5, "YAW_225", 0, 0, 225),
    (6, "YAW_270", 0, 0, 270),
    (7, "YAW_315", 0, 0, 315),
    (8, "ROLL_180", 180, 0, 0),
    (9, "ROLL_180_YAW_45", 180, 0, 45),
    (10, "ROLL_180_YAW_90", 180, 0, 90),
    (11, "ROLL_180_YAW_135", 180, 0, 135),
    (12, "PITCH_180", 0, 180, 0),
    (13, "ROLL_180_YAW_225", 180, 0, 225),
    (14, "ROLL_180_YAW_270", 180, 0, 270),
    (15, "ROLL_180_YAW_315", 180, 0, 315),
    (16, "ROLL_90", 90, 0, 0),
    (17, "ROLL_90_YAW_45", 90, 0, 45),
    (18, "ROLL_90_YAW_90", 90, 0, 90),
    (19, "ROLL_90_YAW_135", 90, 0, 135),
    (20, "ROLL_270", 270, 0, 0),
    (21, "ROLL_270_YAW_45", 270, 0, 45),
    (22, "ROLL_270_YAW_90", 270, 0, 90),
    (23, "ROLL_270_YAW_135", 270, 0, 135),
    (24, "PITCH_90", 0, 90, 0),
    (25, "PITCH_270", 0, 270, 0),
    (26, "PITCH_180_YAW_90", 0, 180, 90),
    (27, "PITCH_180_YAW_270", 0, 180, 270),
    (28, "ROLL_90_PITCH_90", 90, 90, 0),
    (29, "ROLL_180_PITCH_90", 180, 90, 0),
    (30, "ROLL_270_PITCH_90", 270, 90, 0),
    (31, "ROLL_90_PITCH_180", 90, 180, 0),
    (32, "ROLL_270_PITCH_180", 270, 180, 0),
    (33, "ROLL_90_PITCH_270", 90, 270, 0),
    (34, "ROLL_180_PITCH_270", 180, 270, 0),
    (35, "ROLL_270_PITCH_270", 270, 270, 0),
    (36, "ROLL_90_PITCH_180_YAW_90", 90, 180, 90),
    (37, "ROLL_90_YAW_270", 90, 0, 270),
    (38, "ROLL_90_PITCH_68_YAW_293", 90, 68, 293),
    (39, "PITCH_315", 0, 315, 0),
    (40, "ROLL_90_PITCH_315", 90, 315, 0),
)


def rotation_beam(roll_deg: float, pitch_deg: float, yaw_deg: float) -> tuple[float, float, float]:
    """Body +x rotated by R = Rz(yaw) Ry(pitch) Rx(roll) (the enum's Euler angles, FRD, as the autopilots
    apply them): the beam's FRD unit vector. Roll turns the sensor about its own beam, so it does not move
    it; PITCH_270 looks down (0, 0, 1), PITCH_315 45 deg forward-down, YAW_90 right."""
    p, y = math.radians(pitch_deg), math.radians(yaw_deg)
    v = (math.cos(p) * math.cos(y), math.cos(p) * math.sin(y), -math.sin(p))
    return tuple(0.0 if abs(c) < 1e-12 else c for c in v)  # exact zeros for the 90 deg multiples


ENUM_ORIENTATIONS: dict[int, tuple[float, float, float]] = {
    value: rotation_beam(r, p, y) for value, _, r, p, y in SENSOR_ROTATIONS
}
DEFAULT_VARIANCE_M2 = 1.0 / 12.0  # uniform +-0.5 m noise (thesis 3.5), when covariance is unknown
TILT_TOLERANCE_DEG = 3.0  # a reported beam farther than this from tilt_deg contradicts it
MISMATCH_ACTIONS = ("refuse", "warn")


def beam_angles(beam: tuple[float, float, float]) -> tuple[float, float]:
    """(tilt from down toward the nose, sideways) of an FRD beam, deg."""
    bx, by, bz = beam
    return math.degrees(math.atan2(bx, bz)), math.degrees(math.atan2(by, math.hypot(bx, bz)))


def orientation_mismatch(orientation: str, beam, tilt_deg: float) -> str | None:
    """What contradicts ``[mission] tilt_deg`` in a reported beam (``orientation``: how it was reported,
    e.g. ``"25"``), or None when it agrees within ``TILT_TOLERANCE_DEG``."""
    tilt, lateral = beam_angles(beam)
    if abs(tilt - tilt_deg) <= TILT_TOLERANCE_DEG and abs(lateral) <= TILT_TOLERANCE_DEG:
        return None
    return (
        f"the rangefinder reports orientation {orientation}: its beam is tilted {tilt:.1f} deg from down "
        f"toward the nose ({lateral:.1f} deg sideways), but [mission] tilt_deg = {tilt_deg:g} (--tilt-deg)"
    )


MISMATCH_CHOICES = (
    'set [ingest] tilt_override = true to fly tilt_deg, or orientation_mismatch = "warn" to fly the '
    "reported orientation"
)


@dataclass(frozen=True, slots=True)
class IngestConfig:
    autopilot_sysid: int = 1  # only messages from this system id are used
    stale_s: float = 0.5  # s; older than the newest autopilot time by more = stale
    tilt_deg: float = 45.0  # deg from body down toward the nose; used with tilt_override
    tilt_override: bool = False  # True: ignore the reported orientation, use tilt_deg
    sensor_id: int | None = None  # DISTANCE_SENSOR.id to use; None = any
    # several rangefinders fused (companion.filter.fusion): "ID[=MODEL][@TILT_DEG], ..." or "all"
    # (parse_sensors); None = one beam (sensor_id), as always
    sensors: str | None = None
    orientation_mismatch: str = "refuse"  # a reported orientation contradicting tilt_deg: "refuse" | "warn"
    reboot_back_s: float = 2.0  # s; time going back by more than this = autopilot reboot
    heading_deg: float = 0.0  # deg from north toward east: the track frame positions and yaw are decoded into

    def __post_init__(self):
        if self.sensors is not None:
            parse_sensors(self.sensors)  # raises ValueError naming what is wrong
            if self.sensor_id is not None:
                raise ValueError("set sensor_id (one beam) or sensors (several fused), not both")


@dataclass(frozen=True, slots=True)
class SensorSpec:
    """One rangefinder of ``[ingest] sensors``: its DISTANCE_SENSOR id, the model it is (a
    :mod:`companion.rangefinders` name: its variance when the message carries no covariance) and its tilt
    from down toward the nose (deg; None: the orientation the message reports)."""

    sensor_id: int
    model: str = ""
    tilt_deg: float | None = None


ALL_SENSORS = "all"
_SENSOR_RE = re.compile(
    r"^(?P<id>[0-9]+)(?:=(?P<model>[a-z0-9_.-]+))?(?:@(?P<tilt>[-+]?[0-9]+(?:\.[0-9]*)?))?$"
)


def parse_sensors(text: str) -> tuple[SensorSpec, ...] | None:
    """``[ingest] sensors``: ``"all"`` (every DISTANCE_SENSOR id, each with the orientation it reports: None)
    or comma-separated ``ID[=MODEL][@TILT_DEG]``, e.g. ``"0=sf11-c@45, 1=tf03"``: id 0 an SF11/C tilted 45 deg
    from down toward the nose whatever it reports (ArduPilot Copter reports a tilted sensor as 25, down), id 1
    a TF03 with its reported orientation (25 = down). Raises ValueError naming the bad entry."""
    from companion import rangefinders

    t = text.strip().lower()
    if t == ALL_SENSORS:
        return None
    out: list[SensorSpec] = []
    for part in t.split(","):
        entry = part.strip()
        m = _SENSOR_RE.match(entry)
        if m is None:
            raise ValueError(
                f"sensors entry {entry!r}: expected ID[=MODEL][@TILT_DEG] (e.g. '0=sf11-c@45, 1=tf03') "
                "or 'all'"
            )
        sid, model, tilt = int(m.group("id")), m.group("model") or "", m.group("tilt")
        if sid > 255:
            raise ValueError(f"sensors entry {entry!r}: DISTANCE_SENSOR id is 0..255")
        if model and model not in rangefinders.MODELS:
            known = ", ".join(rangefinders.MODELS)
            raise ValueError(f"sensors entry {entry!r}: unknown model {model!r}: one of {known}")
        tilt_deg = None if tilt is None else float(tilt)
        if tilt_deg is not None and not -90.0 < tilt_deg < 90.0:
            raise ValueError(f"sensors entry {entry!r}: the tilt from down must be within (-90, 90) deg")
        if any(o.sensor_id == sid for o in out):
            raise ValueError(f"sensors: id {sid} is listed twice")
        out.append(SensorSpec(sid, model, tilt_deg))
    return tuple(out)


def _tilt_beam(tilt_deg: float | None) -> tuple[float, float, float] | None:
    if tilt_deg is None:
        return None
    a = math.radians(tilt_deg)
    return (math.sin(a), 0.0, math.cos(a))


def tilt_quaternion(tilt_rad: float) -> tuple[float, float, float, float]:
    """DISTANCE_SENSOR quaternion (w, x, y, z) of a beam tilted ``tilt_rad`` from down toward the nose."""
    b = -(math.pi / 2 - tilt_rad)
    return (math.cos(b / 2), 0.0, math.sin(b / 2), 0.0)


def beam_from_quaternion(q) -> tuple[float, float, float] | None:
    """Body +x rotated by unit quaternion ``q`` (w, x, y, z); None if q is not a unit quaternion."""
    try:
        w, x, y, z = (float(v) for v in q)
    except (TypeError, ValueError):
        return None
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not math.isfinite(n) or abs(n - 1.0) > 0.01:  # float32 on the wire: 1e-6 is normal, 1e-2 is a bug
        return None
    w, x, y, z = w / n, x / n, y / n, z / n
    # first column of the rotation matrix R(q)
    v = (1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z), 2.0 * (x * z - w * y))
    m = math.sqrt(sum(c * c for c in v))
    return (v[0] / m, v[1] / m, v[2] / m)


MAX_LOCAL_M = 1.0e6  # m: a LOCAL_NED origin is never 1000 km away (float32 x = 1e38 breaks the map)
MAX_SPEED_MPS = 1.0e3  # m/s: no multicopter flies at Mach 3


def _floats(msg, names: tuple[str, ...]) -> tuple[float, ...] | None:
    """The message fields ``names`` as floats; None if one is missing, not a number, nan or inf."""
    try:
        vals = tuple([float(getattr(msg, n)) for n in names])
    except (TypeError, ValueError, AttributeError):
        return None
    return vals if all(map(math.isfinite, vals)) else None


_ATTITUDE_FIELDS = ("roll", "pitch", "yaw", "rollspeed", "pitchspeed", "yawspeed")
_POSITION_FIELDS = ("x", "y", "z", "vx", "vy", "vz")
_RANGE_FIELDS = ("current_distance", "min_distance", "max_distance")


class Ingest:
    """Stateful decoder; see the module docstring for orientation, time and staleness rules."""

    def __init__(self, cfg: IngestConfig | None = None):
        self.cfg = cfg or IngestConfig()
        if self.cfg.stale_s <= 0 or self.cfg.reboot_back_s < self.cfg.stale_s:
            raise ValueError("IngestConfig: need stale_s > 0 and reboot_back_s >= stale_s")
        if self.cfg.orientation_mismatch not in MISMATCH_ACTIONS:
            raise ValueError(f"IngestConfig: orientation_mismatch must be one of {MISMATCH_ACTIONS}")
        a = math.radians(self.cfg.tilt_deg)
        self._override_beam = (math.sin(a), 0.0, math.cos(a))
        # [ingest] sensors: id -> (its spec, its configured beam or None); None: one beam (sensor_id)
        self.fused = self.cfg.sensors is not None
        specs = parse_sensors(self.cfg.sensors) if self.fused else None
        self.sensor_specs: tuple[SensorSpec, ...] | None = specs  # None with fused: "all"
        self._specs: dict[int, tuple[SensorSpec, tuple | None]] | None = (
            None if specs is None else {sp.sensor_id: (sp, _tilt_beam(sp.tilt_deg)) for sp in specs}
        )
        self.track = TrackFrame.from_deg(self.cfg.heading_deg)  # replaceable (a survey's next leg)
        self.accepted: Counter[str] = Counter()
        self.rejected: Counter[str] = Counter()
        self.ignored: Counter[str] = Counter()  # message types this stage does not use
        self.received: Counter[str] = (
            Counter()
        )  # messages of the types it uses from the autopilot, valid or not
        self.reboots = 0
        self._rebooted = False
        self.t_latest: float | None = None
        self.attitude: Attitude | None = None  # newest decoded
        self.position: Position | None = None
        self._last_q: tuple | None = None  # the last good custom-orientation quaternion and its beam
        self._last_beam: tuple[float, float, float] | None = None
        self.orientation_mismatch: str | None = None  # the first reported beam contradicting tilt_deg
        self._judged: tuple | None = None  # the last (orientation, beam) compared with tilt_deg

    def reset(self) -> None:
        """Forget time and the last attitude/position (after an autopilot reboot)."""
        self.t_latest = None
        self.attitude = None
        self.position = None

    def set_track(self, track: TrackFrame) -> None:
        """Decode into ``track`` from now on; the newest position and attitude held are turned into it."""
        old, self.track = self.track, track
        p, a = self.position, self.attitude
        if p is not None:
            x, y = old.point_to_ned(p.x, p.y)
            vx, vy = old.to_ned(p.vx, p.vy)
            s, e = track.point_to_track(x, y)
            vs, ve = track.to_track(vx, vy)
            self.position = Position(p.t, s, e, p.z, vs, ve, p.vz)
        if a is not None:
            yaw = track.yaw_to_track(old.yaw_to_ned(a.yaw))
            self.attitude = dataclasses.replace(a, yaw=yaw)

    def pop_reboot(self) -> bool:
        """True once after each detected autopilot reboot."""
        r, self._rebooted = self._rebooted, False
        return r

    def decode(self, msg) -> Attitude | Position | RangeSample | None:
        kind = msg.get_type()
        handler = _HANDLERS.get(kind)
        if handler is None:
            self.ignored[kind] += 1
            return None
        if msg.get_srcSystem() != self.cfg.autopilot_sysid:
            return self._reject("wrong_sysid")
        self.received[kind] += 1
        t = msg.time_boot_ms / 1000.0
        if not self._clock(t, may_reboot=kind != "DISTANCE_SENSOR"):
            return None
        out = handler(self, msg, t)
        if out is not None:
            self.accepted[kind] += 1
        return out

    # --- internals ----------------------------------------------------------------------------
    def _reject(self, reason: str) -> None:
        self.rejected[reason] += 1
        return None

    def _clock(self, t: float, may_reboot: bool = True) -> bool:
        """Update ``t_latest``; False (and counted) if the message is stale. Only the vehicle-state
        streams can say the autopilot rebooted: an old rangefinder sample (an autopilot re-sending its
        last reading while the sensor is silent) is stale, not a reboot."""
        if self.t_latest is None or t >= self.t_latest:
            self.t_latest = t
            return True
        if may_reboot and t < self.t_latest - self.cfg.reboot_back_s:
            log.warning("autopilot time went back from %.3f s to %.3f s: reboot", self.t_latest, t)
            self.reboots += 1
            self._rebooted = True
            self.reset()
            self.t_latest = t
            return True
        if t < self.t_latest - self.cfg.stale_s:
            self._reject("stale")
            return False
        return True  # slightly out of order between streams: fine

    def _attitude(self, msg, t: float) -> Attitude | None:
        vals = _floats(msg, _ATTITUDE_FIELDS)
        if vals is None:
            return self._reject("attitude_nan")
        roll, pitch, yaw, *rates = vals
        self.attitude = Attitude(t, roll, pitch, self.track.yaw_to_track(yaw), *rates)
        return self.attitude

    def _position(self, msg, t: float) -> Position | None:
        vals = _floats(msg, _POSITION_FIELDS)
        if vals is None:
            return self._reject("position_nan")
        if any(abs(v) > MAX_LOCAL_M for v in vals[:3]) or any(abs(v) > MAX_SPEED_MPS for v in vals[3:]):
            return self._reject("position_absurd")  # a corrupt or hostile frame, not a vehicle state
        track = self.track
        s, e = track.point_to_track(vals[0], vals[1])
        vs, ve = track.to_track(vals[3], vals[4])
        self.position = Position(t, s, e, vals[2], vs, ve, vals[5])
        return self.position

    def _range(self, msg, t: float) -> RangeSample | None:
        cfg = self.cfg
        if self.fused:
            return self._fused_range(msg, t)
        if cfg.sensor_id is not None and msg.id != cfg.sensor_id:
            return self._reject("wrong_sensor_id")
        if _floats(msg, _RANGE_FIELDS) is None:
            return self._reject("range_nan")
        d, lo, hi = msg.current_distance / 100.0, msg.min_distance / 100.0, msg.max_distance / 100.0
        if hi <= 0 or hi <= lo:
            return self._reject("bad_limits")
        beam = self._beam(msg)
        if beam is None:
            return None
        if (
            not cfg.tilt_override
            and self.orientation_mismatch is None
            and (msg.orientation, beam) != self._judged
        ):
            self._judged = (msg.orientation, beam)
            how = "100 (quaternion)" if msg.orientation == ORIENTATION_CUSTOM else str(int(msg.orientation))
            self.orientation_mismatch = orientation_mismatch(how, beam, cfg.tilt_deg)
        quality = int(getattr(msg, "signal_quality", 0) or 0)
        cov = msg.covariance
        variance = DEFAULT_VARIANCE_M2 if cov in (None, 255) or cov <= 0 else cov * 1e-4
        no_return = d > hi or (quality == 1 and d >= hi)
        if not no_return:
            if quality == 1:
                return self._reject("signal_invalid")
            if d < lo:
                return self._reject("range_below_min")
        if no_return:
            self.accepted["no_return"] += 1
        return RangeSample(
            t=t,
            distance_m=None if no_return else d,
            min_m=lo,
            max_m=hi,
            beam_body=beam,
            sensor_id=int(msg.id),
            quality=quality,
            variance=variance,
        )

    def _fused_range(self, msg, t: float) -> RangeSample | None:
        """One of several rangefinders (``[ingest] sensors``): a listed id (any with ``"all"``), its beam the
        configured tilt or, without one, the orientation it reports (no comparison with ``[mission]
        tilt_deg``: a down beam beside a tilted one is not a mismatch); with its model named and no covariance
        in the message, that model's variance at the range read."""
        try:
            sid = int(msg.id)
        except (TypeError, ValueError):
            return self._reject("wrong_sensor_id")
        spec, beam = None, None
        if self._specs is not None:
            got = self._specs.get(sid)
            if got is None:
                return self._reject("wrong_sensor_id")
            spec, beam = got
        if _floats(msg, _RANGE_FIELDS) is None:
            return self._reject("range_nan")
        d, lo, hi = msg.current_distance / 100.0, msg.min_distance / 100.0, msg.max_distance / 100.0
        if hi <= 0 or hi <= lo:
            return self._reject("bad_limits")
        if beam is None:
            beam = self._reported_beam(msg)
            if beam is None:
                return None
        quality = int(getattr(msg, "signal_quality", 0) or 0)
        cov = msg.covariance
        no_return = d > hi or (quality == 1 and d >= hi)
        if cov in (None, 255) or cov <= 0:
            model = spec.model if spec is not None else ""
            if model and not no_return:
                from companion import rangefinders

                variance = rangefinders.get(model).variance_m2(d)
            else:
                variance = DEFAULT_VARIANCE_M2
        else:
            variance = cov * 1e-4
        if not no_return:
            if quality == 1:
                return self._reject("signal_invalid")
            if d < lo:
                return self._reject("range_below_min")
        else:
            self.accepted["no_return"] += 1
        return RangeSample(
            t=t, distance_m=None if no_return else d, min_m=lo, max_m=hi, beam_body=beam, sensor_id=sid,
            quality=quality, variance=variance,
        )  # fmt: skip

    def _beam(self, msg) -> tuple[float, float, float] | None:
        if self.cfg.tilt_override:
            return self._override_beam
        return self._reported_beam(msg)

    def _reported_beam(self, msg) -> tuple[float, float, float] | None:
        if msg.orientation == ORIENTATION_CUSTOM:
            q = getattr(msg, "quaternion", None) or (0, 0, 0, 0)
            try:
                key = tuple(q)
            except TypeError:
                key = None
            if key is not None and key == self._last_q:  # a fixed sensor sends the same one every time
                return self._last_beam
            beam = beam_from_quaternion(q)
            if beam is None:
                return self._reject("bad_quaternion")
            self._last_q, self._last_beam = key, beam
            return beam
        beam = ENUM_ORIENTATIONS.get(int(msg.orientation))
        if beam is None:
            return self._reject("unsupported_orientation")
        return beam


_HANDLERS = {
    "ATTITUDE": Ingest._attitude,
    "LOCAL_POSITION_NED": Ingest._position,
    "DISTANCE_SENSOR": Ingest._range,
}
