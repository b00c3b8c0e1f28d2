"""``companion check``: everything the companion needs from the vehicle, verified without flying.

It connects exactly as ``companion run`` would (the same ``Link``: heartbeat, flavor detection, the
same SET_MESSAGE_INTERVAL requests), then for a few seconds measures and reads:

* the link: an autopilot heartbeat within the timeout; on a serial device, whether the baud rate
  carries the control streams (``companion.linkbudget``);
* the autopilot's identity (flavor, system/component id, mode, armed);
* its parameters: ArduPilot ``GUID_OPTIONS`` (bit 3 in attitude mode, which ``run`` sets itself),
  ``GUID_TIMEOUT``, ``RNGFND1_TYPE/ORIENT/MAX``; PX4 ``COM_OF_LOSS_T`` and ``COM_OBL_RC_ACT``;
* the streams the companion asked for, each against what its source gives (in autopilot time): the
  measured rate of ATTITUDE and LOCAL_POSITION_NED against ``[link] stream_hz`` (slower: the link or a
  rate cap); DISTANCE_SENSOR's (the rangefinder's own rate: PX4 SIH gives 50 Hz whatever is asked)
  against what the map needs at ``[mission] speed_mps``;
* the rangefinder: the beam direction it reports (orientation enum or quaternion) against
  ``[mission] tilt_deg``, its maximum range against ``[mission] max_range_m``, and, in the air, the
  ground height the range implies against the altitude;
* the log directory: writable, and the free space.

Nothing is sent but the heartbeat, the stream requests and parameter reads: no mode change, no
arming, no parameter write. The result is a :class:`CheckReport`; ``ok`` is False when any item
failed (the CLI exits 1).
"""

from __future__ import annotations

import math
import shutil
import tempfile
import time
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

from companion.config import CompanionConfig
from companion.ingest import MISMATCH_CHOICES, beam_angles, orientation_mismatch
from companion.linkbudget import SENSOR_STREAM, STATE_STREAMS, budget, is_serial

OK, WARN, FAIL = "ok", "warn", "FAIL"
RATE_TOLERANCE = 0.8  # a stream slower than this fraction of the asked rate fails
MAX_LOSS_TIMEOUT_S = 3.0  # GUID_TIMEOUT / COM_OF_LOSS_T above this lets a stalled companion's target fly on
MIN_FREE_MB = 500.0  # a 10-minute flight with every message logged is ~190 MB
IN_AIR_ALT_M = 2.0
ARDUPILOT_PARAMS = ("GUID_OPTIONS", "GUID_TIMEOUT", "RNGFND1_TYPE", "RNGFND1_ORIENT", "RNGFND1_MAX")
PX4_PARAMS = ("COM_OF_LOSS_T", "COM_OBL_RC_ACT")


@dataclass
class Item:
    name: str
    status: str  # OK | WARN | FAIL
    text: str


@dataclass
class CheckReport:
    items: list[Item] = field(default_factory=list)
    rates_hz: dict[str, float] = field(default_factory=dict)  # measured, autopilot time
    params: dict[str, float] = field(default_factory=dict)

    def add(self, name: str, status: str, text: str) -> None:
        self.items.append(Item(name, status, text))

    @property
    def ok(self) -> bool:
        return all(i.status != FAIL for i in self.items)

    @property
    def problems(self) -> list[Item]:
        return [i for i in self.items if i.status == FAIL]

    def text(self) -> str:
        lines = [f"{i.status:>4}  {i.name:<12} {i.text}" for i in self.items]
        n_fail, n_warn = len(self.problems), sum(i.status == WARN for i in self.items)
        verdict = "ready to fly" if self.ok else f"{n_fail} problem{'s' * (n_fail != 1)}: do not fly"
        return "\n".join([*lines, f"check: {verdict} ({n_warn} warning{'s' * (n_warn != 1)})"])


def check_log_dir(cfg: CompanionConfig, report: CheckReport) -> None:
    if not cfg.log.path:
        report.add("log", WARN, "no log configured ([log] path / --log): nothing will be recorded")
        return
    d = Path(cfg.log.path).parent
    try:
        d.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=d, prefix=".companion-check-"):
            pass
    except OSError as e:
        report.add("log", FAIL, f"log directory {d} is not writable: {e.strerror or e}")
        return
    free_mb = shutil.disk_usage(d).free / 1e6
    rot = f", rotating every {cfg.log.rotate_mb:g} MB" if cfg.log.rotate_mb else ""
    status = OK if free_mb >= MIN_FREE_MB else WARN
    report.add("log", status, f"{d} writable, {free_mb:.0f} MB free{rot}")


def _param_name(msg) -> str:
    pid = msg.param_id
    if isinstance(pid, bytes):
        pid = pid.decode("ascii", "replace")
    return pid.rstrip("\x00")


def run_check(
    cfg: CompanionConfig, timeout_s: float = 10.0, sample_s: float = 3.0, clock=time.monotonic, conn=None
) -> CheckReport:
    """Connect with ``cfg.link`` (or over ``conn``, an open mavfile), measure for ``sample_s`` seconds of
    ``clock``, return the report."""
    from companion.link.connection import LinkError
    from companion.link.encode import mavlink
    from companion.link.facade import Link

    report = CheckReport()
    check_log_dir(cfg, report)
    lc = cfg.link
    if is_serial(lc.connect):
        b = budget(lc.baud, lc.stream_hz, cfg.controller.mode)
        if b.fits:
            report.add("link budget", OK, b.describe())
        else:
            report.add(
                "link budget",
                FAIL,
                f"too slow: {b.describe()}; set [link] stream_hz <= "
                f"{b.max_stream_hz:g} or a faster baud (921600)",
            )
    streams = {
        mavlink.MAVLINK_MSG_ID_ATTITUDE: lc.stream_hz,
        mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: lc.stream_hz,
        mavlink.MAVLINK_MSG_ID_DISTANCE_SENSOR: lc.stream_hz,
    }
    try:
        link = Link(conn or lc.connect, baud=lc.baud, sysid=lc.vehicle_sysid, streams=streams, clock=clock)
    except LinkError as e:
        report.add("link", FAIL, str(e))
        return report
    try:
        _check_vehicle(cfg, link, report, timeout_s, sample_s, clock, mavlink)
    finally:
        link.close()
    return report


def _check_vehicle(cfg, link, report, timeout_s, sample_s, clock, mavlink) -> None:
    from companion.ingest import Ingest
    from companion.messages import Attitude, Position, RangeSample
    from companion.terrain.geometry import beam_hit

    end = clock() + timeout_s
    while link.flavor is None and clock() < end:
        if not link.poll():
            link.mav.select(0.05) if getattr(link.mav, "fd", None) is not None else time.sleep(0.01)
    if link.flavor is None:
        report.add(
            "link", FAIL, f"no autopilot on {cfg.link.connect} within {timeout_s:g} s: {link.waiting()}"
        )
        return
    report.add(
        "autopilot",
        OK if link.flavor.value in ("ardupilot", "px4") else WARN,
        f"{link.flavor.value} system {link.target_system} component {link.target_component}, "
        f"type {link.autopilot.autopilot_type}, mode {link.mode}, {'armed' if link.armed else 'disarmed'}",
    )
    names = ARDUPILOT_PARAMS if link.flavor.value == "ardupilot" else PX4_PARAMS
    ingest = Ingest(cfg.ingest_config(link.target_system))
    times: dict[str, list[float]] = defaultdict(list)
    orientations: set[int] = set()
    beams: list[tuple] = []
    per_id: dict[int, tuple] = {}  # [ingest] sensors: id -> (its orientation, its beam, a 1 per reading)
    last_att = last_pos = None
    hits: list[tuple[float, float, float]] = []  # (alt, range, ground height)
    no_return = 0
    asked = 0.0
    t_end = clock() + sample_s
    while clock() < t_end or (len(report.params) < len(names) and clock() < t_end + 2.0):
        now = clock()
        if now - asked >= 1.0:  # (re)ask for the parameters not yet answered, once a second
            asked = now
            for n in names:
                if n not in report.params:
                    link.send(
                        mavlink.MAVLink_param_request_read_message(
                            link.target_system, link.target_component, n.encode(), -1
                        )
                    )
        msgs = link.poll()
        if not msgs:
            link.mav.select(0.02) if getattr(link.mav, "fd", None) is not None else time.sleep(0.005)
        for msg in msgs:
            mt = msg.get_type()
            if mt == "PARAM_VALUE" and _param_name(msg) in names:
                report.params[_param_name(msg)] = float(msg.param_value)
                continue
            if not link.is_autopilot(msg) or not link.streams_ready:
                continue
            if mt in ("ATTITUDE", "LOCAL_POSITION_NED", "DISTANCE_SENSOR"):
                times[mt].append(msg.time_boot_ms / 1000.0)
            out = ingest.decode(msg)
            if isinstance(out, Attitude):
                last_att = out
            elif isinstance(out, Position):
                last_pos = out
            elif isinstance(out, RangeSample):
                orientations.add(int(msg.orientation))
                beams.append(out.beam_body)
                per_id.setdefault(out.sensor_id, (int(msg.orientation), out.beam_body, []))[2].append(1)
                if out.distance_m is None:
                    no_return += 1
                elif last_att is not None and last_pos is not None:
                    _s, h = beam_hit(last_pos, last_att, out.distance_m, out.beam_body)
                    hits.append((last_pos.alt, out.distance_m, h))
    _report_streams(cfg, link, report, times)
    _report_params(cfg, link, report, names)
    if ingest.fused:
        _report_fused(cfg, report, ingest, per_id, hits, no_return, last_pos)
    else:
        _report_rangefinder(cfg, report, orientations, beams, hits, no_return, last_pos)


def _report_fused(cfg, report, ingest, per_id, hits, no_return, last_pos) -> None:
    """``[ingest] sensors``: one line per rangefinder (its beam: configured or reported; none is compared with
    ``[mission] tilt_deg``), a listed one never heard a warning (the others fly), none at all a failure; the
    range against the altitude over all of them."""
    if not per_id:
        report.add("rangefinder", FAIL, "no usable DISTANCE_SENSOR of [ingest] sensors (ingest rules)")
        return
    specs = {sp.sensor_id: sp for sp in ingest.sensor_specs or ()}
    for sid, (orient, beam, n) in sorted(per_id.items()):
        tilt, lateral = beam_angles(beam)
        sp = specs.get(sid)
        how = f"configured @{sp.tilt_deg:g}" if sp is not None and sp.tilt_deg is not None else "reported"
        report.add(
            f"rangefinder {sid}",
            OK,
            f"orientation {orient}: beam {tilt:.1f} deg from down, {lateral:.1f} deg sideways ({how}); "
            f"{len(n)} readings",
        )
    for sid in sorted(set(specs) - set(per_id)):
        report.add(f"rangefinder {sid}", WARN, "listed in [ingest] sensors but not heard: the others fly")
    _report_range(cfg, report, hits, no_return, last_pos)


def _report_streams(cfg, link, report, times) -> None:
    """Each stream against what its source gives: the state streams (the autopilot's) against the rate
    asked -- slower is the link or a rate cap; DISTANCE_SENSOR (the rangefinder's own rate) against what the
    map and the sensor-health timeout need at the mission's speed."""
    want, lc = cfg.link.stream_hz, cfg.link
    if not link.streams_ready:
        report.add("streams", FAIL, "the autopilot did not acknowledge SET_MESSAGE_INTERVAL for the streams")
        return
    # a serial link over its byte budget starves the last stream of each period: DISTANCE_SENSOR (measured
    # at 57600 baud: ATTITUDE 100 Hz, DISTANCE_SENSOR 6 Hz), so its rate is not the sensor's alone
    link_ok = not is_serial(lc.connect) or budget(lc.baud, want, cfg.controller.mode).fits
    for mt in (*STATE_STREAMS, SENSOR_STREAM):
        ts = sorted(set(times.get(mt, [])))
        if len(ts) < 2 or ts[-1] <= ts[0]:
            report.add("streams", FAIL, f"{mt}: not received (asked for {want:g} Hz)")
            link_ok = False
            continue
        hz = (len(ts) - 1) / (ts[-1] - ts[0])
        report.rates_hz[mt] = hz
        if mt == SENSOR_STREAM:
            _report_sensor_rate(cfg, report, hz, link_ok)
            continue
        status = OK if hz >= RATE_TOLERANCE * want else FAIL
        link_ok = link_ok and status == OK
        hint = "" if status == OK else " (link too slow, or the autopilot caps it: SRn_*/MAV_n_RATE)"
        report.add("streams", status, f"{mt} at {hz:.1f} Hz (asked {want:g} Hz){hint}")


def _report_sensor_rate(cfg, report, hz: float, link_ok: bool) -> None:
    """The rangefinder's rate: a reading at least every ``[filter] timeout_s`` (or the sensor is declared
    unhealthy between two), and at the mission's speed readings no farther apart along track than
    ``[filter] fill_gap_m`` (or the map has gaps between them)."""
    f, speed = cfg.filter, cfg.mission.speed_mps
    source = "the rangefinder's own rate" if link_ok else "the link may limit it too: see above"
    text = f"{SENSOR_STREAM} at {hz:.1f} Hz ({source}; asked {cfg.link.stream_hz:g} Hz)"
    apart = speed / hz
    if 1.0 / hz >= f.timeout_s:
        report.add(
            "streams",
            FAIL,
            f"{text}: a reading every {1.0 / hz:.2f} s, not within [filter] timeout_s {f.timeout_s:g} s: "
            "the sensor would be declared unhealthy between readings",
        )
    elif apart > f.fill_gap_m:
        report.add(
            "streams",
            WARN,
            f"{text}: readings {apart:.2f} m apart at {speed:g} m/s, more than [filter] fill_gap_m "
            f"{f.fill_gap_m:g} m: the map has gaps between them (fly at most {hz * f.fill_gap_m:.1f} m/s)",
        )
    else:
        report.add(
            "streams",
            OK,
            f"{text}: readings {apart:.2f} m apart at {speed:g} m/s (joined up to [filter] fill_gap_m "
            f"{f.fill_gap_m:g} m)",
        )


def _report_params(cfg, link, report, names) -> None:
    p = report.params
    missing = [n for n in names if n not in p]
    ardupilot = link.flavor.value == "ardupilot"
    attitude = cfg.controller.mode == "attitude"
    if ardupilot:
        if "GUID_OPTIONS" not in p:
            status = FAIL if attitude else WARN
            report.add("params", status, "GUID_OPTIONS not readable (attitude mode needs bit 3)")
        else:
            v = int(p["GUID_OPTIONS"])
            bit = "set" if v & 8 else ("not set: `companion run` sets it at start" if attitude else "not set")
            report.add("params", OK, f"GUID_OPTIONS = {v} (bit 3, thrust as thrust: {bit})")
        _timeout_param(report, "GUID_TIMEOUT", p, "the vehicle stops/levels when setpoints stop")
        if "RNGFND1_ORIENT" in p:
            report.add(
                "params",
                OK,
                f"RNGFND1_TYPE = {p.get('RNGFND1_TYPE', math.nan):g}, RNGFND1_ORIENT = "
                f"{p['RNGFND1_ORIENT']:g}, RNGFND1_MAX = {p.get('RNGFND1_MAX', math.nan):g} m",
            )
    else:
        _timeout_param(report, "COM_OF_LOSS_T", p, "then COM_OBL_RC_ACT")
        if "COM_OBL_RC_ACT" in p:
            report.add("params", OK, f"COM_OBL_RC_ACT = {p['COM_OBL_RC_ACT']:g} (offboard-loss action)")
    for n in missing:
        if n not in ("GUID_OPTIONS", "GUID_TIMEOUT", "COM_OF_LOSS_T"):
            report.add("params", WARN, f"{n}: no answer")


def _timeout_param(report, name, p, what) -> None:
    if name not in p:
        report.add("params", FAIL, f"{name}: no answer to PARAM_REQUEST_READ")
        return
    v = p[name]
    if 0.0 < v <= MAX_LOSS_TIMEOUT_S:
        report.add("params", OK, f"{name} = {v:g} s ({what})")
    else:
        report.add(
            "params",
            FAIL,
            f"{name} = {v:g} s: must be in (0, {MAX_LOSS_TIMEOUT_S:g}] s, or a stalled "
            f"companion's last target is flown that long ({what})",
        )


def _report_rangefinder(cfg, report, orientations, beams, hits, no_return, last_pos) -> None:
    m = cfg.mission
    if not beams:
        report.add("rangefinder", FAIL, "no usable DISTANCE_SENSOR (see the ingest rules: orientation, id)")
        return
    beam = tuple(sum(b[i] for b in beams) / len(beams) for i in range(3))
    tilt, _lateral = beam_angles(beam)
    orient = ", ".join(str(o) for o in sorted(orientations))
    why = None if cfg.ingest.tilt_override else orientation_mismatch(orient, beam, m.tilt_deg)
    if cfg.ingest.tilt_override:
        report.add(
            "rangefinder", OK, f"orientation {orient} ignored: [ingest] tilt_override, {m.tilt_deg:g} deg"
        )
    elif why is not None and cfg.ingest.orientation_mismatch == "refuse":
        report.add("rangefinder", FAIL, f"{why}: fix the mount/orientation, or {MISMATCH_CHOICES}")
    elif why is not None:
        report.add(
            "rangefinder", WARN, f'{why}: [ingest] orientation_mismatch = "warn": run flies the reported one'
        )
    else:
        report.add(
            "rangefinder",
            OK,
            f"orientation {orient}: beam {tilt:.1f} deg from down (tilt_deg {m.tilt_deg:g})",
        )
    _report_range(cfg, report, hits, no_return, last_pos)


def _report_range(cfg, report, hits, no_return, last_pos) -> None:
    """In the air: the range read against the altitude (the ground it implies, the reach it needs)."""
    m = cfg.mission
    if last_pos is None or last_pos.alt < IN_AIR_ALT_M:
        report.add("range", OK, "on the ground: range against altitude not checked")
        return
    if not hits:
        report.add(
            "range",
            FAIL,
            f"in the air at {last_pos.alt:.1f} m but {no_return} readings and none with a "
            "return: the beam sees no ground",
        )
        return
    alt = sum(h[0] for h in hits) / len(hits)
    rng = sum(h[1] for h in hits) / len(hits)
    ground = sum(h[2] for h in hits) / len(hits)
    need = alt / max(math.cos(math.radians(m.tilt_deg)), 1e-3)
    text = (
        f"{rng:.1f} m along the beam at {alt:.1f} m altitude: ground {ground:+.1f} m from home "
        f"({len(hits)} readings, {no_return} without a return)"
    )
    if need > m.max_range_m:
        report.add("range", WARN, f"{text}; at this altitude the beam needs {need:.0f} m > max_range_m")
    elif abs(ground) > max(5.0, 0.25 * alt):
        report.add("range", WARN, f"{text}: far from the home altitude (terrain, or a wrong orientation?)")
    else:
        report.add("range", OK, text)


__all__ = ["CheckReport", "Item", "run_check", "check_log_dir", "OK", "WARN", "FAIL"]
