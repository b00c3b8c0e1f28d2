"""The flight runner: one complete flight from a scenario -> metrics and log paths.

Every tool (demo, thesis tables, sweeps, benchmarks, loopback tests) flies through ``fly()``.

* ``transport="pipe"`` (default): SITL and companion in this process, joined by the
  in-memory MAVLink pipe (real MAVLink bytes, encoded and parsed), stepped in lockstep:
  deterministic for a given seed and as fast as the CPU allows.
* ``transport="udp"``: ``sitl`` and ``companion run`` as two processes on UDP loopback,
  SITL in ``--lockstep`` -- the way a user runs them.

    python -m tools.fly --terrain double_step --planner cubic --controller pid
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import math
import re
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from tools.metrics import failed, flight_metrics

LOCKSTEP_TIMEOUT_S = 1.0  # s wall, sitl --lockstep-timeout for two-process flights
THESIS_METHOD = ("gaussian", "pid")  # the thesis's own method (Ch. 3 / 5: Gaussian planner + PID)
BEST_METHOD = ("qp", "mpc")  # this project's best method in the thesis's comparison (its tables' column)
DEFAULT_METHOD = ("envelope", "mpc")  # the companion's default: speed planned with the altitude, safe low


@dataclass(frozen=True)
class Scenario:
    """Everything that defines a flight. Units in the names."""

    terrain: str = "step"
    preset: str = "thesis"
    physics: str = "planar"
    flavor: str = "ardupilot"
    planner: str = DEFAULT_METHOD[0]
    controller: str = "mpc"
    mode: str = "attitude"  # "attitude" | "position"
    tilt_deg: float = 45.0
    speed_mps: float = 10.0
    clearance_m: float = 40.0
    distance_m: float = 110.0
    noise: str = "uniform"  # "uniform" | "gaussian" | "none"
    noise_m: float = 0.5
    dropout: float = 0.0
    spike: float = 0.0
    seed: int = 0
    # False: the thesis's "without input constraints" -- the controller ignores the limits and (planar
    # physics) the SITL plant applies any thrust, negative included (sitl --no-thrust-limits)
    thrust_limits: bool = True
    filter: str = "median"
    # "ground": a real take-off first; "airborne": the thesis's start (B.1 Xp) -- armed, in GUIDED/OFFBOARD
    # at clearance_m above the terrain at x = 0, trimmed, at speed_mps (sitl --start-airborne); "hover": the
    # same at rest (sitl --start-airborne --start-vx 0), the companion accelerates to speed_mps itself
    start: str = "ground"
    log_messages: bool = True  # the companion logs every MAVLink message ([log] every_message)
    # False (in-process only): the companion writes no log at all -- for sweeps that keep only the numbers
    # (the metrics come from the truth log; the log writer's thread only costs GIL hand-overs every cycle)
    write_companion_log: bool = True
    # False: the thesis's authority (the vehicle's whole thrust range, no hold-time check) instead of the
    # companion's bounded authority around hover ([safety] bounded_authority)
    bounded_authority: bool = True
    truth_rate_hz: float = 0.0  # Hz, SITL truth log rows; 0 = every physics step (400 Hz)
    # the airframe the companion is told ("" = the SITL's preset): another one flies a model the companion
    # must calibrate from the autopilot's parameters
    airframe: str = ""
    rf_faults: str = ""  # rangefinder faults, space-separated KIND@START+DUR[:VALUE] (sitl --rf-fault)
    # link faults on both directions of the in-process link (sitl.linkfaults spec, e.g.
    # "loss=0.05,latency=0.03,outage=3+2"; "" = none), seeded by ``seed``; over UDP through a relay
    # (sitl.linkfaults.Relay) with the SITL free-running, the faults timed by the wall clock
    link_faults: str = ""
    reboot: str = ""  # autopilot reboot mid-flight, T[+D] s (sitl --reboot-at, sitl.autopilot.reboot)
    # the autopilot's hover throttle parameter off by this fraction (sitl --hover-param-error): a stored
    # MOT_THST_HOVER / MPC_THR_HOVER that is not this flight's hover
    hover_param_error: float = 0.0
    # the 2-D ground instead of ``terrain`` (sitl --field: FAMILY[:K=V,...] or file:PATH.asc|.tif); "" = the
    # terrain profile
    field: str = ""
    # deg from north toward east: the companion's track (companion --heading) and the SITL's world laid
    # along it (sitl --heading: a profile extruded across it); not 0 needs physics "full"
    heading_deg: float = 0.0
    wind: str = ""  # sitl --wind SPEED[@FROM][,dryden][,gust=T+D:AMP] (sitl.dynamics.wind.parse_wind)
    # a real sensor of companion.rangefinders (sitl --rangefinder MODEL, the companion's [mission]
    # rangefinder): "" = the ideal beam of noise/noise_m and the companion's default max range
    rangefinder: str = ""
    # more rangefinders, space-separated MODEL@TILT_DEG (sitl --extra-beam): DISTANCE_SENSOR id 1, 2, ...;
    # the companion reads them as ``sensors`` says
    extra_beams: str = ""
    # the companion's [ingest] sensors (companion.filter.fusion): "" = one beam, as always; e.g. "0,1" fuses
    # the main beam (id 0) and the first extra beam with their reported orientations, "0=tf03,1=tf03" with
    # their models' variances (fused_sensors(): the ids of this scenario's beams with their models)
    sensors: str = ""
    # what covers the ground (sitl --cover FAMILY[:K=V,...], --water ponds[:K=V,...], --dust START+DUR[:P],
    # space-separated; docs/surfaces.md) and the surface the companion holds its clearance above
    # ([terrain] surface: "ground" | "canopy")
    cover: str = ""
    water: str = ""
    dust: str = ""
    surface: str = "ground"
    stable_floor: bool = False  # [terrain] stable_floor: with surface "ground", keep the lower of two levels

    @property
    def companion_airframe(self) -> str:
        return self.airframe or self.preset

    def label(self) -> str:
        return f"{self.planner}+{self.controller if self.mode == 'attitude' else 'position'}"

    def slug(self) -> str:
        """A file-name-safe name, unique per scenario: a short hash of every field that differs from the
        defaults is appended, so parallel flights never share a log."""
        ground = safe_name(self.field or self.terrain)
        base = f"{ground}-{self.label().replace('+', '_')}-{self.tilt_deg:g}deg-s{self.seed}"
        diff = [(f.name, getattr(self, f.name)) for f in dataclasses.fields(self)]
        diff = [(k, v) for k, v in diff if v != _DEFAULTS[k]]
        if not diff:
            return base
        return f"{base}-{hashlib.sha1(repr(diff).encode()).hexdigest()[:8]}"


_DEFAULTS = {f.name: f.default for f in dataclasses.fields(Scenario)}
STARTS = ("ground", "airborne", "hover")
AIRBORNE = ("airborne", "hover")  # the starts in the air


class ScenarioError(ValueError):
    """A scenario that cannot be flown (bad terrain, preset or companion config): one line naming it."""


def safe_name(text: str) -> str:
    """``text`` as one file-name component: a ``file:PATH`` terrain becomes ``file-STEM``; anything but
    letters, digits, ``.``, ``_`` and ``-`` becomes ``_`` (no folders, no drive letters, no ``..``)."""
    if text.startswith("file:"):
        text = "file-" + Path(text[5:]).stem
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip(".") or "_"


def validate(scn: Scenario) -> None:
    """Raise :class:`ScenarioError` (one line) for what would stop the flight before it starts: the start,
    the terrain, the preset (SITL and companion read the same file) and the companion's config."""
    from companion.config import ConfigError
    from sitl.dynamics import PresetError, WindSpecError, load_preset, parse_wind
    from sitl.terrain import make_field, make_terrain

    if scn.start not in STARTS:
        raise ScenarioError(f"start must be one of {', '.join(STARTS)}, not {scn.start!r}")
    from companion.safety import Safety
    from sitl.linkfaults import LinkFaultError, LinkFaults

    try:
        LinkFaults.parse(scn.link_faults, scn.seed)
    except LinkFaultError as e:
        raise ScenarioError(str(e)) from None
    if scn.reboot:
        from sitl.autopilot.reboot import RebootSpecError, parse_reboot

        try:
            parse_reboot(scn.reboot)
        except RebootSpecError as e:
            raise ScenarioError(str(e)) from None

    if scn.heading_deg and scn.physics != "full":
        raise ScenarioError("heading_deg needs physics full (the planar model flies along north only)")
    try:
        load_preset(scn.preset)
        if scn.field:
            make_field(scn.field, seed=scn.seed, heading_deg=scn.heading_deg)
        else:
            make_terrain(scn.terrain, seed=scn.seed)
        if scn.wind:
            parse_wind(scn.wind, scn.seed)
        cfg = companion_config(scn, Path("x.mcap"))
    except ConfigError as e:
        raise ScenarioError(f"companion config: {e}") from None
    except (PresetError, WindSpecError, ValueError, OSError) as e:
        raise ScenarioError(str(e)) from None
    m = cfg.mission
    problems = Safety(cfg.safety, m.clearance_m, m.tilt_rad, m.max_range_m).start_check()
    if problems:  # what the companion's start check would refuse before take-off
        raise ScenarioError(f"companion start check: {'; '.join(problems)}")


@dataclass
class FlightResult:
    scenario: Scenario
    metrics: dict
    truth_log: Path
    companion_log: Path
    status: str
    sim_s: float
    wall_s: float
    engage_t: float | None = None
    extra: dict = field(default_factory=dict)
    # the /truth rows the metrics came from (kept so callers need not decode the log again)
    truth_rows: list | None = field(default=None, repr=False, compare=False)

    @property
    def failure(self) -> str | None:
        """Why the mission failed (not completed, ground contact, never engaged), or None."""
        return failed(self.metrics)

    def as_dict(self) -> dict:
        d = dataclasses.asdict(dataclasses.replace(self, truth_rows=None))
        d.pop("truth_rows")
        d["truth_log"], d["companion_log"] = str(self.truth_log), str(self.companion_log)
        return d


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def sim_timeout_s(scn: Scenario) -> float:
    """Simulated time budget: take-off (unless airborne), the distance at speed, and a generous margin; from a
    hover, the distance at 1 m/s more (a planner that speeds up only as far as it sees, low over the ground,
    may fly that slowly; the budget only costs a flight that never finishes)."""
    takeoff = 0.0 if scn.start in AIRBORNE else 30.0
    slow = scn.distance_m / 1.0 if scn.start == "hover" else 0.0
    return takeoff + 2.0 * scn.distance_m / max(scn.speed_mps, 0.5) + 30.0 + slow


def _check(scn: Scenario) -> None:
    if scn.start not in STARTS:
        raise ValueError(f"Scenario.start must be one of {STARTS}, not {scn.start!r}")


def start_vx(scn: Scenario) -> float:
    """Along-track speed at an airborne start: the asked speed, or 0 for a hover start."""
    return float(scn.speed_mps) if scn.start == "airborne" else 0.0


def sitl_args(scn: Scenario, out: str, truth_log: Path, lockstep: bool = True) -> list[str]:
    _check(scn)
    args = [
        "--out", out, "--flavor", scn.flavor, "--preset", scn.preset, "--physics", scn.physics,
        *(["--field", scn.field] if scn.field else ["--terrain", scn.terrain]),
        "--tilt-deg", str(scn.tilt_deg), "--seed", str(scn.seed),
        "--noise", scn.noise, "--noise-m", str(scn.noise_m), "--dropout", str(scn.dropout),
        "--spike", str(scn.spike), "--duration", str(sim_timeout_s(scn)), "--truth-log", str(truth_log),
    ]  # fmt: skip
    if scn.truth_rate_hz:
        args += ["--truth-rate", str(scn.truth_rate_hz)]
    for fault in scn.rf_faults.split():
        args += ["--rf-fault", fault]
    if scn.reboot:
        args += ["--reboot-at", scn.reboot]
    if scn.hover_param_error:
        args += ["--hover-param-error", repr(float(scn.hover_param_error))]
    if scn.heading_deg:
        args += ["--heading", repr(float(scn.heading_deg))]
    if scn.wind:
        args += ["--wind", scn.wind]
    if scn.rangefinder:
        args += ["--rangefinder", scn.rangefinder]
    for beam in scn.extra_beams.split():
        args += ["--extra-beam", beam]
    if scn.cover:
        args += ["--cover", scn.cover]
    if scn.water:
        args += ["--water", scn.water]
    for burst in scn.dust.split():
        args += ["--dust", burst]
    if scn.start in AIRBORNE:
        args += ["--start-airborne", "--start-alt", str(scn.clearance_m), "--start-vx", str(start_vx(scn))]
    if not scn.thrust_limits and scn.physics == "planar":
        args.append("--no-thrust-limits")  # the full model's rotors cannot reverse: its plant keeps them
    # the companion answers every period (companion --lockstep): a timeout means it stalled (a loaded
    # machine), not that it stopped answering, so wait long enough that it never decides a flight
    return [*args, "--lockstep", "--lockstep-timeout", str(LOCKSTEP_TIMEOUT_S)] if lockstep else args


VEHICLE_SYSID = 1  # the system id of the SITL the runner starts (`sitl --sysid`'s default): named, not "auto"


def companion_args(
    scn: Scenario, connect: str, log: Path, config: Path | None = None, lockstep: bool = True
) -> list[str]:
    """``companion`` argv; ``config`` is a TOML file with what has no flag (``log_config``). With
    ``lockstep`` the companion answers every period (``--lockstep``), so a SITL in another process stays
    in lockstep through the take-off too (in-process, the runner steps both itself)."""
    return [
        "run", "--connect", connect, "--sysid", str(VEHICLE_SYSID), "--planner", scn.planner,
        "--controller", scn.controller,
        "--mode", scn.mode, "--clearance", str(scn.clearance_m), "--speed", str(scn.speed_mps),
        "--tilt-deg", str(scn.tilt_deg), "--distance", str(scn.distance_m), "--filter", scn.filter,
        "--airframe", scn.companion_airframe, "--auto-takeoff", "--log", str(log),
    ] + (["--heading", repr(float(scn.heading_deg))] if scn.heading_deg else []) + (
        ["--lockstep"] if lockstep else []
    ) + ([] if scn.thrust_limits else ["--no-thrust-limits"]) + (
        [] if config is None else ["--config", str(config)]
    )  # fmt: skip


def sim_config(scn: Scenario, out: str, truth_log: Path):
    """The in-process SITL's config, built directly (``sitl_args`` renders the same for a ``sitl`` process
    without ``--lockstep``; a test checks the two agree)."""
    from sitl.cli import DEFAULT_SPEEDUP, FREE_RUN_SPEEDUP
    from sitl.sim import SimConfig

    _check(scn)
    air = scn.start in AIRBORNE
    d = SimConfig()
    return SimConfig(
        out=(out,), flavor=scn.flavor, preset=scn.preset, physics=scn.physics, terrain=scn.terrain,
        tilt_deg=float(scn.tilt_deg), seed=scn.seed, noise=scn.noise, noise_m=float(scn.noise_m),
        dropout=float(scn.dropout), spike=float(scn.spike), duration_s=sim_timeout_s(scn),
        truth_log=str(truth_log), truth_rate_hz=float(scn.truth_rate_hz), start_airborne=air,
        start_alt_m=float(scn.clearance_m) if air else d.start_alt_m,
        start_vx_mps=start_vx(scn) if air else d.start_vx_mps,
        thrust_limits=scn.thrust_limits or scn.physics != "planar",
        speedup=DEFAULT_SPEEDUP, free_run_speedup=FREE_RUN_SPEEDUP, rf_faults=tuple(scn.rf_faults.split()),
        reboot=scn.reboot, hover_param_scale=1.0 + float(scn.hover_param_error),
        field_spec=scn.field, heading_deg=float(scn.heading_deg), wind=scn.wind,
        rangefinder=scn.rangefinder, extra_beams=tuple(scn.extra_beams.split()),
        cover=scn.cover, water=scn.water, dust=tuple(scn.dust.split()),
    )  # fmt: skip


def companion_config(scn: Scenario, log: Path, connect: str = "pipe"):
    """The in-process companion's config, built directly (``companion_args`` + ``log_config`` render the
    same for a ``companion`` process without ``--lockstep``; a test checks the two agree)."""
    from companion.config import load_config

    overrides = {
        "link": {"connect": connect, "sysid": VEHICLE_SYSID},
        "mission": {"clearance_m": float(scn.clearance_m), "speed_mps": float(scn.speed_mps),
                    "tilt_deg": float(scn.tilt_deg), "distance_m": float(scn.distance_m),
                    "auto_takeoff": True, "heading_deg": float(scn.heading_deg),
                    "rangefinder": scn.rangefinder or None},
        "planner": {"name": scn.planner},
        "controller": {"name": scn.controller, "mode": scn.mode,
                       "thrust_limits": None if scn.thrust_limits else False},
        "filter": {"kind": scn.filter},
        "vehicle": {"airframe": scn.companion_airframe},
        "log": {"path": str(log), "every_message": None if scn.log_messages else False},
        "safety": {"bounded_authority": None if scn.bounded_authority else False},
        "terrain": {"surface": scn.surface, "stable_floor": scn.stable_floor},
        "ingest": {"sensors": scn.sensors or None},
    }  # fmt: skip
    return load_config(None, overrides)


def fused_sensors(scn: Scenario) -> str:
    """``[ingest] sensors`` for every beam of ``scn``: the main one (id 0, its ``rangefinder`` model if
    named) and each of ``extra_beams`` (id 1, 2, ... with its model), all with their reported orientations."""
    specs = [f"0={scn.rangefinder}" if scn.rangefinder else "0"]
    specs += [f"{i}={b.split('@')[0]}" for i, b in enumerate(scn.extra_beams.split(), start=1)]
    return ",".join(specs)


def _terrain_toml(scn: Scenario) -> str:
    lines = ([f"surface = {json.dumps(scn.surface)}"] if scn.surface != "ground" else []) + (
        ["stable_floor = true"] if scn.stable_floor else []
    )
    return "[terrain]\n" + "".join(line + "\n" for line in lines) if lines else ""


def log_config(scn: Scenario) -> str | None:
    """TOML for the companion settings without a CLI flag (None: the defaults do)."""
    toml = (
        ("" if scn.log_messages else "[log]\nevery_message = false\n")
        + ("" if scn.bounded_authority else "[safety]\nbounded_authority = false\n")
        + (f"[mission]\nrangefinder = {json.dumps(scn.rangefinder)}\n" if scn.rangefinder else "")
        + _terrain_toml(scn)
        + (f"[ingest]\nsensors = {json.dumps(scn.sensors)}\n" if scn.sensors else "")
    )
    return toml or None


def evaluate(scn: Scenario, truth_log: Path, engage_t: float | None, rows: list | None = None) -> dict:
    from companion.log.reader import read_json_topic
    from sitl.dynamics import load_preset

    preset = load_preset(scn.preset)
    if rows is None:
        rows = read_json_topic(truth_log, "/truth")
    if scn.heading_deg:  # the distance is flown along the track: the metrics' x and vx are along it
        c, s = math.cos(math.radians(scn.heading_deg)), math.sin(math.radians(scn.heading_deg))
        rows = [{**r, "x": r["x"] * c + r["y"] * s, "vx": r["vx"] * c + r["vy"] * s} for r in rows]
    return flight_metrics(
        rows,
        scn.clearance_m,
        preset.thrust_min_n,
        preset.thrust_max_n,
        t_from=engage_t,
        x_from=0.0,
        x_to=scn.distance_m,
        distance_m=scn.distance_m,
        speed_mps=scn.speed_mps,
        # the time a mission may take: the companion's along-track acceleration (its airframe's comfort limit)
        accel_mps2=companion_config(scn, truth_log).vehicle.max_accel_mps2,
    )


def engage_time(companion_log: Path) -> float | None:
    """Autopilot time at which the companion started following terrain (from its /events topic)."""
    return _engage_from_events(read_topics(companion_log, ["/events"])["/events"])


def _engage_from_events(events: list[dict]) -> float | None:
    """The time of the companion's "engaged: ..." state event (its state machine's transition text)."""
    for ev in events:
        if ev.get("source") == "companion" and str(ev.get("text", "")).startswith("engaged"):
            return ev.get("t", ev.get("_t"))
    return None


def read_topics(path: Path, topics) -> dict[str, list[dict]]:
    """The JSON rows of several topics in one pass over the log (MCAP decoding dominates reading)."""
    from companion.log.reader import json_row, read_log

    out: dict[str, list[dict]] = {t: [] for t in topics}
    for topic, t, data in read_log(path, list(topics)).messages:
        out[topic].append(json_row(data, t))
    return out


def fly(scn: Scenario, out_dir: str | Path = "out/flights", transport: str = "pipe", name: str | None = None,
        progress=None, companion_topics=(), until: str = "done", sim_setup=None) -> FlightResult:  # fmt: skip
    """Fly ``scn``; ``companion_topics`` (e.g. "/plan") are returned in ``FlightResult.extra["topics"]``
    (in-process kept in memory as they are logged; over UDP read from the log with its /events).
    ``sim_setup(sim)`` (pipe only) changes the in-process Simulator before the flight (e.g. parameters its
    autopilot does not have).
    ``until="holding"`` (pipe only) ends the flight when the companion has flown the distance and asked
    for the hold, instead of when the autopilot's next heartbeat confirms it (up to 1 s later; nothing
    of it is in the metrics' window), or at a crash."""
    if until not in ("done", "holding"):
        raise ValueError(f"until must be 'done' or 'holding', not {until!r}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    name = name or scn.slug()
    truth_log, comp_log = out_dir / f"{name}-truth.mcap", out_dir / f"{name}-companion.mcap"
    t0 = time.perf_counter()
    if companion_topics and not scn.write_companion_log:
        raise ValueError("companion_topics need the companion's log (write_companion_log=True)")
    if transport == "pipe":  # the companion kept the topics (and its engage time) in memory
        status, sim_s, eng, topics = _fly_pipe(
            scn, truth_log, comp_log, progress, until, companion_topics, sim_setup
        )
    elif transport == "udp":
        if not scn.write_companion_log:
            raise ValueError(
                "write_companion_log=False needs transport='pipe' (over UDP the events come from the log)"
            )
        if sim_setup is not None:
            raise ValueError("sim_setup needs transport='pipe' (the SITL is another process over UDP)")
        status, sim_s, pace = _fly_udp(scn, truth_log, comp_log, progress)
        eng = None
    else:
        raise ValueError(f"transport must be 'pipe' or 'udp', not {transport!r}")
    wall = time.perf_counter() - t0
    from companion.log.reader import read_json_topic

    if transport == "udp":
        topics = read_topics(comp_log, ["/events", *companion_topics])
        eng = _engage_from_events(topics.pop("/events"))
    rows = read_json_topic(truth_log, "/truth")
    metrics = evaluate(scn, truth_log, eng, rows)
    if eng is None:
        metrics["completed"], metrics["failure"] = False, f"the companion never engaged ({status})"
    extra = {"topics": topics} if companion_topics else {}
    if transport == "pipe" and scn.link_faults:
        extra["link_faults"] = topics.pop("_link_faults")
    elif scn.link_faults:
        extra["link_faults"] = pace.pop("link_faults")
    if transport == "udp":
        extra["pace"] = pace  # the companion's own: from its first message to done (no process start-up)
    return FlightResult(scn, metrics, truth_log, comp_log, status, sim_s, wall, eng, extra, truth_rows=rows)


def _fly_pipe(
    scn: Scenario, truth_log: Path, comp_log: Path, progress, until: str = "done", topics=(), sim_setup=None
) -> tuple[str, float, float | None, dict[str, list[dict]]]:
    from companion.app import Companion
    from companion.link.memory import pipe_pair
    from sitl.sim import Simulator

    a, b = pipe_pair()
    sim = Simulator(sim_config(scn, "pipe", truth_log), [a], truth_log_path=str(truth_log))
    if sim_setup is not None:
        sim_setup(sim)
    # The companion's link-loss clock is the simulated one: in-process flights run far faster than real time.
    clock = lambda: sim.t  # noqa: E731
    ends = inject_link_faults(scn, sim, a, b, clock) if scn.link_faults else ()
    cfg = companion_config(scn, comp_log)
    comp = Companion(
        cfg, b, log_path=comp_log if scn.write_companion_log else "", clock=clock, keep_topics=tuple(topics)
    )
    limit = sim_timeout_s(scn)
    next_report = 0.0
    try:
        stop_states = ("holding", "failsafe") if until == "holding" else ()
        # until="holding" also ends at a crash: the flight has failed, the rest would only fly out the budget
        while (
            not comp.done
            and sim.t < limit
            and comp.state not in stop_states
            and not (stop_states and sim.crashed)
        ):
            sim.step_period()
            comp.spin_once()
            if progress is not None and sim.t >= next_report:
                progress(sim.t, sim.truth, comp.status)
                next_report = sim.t + 2.0
    finally:
        comp.close()
        sim.close()
    kept = {t: comp.log.mcap.kept(t) for t in topics}
    if ends:
        kept["_link_faults"] = {e.direction: dict(e.counts) for e in ends}
    return comp.judged_status, sim.t, comp.engaged_t, kept


def inject_link_faults(scn: Scenario, sim, a, b, clock) -> tuple:
    """The scenario's link faults on both ends of the pipe (``a``: uplink, ``b``: downlink), every one
    recorded in the truth log's ``/link_faults`` topic."""
    from sitl.linkfaults import SCHEMA, TOPIC, LinkFaults, inject

    faults = LinkFaults.parse(scn.link_faults, scn.seed)
    record = None
    if sim.truth_log is not None:
        mcap = sim.truth_log.log
        mcap.channel(TOPIC, SCHEMA)
        record = lambda t, row: mcap.write(TOPIC, t, row)  # noqa: E731
    return inject(a, faults, clock, "uplink", record), inject(b, faults, clock, "downlink", record)


_PACE = re.compile(r"pace: ([0-9.]+) s autopilot time in ([0-9.]+) s wall")


def _fly_udp(scn: Scenario, truth_log: Path, comp_log: Path, progress) -> tuple[str, float, dict]:
    port = free_udp_port()
    relay = None
    if scn.link_faults:  # a fault-injecting relay between the two; the SITL free-runs (a lost answer
        # would stall a lockstep SITL for its timeout), faults timed by the wall clock from its start
        from sitl.linkfaults import LinkFaults, Relay

        relay_port = free_udp_port()
        relay = Relay(relay_port, port, LinkFaults.parse(scn.link_faults, scn.seed))
        s_args = sitl_args(scn, f"udpout:127.0.0.1:{relay_port}", truth_log, lockstep=False)
        sitl_cmd = [sys.executable, "-m", "sitl", *s_args]
    else:
        sitl_cmd = [sys.executable, "-m", "sitl", *sitl_args(scn, f"udpout:127.0.0.1:{port}", truth_log)]
    toml = log_config(scn)
    conf = None
    if toml is not None:
        conf = comp_log.with_suffix(".toml")
        conf.write_text(toml)
    # a SITL that dies makes the companion exit (link loss), one that never speaks makes it give up
    # after the flight's simulated budget in wall seconds: a broken flight fails, it never hangs
    comp_cmd = [
        sys.executable, "-m", "companion", *companion_args(scn, f"udpin:127.0.0.1:{port}", comp_log, conf),
        "--exit-on-link-loss", "--max-wall", str(sim_timeout_s(scn)),
    ]  # fmt: skip
    if relay is not None:
        comp_cmd.remove("--lockstep")
    comp = subprocess.Popen(comp_cmd, stderr=subprocess.PIPE, text=True)
    # its first line comes once its udpin port is bound (or it failed to start): the SITL may speak now
    first = comp.stderr.readline()
    if relay is not None:
        relay.start()
    sitl_err = open(truth_log.with_suffix(".sitl.log"), "w")  # noqa: SIM115 - closed below
    sitl = subprocess.Popen(sitl_cmd, stderr=sitl_err, text=True)  # a file: a pipe nobody reads can fill

    def stop_companion_if_sitl_fails() -> None:
        if sitl.wait() != 0 and comp.poll() is None:
            comp.terminate()  # a SITL that failed at start never speaks: don't wait for --max-wall

    threading.Thread(target=stop_companion_if_sitl_fails, daemon=True).start()
    status, pace = first.rstrip() or "unknown", {}
    if progress is not None and first:
        progress(None, None, first.rstrip())
    try:
        for line in comp.stderr:
            line = line.rstrip()
            if progress is not None:
                progress(None, None, line)
            status = line
            m = _PACE.search(line)
            if m:
                sim, wall = float(m.group(1)), float(m.group(2))
                pace = {"sim_s": sim, "wall_s": wall, "x_real_time": sim / wall if wall > 0 else None}
        comp.wait(timeout=60)
    finally:
        if sitl.poll() is None:
            sitl.terminate()
        try:
            sitl.wait(timeout=10)
        except subprocess.TimeoutExpired:
            sitl.kill()
        sitl_err.close()
        if relay is not None:
            relay.stop()
            pace["link_faults"] = relay.counts
    # exit 1 with "not flown as asked" is the companion's own verdict on a flight it flew (companion.verdict):
    # the truth log's metrics judge the flight the same way; so is "not flown: safety hold: ..." (a failsafe
    # ended it: companion.app.Companion.ended_by_failsafe); anything else is the run failing
    verdict = "not flown as asked" in status or "; not flown: " in status
    if comp.returncode != 0 and not (comp.returncode == 1 and verdict):
        raise RuntimeError(
            f"companion exited {comp.returncode}: {status} "
            f"(sitl exit {sitl.returncode}, its log: {sitl_err.name})"
        )
    return status, pace.get("sim_s", float("nan")), pace


def _bool(text: str) -> bool:
    t = text.lower()
    if t in ("1", "true", "yes", "on"):
        return True
    if t in ("0", "false", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"expected true or false, got {text!r}")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m tools.fly", description="Fly one scenario and print its metrics."
    )
    defaults = Scenario()
    for f in dataclasses.fields(Scenario):
        flag = "--" + f.name.replace("_", "-")
        if f.type in ("bool", bool):
            p.add_argument(flag, type=_bool, default=f.default, help=f"true|false (default {f.default})")
        else:
            kind = {"float": float, "int": int}.get(str(f.type), str)
            p.add_argument(flag, type=kind, default=getattr(defaults, f.name), help=f"(default {f.default})")
    p.add_argument("--transport", choices=["pipe", "udp"], default="pipe")
    p.add_argument("--out-dir", default="out/flights")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    a = vars(p.parse_args(argv))
    transport, out_dir, as_json = a.pop("transport"), a.pop("out_dir"), a.pop("json")
    scn = Scenario(**a)
    try:
        validate(scn)
    except ScenarioError as e:
        print(f"tools.fly: error: {e}", file=sys.stderr)
        return 2
    res = fly(scn, out_dir=out_dir, transport=transport)
    if as_json:
        print(json.dumps(res.as_dict() | {"failure": res.failure}, indent=2, default=str))
    else:
        for k, v in res.metrics.items():
            print(f"{k:>18}: {v}")
        print(f"{'truth log':>18}: {res.truth_log}\n{'companion':>18}: {res.companion_log}")
    if res.failure:
        why = f" ({res.status})" if "; not flown: " in res.status else ""  # the companion's own failsafe
        print(f"tools.fly: FAILED: {res.failure}{why}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
