"""The companion's configuration: one TOML file -> a frozen :class:`CompanionConfig`.

Every key, its unit and its default (``companion/configs/example.toml`` is the same, commented):

============  ==================  ==========  =====================================================
section       key                 unit        meaning (default)
============  ==================  ==========  =====================================================
[link]        connect             --          pymavlink connection string (``udpin:0.0.0.0:14550``)
[link]        baud                bit/s       serial baud rate (57600)
[link]        sysid               --          vehicle system id; 0 = the first autopilot heard (1)
[link]        heartbeat_hz        Hz          own HEARTBEAT rate, autopilot time (1.0)
[link]        link_timeout_s      s           no autopilot heartbeat this long = link lost (3.0)
[link]        stream_hz           Hz          requested ATTITUDE/LOCAL_POSITION_NED/DISTANCE_SENSOR rate (100)
[link]        lockstep            bool        answer every LOCAL_POSITION_NED, setpoint or TIMESYNC (false)
[mission]     clearance_m         m           desired clearance above the terrain c* (40)
[mission]     speed_mps           m/s         forward speed along +x (10)
[mission]     distance_m          m           fly this far along track, then hold; omit/inf = forever
[mission]     tilt_deg            deg         beam tilt from body down toward the nose (45)
[mission]     max_range_m         m           rangefinder maximum range (70)
[mission]     auto_takeoff        bool        arm, take off and switch mode by itself (false; SITL use)
[mission]     takeoff_alt_m       m           take-off altitude; omit = clearance_m
[planner]     name                --          planner (``qp``); ``[planner.NAME]`` tables hold its params
[controller]  name                --          controller (``position``); ``[controller.NAME]`` = params
[controller]  mode                --          ``position`` | ``attitude``; omit = from the controller
[controller]  thrust_limits       bool        respect the thrust limits (true)
[vehicle]     airframe            --          airframe file, bundled name or .toml path (``thesis``)
[vehicle]     mass_kg             kg          vehicle mass; omit = from the airframe (each [vehicle] number)
[vehicle]     g                   m/s^2       gravity
[vehicle]     thrust_min_n        N           minimum thrust
[vehicle]     thrust_max_n        N           maximum thrust; normalises SET_ATTITUDE_TARGET
[vehicle]     iyy                 kg m^2      pitch inertia
[vehicle]     max_pitch_rad       rad         pitch command limit (the airframe's tilt limit)
[vehicle]     max_climb_mps       m/s         comfort climb rate
[vehicle]     max_descent_mps     m/s         comfort descent rate
[vehicle]     max_vert_accel_mps2 m/s^2       comfort vertical acceleration
[vehicle]     max_accel_mps2      m/s^2       comfort horizontal acceleration
[ingest]      stale_s             s           older than the newest autopilot time by more = stale (0.5)
[ingest]      tilt_override       bool        use tilt_deg instead of the reported orientation (false)
[ingest]      sensor_id           --          DISTANCE_SENSOR id to use; omit = any
[ingest]      reboot_back_s       s           autopilot time going back by more = reboot (2.0)
[filter]      kind                --          ``none`` | ``lowpass`` | ``median`` (median)
[filter]      cutoff_hz           Hz          lowpass cutoff (5.0)
[filter]      window              samples     median window (5)
[filter]      gate_m              m           outlier gate against the map (8.0)
[filter]      glitch_m            m           a step larger than this is a glitch (2.0)
[filter]      glitch_samples      samples     consistent glitches that re-base the level (3)
[filter]      healthy_after       samples     good readings in a row to be healthy (3)
[filter]      timeout_s           s           no good reading this long = unhealthy (1.0)
[filter]      stuck_s             s           no variation this long while moving = stuck (3.0)
[filter]      stuck_tol_m         m           variation below this counts as none (0.02)
[filter]      fill_gap_m          m           gaps up to this are filled between hits (0.5)
[filter]      gate_min_count      samples     samples a map cell needs before it may gate (3)
[filter]      glitch_radius_m     m           along-track neighbourhood a new hit is compared with (2.0)
[filter]      stuck_min_speed_mps m/s         the stuck check runs only while moving faster (1.0)
[filter]      min_beam_down       --          beam world down component below this sees no terrain (0.05)
[filter]      max_extrapolate_s   s           position moved to the range sample's time up to this (0.2)
[terrain]     cell_m              m           terrain map grid (0.1)
[terrain]     ahead_m             m           map extent ahead of the vehicle (120)
[terrain]     behind_m            m           map extent kept behind the vehicle (60)
[safety]      min_clearance_m     m           clearance floor: climb when below (0.25 x clearance_m)
[safety]      safe_clearance_m    m           clearance to climb to on sensor loss (40)
[safety]      sensor_timeout_s    s           no healthy range this long = sensor-loss failsafe (1)
[safety]      terrain_failsafe_s  s           sensor loss this long = hold/land (5)
[safety]      failsafe_action     --          ``hold`` | ``land`` (hold)
[safety]      ceiling_agl_m       m           never command more than this above ground (120)
[safety]      max_climb_mps       m/s         climb-rate limit (the airframe's)
[safety]      max_descent_mps     m/s         descent-rate limit (the airframe's)
[safety]      ter_margin_m        m           WPNAV_TER_MARGIN-like slow-down margin M (10)
[safety]      min_speed_scale     --          lowest forward-speed scale (0.01)
[safety]      hysteresis_m        m           low-clearance exit margin (2.0)
[safety]      below_m             m           either side of the vehicle: "the ground below" (2.0)
[safety]      near_behind_m       m           nearby terrain behind, for the sensor-loss climb (10)
[safety]      near_ahead_m        m           nearby terrain ahead, for the sensor-loss climb (80)
[safety]      range_margin        --          use at most this fraction of the max range (0.9)
[log]         path                --          MCAP log path; omit = no log
[log]         every_message       bool        log every MAVLink message in and out (true)
============  ==================  ==========  =====================================================

The ``[ingest]``, ``[filter]`` and ``[safety]`` keys are the fields of ``IngestConfig``,
``FilterConfig`` and ``SafetyConfig``; ``[vehicle]`` those of ``VehicleParams``. Unknown keys,
wrong types and out-of-range values raise :class:`ConfigError` naming the file, line, section
and key (with close matches). Planner/controller params are checked against the constructor's
signature at load time, and again when the stage is built.
"""

from __future__ import annotations

import dataclasses
import difflib
import inspect
import math
import re
import tomllib
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from companion.airframe import AirframeError
from companion.control.base import VehicleParams

DEFAULT_AIRFRAME = "thesis"
# [safety] min_clearance_m, when not set: this fraction of [mission] clearance_m (10 m at the default 40 m)
MIN_CLEARANCE_FRACTION = 0.25
DEFAULT_ATTITUDE_CONTROLLER = "mpc"  # what ``--mode attitude`` picks when no controller is named
POSITION_CONTROLLERS = ("position",)


class ConfigError(ValueError):
    """A bad config: names the file, line, section and key."""


@dataclass(frozen=True, slots=True)
class LinkConfig:
    connect: str = "udpin:0.0.0.0:14550"  # pymavlink connection string
    baud: int = 57600  # bit/s, serial only
    sysid: int = 1  # vehicle system id; 0 = the first autopilot heard
    heartbeat_hz: float = 1.0  # Hz of autopilot time
    link_timeout_s: float = 3.0  # s of local time without an autopilot heartbeat
    stream_hz: float = 100.0  # Hz, requested sensor/state message rate
    # SITL lockstep (sitl --lockstep): answer every LOCAL_POSITION_NED -- with the setpoint when one is
    # due, else with a TIMESYNC request stamped with its time -- so the take-off is in lockstep too
    lockstep: bool = False


@dataclass(frozen=True, slots=True)
class MissionConfig:
    clearance_m: float = 40.0  # m
    speed_mps: float = 10.0  # m/s
    distance_m: float | None = None  # m; None = forever
    tilt_deg: float = 45.0  # deg from body down toward the nose
    max_range_m: float = 70.0  # m, rangefinder maximum
    auto_takeoff: bool = False
    takeoff_alt_m: float | None = None  # m; None = clearance_m

    @property
    def takeoff_alt(self) -> float:
        return self.clearance_m if self.takeoff_alt_m is None else self.takeoff_alt_m

    @property
    def tilt_rad(self) -> float:
        return math.radians(self.tilt_deg)


@dataclass(frozen=True, slots=True)
class PlannerConfig:
    name: str = "qp"
    tables: dict[str, dict] = field(default_factory=dict)  # planner name -> its params

    @property
    def params(self) -> dict:
        return dict(self.tables.get(self.name, {}))


@dataclass(frozen=True, slots=True)
class ControllerConfig:
    name: str = "position"
    mode: str = "position"  # "position" | "attitude"
    thrust_limits: bool = True
    tables: dict[str, dict] = field(default_factory=dict)  # controller name -> its params

    @property
    def params(self) -> dict:
        return dict(self.tables.get(self.name, {}))


@dataclass(frozen=True, slots=True)
class VehicleConfig:
    """The ``[vehicle]`` section: an airframe file and, optionally, numbers that override it."""

    airframe: str = DEFAULT_AIRFRAME  # bundled airframe name or an airframe .toml path
    mass_kg: float | None = None  # kg; None = from the airframe
    g: float | None = None  # m/s^2
    thrust_min_n: float | None = None  # N
    thrust_max_n: float | None = None  # N; normalises SET_ATTITUDE_TARGET thrust
    iyy: float | None = None  # kg m^2
    max_pitch_rad: float | None = None  # rad; None = the airframe's tilt_max_rad
    max_climb_mps: float | None = None  # m/s
    max_descent_mps: float | None = None  # m/s
    max_vert_accel_mps2: float | None = None  # m/s^2
    max_accel_mps2: float | None = None  # m/s^2

    def resolve(self) -> VehicleParams:
        """The airframe's model with the numbers set here instead. Raises AirframeError."""
        base = VehicleParams.load(self.airframe)
        set_here = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "airframe"}
        return dataclasses.replace(base, **{k: v for k, v in set_here.items() if v is not None})


def _default_vehicle() -> VehicleParams:
    return VehicleParams.load(DEFAULT_AIRFRAME)


@dataclass(frozen=True, slots=True)
class TerrainConfig:
    cell_m: float = 0.1  # m
    ahead_m: float = 120.0  # m
    behind_m: float = 60.0  # m


@dataclass(frozen=True, slots=True)
class LogConfig:
    path: str | None = None  # MCAP path; None = no log
    every_message: bool = True  # every MAVLink message in and out


@dataclass(frozen=True)
class CompanionConfig:
    link: LinkConfig = field(default_factory=LinkConfig)
    mission: MissionConfig = field(default_factory=MissionConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    vehicle: VehicleParams = field(default_factory=_default_vehicle)  # [vehicle], resolved
    ingest: Any = None  # companion.ingest.IngestConfig
    filter: Any = None  # companion.filter.FilterConfig
    terrain: TerrainConfig = field(default_factory=TerrainConfig)
    safety: Any = None  # companion.safety.SafetyConfig
    log: LogConfig = field(default_factory=LogConfig)
    source: str = ""  # the file it came from ("" = defaults)

    def __post_init__(self):
        types_ = _stage_types()
        for name in ("ingest", "filter", "safety"):
            if getattr(self, name) is None:
                object.__setattr__(self, name, types_[name]())

    def to_dict(self) -> dict:
        out = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            out[f.name] = dataclasses.asdict(v) if dataclasses.is_dataclass(v) else v
        return out

    def ingest_config(self, autopilot_sysid: int):
        """IngestConfig with what other sections own: the vehicle's sysid and the mission's tilt."""
        return dataclasses.replace(
            self.ingest, autopilot_sysid=autopilot_sysid, tilt_deg=self.mission.tilt_deg
        )


# --- loading --------------------------------------------------------------------------------------------

_DERIVED = {"ingest": {"autopilot_sysid", "tilt_deg"}}  # owned by [link]/[mission], not settable here
_TABLED = {"planner", "controller"}  # sections whose sub-tables are per-stage params

# Range checks for our own sections: (predicate, description).
_POS = (lambda v: v > 0, "> 0")
_NONNEG = (lambda v: v >= 0, ">= 0")
_RANGES: dict[tuple[str, str], tuple] = {
    ("link", "baud"): _POS,
    ("link", "sysid"): (lambda v: 0 <= v <= 255, "in 0..255"),
    ("link", "heartbeat_hz"): _POS,
    ("link", "link_timeout_s"): _POS,
    ("link", "stream_hz"): _POS,
    ("mission", "clearance_m"): _POS,
    ("mission", "speed_mps"): _NONNEG,
    ("mission", "distance_m"): _POS,
    ("mission", "tilt_deg"): (lambda v: 0 <= v < 90, "in [0, 90)"),
    ("mission", "max_range_m"): _POS,
    ("mission", "takeoff_alt_m"): _POS,
    ("controller", "mode"): (lambda v: v in ("position", "attitude"), "'position' or 'attitude'"),
    ("vehicle", "mass_kg"): _POS,
    ("vehicle", "g"): _POS,
    ("vehicle", "thrust_min_n"): _NONNEG,
    ("vehicle", "thrust_max_n"): _POS,
    ("vehicle", "iyy"): _POS,
    ("vehicle", "max_pitch_rad"): (lambda v: 0 < v < math.pi / 2, "in (0, pi/2)"),
    ("vehicle", "max_climb_mps"): _POS,
    ("vehicle", "max_descent_mps"): _POS,
    ("vehicle", "max_vert_accel_mps2"): _POS,
    ("vehicle", "max_accel_mps2"): _POS,
    ("terrain", "cell_m"): _POS,
    ("terrain", "ahead_m"): _POS,
    ("terrain", "behind_m"): _NONNEG,
    ("filter", "kind"): (lambda v: v in ("none", "lowpass", "median"), "'none', 'lowpass' or 'median'"),
    ("safety", "failsafe_action"): (lambda v: v in ("hold", "land"), "'hold' or 'land'"),
}


def _stage_types() -> dict[str, type]:
    from companion.filter import FilterConfig
    from companion.ingest import IngestConfig
    from companion.safety import SafetyConfig

    return {"ingest": IngestConfig, "filter": FilterConfig, "safety": SafetyConfig}


def section_types() -> dict[str, type]:
    """Section name -> the dataclass it fills."""
    st = _stage_types()
    return {
        "link": LinkConfig,
        "mission": MissionConfig,
        "planner": PlannerConfig,
        "controller": ControllerConfig,
        "vehicle": VehicleConfig,
        "ingest": st["ingest"],
        "filter": st["filter"],
        "terrain": TerrainConfig,
        "safety": st["safety"],
        "log": LogConfig,
    }


def section_keys(section: str) -> list[str]:
    cls = section_types()[section]
    keys = [f.name for f in dataclasses.fields(cls) if f.name not in _DERIVED.get(section, ())]
    return [k for k in keys if k != "tables"]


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
    cls = section_types()[section]
    hints = typing.get_type_hints(cls)
    allowed = section_keys(section)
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
        check = _RANGES.get((section, key))
        if check is not None and conv is not None and not check[0](conv):
            raise ConfigError(f"{where(section, key)}[{section}] {key} must be {check[1]}, got {value!r}")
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
    for section, values in cfg_dict.items():
        if not isinstance(values, dict):
            continue  # "source"
        values = {k: v for k, v in values.items() if k not in _DERIVED.get(section, ()) and v is not None}
        if section in _TABLED:
            tables = values.pop("tables", {}) or {}
            values.update({k: dict(v) for k, v in tables.items()})
        data[section] = values
    return data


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
            text = Path(path).read_text(encoding="utf-8")
        except OSError as e:
            raise ConfigError(f"{src}: cannot read config: {e.strerror or e}") from e
    if data is None:
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as e:
            raise ConfigError(f"{src}: not valid TOML: {e}") from e
    elif path is not None:
        src = str(path)
    where = _Where(src, text)
    known = section_types()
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
    built["safety"] = _resolve_safety(built, set(merged.get("safety", {})), where)
    cfg = CompanionConfig(**built, source=src)
    if check_components:
        check_stage_params(cfg, where)
    return cfg


def _resolve_safety(built: dict, explicit: set[str], where: _Where):
    """What ``[safety]`` leaves unset comes from the mission and the airframe: the floor ``min_clearance_m``
    is ``MIN_CLEARANCE_FRACTION`` of the clearance, the climb/descent limits the airframe's comfort limits.
    A floor at or above the clearance is an error naming both keys."""
    s, m, v = built["safety"], built["mission"], built["vehicle"]
    derived = {
        "min_clearance_m": MIN_CLEARANCE_FRACTION * m.clearance_m,
        "max_climb_mps": v.max_climb_mps,
        "max_descent_mps": v.max_descent_mps,
    }
    s = dataclasses.replace(s, **{k: val for k, val in derived.items() if k not in explicit})
    if not 0.0 < s.min_clearance_m < m.clearance_m:
        at = where("safety", "min_clearance_m") if "min_clearance_m" in explicit else where("mission")
        raise ConfigError(
            f"{at}[safety] min_clearance_m {s.min_clearance_m:g} m must be above 0 and below "
            f"[mission] clearance_m {m.clearance_m:g} m (unset, it is {MIN_CLEARANCE_FRACTION:g} x clearance_m)"
        )
    return s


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
            accepted = _accepted_kwargs(reg._factories[name])
            if accepted is None:
                continue
            accepted -= _BUILT_IN_KWARGS[section]
            for key in params:
                if key not in accepted:
                    raise ConfigError(
                        f"{where(section + '.' + name, key)}[{section}.{name}] unknown parameter {key!r}"
                        f"{_suggest(key, accepted)}; {name} takes: {', '.join(sorted(accepted)) or 'none'}"
                    )


__all__ = [
    "CompanionConfig",
    "ConfigError",
    "ControllerConfig",
    "LinkConfig",
    "LogConfig",
    "MissionConfig",
    "PlannerConfig",
    "TerrainConfig",
    "VehicleConfig",
    "check_stage_params",
    "config_data",
    "load_config",
    "section_keys",
    "section_types",
]
