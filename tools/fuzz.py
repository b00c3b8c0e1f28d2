"""Fuzz both programs' MAVLink input with random and mutated frames.

``python -m tools.fuzz --frames 1000000 --seed 0`` sends the frames, as datagrams of 1-3 frames, into

* the companion (``companion.app.Companion``, logging every message), engaged over a scripted
  autopilot that keeps flying it (``tests.companion.scripted.ScriptedAutopilot``): the fuzz frames are
  interleaved with the real telemetry, most of them posing as the autopilot (system 1, component 1);
  ``companion_engaged``: the same without well-formed vehicle-state frames, so it stays engaged;
* the SITL (``sitl.sim.Simulator``), flying: the frames pose as the companion (1:191).

Frame kinds (``KINDS``), drawn evenly:

* ``random`` -- random bytes, 1-300 long, a third of them starting with a MAVLink 2 or 1 start byte;
* ``valid`` -- a well-formed MAVLink 2 frame (right length and CRC) of a random message id of the
  dialect with a random payload: every field's extreme, NaN and inf floats included;
* ``unknown`` -- a well-formed frame of an id outside the dialect (pymavlink's ``MAVLink_unknown``);
* ``mutated`` -- a valid frame with 1-4 bytes changed, truncated, extended or its length byte rewritten;
* ``signed`` -- a valid frame with the signed flag and a random signature block.

Result: frames and bytes sent, exceptions that escaped the programs' loops (must be 0), errors the
companion's own per-message guard caught (``companion.errors``), what each program counted as bad
input, and the resident memory at the start and end (bounded: the input leaves nothing behind).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import os
import resource
import sys
import time
import traceback
import tracemalloc
from collections import Counter
from dataclasses import asdict, dataclass, field

import numpy as np

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from sitl.autopilot.codec import _mcrf4xx  # noqa: E402

KINDS = ("random", "valid", "unknown", "mutated", "signed")
_IDS = sorted(mavlink.mavlink_map)
_UNKNOWN_IDS = [i for i in (8, 380, 410, 411, 12900, 16777215) if i not in mavlink.mavlink_map]


# what the vehicle's own state arrives in: posing as the autopilot with these, the frames are the flight
# data (a forged reboot, mode or position is what signing is for); without them the engaged pipeline runs
STATE_IDS = frozenset(
    getattr(mavlink, f"MAVLINK_MSG_ID_{n}")
    for n in ("HEARTBEAT", "ATTITUDE", "LOCAL_POSITION_NED", "DISTANCE_SENSOR", "SYSTEM_TIME",
              "GLOBAL_POSITION_INT", "EXTENDED_SYS_STATE", "TIMESYNC")
)  # fmt: skip


class FrameMaker:
    """Seeded generator of hostile frames (``next()`` -> (kind, bytes)); ``exclude``: message ids never
    made as well-formed frames."""

    def __init__(self, seed: int, sysid: int = 1, compid: int = 1, exclude=frozenset()):
        self.rng = np.random.default_rng(seed)
        self.sysid, self.compid = sysid, compid
        self.seq = 0
        self._ids = [i for i in _IDS if i not in exclude]

    def _frame(self, mid: int, payload: bytes, crc_extra: int, flags: int = 0, src=None) -> bytes:
        sysid, compid = src or (self.sysid, self.compid)
        self.seq = (self.seq + 1) & 0xFF
        hdr = bytes((0xFD, len(payload), flags, 0, self.seq, sysid, compid, mid & 0xFF, (mid >> 8) & 0xFF,
                     mid >> 16))  # fmt: skip
        body = hdr + payload
        return body + _mcrf4xx(body[1:] + bytes((crc_extra,)), 0xFFFF).to_bytes(2, "little")

    def _payload(self, cls) -> bytes:
        rng = self.rng
        size = cls.unpacker.size
        raw = bytearray(rng.integers(0, 256, size, dtype=np.uint8).tobytes())
        if rng.random() < 0.5:  # plant NaN, inf, 0 and the integer extremes in the float/int fields
            specials = (b"\x00\x00\xc0\x7f", b"\x00\x00\x80\x7f", b"\x00\x00\x80\xff", b"\xff\xff\xff\x7f",
                        b"\x00\x00\x00\x00", b"\xff\xff\xff\xff")  # fmt: skip
            for _ in range(int(rng.integers(1, 4))):
                if size >= 4:
                    at = int(rng.integers(0, size - 3))
                    raw[at : at + 4] = specials[int(rng.integers(0, len(specials)))]
        cut = int(rng.integers(1, size + 1)) if rng.random() < 0.3 else size  # MAVLink 2 truncation
        return bytes(raw[:cut])

    def valid(self) -> bytes:
        cls = mavlink.mavlink_map[self._ids[int(self.rng.integers(0, len(self._ids)))]]
        return self._frame(cls.id, self._payload(cls), cls.crc_extra)

    def next(self) -> tuple[str, bytes]:
        rng = self.rng
        kind = KINDS[int(rng.integers(0, len(KINDS)))]
        if kind == "random":
            n = int(rng.integers(1, 301))
            data = bytearray(rng.integers(0, 256, n, dtype=np.uint8).tobytes())
            if rng.random() < 1 / 3:
                data[0] = 0xFD if rng.random() < 0.7 else 0xFE
            return kind, bytes(data)
        if kind == "unknown":
            mid = _UNKNOWN_IDS[int(rng.integers(0, len(_UNKNOWN_IDS)))]
            payload = rng.integers(0, 256, int(rng.integers(1, 256)), dtype=np.uint8).tobytes()
            return kind, self._frame(mid, payload, int(rng.integers(0, 256)))
        frame = bytearray(self.valid())
        if kind == "signed":
            frame[2] |= 0x01
            return kind, bytes(frame) + rng.integers(0, 256, 13, dtype=np.uint8).tobytes()
        if kind == "mutated":
            how = int(rng.integers(0, 4))
            if how == 0:
                for _ in range(int(rng.integers(1, 5))):
                    frame[int(rng.integers(0, len(frame)))] = int(rng.integers(0, 256))
            elif how == 1:
                frame = frame[: int(rng.integers(1, len(frame)))]
            elif how == 2:
                frame += rng.integers(0, 256, int(rng.integers(1, 64)), dtype=np.uint8).tobytes()
            else:
                frame[1] = int(rng.integers(0, 256))
        return kind, bytes(frame)

    def datagram(self, kinds: Counter) -> tuple[int, bytes]:
        """1-3 frames joined (parsers see frames split and glued across reads too)."""
        n = int(self.rng.integers(1, 4))
        parts = []
        for _ in range(n):
            kind, data = self.next()
            kinds[kind] += 1
            parts.append(data)
        return n, b"".join(parts)


def _rss_mb() -> float:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6


@dataclass
class FuzzResult:
    target: str
    frames: int = 0
    bytes: int = 0
    kinds: dict = field(default_factory=dict)
    escaped: int = 0  # exceptions out of the program's loop: must be 0
    escaped_first: str | None = None
    counted: dict = field(default_factory=dict)  # what the program counted as bad input
    rss_mb_start: float = 0.0  # after warm-up (the first tenth of the frames)
    rss_mb_end: float = 0.0
    traced_kb: float | None = None  # with ``trace``: Python memory allocated after warm-up and still held
    wall_s: float = 0.0
    state: str = ""  # the program's state at the end


def _warmed(res: FuzzResult, trace: bool) -> None:
    res.rss_mb_start = _rss_mb()
    if trace:
        tracemalloc.start()


def _finish(res: FuzzResult, trace: bool) -> None:
    res.rss_mb_end = _rss_mb()
    if trace and tracemalloc.is_tracing():
        res.traced_kb = tracemalloc.get_traced_memory()[0] / 1e3
        tracemalloc.stop()


def fuzz_companion(
    frames: int, seed: int = 0, trace: bool = False, per_step: int | None = None, engaged: bool = False
) -> FuzzResult:
    """The companion, engaged in position mode over a scripted ArduPilot, with fuzz frames in its input.
    ``engaged``: no well-formed frames of the vehicle-state messages (``STATE_IDS``), so it stays engaged
    and every control cycle runs under the fire (otherwise forged heartbeats and reboots keep handing
    the vehicle back, which is right, and little of the flight runs). ``per_step``: fuzz datagrams per
    10 ms period (default 20; each datagram is parsed on its own, so none swallows the real telemetry)."""
    per_step = per_step if per_step is not None else 20
    import tempfile

    from companion.app import Companion
    from companion.config import load_config
    from companion.link.memory import pipe_pair
    from tests.companion.scripted import ScriptedAutopilot

    res = FuzzResult("companion_engaged" if engaged else "companion")
    kinds: Counter = Counter()
    maker = FrameMaker(seed, sysid=1, compid=1, exclude=STATE_IDS if engaged else frozenset())
    with tempfile.TemporaryDirectory() as tmp:
        a, b = pipe_pair()
        ap = ScriptedAutopilot(a, alt=40.0, mode="GUIDED", armed=True)
        cfg = load_config(
            None, {"link": {"sysid": 1}, "planner": {"name": "qp"}, "mission": {"distance_m": None}}
        )
        # link loss on the simulated clock: a loaded machine must not make the run depend on its speed
        comp = Companion(cfg, b, log_path=os.path.join(tmp, "fuzz.mcap"), clock=lambda: ap.t)
        warm = max(frames // 10, 1)
        t0 = time.perf_counter()
        steps = 0
        try:
            while res.frames < frames:
                steps += 1
                with contextlib.suppress(Exception):  # the scripted autopilot is not under test
                    ap.step(0.01)
                ap.setpoints.clear()  # it keeps every message it got: not the companion's memory
                ap.received.clear()
                for _ in range(per_step):
                    n, data = maker.datagram(kinds)
                    a.write(data)
                    res.frames += n
                    res.bytes += len(data)
                try:
                    comp.spin_once(max_messages=10_000)
                except Exception as e:  # an escape: the bug this job looks for
                    res.escaped += 1
                    res.escaped_first = res.escaped_first or "".join(traceback.format_exception_only(e))
                if res.frames >= warm and not res.rss_mb_start:
                    _warmed(res, trace)
            comp.log.sync()  # what the log writer still holds is part of the input's footprint
            res.wall_s = time.perf_counter() - t0
            _finish(res, trace)
            res.state = comp.state
            res.counted = {
                "bad_data": comp.link.counters["bad_data"],
                "caught_errors": comp.counters["errors"],
                "control_cycles": comp.counters["cycles"],  # the control path ran under fire too
                "autopilot_periods": steps,  # each sent ATTITUDE + LOCAL_POSITION_NED + DISTANCE_SENSOR
                "telemetry_accepted": sum(comp.pipeline.ingest.accepted.values()),
                "reboots_seen": comp.link.reboots,
                "read_errors": comp.counters["read_errors"],
                "ingest_rejected": sum(comp.pipeline.ingest.rejected.values()),
                "log_dropped": comp.log.stats["dropped"],
                "log_errors": comp.log.stats["errors"],
            }
        finally:
            comp.close()
    res.kinds = dict(kinds)
    return res


def fuzz_sitl(frames: int, seed: int = 0, trace: bool = False, per_step: int = 20) -> FuzzResult:
    """The SITL, flying (airborne start, GUIDED), with fuzz frames posing as the companion."""
    from companion.link.memory import pipe_pair
    from sitl.sim import SimConfig, Simulator

    res = FuzzResult("sitl")
    kinds: Counter = Counter()
    maker = FrameMaker(seed + 1, sysid=1, compid=191)
    a, b = pipe_pair()
    sim = Simulator(SimConfig(start_airborne=True, start_alt_m=40.0, terrain="flat"), [a])
    warm = max(frames // 10, 1)
    t0 = time.perf_counter()
    try:
        while res.frames < frames:
            for _ in range(per_step):
                n, data = maker.datagram(kinds)
                b.write(data)
                res.frames += n
                res.bytes += len(data)
            try:
                sim.step_period()
            except Exception as e:
                res.escaped += 1
                res.escaped_first = res.escaped_first or "".join(traceback.format_exception_only(e))
            while b.recv():  # nobody reads the telemetry: keep the pipe from growing
                pass
            if res.frames >= warm and not res.rss_mb_start:
                _warmed(res, trace)
        res.wall_s = time.perf_counter() - t0
        _finish(res, trace)
        res.state = f"{sim.mode_name}, armed={sim.armed}, crashed={sim.crashed}"
        st = sim.stats
        res.counted = {
            k: st[k] for k in ("malformed_messages", "unknown_messages", "wrong_target") if k in st
        }
    finally:
        sim.close()
    res.kinds = dict(kinds)
    return res


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tools.fuzz", description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=1_000_000, help="frames per program (default 10^6)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--target", choices=["all", "companion", "companion_engaged", "sitl"], default="all")
    p.add_argument("--out", help="write the result as JSON here too")
    a = p.parse_args(argv)
    logging.basicConfig(level=logging.ERROR)  # the programs log every odd message they ignore
    if a.frames < 1:
        p.error("--frames must be >= 1")
    results = []
    t0 = time.perf_counter()
    if a.target in ("all", "companion"):
        results.append(fuzz_companion(a.frames, a.seed))
    if a.target in ("all", "companion_engaged"):
        results.append(fuzz_companion(a.frames, a.seed, engaged=True))
    if a.target in ("all", "sitl"):
        results.append(fuzz_sitl(a.frames, a.seed))
    out = {
        "command": "python -m tools.fuzz " + " ".join(argv if argv is not None else sys.argv[1:]),
        "seed": a.seed,
        "wall_s": time.perf_counter() - t0,
        "max_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3,
        "results": [asdict(r) for r in results],
    }
    text = json.dumps(out, indent=2)
    if a.out:
        os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
        with open(a.out, "w") as fh:
            fh.write(text + "\n")
    print(text)
    return 1 if any(r.escaped for r in results) else 0


if __name__ == "__main__":
    sys.exit(main())
