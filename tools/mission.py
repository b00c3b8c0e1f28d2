"""A small ground station for missions: build a lawnmower, upload it, start it as each autopilot needs, record
the flight and measure it.

* ``lawnmower(...)``: N parallel lines at a heading, a spacing apart, of a length, at an altitude (above
  home, or above the ground: the terrain frame), a speed (DO_CHANGE_SPEED), take-off first and RTL last
  (RTL in MAV_FRAME_MISSION: PX4 refuses it in a global frame). Items: ``companion.missionfile.PlanItem``,
  the list a ``.plan`` / ``.waypoints`` file reads into (``companion.missionfile.read_mission_file``).
* ``Gcs``: the mission protocol over any pymavlink connection (``mavutil.mavlink_connection`` or the
  in-memory pipe): ``upload`` (MISSION_COUNT, then each requested item as MISSION_ITEM_INT or, with
  ``use_float``, MISSION_ITEM; ArduPilot's item 0 is home), ``download``, ``clear``, ``start`` (ArduPilot:
  GUIDED, arm, AUTO, MISSION_START, as it will not arm in AUTO; PX4: AUTO.MISSION, arm).
* ``pattern_metrics``: per line the cross-track rms and max and the height rms against the asked altitude
  (on the line's straight part, ``trim_m`` from its ends), the corner cuts (how far the flown track passes
  inside each turn's waypoint), and the MISSION_ITEM_REACHED seen.

    python -m tools.mission --connect tcp:127.0.0.1:5760 --flavor ardupilot --lines 6 --spacing 10 \\
        --length 100 --alt 10 --speed 7 [--terrain] [--heading 30] [--file survey.plan] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field

os.environ.setdefault("MAVLINK20", "1")

from companion.missionfile import (  # noqa: E402
    DO_CHANGE_SPEED,
    FRAME_GLOBAL_RELATIVE_ALT_INT,
    FRAME_GLOBAL_TERRAIN_ALT_INT,
    FRAME_MISSION,
    NAV_RTL,
    NAV_TAKEOFF,
    NAV_WAYPOINT,
    MissionFileError,
    PlanItem,
    read_mission_file,
)
from sitl.autopilot.geo import latlon_offset, offset_latlon  # noqa: E402

ARDUPILOT_GUIDED, ARDUPILOT_AUTO = 4, 3  # custom modes
PX4_AUTO, PX4_MISSION = 4, 4  # main mode AUTO, sub mode MISSION
CMD_SET_MODE, CMD_ARM, CMD_MISSION_START = 176, 400, 300
FLOAT_FRAMES = {5: 0, 6: 3, 11: 10}  # the *_INT frames' float twins (MISSION_ITEM)


# ---------------------------------------------------------------- the pattern
@dataclass(frozen=True)
class Pattern:
    """A lawnmower in metres from home: its lines' (start, end) points (north, east) and the asked height."""

    lines: tuple[tuple[tuple[float, float], tuple[float, float]], ...]
    alt_m: float
    terrain: bool
    speed_mps: float
    spacing_m: float

    @property
    def corners(self) -> tuple[tuple[float, float], ...]:
        """The turn points: every line end but the last, every line start but the first."""
        out = []
        for k, (a, b) in enumerate(self.lines):
            if k > 0:
                out.append(a)
            if k < len(self.lines) - 1:
                out.append(b)
        return tuple(out)


def lawnmower_pattern(
    lines: int, heading_deg: float, spacing_m: float, length_m: float, alt_m: float, speed_mps: float,
    terrain: bool = False, start: tuple[float, float] = (0.0, 0.0), side: float = 1.0,
) -> Pattern:  # fmt: skip
    """``lines`` lines along ``heading_deg`` (from north toward east), the first from ``start`` (m from
    home), each next one ``spacing_m`` to the right (``side`` -1: the left), flown alternately."""
    for name, v in (("lines", lines), ("spacing_m", spacing_m), ("length_m", length_m), ("alt_m", alt_m)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ValueError(f"lawnmower {name} must be > 0, got {v}")
    if not (math.isfinite(speed_mps) and speed_mps > 0):
        raise ValueError(f"lawnmower speed_mps must be > 0, got {speed_mps}")
    h = math.radians(heading_deg)
    ux, uy = math.cos(h), math.sin(h)  # along (north, east)
    rx, ry = -uy * side, ux * side  # across, to the right of the heading (NED)
    out = []
    for k in range(int(lines)):
        o = (start[0] + k * spacing_m * rx, start[1] + k * spacing_m * ry)
        a, b = o, (o[0] + length_m * ux, o[1] + length_m * uy)
        out.append((a, b) if k % 2 == 0 else (b, a))
    return Pattern(tuple(out), float(alt_m), bool(terrain), float(speed_mps), float(spacing_m))


def lawnmower(
    home_lat: float, home_lon: float, pattern: Pattern, takeoff_alt_m: float | None = None
) -> list[PlanItem]:
    """The pattern as mission items: NAV_TAKEOFF (above home), DO_CHANGE_SPEED, the waypoints, RTL."""
    frame = FRAME_GLOBAL_TERRAIN_ALT_INT if pattern.terrain else FRAME_GLOBAL_RELATIVE_ALT_INT
    tko = pattern.alt_m if takeoff_alt_m is None else takeoff_alt_m
    items = [
        PlanItem(NAV_TAKEOFF, FRAME_GLOBAL_RELATIVE_ALT_INT, lat=home_lat, lon=home_lon, alt=tko),
        PlanItem(DO_CHANGE_SPEED, FRAME_MISSION, param1=1.0, param2=pattern.speed_mps, param3=-1.0),
    ]
    for a, b in pattern.lines:
        for n, e in (a, b):
            lat, lon = offset_latlon(home_lat, home_lon, n, e)
            items.append(PlanItem(NAV_WAYPOINT, frame, lat=lat, lon=lon, alt=pattern.alt_m))
    items.append(PlanItem(NAV_RTL, FRAME_MISSION))
    return items


# ---------------------------------------------------------------- the protocol
@dataclass
class UploadResult:
    ack: int | None  # MAV_MISSION_RESULT of the final MISSION_ACK (None: none came)
    requests: list[str] = field(default_factory=list)  # message type of each request, in order
    seqs: list[int] = field(default_factory=list)


class Gcs:
    """The mission protocol over ``link`` (a pymavlink connection: ``.mav`` and ``recv_msg()``). ``pump()``
    lets time pass and returns how much (s): a simulator's period in-process, a short sleep on a real link.
    Every message received is kept in ``got`` as (time, message)."""

    def __init__(self, link, pump=None, target: tuple[int, int] = (1, 1)):
        self.link, self.target = link, target
        self.pump = pump or self._sleep
        self.t = 0.0
        self.got: list = []
        self._seen = 0

    @staticmethod
    def _sleep() -> float:
        time.sleep(0.01)
        return 0.01

    def _drain(self) -> None:
        while (m := self.link.recv_msg()) is not None:
            if m.get_type() != "BAD_DATA":
                self.got.append((self.t, m))

    def wait(self, types: tuple[str, ...], timeout_s: float, pred=None):
        """The next message of ``types`` (after the ones already looked at) that passes ``pred``."""
        end = self.t + timeout_s
        while True:
            self._drain()
            while self._seen < len(self.got):
                m = self.got[self._seen][1]
                self._seen += 1
                if m.get_type() in types and (pred is None or pred(m)):
                    return m
            if self.t >= end:
                return None
            self.t += self.pump()

    def messages(self, mtype: str, seen_only: bool = False) -> list:
        """Every ``mtype`` received; ``seen_only``: only those :meth:`wait` has looked at (received before
        the message it returned last -- the drain may already hold later ones, far later on a slow reader)."""
        got = self.got[: self._seen] if seen_only else self.got
        return [m for _, m in got if m.get_type() == mtype]

    def command(self, command: int, *p: float, timeout_s: float = 3.0):
        p = list(p) + [0.0] * (7 - len(p))
        self.link.mav.command_long_send(*self.target, command, 0, *p)
        return self.wait(("COMMAND_ACK",), timeout_s, lambda m: m.command == command)

    def _send_item(self, seq: int, it: PlanItem, use_float: bool) -> None:
        mav, (ts, tc) = self.link.mav, self.target
        p = [0.0 if math.isnan(v) else v for v in (it.param1, it.param2, it.param3, it.param4)]
        if use_float:
            frame = FLOAT_FRAMES.get(it.frame, it.frame)
            mav.mission_item_send(
                ts, tc, seq, frame, it.command, 0, int(it.autocontinue), *p, it.lat, it.lon, it.alt
            )
        else:
            x, y = int(round(it.lat * 1e7)), int(round(it.lon * 1e7))
            mav.mission_item_int_send(
                ts, tc, seq, it.frame, it.command, 0, int(it.autocontinue), *p, x, y, it.alt
            )

    def upload(
        self, items: list[PlanItem], home_item: bool, home=None, use_float: bool = False, timeout_s=10.0
    ) -> UploadResult:
        """MISSION_COUNT, then each item asked for; ``home_item`` (ArduPilot): seq 0 is ``home`` (lat, lon,
        alt) or a placeholder the autopilot replaces with its own."""
        seq_items = list(items)
        if home_item:
            lat, lon, alt = home if home is not None else (0.0, 0.0, 0.0)
            seq_items.insert(0, PlanItem(NAV_WAYPOINT, 0, lat=lat, lon=lon, alt=alt))
        self.link.mav.mission_count_send(*self.target, len(seq_items))
        res = UploadResult(None)
        types = ("MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK")
        while (m := self.wait(types, timeout_s)) is not None:
            if m.get_type() == "MISSION_ACK":
                res.ack = m.type
                return res
            res.requests.append(m.get_type())
            res.seqs.append(m.seq)
            if 0 <= m.seq < len(seq_items):
                self._send_item(m.seq, seq_items[m.seq], use_float)
        return res

    def download(self, timeout_s: float = 5.0) -> list | None:
        """MISSION_REQUEST_LIST, then every item with MISSION_REQUEST_INT; None when it does not complete."""
        self.link.mav.mission_request_list_send(*self.target)
        c = self.wait(("MISSION_COUNT",), timeout_s)
        if c is None:
            return None
        out = []
        for seq in range(c.count):
            self.link.mav.mission_request_int_send(*self.target, seq)
            m = self.wait(("MISSION_ITEM_INT",), timeout_s, lambda m, s=seq: m.seq == s)
            if m is None:
                return None
            out.append(m)
        self.link.mav.mission_ack_send(*self.target, 0)
        return out

    def clear(self, timeout_s: float = 3.0):
        self.link.mav.mission_clear_all_send(*self.target)
        m = self.wait(("MISSION_ACK",), timeout_s)
        return None if m is None else m.type

    def start(self, flavor: str, timeout_s: float = 5.0, arm_retries: int = 0) -> list:
        """Arm and start the mission as ``flavor`` needs; the COMMAND_ACKs (None: one did not come).
        ``arm_retries``: a refused arm is asked again a second later, as often (pre-arm checks pending)."""
        if flavor == "ardupilot":
            steps = [
                (CMD_SET_MODE, 1, ARDUPILOT_GUIDED),
                (CMD_ARM, 1),
                (CMD_SET_MODE, 1, ARDUPILOT_AUTO),
                (CMD_MISSION_START, 0, 0),
            ]
        else:
            steps = [(CMD_SET_MODE, 1, PX4_AUTO, PX4_MISSION), (CMD_ARM, 1)]
        acks = []
        for cmd, *p in steps:
            ack = self.command(cmd, *p, timeout_s=timeout_s)
            for _ in range(arm_retries if cmd == CMD_ARM else 0):
                if ack is None or ack.result == 0:
                    break
                self.wait(("NONE",), 1.0)  # not ready yet (pre-arm checks): again in a second
                ack = self.command(cmd, *p, timeout_s=timeout_s)
            # PX4 answers a mode change twice (ACCEPTED, then the verdict): wait for the verdict
            if flavor == "px4" and cmd == CMD_SET_MODE and ack is not None:
                ack = self.wait(("COMMAND_ACK",), 1.0, lambda m, c=cmd: m.command == c) or ack
            acks.append(ack)
        return acks


# ---------------------------------------------------------------- measuring a flight
def pattern_metrics(samples, pattern: Pattern, reached: list[int], trim_m: float = 10.0) -> dict:
    """``samples``: (x, y, height) with height above home (or above the ground for a terrain pattern).
    Per line, over its part ``trim_m`` or more from both ends and within half a spacing of it: cross-track
    rms / max (m) and height rms against the asked altitude; per corner the cut: the least horizontal
    distance of the track from the turn's waypoint (m)."""
    band = 0.5 * pattern.spacing_m
    out_lines = []
    for a, b in pattern.lines:
        ux, uy = b[0] - a[0], b[1] - a[1]
        length = math.hypot(ux, uy)
        ux, uy = ux / length, uy / length
        e2, h2, emax, n = 0.0, 0.0, 0.0, 0
        for x, y, h in samples:
            s = (x - a[0]) * ux + (y - a[1]) * uy
            e = -(x - a[0]) * uy + (y - a[1]) * ux
            if trim_m <= s <= length - trim_m and abs(e) < band:
                e2 += e * e
                h2 += (h - pattern.alt_m) ** 2
                emax = max(emax, abs(e))
                n += 1
        out_lines.append(
            {
                "samples": n,
                "cross_track_rms_m": math.sqrt(e2 / n) if n else math.nan,
                "cross_track_max_m": emax,
                "height_rms_m": math.sqrt(h2 / n) if n else math.nan,
            }
        )
    cuts = [min(math.hypot(x - c[0], y - c[1]) for x, y, _ in samples) for c in pattern.corners]
    return {"lines": out_lines, "corner_cuts_m": cuts, "reached": list(reached)}


# ---------------------------------------------------------------- the command line
def _fly(args) -> dict:
    from pymavlink import mavutil

    # bad input first, before any connection
    pattern = lawnmower_pattern(
        args.lines, args.heading, args.spacing, args.length, args.alt, args.speed, args.terrain
    )
    from_file = read_mission_file(args.file).items if args.file else None
    link = mavutil.mavlink_connection(args.connect, source_system=255, source_component=190)
    gcs = Gcs(link)
    hb = None
    for _ in range(30):  # a GCS heartbeat each second: PX4 talks only to a partner it has heard
        link.mav.heartbeat_send(6, 8, 0, 0, 0)  # MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID
        hb = gcs.wait(("HEARTBEAT",), 1.0, lambda m: m.get_srcComponent() == 1)
        if hb is not None:
            break
    if hb is None:
        raise SystemExit(f"mission: no HEARTBEAT from {args.connect} in 30 s")
    gcs.target = (hb.get_srcSystem(), 1)
    for mid in (32, 33, 42, 46):  # LOCAL_POSITION_NED, GLOBAL_POSITION_INT, MISSION_CURRENT, ITEM_REACHED
        gcs.command(511, mid, 100_000, timeout_s=1.0)
    pos = gcs.wait(("GLOBAL_POSITION_INT",), 30.0)
    if pos is None:
        raise SystemExit("mission: no GLOBAL_POSITION_INT (no position estimate yet?)")
    home = (pos.lat * 1e-7, pos.lon * 1e-7)
    items = list(from_file) if from_file is not None else lawnmower(*home, pattern)
    res = gcs.upload(items, home_item=args.flavor == "ardupilot", use_float=args.float)
    if res.ack != 0:
        raise SystemExit(f"mission: upload refused (MISSION_ACK {res.ack}) after {len(res.seqs)} requests")
    acks = gcs.start(args.flavor, arm_retries=30)
    if any(a is None or a.result != 0 for a in acks):
        raise SystemExit(f"mission: start refused: {[None if a is None else a.result for a in acks]}")
    samples, end = [], time.monotonic() + args.max_wall
    home_alt = None
    while time.monotonic() < end:
        m = gcs.wait(("GLOBAL_POSITION_INT",), 1.0)
        if m is None:
            continue
        n, e = latlon_offset(*home, m.lat * 1e-7, m.lon * 1e-7)
        home_alt = m.relative_alt * 1e-3
        samples.append((n, e, home_alt))
        hbs = gcs.messages("HEARTBEAT", seen_only=True)  # the state at this sample, not the newest drained
        if hbs and not hbs[-1].base_mode & 128 and len(samples) > 50:
            break  # disarmed: landed after the RTL
    reached = [m.seq for m in gcs.messages("MISSION_ITEM_REACHED")]
    return {"upload": res.requests[:3], "metrics": pattern_metrics(samples, pattern, sorted(set(reached)))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.mission", description=__doc__.split("\n\n")[0])
    ap.add_argument("--connect", required=True, help="pymavlink connection string, e.g. tcp:127.0.0.1:5760")
    ap.add_argument("--flavor", choices=("ardupilot", "px4"), default="ardupilot")
    ap.add_argument("--lines", type=int, default=6)
    ap.add_argument("--heading", type=float, default=0.0, help="deg from north toward east")
    ap.add_argument("--spacing", type=float, default=10.0, help="m between lines")
    ap.add_argument("--length", type=float, default=100.0, help="m, each line")
    ap.add_argument("--alt", type=float, default=10.0, help="m above home (above the ground with --terrain)")
    ap.add_argument("--speed", type=float, default=7.0, help="m/s")
    ap.add_argument("--terrain", action="store_true", help="MAV_FRAME_GLOBAL_TERRAIN_ALT_INT waypoints")
    ap.add_argument("--file", help="a .plan or .waypoints file to upload instead of the lawnmower")
    ap.add_argument("--float", action="store_true", help="upload float MISSION_ITEMs")
    ap.add_argument("--max-wall", type=float, default=600.0, help="s of wall time to record at most")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    try:
        out = _fly(args)
    except (ValueError, MissionFileError) as e:
        print(f"mission: {e}", file=sys.stderr)
        return 2
    print(json.dumps(out, indent=2) if args.json else out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
