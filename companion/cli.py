"""``companion``: run the terrain-following companion, check a vehicle, replay a log, list the stages.

    companion run --connect udpin:0.0.0.0:14550 --planner envelope --controller mpc --mode attitude
    companion check --connect /dev/ttyAMA0 --baud 921600 --log /var/log/companion/companion.mcap
    companion replay out/demo-companion.mcap --planner gaussian --out metrics.json
    companion --list-planners

Exit codes (every subcommand): 0 done / check passed; 1 runtime failure (link lost with
--exit-on-link-loss, a refused take-off step, --max-wall reached, a fatal error, a hold that did not
take or a parameter not restored when leaving, a mission ended by a safety hold or land before its end
(the final line's "not flown: safety hold: ..."), a mission not flown as asked -- below the floor, too high
too long or slow, as the companion measured it (``companion.verdict``) --, a check that found a problem,
an unreadable log);
2 usage or config error (bad flag, config key, environment variable, start check, unwritable log,
a serial link too slow for the control rate), reported before take-off; 130 interrupted (SIGINT),
143 terminated (SIGTERM).

However ``run`` ends (mission over, SIGINT, SIGTERM, --max-wall, a fatal error, link loss) it first
leaves the vehicle (``Companion.leave``, at most ``app.LEAVE_BOUND_S`` s): the hold that holds without a
pilot, verified in the heartbeat, and GUID_OPTIONS back to what it was; one line says what took.

Configuration precedence: built-in defaults < the config file (``--config`` or ``$COMPANION_CONFIG``)
< environment variables ``COMPANION_<SECTION>_<KEY>`` (e.g. ``COMPANION_LINK_CONNECT=/dev/ttyAMA0``,
``COMPANION_MISSION_CLEARANCE_M=30``; the value is read as a TOML value, else as a string) < flags.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import signal
import sys
import time
import tomllib

from companion.config import CompanionConfig, ConfigError, load_config, section_keys, section_types
from companion.link import signing

EXIT_OK, EXIT_FAIL, EXIT_CONFIG, EXIT_INTERRUPTED, EXIT_TERMINATED = 0, 1, 2, 130, 143
MAV_SEVERITY_WARNING = 4
ENV_PREFIX = "COMPANION_"
ENV_CONFIG = "COMPANION_CONFIG"
_QUIET = {"on": False}


def version() -> str:
    """The installed distribution's version (the package's own when run from a source tree)."""
    from importlib import metadata

    try:
        return metadata.version("terrain-lookahead")
    except metadata.PackageNotFoundError:
        from companion import __version__

        return __version__


def _add_stage_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--config", metavar="PATH.toml", help="TOML config file (see companion/configs/example.toml)"
    )
    p.add_argument("--planner", metavar="NAME", help="planner (see --list-planners); config [planner] name")
    p.add_argument("--controller", metavar="NAME", help="controller (see --list-controllers)")
    p.add_argument(
        "--mode",
        choices=("position", "attitude"),
        help="output: position = SET_POSITION_TARGET_LOCAL_NED (the autopilot tracks), "
        "attitude = SET_ATTITUDE_TARGET thrust + pitch (the companion's controller)",
    )
    p.add_argument(
        "--clearance", type=float, metavar="M", help="desired clearance above the terrain, m (default 40)"
    )
    p.add_argument("--speed", type=float, metavar="MPS", help="forward speed, m/s (default 10)")
    p.add_argument(
        "--tilt-deg", type=float, metavar="DEG", help="beam tilt from straight down, deg (default 45)"
    )
    p.add_argument("--distance", type=float, metavar="M", help="fly this far along track, m, then hold")
    p.add_argument("--filter", choices=("none", "lowpass", "median"), help="range filter (default median)")
    p.add_argument("--max-range", type=float, metavar="M", help="rangefinder maximum range, m (default 70)")
    p.add_argument(
        "--airframe",
        metavar="NAME|PATH.toml",
        help="airframe file (the one `sitl --preset` reads): mass, thrust range, tilt and comfort limits "
        "for the controllers and planner; config [vehicle] airframe (default thesis)",
    )
    p.add_argument(
        "--no-thrust-limits",
        action="store_true",
        default=None,
        help="ignore the thrust limits (thesis comparison)",
    )
    _add_verbosity(p)


def _add_verbosity(p: argparse.ArgumentParser) -> None:
    p.add_argument("-v", "--verbose", action="count", default=0, help="more logging (-vv: debug)")
    p.add_argument(
        "-q", "--quiet", action="store_true", help="errors only: no status or progress lines, no warnings"
    )


def _sysid(text: str) -> int | str:
    if text == "auto":
        return text
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be auto or a system id 0..255, not {text!r}") from None


def _add_link_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--connect",
        metavar="CONN",
        help="pymavlink connection: udpin:HOST:PORT, udpout:, tcp:HOST:PORT, tcpin:HOST:PORT, or a serial "
        "device (default udpin:0.0.0.0:14550)",
    )
    p.add_argument("--baud", type=int, metavar="BPS", help="serial baud rate, bit/s (default 57600)")
    p.add_argument(
        "--sysid",
        type=_sysid,
        metavar="N",
        help="vehicle system id 1..255, or auto: the only autopilot on the link, never one of several "
        "(default auto); 0 = the first heard",
    )
    p.add_argument(
        "--stream-hz",
        type=float,
        metavar="HZ",
        help="control rate = requested ATTITUDE/LOCAL_POSITION_NED/DISTANCE_SENSOR rate, Hz (default 100; "
        "a 57600-baud serial link carries at most 34)",
    )


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="companion",
        description="Terrain look-ahead companion: tilted rangefinder -> terrain map -> planner -> "
        "controller -> MAVLink (ArduPilot or PX4). Units: m, m/s, deg, s.",
    )
    p.add_argument("--version", action="version", version=f"companion {version()}")
    p.add_argument("--list-planners", action="store_true", help="list the planners and exit")
    p.add_argument("--list-controllers", action="store_true", help="list the controllers and exit")
    p.epilog = (
        "exit codes: 0 ok, 1 runtime failure (or check found a problem), 2 usage/config error, "
        "130 interrupted. Config precedence: defaults < --config file ($COMPANION_CONFIG) < "
        "COMPANION_<SECTION>_<KEY> environment variables < flags."
    )
    sub = p.add_subparsers(dest="command", help="run: fly; check: verify a vehicle; replay: replay a log")
    run = sub.add_parser(
        "run",
        help="connect to the autopilot and follow terrain",
        description="Connect, wait for the autopilot, and follow terrain once the vehicle is in GUIDED "
        "(ArduPilot) or OFFBOARD (PX4) in the air. Without --auto-takeoff it never arms or takes off "
        "by itself.",
    )
    _add_link_options(run)
    run.add_argument(
        "--auto-takeoff",
        action="store_true",
        default=None,
        help="SITL use: switch mode, arm and take off to the clearance by itself",
    )
    run.add_argument(
        "--takeoff-alt", type=float, metavar="M", help="auto take-off altitude, m (default = clearance)"
    )
    run.add_argument(
        "--log", metavar="PATH.mcap", help="MCAP log of every MAVLink message and internal topic"
    )
    run.add_argument(
        "--tlog", metavar="PATH.tlog", help="also write a pymavlink/MAVProxy telemetry log of the link"
    )
    run.add_argument(
        "--check",
        action="store_true",
        help="first verify the vehicle as `companion check` does; refuse to start (exit 2) on a problem",
    )
    run.add_argument(
        "--exit-on-link-loss", action="store_true", help="exit (code 1) when the autopilot link is lost"
    )
    run.add_argument(
        "--lockstep",
        action="store_true",
        default=None,
        help="with `sitl --lockstep`: answer every LOCAL_POSITION_NED (a TIMESYNC request stamped with its "
        "time when no setpoint is due), so the SITL never runs ahead, take-off included",
    )
    run.add_argument(
        "--max-wall", type=float, metavar="S", help="give up after this many seconds of wall time"
    )
    run.add_argument("--progress-s", type=float, default=5.0, metavar="S", help="progress line period, s (5)")
    run.add_argument(
        "--heading",
        type=float,
        metavar="DEG",
        help="track heading from north toward east, deg: the line through the engagement point (default 0)",
    )
    run.add_argument(
        "--mission",
        metavar="FILE|autopilot",
        help="fly a mission leg by leg: a QGroundControl .plan or Mission Planner .waypoints file "
        "(autopilot: the one the GCS uploaded, downloaded at connection; it flies --clearance / --speed), "
        "a file at its terrain-frame height (else --clearance) and its DO_CHANGE_SPEED (else --speed); "
        "hands back to the autopilot's hold at its end",
    )
    signing.add_arguments(run)  # --signing-key-file/--signing-key-env/--require-signing/--allow-source
    _add_stage_options(run)
    chk = sub.add_parser(
        "check",
        help="verify the link, the autopilot, its parameters, the rangefinder and the log directory",
        description="Without flying (no mode change, no arming, no parameter write): connect as `run` "
        "would, measure the streams for a few seconds, read the parameters, check the rangefinder's "
        "orientation and range against the altitude and the log directory; print a short report. "
        "Exit 0 when ready to fly, 1 on a problem, 2 on a config error.",
    )
    _add_link_options(chk)
    chk.add_argument(
        "--log", metavar="PATH.mcap", help="the log path `run` will use (its directory is checked)"
    )
    chk.add_argument(
        "--timeout", type=float, default=10.0, metavar="S", help="wait this long for a heartbeat, s (10)"
    )
    chk.add_argument(
        "--sample-s", type=float, default=3.0, metavar="S", help="measure the streams this long, s (3)"
    )
    _add_stage_options(chk)
    rep = sub.add_parser(
        "replay",
        help="feed a recorded sensor stream (.mcap or .tlog) through the pipeline",
        description="Replay the recorded DISTANCE_SENSOR / ATTITUDE / LOCAL_POSITION_NED stream through the "
        "same pipeline, as fast as the CPU allows; with the log's own config (MCAP) unless --config/flags "
        "say otherwise.",
    )
    rep.add_argument("log_file", metavar="LOG", help="companion MCAP log or pymavlink .tlog")
    rep.add_argument("--out", metavar="metrics.json", help="write the metrics JSON here")
    rep.add_argument("--log", metavar="PATH.mcap", help="MCAP log of the replayed outputs")
    _add_stage_options(rep)
    return p


def overrides_from_args(args: argparse.Namespace) -> dict[str, dict]:
    """CLI flags -> {section: {key: value}} (None = not given, the file wins)."""
    g = lambda name: getattr(args, name, None)  # noqa: E731
    return {
        "link": {
            "connect": g("connect"),
            "baud": g("baud"),
            "sysid": g("sysid"),
            "lockstep": g("lockstep"),
            "stream_hz": g("stream_hz"),
        },
        "mission": {
            "clearance_m": g("clearance"),
            "speed_mps": g("speed"),
            "tilt_deg": g("tilt_deg"),
            "distance_m": g("distance"),
            "auto_takeoff": g("auto_takeoff"),
            "takeoff_alt_m": g("takeoff_alt"),
            "max_range_m": g("max_range"),
            "heading_deg": g("heading"),
            "plan": g("mission"),
        },
        "planner": {"name": g("planner")},
        "controller": {
            "name": g("controller"),
            "mode": g("mode"),
            "thrust_limits": False if g("no_thrust_limits") else None,
        },
        "filter": {"kind": g("filter")},
        "vehicle": {"airframe": g("airframe")},
        "log": {"path": g("log")} if g("command") in ("run", "check") else {},
    }


def overrides_from_env(environ=None) -> dict[str, dict]:
    """``COMPANION_<SECTION>_<KEY>=VALUE`` -> {section: {key: value}}; VALUE is read as TOML, else text.

    Raises ConfigError naming the variable when it names no section or key."""
    environ = os.environ if environ is None else environ
    out: dict[str, dict] = {}
    sections = sorted(section_types(), key=len, reverse=True)
    for name, raw in sorted(environ.items()):
        if not name.startswith(ENV_PREFIX) or name == ENV_CONFIG:
            continue
        rest = name[len(ENV_PREFIX) :].lower()
        section = next((s for s in sections if rest.startswith(s + "_")), None)
        if section is None:
            raise ConfigError(
                f"environment {name}: no config section in it; use COMPANION_<SECTION>_<KEY> with a "
                f"section of: {', '.join(section_types())}"
            )
        key = rest[len(section) + 1 :]
        if key not in section_keys(section):
            raise ConfigError(
                f"environment {name}: [{section}] has no key {key!r}; known keys: "
                f"{', '.join(section_keys(section))}"
            )
        try:
            value = tomllib.loads(f"v = {raw}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw
        out.setdefault(section, {})[key] = value
    return out


def resolve_config(args: argparse.Namespace, environ=None) -> CompanionConfig:
    """defaults < config file (--config, else $COMPANION_CONFIG) < environment < flags."""
    environ = os.environ if environ is None else environ
    merged = overrides_from_env(environ)
    if merged:
        try:
            load_config(None, merged, check_components=False)
        except ConfigError as e:
            names = ", ".join(f"{ENV_PREFIX}{s.upper()}_{k.upper()}" for s, kv in merged.items() for k in kv)
            raise ConfigError(f"environment ({names}): {e}") from e
    for section, values in overrides_from_args(args).items():
        for k, v in values.items():
            if v is not None:
                merged.setdefault(section, {})[k] = v
    path = args.config or environ.get(ENV_CONFIG) or None
    return load_config(path, merged)


def config_from_args(argv: list[str], environ=None) -> CompanionConfig:
    """The config ``companion ARGV...`` would run with (``argv`` includes ``run``). Raises ConfigError.

    ``environ`` defaults to none at all (``{}``): flights built from argv do not depend on the caller's
    environment; the CLI itself reads ``os.environ``."""
    args = build_parser().parse_args(argv)
    return resolve_config(args, {} if environ is None else environ)


def _list(kind: str) -> int:
    if kind == "planner":
        import companion.planner  # noqa: F401
        from companion.planner.base import PLANNERS as reg
    else:
        import companion.control  # noqa: F401
        from companion.control.base import CONTROLLERS as reg
    for name, doc in reg.describe():
        print(f"{name:10s} {doc}")
    return EXIT_OK


def _setup_logging(verbose: int, quiet: bool = False) -> None:
    level = logging.WARNING if verbose == 0 else logging.INFO if verbose == 1 else logging.DEBUG
    if quiet:
        level = logging.ERROR
    _QUIET["on"] = quiet
    logging.basicConfig(level=level, stream=sys.stderr, format="%(levelname)s %(name)s: %(message)s")


def _err(text: str) -> None:
    """An error: always printed (stderr)."""
    print(f"companion: {text}", file=sys.stderr, flush=True)


def _say(text: str) -> None:
    """A status or progress line (stderr); not with -q."""
    if not _QUIET["on"]:
        print(f"companion: {text}", file=sys.stderr, flush=True)


def _fmt(v, unit: str) -> str:
    return "-" if v is None else f"{v:.1f} {unit}"


def _seen(ahead_m) -> str:
    """Where the ground the clearance is measured from was seen: " over the ground seen 6.2 m behind"."""
    if ahead_m is None:
        return ""
    return f" over the ground seen {abs(ahead_m):.1f} m {'ahead' if ahead_m > 0 else 'behind'}"


def _open_log(cfg: CompanionConfig):
    """The rotating log when ``[log] rotate_mb`` is set (the Companion then gets none of its own)."""
    if not (cfg.log.path and cfg.log.rotate_mb):
        return cfg, None
    import dataclasses

    from companion.logrotate import RotatingCompanionLog

    rot = RotatingCompanionLog(
        cfg.log.path, cfg.log.every_message, int(cfg.log.rotate_mb * 1e6), cfg.log.keep_files, config=cfg
    )
    return dataclasses.replace(cfg, log=dataclasses.replace(cfg.log, path=None)), rot


def _link_budget_problem(cfg: CompanionConfig) -> str | None:
    from companion.linkbudget import budget, is_serial

    if not is_serial(cfg.link.connect):
        return None
    b = budget(cfg.link.baud, cfg.link.stream_hz, cfg.controller.mode)
    if b.fits:
        return None
    return (
        f"serial link too slow: {b.describe()}; set [link] stream_hz <= {b.max_stream_hz:g} "
        f"(--stream-hz) or use a faster baud (921600)"
    )


def _serial_streams(link, cfg: CompanionConfig) -> None:
    """On a serial link, ask the autopilot to stop the position/altitude streams the companion does not
    read (GLOBAL_POSITION_INT, ALTITUDE): every byte of a slow link goes to the control streams."""
    from companion.linkbudget import is_serial

    if is_serial(cfg.link.connect):
        from companion.link.encode import mavlink

        for mid in (mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, mavlink.MAVLINK_MSG_ID_ALTITUDE):
            link.ops.optional_streams[mid] = 0.0  # SET_MESSAGE_INTERVAL -1: off (at the first heartbeat)


class Terminated(BaseException):
    """SIGTERM, raised in the main loop (as SIGINT raises KeyboardInterrupt) so the vehicle is left first; a
    BaseException like KeyboardInterrupt, so the loop's per-message ``except Exception`` never swallows it."""


def _raise_terminated(signum, frame) -> None:
    raise Terminated()


def _noted(signum, frame) -> None:
    _err(f"{signal.Signals(signum).name} while leaving the vehicle: finishing that first (bounded)")


def fly(comp, max_wall_s: float | None = None, on_tick=None, lost=lambda: False) -> tuple[str, int]:
    """Run ``comp`` until it ends -- mission over, SIGINT, SIGTERM (``Terminated``), ``max_wall_s``, a
    fatal error, link loss (``lost()``) -- then leave the vehicle (``Companion.leave``; a second signal is
    only reported meanwhile). Returns (the final line, the exit code)."""
    code = None
    old_term = signal.signal(signal.SIGTERM, _raise_terminated)
    # SIGINT raises KeyboardInterrupt even where the process inherited it ignored (a job started in the
    # background by a non-interactive shell): a Ctrl-C or a supervisor's SIGINT always leaves the vehicle
    old_int = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        comp.run(max_wall_s=max_wall_s, on_tick=on_tick)
        if lost():
            why, code = "link lost", EXIT_FAIL
        elif comp.done:
            why = "mission over"
            code = (
                EXIT_FAIL if comp.state == "error" or comp.not_as_asked or comp.ended_by_failsafe else EXIT_OK
            )
        else:
            why, code = f"--max-wall {max_wall_s:g} s reached", EXIT_FAIL
    except KeyboardInterrupt:
        why, code = "interrupted (SIGINT)", EXIT_INTERRUPTED
    except Terminated:
        why, code = "terminated (SIGTERM)", EXIT_TERMINATED
    except Exception as e:  # a fatal error in the loop: leave the vehicle, then fail
        logging.getLogger(__name__).debug("fatal error in the run loop", exc_info=True)
        why, code = f"fatal error: {type(e).__name__}: {e}", EXIT_FAIL
    finally:
        signal.signal(signal.SIGTERM, old_term)
        signal.signal(signal.SIGINT, old_int)
    handlers = {sig: signal.signal(sig, _noted) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        comp.leave(why)
        comp.finish_leaving(on_tick=on_tick)
        left, ok = comp.mission.left, comp.mission.left_ok
    except Exception as e:
        left, ok = f"leaving failed: {type(e).__name__}: {e}", False
    finally:
        for sig, old in handlers.items():
            signal.signal(sig, old)
    outcome = comp.mission.outcome or comp.status
    if why != "mission over":
        outcome = f"{why}, in {outcome}"
    if comp.ended_by_failsafe:  # a safety hold/land ended the mission before its end: not flown
        outcome = f"{outcome}; not flown: {comp.ended_by_failsafe}"
    elif comp.not_as_asked:
        outcome = f"{outcome}; not flown as asked: {comp.not_as_asked}"
    elif comp.verdict is not None and comp.mission.flown and (tilt := comp.verdict.tilt_bound):
        outcome = f"{outcome}; flown {tilt}"  # fast enough, and the autopilot's limit is why not faster
    return f"{outcome}; left: {left}", code if ok else EXIT_FAIL


def mission_items(cfg):
    """``[mission] plan`` a file: its items read and checked (``companion.route``), and what the mission
    asks for: ``{"clearance_m": its terrain-frame height, "speed_mps": its speed, "not_as_asked": what the
    companion would not fly as asked, (option, line) each}`` (None: not asked).
    Returns (items or None without a file, asked). Raises ValueError (MissionFileError, RouteError)."""
    from companion.missionfile import read_mission_file
    from companion.route import route_from_items

    plan = cfg.mission.plan
    if not plan:
        return None, {}
    if plan == "autopilot":  # downloaded once connected (companion.link.mission_download)
        return None, {}
    items = read_mission_file(plan).items
    first = next((it for it in items if math.isfinite(it.lat) and math.isfinite(it.lon)), None)
    route = route_from_items(items, (first.lat, first.lon) if first else (0.0, 0.0), plan)
    return items, {"clearance_m": route.clearance_m, "speed_mps": route.speed_mps,
                   "not_as_asked": route.not_as_asked()}  # fmt: skip


def cmd_run(args: argparse.Namespace) -> int:
    from companion.app import Companion, StartCheckError, settle_heap
    from companion.ingest import MISMATCH_CHOICES
    from companion.link.connection import LinkError
    from companion.log.mcap_log import LogPathError

    try:
        cfg = resolve_config(args)
    except ConfigError as e:
        _err(f"config error: {e}")
        return EXIT_CONFIG
    try:
        items, asked = mission_items(cfg)
        given = {"--clearance": args.clearance, "--speed": args.speed}
        for opt, what in asked.get("not_as_asked", ()):
            if given[opt] is None:
                raise ValueError(f"{cfg.mission.plan}: {what} (give it with {opt})")
            _err(f"mission: {cfg.mission.plan}: {what}: flying {opt} {given[opt]:g}")
        if asked.get("clearance_m") is not None and args.clearance is None:
            args.clearance = asked["clearance_m"]  # the mission's terrain-frame height, unless --clearance
        if asked.get("speed_mps") is not None and args.speed is None:
            args.speed = asked["speed_mps"]
        cfg = resolve_config(args) if asked else cfg
    except ValueError as e:  # MissionFileError, RouteError, ConfigError: one line
        _err(f"mission: {e}")
        return EXIT_CONFIG
    slow = _link_budget_problem(cfg)
    if slow:
        _err(slow)
        return EXIT_CONFIG
    if args.check:
        from companion.check import run_check

        report = run_check(cfg)
        for line in report.text().splitlines():
            (_err if line.lstrip().startswith("FAIL") else _say)(f"check: {line.strip()}")
        if not report.ok:
            _err("refusing to start: the pre-flight check found a problem (see FAIL above)")
            return EXIT_CONFIG
    try:
        sig, allow = signing.from_args(args)
    except signing.SigningError as e:
        _err(str(e))
        return EXIT_CONFIG
    rot = tlog = None
    try:
        run_cfg, rot = _open_log(cfg)
        comp = Companion(run_cfg, cfg.link.connect, mission_items=items)
        if rot is not None:
            comp.log = comp.telemetry.log = rot
        _serial_streams(comp.link, cfg)
        if args.tlog:
            from companion.tlog import attach

            tlog = attach(comp.link, args.tlog)
    except (ConfigError, StartCheckError, LogPathError) as e:
        if rot is not None:
            rot.close()
        _err(str(e))
        return EXIT_CONFIG
    except LinkError as e:
        if rot is not None:
            rot.close()
        _err(str(e))
        return EXIT_FAIL
    signing.apply(comp.link.mav, sig)
    comp.link.allow_sources = allow
    _say(f"{comp.status} ({cfg.planner.name} + {cfg.controller.name}, {cfg.controller.mode} mode)")
    last = {"status": comp.status, "t": time.monotonic(), "lost": False, "waiting": None, "mismatch": None}
    refused: list[str] = []
    from companion.linkbudget import RateWatch

    watch = RateWatch(cfg.link.stream_hz)

    def on_tick(c: Companion) -> None:
        mismatch = c.pipeline.ingest.orientation_mismatch
        if mismatch is not None and last["mismatch"] is None:  # the sensor contradicts tilt_deg: once
            last["mismatch"] = mismatch
            # not following terrain yet (an auto take-off is the autopilot's own climb): refuse to start
            idle = c.state in ("connecting", "waiting_autopilot", "takeoff", "waiting_for_pilot", "link_lost")
            if cfg.ingest.orientation_mismatch == "refuse" and idle:
                refused.append(
                    f'refusing to fly: {mismatch}; [ingest] orientation_mismatch = "refuse": '
                    f"{MISMATCH_CHOICES}"
                )
                c.done = True
            else:  # "warn"; or seen while following terrain: the vehicle is never dropped in the air
                how = (
                    'flying the reported orientation ([ingest] orientation_mismatch = "warn")'
                    if cfg.ingest.orientation_mismatch == "warn"
                    else f"seen while {c.state}: not stopping in flight (the in-flight checks stay)"
                )
                text = f"warning: {mismatch}; {how}"
                _err(text)
                c.link.statustext(text, MAV_SEVERITY_WARNING)
        waiting = c.link.waiting()
        if waiting != last["waiting"]:  # what the link hears while no autopilot is taken, once per change
            last["waiting"] = waiting
            ap = c.link.autopilot
            if waiting is not None and ap.heard:  # a problem (not the one asked for, several) is an error
                benign = ap.sysid_wanted is None and len(ap.heard) == 1
                (_say if benign else _err)(f"waiting for the autopilot: {waiting}")
        if c.link.streams_ready:  # the streams were asked for and acknowledged: are they arriving?
            for text in watch.update(c.link.t, c.pipeline.ingest.received):
                _err(text)
                c.link.statustext(text, MAV_SEVERITY_WARNING)
                if c.log is not None:
                    c.log.event(c.link.t or 0.0, "link", text)
        if c.status != last["status"]:
            last["status"] = c.status
            (_err if c.state in ("error", "link_lost", "failsafe") else _say)(c.status)
        now = time.monotonic()
        if now - last["t"] >= args.progress_s:
            last["t"] = now
            p = c.progress()
            _say(
                f"[{p['state']}] t={_fmt(p['t'], 's')} mode {p['mode']} flown {_fmt(p['flown_m'], 'm')} "
                f"cross-track {_fmt(p['cross_m'], 'm')} "
                f"alt {_fmt(p['alt'], 'm')} clearance {_fmt(p['clearance_m'], 'm')}"
                + _seen(p["seen_ahead_m"])
                + ("" if p["look_ahead"] is None else " (no look-ahead: following it)")
                + (f"; {waiting}" if waiting is not None else "")
            )
        if args.exit_on_link_loss and c.state == "link_lost":
            last["lost"] = True
            c.done = True

    settle_heap()
    try:
        final, code = fly(comp, args.max_wall, on_tick, lambda: last["lost"])
    finally:
        m = comp.metrics()
        comp.close()
        if tlog is not None:
            tlog.close()
    if refused:
        _err(refused[0])
        return EXIT_CONFIG
    cyc = m["cycle_ms"]
    if cyc["n"]:
        _say(f"cycles {cyc['n']}, compute median {cyc['median']:.3f} ms, p99 {cyc['p99']:.3f} ms")
    pace = m["pace"]
    if pace["x_real_time"]:
        sim, wall, x = pace["sim_s"], pace["wall_s"], pace["x_real_time"]
        _say(f"pace: {sim:.2f} s autopilot time in {wall:.2f} s wall ({x:.1f}x real time)")
    if rot is not None:
        _say(f"logs: {', '.join(str(p) for p in rot.files)}")
    (_err if code != EXIT_OK else _say)(f"final: {final}")
    return code


def cmd_check(args: argparse.Namespace) -> int:
    from companion.check import run_check

    try:
        cfg = resolve_config(args)
    except ConfigError as e:
        _err(f"config error: {e}")
        return EXIT_CONFIG
    if args.timeout <= 0 or args.sample_s <= 0:
        _err("check: --timeout and --sample-s must be > 0")
        return EXIT_CONFIG
    report = run_check(cfg, timeout_s=args.timeout, sample_s=args.sample_s)
    text = report.text()
    if _QUIET["on"]:
        text = "\n".join(line for line in text.splitlines() if line.lstrip().startswith("FAIL"))
    if text:
        print(text, flush=True)
    return EXIT_OK if report.ok else EXIT_FAIL


def cmd_replay(args: argparse.Namespace) -> int:
    from companion.app import StartCheckError
    from companion.log.mcap_log import LogPathError
    from companion.replay import ReplayError, replay_file

    try:
        overrides = overrides_from_env()
        for section, values in overrides_from_args(args).items():
            for k, v in values.items():
                if v is not None:
                    overrides.setdefault(section, {})[k] = v
        res = replay_file(
            args.log_file,
            config_path=args.config or os.environ.get(ENV_CONFIG) or None,
            overrides=overrides,
            out_log=args.log,
        )
    except ConfigError as e:
        _err(f"config error: {e}")
        return EXIT_CONFIG
    except (StartCheckError, LogPathError) as e:
        _err(str(e))
        return EXIT_CONFIG
    except (ReplayError, FileNotFoundError) as e:
        _err(str(e))
        return EXIT_FAIL
    if res.error:
        _err(f"warning: {res.error}; replayed what was readable")
    text = json.dumps(res.metrics, indent=2, default=str)
    if args.out:
        with open(args.out, "w", encoding="utf-8") as fh:
            fh.write(text + "\n")
        _say(f"metrics written to {args.out}")
    print(text)
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.list_planners:
        return _list("planner")
    if args.list_controllers:
        return _list("controller")
    if args.command is None:
        parser.print_help()
        return EXIT_CONFIG
    _setup_logging(args.verbose, args.quiet)
    if args.command == "run":
        return cmd_run(args)
    if args.command == "check":
        return cmd_check(args)
    return cmd_replay(args)


if __name__ == "__main__":
    sys.exit(main())
