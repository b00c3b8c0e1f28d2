"""The companion's configuration: one TOML file -> a frozen :class:`CompanionConfig`, and one schema.

The schema is the dataclass fields: each carries its unit, meaning and range check as metadata (``key()``;
the ``[ingest]``, ``[filter]`` and ``[safety]`` dataclasses live with their stages, their metadata is
``STAGE_KEYS`` here). ``companion/configs/example.toml`` and the config table of docs/reference.md are
generated from it and a test keeps them in sync:

    python -m companion.config --example > companion/configs/example.toml
    python -m companion.config --table          # docs/reference.md's markdown table

Unknown keys, wrong types and out-of-range values raise :class:`ConfigError` naming the file, line, section
and key (with close matches). Planner/controller params are checked against the constructor's signature at
load time, and again when the stage is built. What a section leaves unset may come from elsewhere: the
``[vehicle]`` numbers from its airframe file, ``[safety] min_clearance_m`` from the clearance
(``MIN_CLEARANCE_FRACTION``), ``[safety]`` climb/descent limits from the airframe.
"""

from __future__ import annotations

import dataclasses
import difflib
import inspect
import json
import math
import re
import sys
import tomllib
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from companion import rangefinders as rangefinder_models
from companion.airframe import AUTO, AUTO_BASE, AirframeError, list_airframes
from companion.control.base import VehicleParams
from companion.filter import FilterConfig
from companion.ingest import IngestConfig
from companion.safety import SafetyConfig

DEFAULT_AIRFRAME = AUTO
# [safety] min_clearance_m, when not set: this fraction of [mission] clearance_m (10 m at the default 40 m)
MIN_CLEARANCE_FRACTION = 0.25
# [safety] max_accel_up/down_mps2 (the bounded-authority band), when not set: this multiple of the airframe's
# comfort vertical acceleration (the planner plans within the comfort limit; the controller's feedback needs
# room beyond it to correct a tracking error while the plan accelerates at its limit: 20 %), downward at most
# AUTHORITY_DOWN_MAX_G x g (the thrust never goes near zero). The thesis airframe's 5 m/s^2 gives 6 m/s^2.
AUTHORITY_MARGIN = 1.2
AUTHORITY_DOWN_MAX_G = 0.8
DEFAULT_ATTITUDE_CONTROLLER = "mpc"  # what ``--mode attitude`` picks when no controller is named
POSITION_CONTROLLERS = ("position",)


class ConfigError(ValueError):
    """A bad config: names the file, line, section and key."""


# --- the schema -----------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Check:
    ok: typing.Callable[[Any], bool]
    text: str  # "must be ..." completion


POSITIVE = Check(lambda v: v > 0, "> 0")
NONNEG = Check(lambda v: v >= 0, ">= 0")


def one_of(*choices: str) -> Check:
    quoted = [repr(c) for c in choices]
    return Check(lambda v: v in choices, f"{', '.join(quoted[:-1])} or {quoted[-1]}")


def key(default=dataclasses.MISSING, *, unit: str = "", doc: str, check: Check | None = None,
        example=None, unset: str = "", factory=None):  # fmt: skip
    """A config field with its schema: ``unit`` (``""`` none, ``bool``, ``m`` ...), ``doc`` (one line),
    ``check`` (range), ``example`` (shown for a key whose default is None) and ``unset`` (what leaving it
    out means when the loader derives it)."""
    md = {"unit": unit, "doc": doc, "check": check, "example": example, "unset": unset}
    if factory is not None:
        return field(default_factory=factory, metadata=md)
    return field(default=default, metadata=md)


@dataclass(frozen=True, slots=True)
class LinkConfig:
    connect: str = key(
        "udpin:0.0.0.0:14550", doc="pymavlink connection: udpin:/udpout:/tcp:HOST:PORT or a serial device"
    )
    baud: int = key(57600, unit="bit/s", doc="serial baud rate (serial links only)", check=POSITIVE)
    sysid: int | str = key(
        "auto",
        doc='vehicle system id 1..255; "auto" = the only autopilot on the link (never one of several); '
        "0 = the first heard",
        check=Check(lambda v: v == "auto" or (isinstance(v, int) and 0 <= v <= 255), '"auto" or in 0..255'),
    )
    heartbeat_hz: float = key(1.0, unit="Hz", doc="own HEARTBEAT rate (autopilot time)", check=POSITIVE)
    link_timeout_s: float = key(
        3.0,
        unit="s",
        doc="no autopilot heartbeat this long (local time; as many autopilot seconds when its clock runs "
        "slower) = link lost",
        check=POSITIVE,
    )
    stream_hz: float = key(
        100.0,
        unit="Hz",
        check=POSITIVE,
        doc="requested ATTITUDE / LOCAL_POSITION_NED / DISTANCE_SENSOR rate (= control rate)",
    )
    lockstep: bool = key(
        False,
        unit="bool",
        doc="with `sitl --lockstep`: answer every LOCAL_POSITION_NED "
        "(a TIMESYNC request when no setpoint is due)",
    )

    @property
    def vehicle_sysid(self) -> int | None:
        """``sysid`` as the link takes it: None = auto."""
        return None if self.sysid == "auto" else self.sysid


@dataclass(frozen=True, slots=True)
class MissionConfig:
    clearance_m: float = key(40.0, unit="m", doc="desired clearance above the terrain (c*)", check=POSITIVE)
    speed_mps: float = key(10.0, unit="m/s", doc="forward speed along the track", check=NONNEG)
    distance_m: float | None = key(
        None,
        unit="m",
        doc="fly this far along track, then hold; omit (or inf) = forever",
        check=POSITIVE,
        example=110.0,
    )
    tilt_deg: float = key(
        45.0,
        unit="deg",
        doc="beam tilt from body down toward the nose",
        check=Check(lambda v: 0 <= v < 90, "in [0, 90)"),
    )
    max_range_m: float = key(
        70.0,
        unit="m",
        doc="rangefinder maximum range (start check, look-ahead)",
        check=POSITIVE,
        unset="the named rangefinder's, else 70",
    )
    rangefinder: str = key(
        "",
        doc="the sensor (docs/rangefinders.md): "
        + " | ".join(rangefinder_models.MODELS)
        + '; sets max_range_m and refuses a clearance / tilt it cannot reach; "" = unnamed',
        check=one_of("", *rangefinder_models.MODELS),
    )
    heading_deg: float = key(
        0.0,
        unit="deg",
        doc="the track: a line through the engagement point at this heading, from north toward east "
        "(companion run --heading)",
        check=Check(lambda v: -360 <= v <= 360, "in [-360, 360]"),
    )
    plan: str = key(
        "",
        doc="the mission flown leg by leg (companion run --mission): a QGroundControl .plan or Mission "
        'Planner .waypoints file | autopilot = the one the GCS uploaded to it; "" = one line at heading_deg',
    )
    auto_takeoff: bool = key(False, unit="bool", doc="switch mode, arm and take off by itself (SITL use)")
    takeoff_alt_m: float | None = key(
        None, unit="m", doc="auto take-off altitude; omit = clearance_m", check=POSITIVE, example=40.0
    )
    takeoff_check_s: float = key(
        10.0,
        unit="s",
        doc="auto take-off: armed in the offboard mode with under 0.5 m of climb after this long = the "
        "autopilot is not flying the take-off: ask it to land and stop (exit 1)",
        check=POSITIVE,
    )

    @property
    def takeoff_alt(self) -> float:
        return self.clearance_m if self.takeoff_alt_m is None else self.takeoff_alt_m

    @property
    def tilt_rad(self) -> float:
        return math.radians(self.tilt_deg)


@dataclass(frozen=True, slots=True)
class PlannerConfig:
    name: str = key(
        "envelope",
        doc="planner (companion --list-planners): envelope (altitude and speed: slows to what the beam "
        "sees) | qp | gaussian | cubic | linear | mpc_path | none; [planner.NAME] tables hold its keyword "
        "parameters",
    )
    tables: dict[str, dict] = field(default_factory=dict)  # planner name -> its params

    @property
    def params(self) -> dict:
        return dict(self.tables.get(self.name, {}))


@dataclass(frozen=True, slots=True)
class ControllerConfig:
    name: str = key(
        "position",
        doc="controller (companion --list-controllers): position | pid | lqi | mpc; "
        "[controller.NAME] tables hold its keyword parameters",
    )
    mode: str = key(
        "position",
        doc="position (SET_POSITION_TARGET_LOCAL_NED, the autopilot tracks) | attitude "
        "(SET_ATTITUDE_TARGET, our controller)",
        unset="from the controller",
        check=one_of("position", "attitude"),
    )
    thrust_limits: bool = key(True, unit="bool", doc="respect the airframe's thrust range")
    tables: dict[str, dict] = field(default_factory=dict)  # controller name -> its params

    @property
    def params(self) -> dict:
        return dict(self.tables.get(self.name, {}))


def _from_airframe(unit: str, doc: str, check: Check = POSITIVE):
    return key(None, unit=unit, doc=doc, check=check, unset="from the airframe")


@dataclass(frozen=True, slots=True)
class VehicleConfig:
    """The ``[vehicle]`` section: an airframe file and, optionally, numbers that override it."""

    airframe: str = key(DEFAULT_AIRFRAME, doc="airframe file (the one `sitl --preset` reads): "
                        f"{', '.join(list_airframes())} or a .toml path; {AUTO} = a generic multicopter "
                        f"({AUTO_BASE}'s numbers) with the autopilot's tilt and climb limits")  # fmt: skip
    mass_kg: float | None = _from_airframe("kg", "vehicle mass")
    g: float | None = _from_airframe("m/s^2", "gravity")
    thrust_min_n: float | None = _from_airframe("N", "thrust at throttle 0", NONNEG)
    thrust_max_n: float | None = _from_airframe(
        "N", "thrust at throttle 1; SET_ATTITUDE_TARGET thrust = thrust_n / thrust_max_n"
    )
    iyy: float | None = _from_airframe("kg m^2", "pitch inertia")
    max_pitch_rad: float | None = _from_airframe(
        "rad",
        "pitch command limit (the airframe's tilt_max_rad)",
        Check(lambda v: 0 < v < math.pi / 2, "in (0, pi/2)"),
    )
    max_climb_mps: float | None = _from_airframe("m/s", "comfort climb rate")
    max_descent_mps: float | None = _from_airframe("m/s", "comfort descent rate")
    max_vert_accel_mps2: float | None = _from_airframe("m/s^2", "comfort vertical acceleration")
    max_accel_mps2: float | None = _from_airframe("m/s^2", "comfort horizontal acceleration")
    speed_kp: float | None = _from_airframe(
        "rad per m/s", "attitude mode: forward-speed loop, proportional", NONNEG
    )
    speed_ki: float | None = _from_airframe(
        "rad per m", "attitude mode: forward-speed loop, integral", NONNEG
    )
    speed_kd: float | None = _from_airframe(
        "rad s per m", "attitude mode: forward-speed loop, derivative", NONNEG
    )

    def resolve(self) -> VehicleParams:
        """The airframe's model with the numbers set here instead. Raises AirframeError."""
        base = VehicleParams.load(self.airframe)
        set_here = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "airframe"}
        return dataclasses.replace(base, **{k: v for k, v in set_here.items() if v is not None})


def _default_vehicle() -> VehicleParams:
    return VehicleParams.load(DEFAULT_AIRFRAME)


@dataclass(frozen=True, slots=True)
class TerrainConfig:
    cell_m: float = key(0.1, unit="m", doc="terrain map grid", check=POSITIVE)
    ahead_m: float = key(120.0, unit="m", doc="map extent ahead of the vehicle", check=POSITIVE)
    behind_m: float = key(60.0, unit="m", doc="map extent kept behind the vehicle", check=NONNEG)
    surface: str = key(
        "ground",
        doc="the surface the clearance is held above: ground (survey; every return, as always) | canopy "
        "(spraying: the crop's top; the stable floor drops the ground seen through gaps and holds spray/dust "
        "returns; docs/surfaces.md)",
        check=one_of("ground", "canopy"),
    )
    stable_floor: bool = key(
        False,
        unit="bool",
        doc="with surface = ground: the stable floor keeps the lower level of two-level (canopy) returns; "
        "canopy always uses it",
    )
    field_cell_m: float = key(
        0.5,
        unit="m",
        doc="2-D ground map grid (a mission's legs: ground seen on one counts on the next)",
        check=POSITIVE,
    )
    field_radius_m: float = key(
        150.0,
        unit="m",
        doc="2-D ground map kept this far around the vehicle (bounded memory)",
        check=POSITIVE,
    )


@dataclass(frozen=True, slots=True)
class LogConfig:
    path: str | None = key(None, doc="MCAP log path; omit = no log", example="out/companion.mcap")
    every_message: bool = key(True, unit="bool", doc="log every MAVLink message in and out")
    rotate_mb: float | None = key(
        None,
        unit="MB",
        doc="start a new file (PATH-00001.mcap, -00002 ...) every this many MB; omit = one file",
        check=POSITIVE,
        example=64.0,
    )
    keep_files: int = key(
        0, unit="files", doc="with rotate_mb: keep this many newest files; 0 = all", check=NONNEG
    )


# The schema of the stage sections (their dataclasses live with the stages): (unit, doc[, check][, unset]).
STAGE_KEYS: dict[str, dict[str, tuple]] = {
    "ingest": {
        "stale_s": ("s", "a message older than the newest autopilot time by more is stale"),
        "tilt_override": ("bool", "use [mission] tilt_deg, not the reported sensor orientation"),
        "sensor_id": ("", "DISTANCE_SENSOR id to use; omit = any", None, "", 0),
        "sensors": (
            "",
            "several rangefinders fused into one map (docs/fusion.md): ID[=MODEL][@TILT_DEG], ... (the tilt "
            "from down toward the nose, else the orientation it reports, 25 = down; MODEL: its variance when "
            'it sends no covariance) or "all"; each its own detectors, one that fails is dropped; omit = '
            "one beam (sensor_id)",
            None,
            "",
            "0=sf11-c@45, 1=tf03",
        ),
        "reboot_back_s": ("s", "autopilot time going back by more = reboot"),
        "orientation_mismatch": (
            "",
            "the sensor reports an orientation > 3 deg off [mission] tilt_deg: refuse (`run` does not start "
            "following terrain: exit 2) | warn (flies the reported one); tilt_override = true flies tilt_deg",
            one_of("refuse", "warn"),
        ),
    },
    "filter": {
        "kind": (
            "",
            "none | lowpass | median, on the earth-frame terrain height",
            one_of("none", "lowpass", "median"),
        ),
        "cutoff_hz": ("Hz", "lowpass cutoff"),
        "window": ("samples", "median window"),
        "gate_m": ("m", "reject a height this far from a confident map cell"),
        "gate_min_count": ("samples", "samples a map cell needs before it may gate"),
        "glitch_m": ("m", "a step larger than this is a glitch (SURFTRAK_GLDST)"),
        "glitch_samples": ("samples", "consistent glitches that re-base the level (SURFTRAK_GLSAM)"),
        "glitch_radius_m": ("m", "along-track neighbourhood a new hit is compared with"),
        "healthy_after": ("samples", "good readings in a row to be healthy"),
        "timeout_s": ("s", "without a good reading this long = unhealthy"),
        "stuck_s": (
            "s",
            "range frozen this long while it should have changed = stuck; a gap of timeout_s without a good "
            "reading restarts it (<= 0 disables)",
        ),
        "stuck_tol_m": ("m", "variation below this counts as none"),
        "stuck_motion_m": ("m", "frozen while climbing/pitching moved the implied ground this much = stuck"),
        "orientation_window_s": (
            "s",
            "climbing/descending in place with the rays on one ground point (a beam near straight down), "
            "the beam's vertical component must follow the altitude 1:1 over this window, else: wrong "
            "orientation; a tilted beam's is not judged there (unknown: no hold) (<= 0 disables)",
        ),
        "orientation_tol": (
            "",
            "ratio of the beam's vertical change to the altitude's beyond 1 +- this = wrong",
        ),
        "fill_gap_m": ("m", "consecutive hits closer than this along track are joined"),
        "min_beam_down": ("", "a beam whose world down component is below this cannot see terrain"),
        "max_extrapolate_s": ("s", "the vehicle position is moved to the range sample's time up to this"),
        "no_return_confirm_s": (
            "s",
            "a no-return's free air is written only once no-returns have lasted this long (and 5 samples) "
            "with no return between: a sample lost among returns proves no free air (0: at once)",
        ),
    },
    "safety": {
        "min_clearance_m": (
            "m",
            "below this above known ground: climb; must be below [mission] clearance_m",
            None,
            f"{MIN_CLEARANCE_FRACTION:g} x [mission] clearance_m",
        ),
        "safe_clearance_m": ("m", "climb to this above the highest known terrain on sensor loss"),
        "sensor_timeout_s": ("s", "without a good reading this long = sensor lost"),
        "terrain_failsafe_s": ("s", "sensor loss this long = ask the autopilot to hold/land"),
        "failsafe_action": ("", "hold | land: what to ask the autopilot for", one_of("hold", "land")),
        "no_ground_s": (
            "s",
            "every reading a no-return (no ground in reach of the beam) this long while the vehicle flew "
            "less than half the asked speed's distance = hand it to the autopilot's hold (<= 0 disables)",
        ),
        "ceiling_agl_m": ("m", "above the known ground, never commanded higher"),
        "max_climb_mps": ("m/s", "climb-rate limit", None, "the airframe's max_climb_mps"),
        "max_descent_mps": ("m/s", "descent-rate limit", None, "the airframe's max_descent_mps"),
        "ter_margin_m": ("m", "WPNAV_TER_MARGIN-style forward slow-down margin"),
        "min_speed_scale": ("", "lowest forward-speed scale"),
        "hysteresis_m": ("m", "low-clearance exit margin"),
        "below_m": ("m", 'either side of the vehicle: "the ground below"'),
        "near_behind_m": ("m", "nearby terrain behind, for the sensor-loss climb"),
        "near_ahead_m": ("m", "nearby terrain ahead, for the sensor-loss climb"),
        "range_margin": ("", "use at most this fraction of the rangefinder's max range"),
        "stale_s": ("s", "newest state older, or no control cycle this long = stale: ask for the hold"),
        "reengage_s": ("s", "fresh data this long before re-engaging after a stale hold"),
        "bounded_authority": ("bool", "attitude mode: thrust within hover +- the two accelerations below"),
        "max_accel_up_mps2": (
            "m/s^2",
            "vertical acceleration an attitude target may command, up",
            None,
            f"{AUTHORITY_MARGIN:g} x the airframe's max_vert_accel_mps2, narrowed at start to what "
            "GUID_TIMEOUT / COM_OF_LOSS_T allows",
        ),
        "max_accel_down_mps2": (
            "m/s^2",
            "vertical acceleration an attitude target may command, down",
            None,
            f"as max_accel_up_mps2, at most {AUTHORITY_DOWN_MAX_G:g} g",
        ),
        "safe_hold_vz_mps": (
            "m/s",
            "vertical speed a target held for GUID_TIMEOUT / COM_OF_LOSS_T may build",
        ),
        "hold_decel_mps2": (
            "m/s^2",
            "vertical deceleration the autopilot stops a timed-out target with (WPNAV_ACCEL_Z)",
        ),
        "ceiling_m": ("m", "above the take-off point (the local origin), never exceeded"),
        "follow_check": (
            "bool",
            "attitude mode: the autopilot's hold when the vehicle does not follow the attitude sent",
        ),
        "attitude_tau_s": (
            "s",
            "the autopilot's attitude response time constant the follow check expects",
            POSITIVE,
        ),
        "follow_tol_deg": (
            "deg",
            "attitude error beyond the lagged target (plus tau x its rate) = not followed",
            POSITIVE,
        ),
        "follow_window_s": (
            "s",
            "not followed (and not closing) this long: ask the autopilot for its hold",
            POSITIVE,
        ),
    },
}
# owned by [link]/[mission], not settable here
_DERIVED = {"ingest": {"autopilot_sysid", "tilt_deg", "heading_deg"}}
_TABLED = {"planner", "controller"}  # sections whose sub-tables are per-stage params

SECTIONS: dict[str, type] = {
    "link": LinkConfig,
    "mission": MissionConfig,
    "planner": PlannerConfig,
    "controller": ControllerConfig,
    "vehicle": VehicleConfig,
    "ingest": IngestConfig,
    "filter": FilterConfig,
    "terrain": TerrainConfig,
    "safety": SafetyConfig,
    "log": LogConfig,
}


@dataclass(frozen=True, slots=True)
class Key:
    """One key of the schema."""

    section: str
    name: str
    type: Any
    default: Any  # None = unset
    unit: str
    doc: str
    check: Check | None
    example: Any  # shown (commented) for a key whose default is None
    unset: str  # what leaving it out means when the loader derives it ("" = the default)


def schema() -> list[Key]:
    """Every settable key of every section, in file order."""
    out = []
    for section, cls in SECTIONS.items():
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            if f.name == "tables" or f.name in _DERIVED.get(section, ()):
                continue
            if section in STAGE_KEYS:
                unit, doc, check, unset, example = (*STAGE_KEYS[section][f.name], None, "", None)[:5]
                md = {"unit": unit, "doc": doc, "check": check, "unset": unset, "example": example}
            else:
                md = f.metadata
            default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
            out.append(Key(section, f.name, hints[f.name], default, md["unit"], md["doc"], md["check"],
                           md["example"], md["unset"]))  # fmt: skip
    return out


@dataclass(frozen=True)
class CompanionConfig:
    link: LinkConfig = field(default_factory=LinkConfig)
    mission: MissionConfig = field(default_factory=MissionConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    vehicle: VehicleParams = field(default_factory=_default_vehicle)  # [vehicle], resolved
    ingest: IngestConfig = field(default_factory=IngestConfig)
    filter: FilterConfig = field(default_factory=FilterConfig)
    terrain: TerrainConfig = field(default_factory=TerrainConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    log: LogConfig = field(default_factory=LogConfig)
    source: str = ""  # the file it came from ("" = defaults)
    # "section.key" of the values the loader derived (not set in the file or the overrides)
    derived: tuple[str, ...] = ()

    def is_derived(self, section: str, key: str) -> bool:
        return f"{section}.{key}" in self.derived

    def to_dict(self) -> dict:
        out = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            out[f.name] = dataclasses.asdict(v) if dataclasses.is_dataclass(v) else v
        return out

    def ingest_config(self, autopilot_sysid: int):
        """IngestConfig with what other sections own: the vehicle's sysid, the mission's tilt and heading."""
        m = self.mission
        return dataclasses.replace(
            self.ingest, autopilot_sysid=autopilot_sysid, tilt_deg=m.tilt_deg, heading_deg=m.heading_deg
        )


# --- loading --------------------------------------------------------------------------------------------


def section_types() -> dict[str, type]:
    """Section name -> the dataclass it fills."""
    return dict(SECTIONS)


def section_keys(section: str) -> list[str]:
    return [k.name for k in schema() if k.section == section]


class _Where:
    """Finds the line of ``[section] key`` in the TOML text, for messages."""

    def __init__(self, path: str, text: str):
        self.path = path
        self.lines = text.splitlines()

    def __call__(self, section: str, key: str | None = None) -> str:
        current = ""
        for i, line in enumerate(self.lines, 1):
            s = line.strip()
            m = re.match(r"^\[\s*([A-Za-z0-9_.\-]+)\s*\]", s)
            if m:
                current = m.group(1)
                if key is None and current == section:
                    return f"{self.path}:{i}: "
                continue
            if key is not None and current == section and re.match(rf"^{re.escape(key)}\s*=", s):
                return f"{self.path}:{i}: "
        return f"{self.path}: " if self.path else ""


def _type_ok(value, hint) -> tuple[bool, Any]:
    """(accepted, converted value) for a TOML value against a dataclass field type."""
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(hint)
        if value is None and type(None) in args:
            return True, None
        for a in args:
            if a is type(None):
                continue
            ok, v = _type_ok(value, a)
            if ok:
                return True, v
        return False, value
    if hint is bool:
        return isinstance(value, bool), value
    if hint is int:
        return isinstance(value, int) and not isinstance(value, bool), value
    if hint is float:
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        return ok, float(value) if ok else value
    if hint is str:
        return isinstance(value, str), value
    return True, value


def _type_name(hint) -> str:
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        return " or ".join(_type_name(a) for a in typing.get_args(hint) if a is not type(None))
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string"}.get(hint, str(hint))


def _suggest(key: str, choices) -> str:
    close = difflib.get_close_matches(key, list(choices), n=3, cutoff=0.6)
    return f" (did you mean {', '.join(repr(c) for c in close)}?)" if close else ""


def _build_section(section: str, values: dict, where: _Where):
    cls = SECTIONS[section]
    hints = typing.get_type_hints(cls)
    keys = [k for k in schema() if k.section == section]
    allowed = [k.name for k in keys]
    checks = {k.name: k.check for k in keys}
    kwargs = {}
    for key, value in values.items():
        if key not in allowed:
            if key in _DERIVED.get(section, ()):
                raise ConfigError(
                    f"{where(section, key)}[{section}] {key} is set from [link]/[mission], not here"
                )
            raise ConfigError(
                f"{where(section, key)}[{section}] unknown key {key!r}{_suggest(key, allowed)}; "
                f"known keys: {', '.join(allowed)}"
            )
        hint = hints[key]
        if (
            isinstance(value, float)
            and math.isinf(value)
            and value > 0
            and (section, key) == ("mission", "distance_m")
        ):
            value = None
        ok, conv = _type_ok(value, hint)
        if not ok:
            raise ConfigError(
                f"{where(section, key)}[{section}] {key} must be {_type_name(hint)}, got {value!r} "
                f"({type(value).__name__})"
            )
        if isinstance(conv, float) and not math.isfinite(conv):
            raise ConfigError(f"{where(section, key)}[{section}] {key} must be finite, got {value!r}")
        check = checks.get(key)
        if check is not None and conv is not None and not check.ok(conv):
            raise ConfigError(f"{where(section, key)}[{section}] {key} must be {check.text}, got {value!r}")
        kwargs[key] = conv
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as e:
        raise ConfigError(f"{where(section)}[{section}] {e}") from e


def _merge(file_data: dict, overrides: dict) -> dict:
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in file_data.items()}
    for section, values in overrides.items():
        tgt = out.setdefault(section, {})
        for k, v in values.items():
            if v is not None:
                tgt[k] = v
    return out


def config_data(cfg_dict: dict) -> dict:
    """``CompanionConfig.to_dict()`` (e.g. from a log's /config) -> TOML-shaped data for ``load_config``."""
    data: dict = {}
    derived = set(cfg_dict.get("derived") or ())  # left out: derived again, the same way
    for section, values in cfg_dict.items():
        if not isinstance(values, dict):
            continue  # "source", "derived"
        values = {
            k: v
            for k, v in values.items()
            if k not in _DERIVED.get(section, ()) and v is not None and f"{section}.{k}" not in derived
        }
        if section in _TABLED:
            tables = values.pop("tables", {}) or {}
            values.update({k: dict(v) for k, v in tables.items()})
        data[section] = values
    return data


MAX_CONFIG_BYTES = 1 << 20


def load_config(
    path: str | Path | None = None,
    overrides: dict[str, dict] | None = None,
    check_components: bool = True,
    data: dict | None = None,
) -> CompanionConfig:
    """Load ``path`` (None = defaults only) and apply ``overrides`` ({section: {key: value}}, None = unset).

    ``data`` (TOML-shaped dict, see ``config_data``) is used instead of a file when given.
    Raises :class:`ConfigError` naming the file, line, section and key of anything wrong.
    """
    text, src = "", ""
    if data is None and path is not None:
        src = str(path)
        try:
            if Path(path).stat().st_size > MAX_CONFIG_BYTES:  # a config is a page of TOML, never megabytes
                raise ConfigError(f"{src}: not a config file: larger than {MAX_CONFIG_BYTES // 1024} KiB")
            text = Path(path).read_text(encoding="utf-8")
        except OSError as e:
            raise ConfigError(f"{src}: cannot read config: {e.strerror or e}") from e
        except UnicodeDecodeError as e:
            raise ConfigError(f"{src}: not a config file: byte {e.start} is not UTF-8 text") from e
    if data is None:
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as e:
            raise ConfigError(f"{src}: not valid TOML: {e}") from e
    elif path is not None:
        src = str(path)
    where = _Where(src, text)
    known = SECTIONS
    for section, values in data.items():
        if section not in known:
            raise ConfigError(
                f"{where(section)}unknown section [{section}]{_suggest(section, known)}; "
                f"known sections: {', '.join(known)}"
            )
        if not isinstance(values, dict):
            raise ConfigError(f"{where(section)}{section} must be a [table], got {values!r}")
    explicit_ctrl = set(data.get("controller", {})) | {
        k for k, v in (overrides or {}).get("controller", {}).items() if v is not None
    }
    merged = _merge(data, overrides or {})
    built = {}
    for section in known:
        values = dict(merged.get(section, {}))
        if section in _TABLED:
            tables = {k: v for k, v in values.items() if isinstance(v, dict)}
            values = {k: v for k, v in values.items() if not isinstance(v, dict)}
            sec = _build_section(section, values, where)
            built[section] = dataclasses.replace(sec, tables=tables)
        else:
            built[section] = _build_section(section, values, where)
    built["controller"] = _resolve_mode(built["controller"], explicit_ctrl, where)
    try:
        built["vehicle"] = built["vehicle"].resolve()
    except AirframeError as e:
        raise ConfigError(f"{where('vehicle', 'airframe')}[vehicle] airframe: {e}") from None
    built["mission"] = _resolve_rangefinder(built["mission"], set(merged.get("mission", {})), where)
    explicit_safety = set(merged.get("safety", {}))
    built["safety"] = _resolve_safety(built, explicit_safety, where)
    derived = tuple(f"safety.{k}" for k in SAFETY_DERIVED if k not in explicit_safety)
    cfg = CompanionConfig(**built, source=src, derived=derived)
    if check_components:
        check_stage_params(cfg, where)
    return cfg


SAFETY_DERIVED = ("min_clearance_m", "max_climb_mps", "max_descent_mps", "max_accel_up_mps2",
                  "max_accel_down_mps2")  # fmt: skip


def _resolve_safety(built: dict, explicit: set[str], where: _Where):
    """What ``[safety]`` leaves unset comes from the mission and the airframe: the floor ``min_clearance_m``
    is ``MIN_CLEARANCE_FRACTION`` of the clearance, the climb/descent limits the airframe's comfort limits,
    the bounded-authority band ``AUTHORITY_MARGIN`` x its comfort vertical acceleration.
    A floor at or above the clearance is an error naming both keys."""
    s, m, v = built["safety"], built["mission"], built["vehicle"]
    band = AUTHORITY_MARGIN * v.max_vert_accel_mps2
    derived = {
        "min_clearance_m": MIN_CLEARANCE_FRACTION * m.clearance_m,
        "max_climb_mps": v.max_climb_mps,
        "max_descent_mps": v.max_descent_mps,
        "max_accel_up_mps2": band,
        "max_accel_down_mps2": min(band, AUTHORITY_DOWN_MAX_G * v.g),
    }
    s = dataclasses.replace(s, **{k: val for k, val in derived.items() if k not in explicit})
    if not 0.0 < s.min_clearance_m < m.clearance_m:
        at = where("safety", "min_clearance_m") if "min_clearance_m" in explicit else where("mission")
        raise ConfigError(
            f"{at}[safety] min_clearance_m {s.min_clearance_m:g} m must be above 0 and below "
            f"[mission] clearance_m {m.clearance_m:g} m (unset, it is {MIN_CLEARANCE_FRACTION:g} x "
            "clearance_m)"
        )
    return s


def _resolve_rangefinder(m: MissionConfig, explicit: set[str], where: _Where) -> MissionConfig:
    """A named sensor (``[mission] rangefinder``) gives ``max_range_m`` unless set, which may not exceed it;
    a clearance whose beam over flat ground (clearance / cos(tilt)) is beyond its range is an error naming
    the sensor and its range."""
    if not m.rangefinder:
        return m
    sensor = rangefinder_models.get(m.rangefinder)
    if "max_range_m" not in explicit:
        m = dataclasses.replace(m, max_range_m=sensor.max_m)
    elif m.max_range_m > sensor.max_m:
        raise ConfigError(
            f"{where('mission', 'max_range_m')}[mission] max_range_m {m.max_range_m:g} m is beyond the "
            f"{sensor.title}'s {sensor.max_m:g} m ([mission] rangefinder {m.rangefinder!r})"
        )
    need = m.clearance_m / math.cos(m.tilt_rad)
    if need > sensor.max_m:
        raise ConfigError(
            f"{where('mission', 'rangefinder')}[mission] rangefinder {m.rangefinder!r}: the {sensor.title} "
            f"reaches {sensor.max_m:g} m, but clearance {m.clearance_m:g} m at tilt {m.tilt_deg:g} deg needs "
            f"{need:.1f} m"
        )
    return m


def _resolve_mode(ctrl: ControllerConfig, explicit: set[str], where: _Where) -> ControllerConfig:
    """``mode`` and ``name`` agree: position mode = the position controller (the autopilot tracks)."""
    if "mode" not in explicit:
        mode = "position" if ctrl.name in POSITION_CONTROLLERS else "attitude"
        return dataclasses.replace(ctrl, mode=mode)
    if ctrl.mode == "position":
        return dataclasses.replace(ctrl, name="position") if ctrl.name not in POSITION_CONTROLLERS else ctrl
    if ctrl.name in POSITION_CONTROLLERS:
        if "name" in explicit:
            raise ConfigError(
                f"{where('controller', 'mode')}[controller] mode 'attitude' needs an attitude "
                f"controller, not {ctrl.name!r}"
            )
        return dataclasses.replace(ctrl, name=DEFAULT_ATTITUDE_CONTROLLER)
    return ctrl


def _accepted_kwargs(factory) -> set[str] | None:
    """Keyword names a factory accepts (None = any, it has **kwargs)."""
    try:
        sig = inspect.signature(factory)
    except (TypeError, ValueError):
        return None
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in sig.parameters.values()):
        return None
    return {n for n, p in sig.parameters.items() if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)}


_BUILT_IN_KWARGS = {"planner": {"ctx"}, "controller": {"vehicle", "dt", "thrust_limits"}}


def check_stage_params(cfg: CompanionConfig, where: _Where | None = None) -> None:
    """The planner/controller exist and every ``[planner.NAME]``/``[controller.NAME]`` param is theirs."""
    import companion.control  # noqa: F401 - registers the controllers
    import companion.planner  # noqa: F401 - registers the planners
    from companion.control.base import CONTROLLERS
    from companion.planner.base import PLANNERS

    where = where or _Where(cfg.source, "")
    for section, reg, sec in (
        ("planner", PLANNERS, cfg.planner),
        ("controller", CONTROLLERS, cfg.controller),
    ):
        if sec.name not in reg.names():
            raise ConfigError(
                f"{where(section, 'name')}[{section}] name {sec.name!r}: unknown {section}"
                f"{_suggest(sec.name, reg.names())}; choose one of: {', '.join(reg.names())}"
            )
        for name, params in sec.tables.items():
            if name not in reg.names():
                raise ConfigError(
                    f"{where(section + '.' + name)}[{section}.{name}]: no {section} named {name!r}"
                    f"{_suggest(name, reg.names())}"
                )
            accepted = _accepted_kwargs(reg.factory(name))
            if accepted is None:
                continue
            accepted -= _BUILT_IN_KWARGS[section]
            for key in params:
                if key not in accepted:
                    raise ConfigError(
                        f"{where(section + '.' + name, key)}[{section}.{name}] unknown parameter {key!r}"
                        f"{_suggest(key, accepted)}; {name} takes: {', '.join(sorted(accepted)) or 'none'}"
                    )


# --- generated documents ---------------------------------------------------------------------------------

EXAMPLE_HEAD = (
    "# Terrain look-ahead companion: example config, generated by `python -m companion.config --example`\n"
    "# from the schema in companion/config.py -- edit the schema, not this file. Every key with its unit;\n"
    "# omit a key to use its default. Run: companion run --config companion/configs/example.toml\n"
    "# (CLI flags override these values)\n"
)
_EXAMPLE_TABLES = {  # (commented line, its comment) after the section's keys
    "planner": [
        ("[planner.qp]", "one planner's keyword parameters (checked at start), e.g."),
        ("replan_s = 0.05", "s, qp: solve every 0.05 s (20 Hz) and fly the last plan on"),
    ],
    "controller": [
        ("[controller.pid]", "one controller's keyword parameters, e.g."),
        ("kp = 13.8", "1/s^2, pid: altitude proportional gain"),
    ],
}


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    return repr(v)


def _comment(k: Key) -> str:
    unit = k.unit or ""
    return (f"{unit}, {k.doc}" if unit else k.doc) + (f"; omit = {k.unset}" if k.unset else "")


def example_toml() -> str:
    """``companion/configs/example.toml``: every key, its unit and meaning, at its default (commented out
    when leaving it out means something else: derived or unset)."""
    lines = [EXAMPLE_HEAD.rstrip("\n")]
    section = None
    for k in schema():
        if k.section != section:
            lines += [f"{'# ' + a:<32} # {c}" for a, c in _EXAMPLE_TABLES.get(section, ())]
            section = k.section
            lines += ["", f"[{section}]"]
        if k.unset == "from the airframe":
            value = getattr(_default_vehicle(), k.name)
        elif k.default is None:
            value = k.example
        else:
            value = k.default
        assign = f"{k.name} = {toml_value(value)}"
        commented = k.default is None or bool(k.unset)
        left = f"# {assign}" if commented else assign
        lines.append(f"{left:<32} # {_comment(k)}")
    lines += [f"{'# ' + a:<32} # {c}" for a, c in _EXAMPLE_TABLES.get(section, ())]
    return "\n".join(lines) + "\n"


def _default_text(k: Key) -> str:
    if k.unset:
        return k.unset
    if k.default is None:
        return "unset"
    return f"`{toml_value(k.default)}`"


def markdown_table() -> str:
    """docs/reference.md's config table: section, key, unit, default, meaning."""
    lines = ["| section | key | unit | default | meaning |", "|---|---|---|---|---|"]
    for k in schema():
        doc = k.doc.replace("|", "\\|")
        lines.append(f"| `[{k.section}]` | `{k.name}` | {k.unit or '-'} | {_default_text(k)} | {doc} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    import argparse

    p = argparse.ArgumentParser(
        prog="python -m companion.config", description="The config schema's documents."
    )
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--example", action="store_true", help="print companion/configs/example.toml")
    g.add_argument("--table", action="store_true", help="print the config table of docs/reference.md")
    a = p.parse_args(argv)
    sys.stdout.write(example_toml() if a.example else markdown_table())
    return 0


__all__ = [
    "CompanionConfig",
    "ConfigError",
    "ControllerConfig",
    "LinkConfig",
    "LogConfig",
    "MissionConfig",
    "PlannerConfig",
    "TerrainConfig",
    "Key",
    "VehicleConfig",
    "check_stage_params",
    "example_toml",
    "markdown_table",
    "schema",
    "config_data",
    "load_config",
    "section_keys",
    "section_types",
]


if __name__ == "__main__":
    sys.exit(main())
