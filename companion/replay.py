"""Replay a recorded sensor stream through the same pipeline, as fast as the CPU allows.

Input: our MCAP logs (``/mavlink/in`` raw bytes, ``/config``, ``/state``) or pymavlink ``.tlog``
files. Every recorded inbound message is fed, in order, to a :class:`~companion.app.Companion`
whose link is a sink (nothing is sent anywhere): the same ``feed`` code path as a live flight. A live
companion answers the newest position report once per wake (after draining what had arrived), so the
replay answers where the recording did: after the inbound message each recorded answer (setpoint or
lockstep tick) followed; a log without them is answered after every position report.
The companion engages where the log did (``/state`` "engaged" transitions, by inbound message
index); a .tlog has no such record, so there it engages when the recorded vehicle is in
GUIDED/OFFBOARD, armed and in the air.

With the log's own config, every SET_* message sent while engaged is reproduced exactly
(``ReplayResult.mismatches == 0``). A truncated or corrupt log is replayed up to what is
readable; ``ReplayResult.error`` says where it stopped.
"""

from __future__ import annotations

import base64
import json
import logging
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from companion.config import CompanionConfig, config_data, load_config  # noqa: E402
from companion.link.connection import COMPANION_COMPONENT  # noqa: E402
from companion.link.memory import PipeEnd  # noqa: E402

log = logging.getLogger(__name__)
mavlink = mavutil.mavlink
SETPOINT_TYPES = ("SET_POSITION_TARGET_LOCAL_NED", "SET_ATTITUDE_TARGET")
_FLYING = ("engaged", "stale", "holding", "failsafe")


class ReplayError(ValueError):
    """The log cannot be replayed at all (not a log, nothing readable)."""


@dataclass
class Recording:
    """What a log holds for replay."""

    inbound: list = field(default_factory=list)  # (t s, pymavlink message), in order
    recorded_setpoints: list = field(default_factory=list)  # decoded SET_* messages the companion sent
    config: dict | None = None  # the recorded CompanionConfig.to_dict()
    engage_at: list[int] | None = None  # inbound message indices (1-based) where the companion engaged
    answers_at: set[int] | None = None  # inbound message counts after which the companion answered
    calibrations: list[dict] = field(default_factory=list)  # the recorded /calibration rows
    lockstep: bool = False  # the companion sent lockstep ticks (a .tlog has no config that says so)
    error: str | None = None  # where reading stopped, if the log is damaged
    bad: int = 0  # unparseable records skipped


@dataclass
class ReplayResult:
    metrics: dict
    setpoints: list  # SET_* messages the replay produced (decoded from their bytes)
    recorded_setpoints: list
    mismatches: int  # setpoints differing from the recording (same config: 0)
    compared: int
    error: str | None = None


def _parser():
    p = mavlink.MAVLink(None)
    p.robust_parsing = True
    return p


def is_lockstep_tick(msg) -> bool:
    """The companion's lockstep answer when no setpoint is due: TIMESYNC tc1 = 0, whole milliseconds."""
    return msg.get_type() == "TIMESYNC" and msg.tc1 == 0 and msg.ts1 % 1_000_000 == 0


def decode_packet(raw: bytes, parser=None):
    """One MAVLink packet -> pymavlink message (None if it does not parse)."""
    parser = parser or _parser()
    try:
        msgs = parser.parse_buffer(raw) or []
    except Exception:  # the parser raises on some corrupt packets even in robust mode
        return None
    good = [m for m in msgs if m.get_type() != "BAD_DATA"]
    return good[0] if good else None


def read_mcap(path: str | Path) -> Recording:
    from companion.log.reader import LogFormatError, read_log

    try:
        res = read_log(path, ["/mavlink/in", "/mavlink/out", "/config", "/state", "/calibration"])
    except LogFormatError as e:
        raise ReplayError(str(e)) from e
    rec = Recording(error=res.error)
    parser = _parser()
    engage: list[int] = []
    windows: list[list[float]] = []  # [n_in start, n_in end) while the companion was streaming its plan
    out_sp: list[tuple[int, object]] = []
    answers: set[int] = set()
    for i, (topic, t, payload) in enumerate(res.messages):
        try:
            d = json.loads(payload)
        except ValueError:
            rec.bad += 1
            rec.error = rec.error or f"{path}: record {i} (t={t:.3f} s) on {topic} is not JSON"
            continue
        if topic == "/config":
            rec.config = d.get("config")
        elif topic == "/calibration":
            rec.calibrations.append(d)
        elif topic == "/state":
            n = int(d.get("n_in") or 0)
            if d.get("state") == "engaged":
                engage.append(n)
            open_ = bool(windows) and windows[-1][1] == float("inf")
            if d.get("state") in _FLYING and not open_:
                windows.append([n, float("inf")])
            elif d.get("state") not in _FLYING and open_:
                windows[-1][1] = n
        else:
            msg = decode_packet(base64.b64decode(d.get("raw", "")), parser)
            if msg is None:
                rec.bad += 1
                rec.error = (
                    rec.error or f"{path}: record {i} (t={t:.3f} s) on {topic}: MAVLink packet does not parse"
                )
                continue
            if topic == "/mavlink/in":
                rec.inbound.append((t, msg))
            elif msg.get_type() in SETPOINT_TYPES:
                out_sp.append((int(d.get("n_in") or 0), msg))
                answers.add(int(d.get("n_in") or 0))
            elif is_lockstep_tick(msg):
                answers.add(int(d.get("n_in") or 0))
    rec.engage_at = engage
    rec.answers_at = answers or None
    # Only what the companion sent while flying its plan (PX4's pre-OFFBOARD stream is not replayed);
    # an answer follows the messages it drained, so the one after the last message of a window is in it.
    rec.recorded_setpoints = [m for n, m in out_sp if any(a <= n <= b for a, b in windows)]
    if rec.bad:
        log.warning("%s: %d unreadable records skipped", path, rec.bad)
    return rec


def read_tlog(path: str | Path) -> Recording:
    """A pymavlink .tlog: autopilot messages in; the companion's own (component 191) SET_* recorded."""
    try:
        mlog = mavutil.mavlink_connection(str(path), robust_parsing=True)
    except Exception as e:
        raise ReplayError(f"{path}: cannot open tlog: {e}") from e
    rec = Recording()
    answers: set[int] = set()
    n = 0
    engage: list[int] = []
    pending = False
    flying: bool | None = None  # None: the tlog has no state STATUSTEXT of the companion's
    try:
        while True:
            try:
                msg = mlog.recv_msg()
            except Exception as e:
                rec.error = f"{path}: unreadable after {n} messages: {e}"
                break
            if msg is None:
                break
            n += 1
            if msg.get_type() == "BAD_DATA":
                rec.bad += 1
                if rec.error is None:
                    rec.error = (
                        f"{path}: corrupt data after message {n} (t={getattr(msg, '_timestamp', 0):.3f})"
                    )
                continue
            if msg.get_srcComponent() == COMPANION_COMPONENT:
                state = _state_of_statustext(msg)
                if state is not None:  # `companion run --tlog`: its state changes, as MCAP's /state
                    if state == "engaged":
                        engage.append(len(rec.inbound))
                        pending = True
                    flying = state in _FLYING
                if msg.get_type() in SETPOINT_TYPES and flying is not False:
                    rec.recorded_setpoints.append(msg)
                    if pending:  # a recorder may log the state text after later inbound messages
                        pending = False  # (MAVProxy): never later than the report the setpoint answered
                        engage[-1] = min(engage[-1], _answered(rec.inbound, msg.time_boot_ms, engage[-1]))
                if msg.get_type() in SETPOINT_TYPES or is_lockstep_tick(msg):
                    answers.add(len(rec.inbound))
                rec.lockstep = rec.lockstep or is_lockstep_tick(msg)
                continue
            rec.inbound.append((getattr(msg, "_timestamp", 0.0), msg))
    finally:
        mlog.close()
    if flying is not None:
        rec.engage_at = engage
    rec.answers_at = answers or None
    return rec


_STATES = ("waiting_autopilot", "takeoff", "waiting_for_pilot", "engaged", "holding", "failsafe", "done",
           "error", "link_lost")  # fmt: skip


def _answered(inbound: list, time_boot_ms: int, default: int, back: int = 1000) -> int:
    """The 1-based index of the LOCAL_POSITION_NED stamped ``time_boot_ms`` (the report a setpoint
    answered) among the last ``back`` inbound messages; ``default`` if none. A recorder that interleaves
    the two directions in its own order (MAVProxy's tlog) then engages replay where the companion did."""
    for j in range(len(inbound) - 1, max(-1, len(inbound) - 1 - back), -1):
        m = inbound[j][1]
        if m.get_type() == "LOCAL_POSITION_NED" and m.time_boot_ms == time_boot_ms:
            return j + 1
    return default


def _state_of_statustext(msg) -> str | None:
    """The companion's state from the first chunk of its STATUSTEXT ``"state: reason"``, else None."""
    if msg.get_type() != "STATUSTEXT" or getattr(msg, "chunk_seq", 0):
        return None
    text = msg.text if isinstance(msg.text, str) else msg.text.decode("ascii", "replace")
    head = text.split(":", 1)[0].strip()
    return head if head in _STATES and ":" in text else None


def read_recording(path: str | Path) -> Recording:
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"{path}: no such log")
    with open(p, "rb") as fh:
        magic = fh.read(8)
    if magic.startswith(b"\x89MCAP"):
        return read_mcap(p)
    if p.suffix.lower() == ".mcap":
        raise ReplayError(f"{path}: not an MCAP file (bad magic {magic!r})")
    return read_tlog(p)


def _fields(msg) -> dict:
    d = msg.to_dict()
    d.pop("mavpackettype", None)
    return d


def compare_setpoints(a: list, b: list) -> tuple[int, int]:
    """(mismatches, compared) over the common length; a length difference counts as mismatches."""
    n = min(len(a), len(b))
    bad = sum(
        1
        for x, y in zip(a[:n], b[:n], strict=True)
        if x.get_type() != y.get_type() or _fields(x) != _fields(y)
    )
    return bad + abs(len(a) - len(b)), max(len(a), len(b))


def replay_config(
    rec: Recording, config_path: str | None = None, overrides: dict | None = None
) -> CompanionConfig:
    """The log's config (MCAP) unless ``config_path`` is given; ``overrides`` on top; no log/takeoff."""
    ov = {k: dict(v) for k, v in (overrides or {}).items()}
    ov.setdefault("mission", {})["auto_takeoff"] = None
    if rec.lockstep and ov.setdefault("link", {}).get("lockstep") is None:
        ov["link"]["lockstep"] = True  # flown in lockstep: the ages were not measured, as live
    if config_path is None and rec.config is not None:
        data = config_data(rec.config)
        data.setdefault("log", {}).pop("path", None)
        return load_config(None, ov, data=data)
    recorded = _recorded_autopilot(rec)
    if config_path is None and recorded is not None and ov.setdefault("link", {}).get("sysid") is None:
        # no config (a .tlog): the autopilot recorded, by its id, taken at its first heartbeat as the flight
        # did ("auto" would wait for a second one and answer a second later than the recording)
        ov["link"]["sysid"] = recorded
    return load_config(config_path, ov)


def _recorded_autopilot(rec: Recording) -> int | None:
    """The system id of the first autopilot HEARTBEAT in the recording (not a ground station's)."""
    for _t, msg in rec.inbound:
        if msg.get_type() == "HEARTBEAT" and msg.autopilot != mavutil.mavlink.MAV_AUTOPILOT_INVALID:
            return msg.get_srcSystem()
    return None


def replay(
    rec: Recording,
    cfg: CompanionConfig,
    out_log: str | None = None,
    tick_every: int = 50,
) -> ReplayResult:
    """Feed ``rec`` through a Companion built from ``cfg``; compare its setpoints with the recorded ones."""
    from companion.app import Companion
    from companion.policy import ReplayPolicy

    now = [rec.inbound[0][0] if rec.inbound else 0.0]
    sink = PipeEnd("replay-sink", 1, COMPANION_COMPONENT)  # no peer: every write goes nowhere
    policy = ReplayPolicy(rec.engage_at, rec.calibrations)
    comp = Companion(cfg, sink, log_path=out_log, clock=lambda: now[0], policy=policy)
    wall0 = time.perf_counter()
    try:
        for i, (t, msg) in enumerate(rec.inbound):
            now[0] = t
            comp.feed(msg)
            if rec.answers_at is None or i + 1 in rec.answers_at:
                comp.answer()
            if i % tick_every == 0:
                comp.tick()
        wall = time.perf_counter() - wall0
        produced = [decode_packet(bytes(m.get_msgbuf())) for m in comp.setpoints]
        produced = [m for m in produced if m is not None]
        mism, compared = compare_setpoints(produced, rec.recorded_setpoints)
        metrics = comp.metrics()
    finally:
        comp.close()
    span = (rec.inbound[-1][0] - rec.inbound[0][0]) if len(rec.inbound) > 1 else 0.0
    metrics["replay"] = {
        "messages": len(rec.inbound),
        "log_span_s": span,
        "wall_s": wall,
        "speedup": span / wall if wall > 0 else None,
        "messages_per_s": len(rec.inbound) / wall if wall > 0 else None,
        "setpoints": len(produced),
        "recorded_setpoints": len(rec.recorded_setpoints),
        "mismatches": mism,
        "bad_records": rec.bad,
        "error": rec.error,
    }
    return ReplayResult(metrics, produced, rec.recorded_setpoints, mism, compared, rec.error)


def replay_file(
    path: str | Path,
    config_path: str | None = None,
    overrides: dict | None = None,
    out_log: str | None = None,
) -> ReplayResult:
    """``companion replay``: read, configure, replay. Raises ReplayError when nothing is readable."""
    rec = read_recording(path)
    if not rec.inbound:
        raise ReplayError(
            f"{path}: no inbound MAVLink messages to replay" + (f" ({rec.error})" if rec.error else "")
        )
    cfg = replay_config(rec, config_path, overrides)
    return replay(rec, cfg, out_log=out_log)


__all__ = ["Recording", "ReplayError", "ReplayResult", "compare_setpoints", "read_recording", "replay",
           "replay_config", "replay_file"]  # fmt: skip
