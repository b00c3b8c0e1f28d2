"""``sitl`` command line: fly the emulated autopilot over MAVLink links."""

from __future__ import annotations

import argparse
import logging
import math
import signal
import sys

from companion.rangefinders import MODELS as _RF_MODELS
from sitl.argtypes import hover_error as _hover_error
from sitl.argtypes import nonneg as _nonneg
from sitl.argtypes import positive as _positive
from sitl.argtypes import prob as _prob
from sitl.argtypes import spec as _spec
from sitl.autopilot.attfault import AttitudeFaultError, parse_attitude_fault
from sitl.autopilot.reboot import WATCHDOG_GAP_S, RebootSpecError, parse_reboot
from sitl.rangefinder import parse_beam
from sitl.terrain.cover import parse_dust

RANGEFINDER_MODELS = tuple(_RF_MODELS)  # sitl --rangefinder MODEL: the real sensors (companion.rangefinders)

EXIT_USAGE = 2


class _Stopped(Exception):
    """SIGTERM while waiting for the lockstep answer."""


DEFAULT_SPEEDUP = 1.0  # x wall clock without --lockstep
FREE_RUN_SPEEDUP = 4.0  # x wall clock, --lockstep free-run pace without --speedup (sitl.sim.FREE_RUN_SPEEDUP)


DEFAULT_OUT = "udpout:127.0.0.1:14550"  # where a SITL without --out sends (a ground station's port)


_reboot = _spec(parse_reboot, RebootSpecError)
_attitude_fault = _spec(parse_attitude_fault, AttitudeFaultError)
_dust = _spec(parse_dust)
_beam = _spec(parse_beam)


ORIENTATIONS = ("custom", "pitch270", "pitch315", "none")  # sitl.autopilot.protocol.SENSOR_ORIENTATIONS


def _orientation(s: str) -> str:
    """``PITCH_315``, ``MAV_SENSOR_ROTATION_PITCH_315`` and ``pitch315`` are one name."""
    return s.lower().removeprefix("mav_sensor_rotation_").replace("_", "")


def build_parser() -> argparse.ArgumentParser:
    from companion.link import signing as _signing
    from sitl.rangefinder import faults as _faults

    p = argparse.ArgumentParser(
        prog="sitl",
        description="Python SITL: an emulated ArduPilot/PX4 quadrotor over MAVLink 2 with a tilted "
        "rangefinder above the ground (a terrain profile, or a 2-D field with --field), in wind (--wind). "
        "Simulated time appears in every time_boot_ms/time_usec. "
        "`sitl json --help`: the same world as the physics of a real ArduPilot SITL (--model JSON).",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument(
        "--out",
        action="append",
        metavar="CONN",
        help="MAVLink connection (repeatable; messages go to all, commands accepted from all): "
        "udpout:HOST:PORT, udpin:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT, /dev/ttyUSB0:57600 "
        f"[default: {DEFAULT_OUT}]",
    )
    p.add_argument("--flavor", choices=["ardupilot", "px4"], default="ardupilot", help="autopilot to emulate")
    p.add_argument(
        "--preset", default="thesis", help="airframe preset name (see --list-presets) or .toml path"
    )
    p.add_argument(
        "--terrain",
        default=None,
        metavar="NAME|file:PATH",
        help="terrain profile h(x) (see --list-terrains) or a CSV distance_m,elevation_m, extruded across "
        "--heading (default: step)",
    )
    p.add_argument(
        "--field",
        default=None,
        metavar="FAMILY[:K=V,...]|file:PATH",
        help="2-D ground h(x, y) instead of --terrain: a seeded family (see --list-fields; parameters as "
        "hillside:slope_deg=15,width_m=200), an ESRI ASCII grid file:PATH.asc or a GeoTIFF file:PATH.tif "
        "(needs rasterio)",
    )
    p.add_argument(
        "--heading",
        type=float,
        default=0.0,
        metavar="DEG",
        help="the track's heading from north toward east: a --terrain profile is laid along it and a --field "
        "family laid out along it (needs --physics full when not 0)",
    )
    p.add_argument(
        "--wind",
        default=None,
        metavar="SPEED[@FROM][,...]",
        help="wind, acting through the preset's drag: SPEED m/s from FROM deg (from north toward east, "
        "default 0), then optionally ',dryden' (MIL-F-8785C turbulence, W20 = SPEED; or dryden=W20 / "
        "light / moderate / severe), ',alt=M' (its height above ground, default 10), ',up=MPS', and "
        "',gust=T+D:AMP[@FROM]' (a 1-cosine gust of AMP m/s from T s for D s; repeatable). Seeded by "
        "--seed. E.g. 7@270,dryden,gust=30+2:4",
    )
    p.add_argument(
        "--tilt-deg",
        type=float,
        default=45.0,
        metavar="DEG",
        help="rangefinder tilt from body down toward the nose, degrees",
    )
    p.add_argument("--seed", type=int, default=0, help="seed for the random terrain and the sensor noise")
    p.add_argument(
        "--speedup",
        type=_nonneg,
        default=argparse.SUPPRESS,  # its default depends on --lockstep (named in the help)
        metavar="N",
        help="simulated time runs at N x wall clock (0 = as fast as possible) (default: 1). With --lockstep: "
        "the free-run pace while the companion is not answering (no setpoint stream, e.g. the take-off); "
        "must be > 0 there, since an unpaced free run floods a listening companion's UDP receive buffer "
        f"(default: {FREE_RUN_SPEEDUP:g})",
    )
    p.add_argument(
        "--lockstep",
        action="store_true",
        help="advance one 10 ms period only after a peer answered it -- a setpoint, or the TIMESYNC tick "
        "of `companion run --lockstep` -- (or --lockstep-timeout); free-run at --speedup x wall clock "
        "while nobody answers",
    )
    p.add_argument(
        "--lockstep-timeout",
        type=_positive(float),
        default=0.05,
        metavar="S",
        help="lockstep: wall seconds to wait for a peer per period; after 3 timeouts in a row "
        "free-run until an answer arrives again",
    )
    p.add_argument(
        "--duration",
        type=_positive(float),
        default=None,
        metavar="SECONDS",
        help="simulated seconds to run, then exit 0 (default: run until Ctrl-C)",
    )
    p.add_argument(
        "--truth-log", metavar="PATH.mcap", help="write ground truth (topic /truth, JSON) to this MCAP"
    )
    p.add_argument(
        "--truth-rate",
        type=_nonneg,
        default=0.0,
        metavar="HZ",
        help="truth log rows per simulated second (0 = every physics step, 400 Hz)",
    )
    p.add_argument(
        "--physics",
        choices=["planar", "full"],
        default="planar",
        help="dynamics: planar x-up with pitch (thesis), or full 6-DOF with the rotor mixer",
    )
    p.add_argument("--start-x", type=float, default=0.0, metavar="M", help="start position along track, m")
    p.add_argument(
        "--streams-until-asked",
        action="store_true",
        help="ArduPilot flavor: stream only HEARTBEAT until a client asks (SET_MESSAGE_INTERVAL or "
        "REQUEST_DATA_STREAM), as ArduCopter does (its SRn_ rates default to 0)",
    )
    p.add_argument(
        "--start-airborne",
        action="store_true",
        help="start armed and in the air (the thesis's initial state): ArduPilot in GUIDED, PX4 in OFFBOARD "
        "with its offboard-loss clock running from boot; level, thrust = m g, cruising at --start-vx until "
        "the first setpoint",
    )
    p.add_argument(
        "--start-alt",
        type=_positive(float),
        default=40.0,
        metavar="M",
        help="--start-airborne: height above the terrain at --start-x, m",
    )
    p.add_argument(
        "--start-vx", type=float, default=0.0, metavar="MPS", help="--start-airborne: along-track speed, m/s"
    )
    p.add_argument(
        "--no-thrust-limits",
        action="store_true",
        help="research option (thesis 'without input constraints', planar physics only): the plant applies "
        "any thrust, negative included, and SET_ATTITUDE_TARGET thrust is not clamped to 0..1 before "
        "scaling by the preset's maximum; real autopilots and motors clamp",
    )
    p.add_argument(
        "--noise", choices=["uniform", "gaussian", "none"], default="uniform", help="rangefinder noise model"
    )
    p.add_argument(
        "--noise-m",
        type=_nonneg,
        default=0.5,
        metavar="M",
        help="noise size, m: uniform half-width or gaussian sigma",
    )
    p.add_argument("--dropout", type=_prob, default=0.0, metavar="P", help="probability of a dropped return")
    p.add_argument("--spike", type=_prob, default=0.0, metavar="P", help="probability of an outlier sample")
    _faults.add_arguments(p)  # --rf-fault KIND@START+DUR[:VALUE] (sitl.rangefinder.faults)
    _signing.add_arguments(p)  # --signing-key-file/--signing-key-env/--require-signing/--allow-source
    p.add_argument(
        "--reboot-at",
        type=_reboot,
        default=None,
        metavar="T[+D]",
        help="reset the autopilot at T simulated seconds, silent for D s (default a watchdog reset's "
        f"{WATCHDOG_GAP_S:g} s): it comes back with time_boot_ms from the reset, its boot streams and "
        "(ArduPilot) armed in its mode, (PX4) disarmed; on the truth log's /faults",
    )
    p.add_argument(
        "--attitude-fault",
        type=_attitude_fault,
        default=None,
        metavar="frozen@T[+D]",
        help="from T simulated seconds for D s (default: to the end) the autopilot takes SET_ATTITUDE_TARGET "
        "and flies its thrust but keeps the pitch and roll it had at T (sitl.autopilot.attfault); on the "
        "truth log's /faults",
    )
    p.add_argument("--range-min", type=_nonneg, default=0.2, metavar="M", help="rangefinder minimum range, m")
    p.add_argument(
        "--range-max", type=_positive(float), default=70.0, metavar="M", help="rangefinder maximum range, m"
    )
    p.add_argument(
        "--rate-hz",
        type=_positive(float),
        default=100.0,
        metavar="HZ",
        help="rangefinder sample rate, Hz (DISTANCE_SENSOR goes out with every sample)",
    )
    p.add_argument(
        "--orientation",
        type=_orientation,
        choices=ORIENTATIONS,
        default="custom",
        help="DISTANCE_SENSOR orientation reported: custom (100, the beam's quaternion) or a "
        "MAV_SENSOR_ORIENTATION name (pitch270 = 25 down, pitch315 = 39 45 deg forward-down, none = 0 "
        "forward; PITCH_315 or MAV_SENSOR_ROTATION_PITCH_315 spell the same); an enum is what the "
        "autopilot is told, whatever --tilt-deg the beam has",
    )
    p.add_argument(
        "--rangefinder",
        choices=["beam", "px4-sih", *RANGEFINDER_MODELS],
        default="beam",
        help="beam: the tilted beam of --tilt-deg and the options above; px4-sih: what PX4 1.17's SIH "
        "simulator publishes (replaces --tilt-deg, --orientation, --range-min/max, --rate-hz): straight "
        "down at the true height, orientation 25, 0-100 m, 10 Hz, 65535 cm when nothing is in range; "
        f"{', '.join(RANGEFINDER_MODELS)}: that real sensor on the --tilt-deg beam (docs/rangefinders.md: "
        "its range, rate, noise versus range, resolution, beam cone and ArduPilot's no-return value "
        "replace --range-min/max, --rate-hz, --noise, --noise-m)",
    )
    p.add_argument(
        "--extra-beam",
        action="append",
        default=[],
        type=_beam,
        metavar="MODEL@TILT_DEG",
        help="another rangefinder, repeatable: a real sensor (as --rangefinder) tilted TILT_DEG from down "
        "toward the nose, e.g. tfmini-s@0 straight down; DISTANCE_SENSOR id 1, 2, ... with its own "
        "quaternion, limits, rate and no-return value",
    )
    p.add_argument(
        "--cover",
        default="",
        metavar="FAMILY[:K=V,...]",
        help="vegetation over the ground (see --list-covers; docs/surfaces.md): crop rows, an "
        "orchard, hedges or a forest edge with a height, a gap fraction and a density, e.g. "
        "crop:height_m=1.2,gap=0.3; the beam returns from the canopy's top, the ground through a gap or "
        "the ground behind the foliage (1 - density of the samples)",
    )
    p.add_argument(
        "--water",
        default="",
        metavar="ponds[:K=V,...]",
        help="water bands across the track (ponds:count=2,length_m=8,...; see --list-covers): a beam within "
        "specular_deg of the vertical returns from the water, any other gets no return",
    )
    p.add_argument(
        "--dust",
        action="append",
        default=[],
        type=_dust,
        metavar="START+DUR[:P]",
        help="a dust or spray burst, repeatable: from START for DUR simulated seconds each sample is, with "
        "probability P (0.3), a short false return within 2 m of the sensor (seeded)",
    )
    p.add_argument(
        "--sysid", type=int, default=1, metavar="ID", help="MAVLink system id of the vehicle (1-255)"
    )
    p.add_argument(
        "--ekf-delay",
        type=_nonneg,
        default=1.0,
        metavar="S",
        help="simulated seconds after boot before the position estimate is ready (arming refused)",
    )
    p.add_argument(
        "--hover-param-error",
        type=_hover_error,
        default=0.0,
        metavar="F",
        help="report the hover throttle parameter (MOT_THST_HOVER / MPC_THR_HOVER) off by this fraction of "
        "the true hover, -0.5..1 (a stored value from another flight, as ArduCopter's learnt one is)",
    )
    p.add_argument("--list-terrains", action="store_true", help="list terrain profiles and exit")
    p.add_argument("--list-fields", action="store_true", help="list the 2-D ground families and exit")
    p.add_argument("--list-covers", action="store_true", help="list the covers (--cover, --water) and exit")
    p.add_argument("--list-presets", action="store_true", help="list airframe presets and exit")
    p.add_argument("-v", "--verbose", action="count", default=0, help="more log output (-v info, -vv debug)")
    return p


# --rangefinder px4-sih: PX4 SIH's distance sensor (SIH_DISTSNSR_MIN/MAX 0/100 m), observed on PX4 1.17
PX4_SIH_RANGEFINDER = {
    "tilt_deg": 0.0,
    "orientation": "pitch270",
    "range_min_m": 0.0,
    "range_max_m": 100.0,
    "rate_hz": 10.0,
    "no_return_cm": 65535,
}


def config_from_args(args):
    from sitl.sim import SimConfig

    sih = PX4_SIH_RANGEFINDER if args.rangefinder == "px4-sih" else {}
    if args.rangefinder in RANGEFINDER_MODELS:
        sih = {"rangefinder": args.rangefinder}
    kw = dict(
        out=tuple(args.out or [DEFAULT_OUT]),
        flavor=args.flavor,
        preset=args.preset,
        terrain=args.terrain or "step",
        field_spec=args.field or "",
        heading_deg=args.heading,
        wind=args.wind or "",
        tilt_deg=args.tilt_deg,
        seed=args.seed,
        speedup=0.0 if args.lockstep else getattr(args, "speedup", DEFAULT_SPEEDUP),
        lockstep=args.lockstep,
        free_run_speedup=getattr(args, "speedup", FREE_RUN_SPEEDUP) if args.lockstep else FREE_RUN_SPEEDUP,
        lockstep_timeout_s=args.lockstep_timeout,
        duration_s=args.duration,
        truth_log=args.truth_log,
        truth_rate_hz=args.truth_rate,
        physics=args.physics,
        start_x=args.start_x,
        start_airborne=args.start_airborne,
        streams_until_asked=args.streams_until_asked,
        start_alt_m=args.start_alt,
        start_vx_mps=args.start_vx,
        thrust_limits=not args.no_thrust_limits,
        noise=args.noise,
        noise_m=args.noise_m,
        dropout=args.dropout,
        spike=args.spike,
        range_min_m=args.range_min,
        range_max_m=args.range_max,
        rate_hz=args.rate_hz,
        orientation=args.orientation,
        sysid=args.sysid,
        ekf_delay_s=args.ekf_delay,
        hover_param_scale=1.0 + args.hover_param_error,
        rf_faults=tuple(getattr(args, "rf_fault", ())),
        reboot=getattr(args, "reboot_at", None) or "",
        attitude_fault=getattr(args, "attitude_fault", None) or "",
        extra_beams=tuple(getattr(args, "extra_beam", ())),
        cover=args.cover,
        water=args.water,
        dust=tuple(args.dust),
    )
    return SimConfig(**{**kw, **sih})


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["json"]:  # `sitl json ...`: the physics of a real ArduPilot SITL (sitl.jsonsim)
        from sitl import jsonsim

        return jsonsim.main(argv[1:])
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=[logging.WARNING, logging.INFO, logging.DEBUG][min(args.verbose, 2)],
        format="%(asctime)s %(name)s %(levelname)s: %(message)s",
    )
    if args.list_terrains:
        from sitl.terrain import list_terrains

        for name, desc in list_terrains():
            print(f"{name:14s} {desc}")
        return 0
    if args.list_fields:
        from sitl.terrain import list_fields

        for name, desc in list_fields():
            print(f"{name:14s} {desc}")
        return 0
    if args.list_covers:
        from sitl.terrain.cover import list_covers

        for name, desc in list_covers():
            print(f"{name:14s} {desc}")
        return 0
    if args.field and args.terrain is not None:
        parser.error("give --terrain (a profile) or --field (2-D ground), not both")
    if not math.isfinite(args.heading):
        parser.error(f"--heading must be finite, got {args.heading}")
    if args.heading and args.physics != "full":
        parser.error("--heading needs --physics full (the planar model flies along north only)")
    if args.wind:
        from sitl.dynamics import WindSpecError, parse_wind

        try:
            parse_wind(args.wind)
        except WindSpecError as e:
            parser.error(str(e))
    if args.list_presets:
        from sitl.dynamics import list_presets, load_preset

        for name in list_presets():
            pr = load_preset(name)
            print(
                f"{name:16s} m={pr.mass_kg} kg, thrust {pr.thrust_min_n}-{pr.thrust_max_n} N, "
                f"tilt {math.degrees(pr.tilt_max_rad):.1f} deg, motor lag {pr.motor_tau_s} s"
            )
        return 0
    if not 1 <= args.sysid <= 255:
        parser.error(f"--sysid must be 1..255, got {args.sysid}")
    if not 0 <= args.tilt_deg < 90:
        parser.error(f"--tilt-deg must be in [0, 90), got {args.tilt_deg}")
    if args.no_thrust_limits and args.physics != "planar":
        parser.error("--no-thrust-limits needs --physics planar (the full model's rotors cannot reverse)")
    if args.lockstep and getattr(args, "speedup", None) == 0:
        parser.error(
            "--speedup 0 cannot be used with --lockstep: with --lockstep, --speedup is the free-run pace "
            "while the companion is not answering, and an unpaced free run would flood a listening "
            "companion's UDP receive buffer and lose datagrams; give N > 0 (default 4)"
        )
    if args.range_min >= args.range_max:
        parser.error(f"--range-min ({args.range_min}) must be below --range-max ({args.range_max})")
    cfg = config_from_args(args)

    from companion.link import signing
    from sitl import signing as sitl_signing
    from sitl.dynamics import PresetError
    from sitl.links import LinkError
    from sitl.sim import open_simulator
    from sitl.terrain import TerrainFileError

    try:
        sig, allow = signing.from_args(args)
        sim = open_simulator(cfg)
    except (TerrainFileError, PresetError, LinkError, ValueError, OSError) as e:
        print(f"sitl: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    sitl_signing.enable(sim, sig)
    sim.allow_sources = allow

    stopping = []

    def on_term(signum, frame):
        stopping.append(signum)
        if sim.waiting:  # blocked up to --lockstep-timeout: stop now; nothing is half-written there
            raise _Stopped

    old = signal.signal(signal.SIGTERM, on_term)
    try:
        sim.run(stop=lambda: bool(stopping))
    except (KeyboardInterrupt, _Stopped):
        pass
    finally:
        signal.signal(signal.SIGTERM, old)
        sim.close()
    s = sim.stats
    logging.getLogger("sitl").info(
        "stopped at t=%.2f s: %d periods, %d crashes, %d malformed messages, %d messages out (%d bytes), "
        "%d lockstep timeouts",
        sim.t,
        s["periods"],
        s["crashes"],
        s["malformed_messages"],
        s["messages_out"],
        s["bytes_out"],
        s["lockstep_timeouts"],
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
