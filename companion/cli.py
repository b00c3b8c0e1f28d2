"""``companion``: run the terrain-following companion, replay a log, list the stages.

    companion run --connect udpin:0.0.0.0:14550 --planner qp --controller mpc --mode attitude
    companion replay out/demo-companion.mcap --planner gaussian --out metrics.json
    companion --list-planners

Config errors name the key and exit 2; start-check and log-path errors exit 2 before take-off.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time

from companion.config import CompanionConfig, ConfigError, load_config

EXIT_OK, EXIT_FAIL, EXIT_CONFIG = 0, 1, 2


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
    p.add_argument("-v", "--verbose", action="count", default=0, help="more logging (-vv: debug)")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="companion",
        description="Terrain look-ahead companion: tilted rangefinder -> terrain map -> planner -> "
        "controller -> MAVLink (ArduPilot or PX4). Units: m, m/s, deg, s.",
    )
    p.add_argument("--list-planners", action="store_true", help="list the planners and exit")
    p.add_argument("--list-controllers", action="store_true", help="list the controllers and exit")
    sub = p.add_subparsers(dest="command", help="run: fly; replay: replay a log")
    run = sub.add_parser(
        "run",
        help="connect to the autopilot and follow terrain",
        description="Connect, wait for the autopilot, and follow terrain once the vehicle is in GUIDED "
        "(ArduPilot) or OFFBOARD (PX4) in the air. Without --auto-takeoff it never arms or takes off "
        "by itself.",
    )
    run.add_argument(
        "--connect",
        metavar="CONN",
        help="pymavlink connection: udpin:HOST:PORT, udpout:, tcp:HOST:PORT, or a serial device "
        "(default udpin:0.0.0.0:14550)",
    )
    run.add_argument("--baud", type=int, metavar="BPS", help="serial baud rate, bit/s (default 57600)")
    run.add_argument(
        "--sysid", type=int, metavar="N", help="vehicle system id; 0 = first autopilot heard (default 1)"
    )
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
    _add_stage_options(run)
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
        "link": {"connect": g("connect"), "baud": g("baud"), "sysid": g("sysid"), "lockstep": g("lockstep")},
        "mission": {
            "clearance_m": g("clearance"),
            "speed_mps": g("speed"),
            "tilt_deg": g("tilt_deg"),
            "distance_m": g("distance"),
            "auto_takeoff": g("auto_takeoff"),
            "takeoff_alt_m": g("takeoff_alt"),
            "max_range_m": g("max_range"),
        },
        "planner": {"name": g("planner")},
        "controller": {
            "name": g("controller"),
            "mode": g("mode"),
            "thrust_limits": False if g("no_thrust_limits") else None,
        },
        "filter": {"kind": g("filter")},
        "vehicle": {"airframe": g("airframe")},
        "log": {"path": g("log")} if g("command") == "run" else {},
    }


def config_from_args(argv: list[str]) -> CompanionConfig:
    """The config ``companion ARGV...`` would run with (``argv`` includes ``run``). Raises ConfigError."""
    args = build_parser().parse_args(argv)
    return load_config(args.config, overrides_from_args(args))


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


def _setup_logging(verbose: int) -> None:
    level = logging.WARNING if verbose == 0 else logging.INFO if verbose == 1 else logging.DEBUG
    logging.basicConfig(level=level, stream=sys.stderr, format="%(levelname)s %(name)s: %(message)s")


def _err(text: str) -> None:
    print(f"companion: {text}", file=sys.stderr, flush=True)


def _fmt(v, unit: str) -> str:
    return "-" if v is None else f"{v:.1f} {unit}"


def cmd_run(args: argparse.Namespace) -> int:
    from companion.app import Companion, StartCheckError
    from companion.link.connection import LinkError
    from companion.log.mcap_log import LogPathError

    try:
        cfg = load_config(args.config, overrides_from_args(args))
    except ConfigError as e:
        _err(f"config error: {e}")
        return EXIT_CONFIG
    try:
        comp = Companion(cfg, cfg.link.connect)
    except (ConfigError, StartCheckError, LogPathError) as e:
        _err(str(e))
        return EXIT_CONFIG
    except LinkError as e:
        _err(str(e))
        return EXIT_FAIL
    _err(f"{comp.status} ({cfg.planner.name} + {cfg.controller.name}, {cfg.controller.mode} mode)")
    last = {"status": comp.status, "t": time.monotonic(), "lost": False}

    def on_tick(c: Companion) -> None:
        if c.status != last["status"]:
            last["status"] = c.status
            _err(c.status)
        now = time.monotonic()
        if now - last["t"] >= args.progress_s:
            last["t"] = now
            p = c.progress()
            _err(
                f"[{p['state']}] t={_fmt(p['t'], 's')} mode {p['mode']} flown {_fmt(p['flown_m'], 'm')} "
                f"alt {_fmt(p['alt'], 'm')} clearance {_fmt(p['clearance_m'], 'm')}"
            )
        if args.exit_on_link_loss and c.state == "link_lost":
            last["lost"] = True
            c.done = True

    try:
        comp.run(max_wall_s=args.max_wall, on_tick=on_tick)
    except KeyboardInterrupt:
        _err("interrupted: stopped sending")
        comp.close()
        return 130
    finally:
        m = comp.metrics()
        comp.close()
    cyc = m["cycle_ms"]
    if cyc["n"]:
        _err(f"cycles {cyc['n']}, compute median {cyc['median']:.3f} ms, p99 {cyc['p99']:.3f} ms")
    pace = m["pace"]
    if pace["x_real_time"]:
        sim, wall, x = pace["sim_s"], pace["wall_s"], pace["x_real_time"]
        _err(f"pace: {sim:.2f} s autopilot time in {wall:.2f} s wall ({x:.1f}x real time)")
    _err(f"final: {comp.status}")
    if comp.state == "error" or last["lost"] or not comp.done:
        return EXIT_FAIL
    return EXIT_OK


def cmd_replay(args: argparse.Namespace) -> int:
    from companion.app import StartCheckError
    from companion.log.mcap_log import LogPathError
    from companion.replay import ReplayError, replay_file

    try:
        res = replay_file(
            args.log_file, config_path=args.config, overrides=overrides_from_args(args), out_log=args.log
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
        _err(f"metrics written to {args.out}")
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
    _setup_logging(args.verbose)
    if args.command == "run":
        return cmd_run(args)
    return cmd_replay(args)


if __name__ == "__main__":
    sys.exit(main())
