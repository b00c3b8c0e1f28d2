"""The attitude follow check flown: ``python -m tools.follow`` prints the numbers of docs/attitude-follow.md.

Two parts, in-process and in lockstep (``tools.fly``'s scenarios):

* ``faults``: a frozen attitude (``sitl --attitude-fault frozen@4``) on the thesis airframe (ArduPilot and
  PX4 flavors) and the realistic one (6-DOF): when the companion asked for the hold, what the event line
  said, when the vehicle had stopped, the lowest clearance.
* ``families``: attitude-mode flights over the seeded terrain families (``sitl.terrain.families``), each
  preset (``--presets``, ``PRESET:PHYSICS``) from an airborne and a ground start, ``--seeds`` seeds: the
  longest not-followed run, the largest error of any cycle, and whether a verdict came (it must not).
* ``digest``: default attitude-mode flights (thesis airborne, realistic 6-DOF from the ground) hashed --
  the truth trajectory and every setpoint's bytes -- so that a checkout without the check can be compared
  (it uses nothing the check added: ``PYTHONPATH=OTHER_CHECKOUT python path/to/tools/follow.py digest``).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import tempfile
import time
from pathlib import Path

from tools.fly import Scenario, companion_config, sim_config, sim_timeout_s

FAULT_AT = 4.0  # s
FAULT_CASES = (
    ("ardupilot", "thesis", "planar"),
    ("px4", "thesis", "planar"),
    ("ardupilot", "realistic", "full"),
)
DEFAULT_PRESETS = "thesis:planar,realistic:full,quad_fast:full,hexa_spray:full"


def flight(out_dir: Path, scn: Scenario, fault: str = "", after_hold_s: float = 10.0) -> dict:
    """One flight (``fault``: ``sitl --attitude-fault``); ends ``after_hold_s`` after the follow check's hold
    was asked for, or when the companion is done. The truth and companion logs only with a fault."""
    from companion.app import Companion
    from companion.link.memory import pipe_pair
    from companion.log.reader import read_json_topic
    from sitl.sim import Simulator

    truth, clog = out_dir / "truth.mcap", out_dir / "c.mcap"
    a, b = pipe_pair()
    conf = dataclasses.replace(sim_config(scn, "pipe", truth), attitude_fault=fault)
    sim = Simulator(conf, [a], truth_log_path=str(truth) if fault else "")
    cfg = companion_config(scn, clog)
    comp = Companion(cfg, b, log_path=clog if fault else "", clock=lambda: sim.t)
    out = {"min_clear": math.inf, "failsafe_t": None, "vx_after": [], "crashed": False}
    try:
        while sim.t < sim_timeout_s(scn) and not sim.crashed:
            sim.step_period()
            comp.spin_once()
            out["min_clear"] = min(out["min_clear"], sim.truth.alt - sim.terrain_h)
            if out["failsafe_t"] is None and comp.state == "failsafe":
                out["failsafe_t"] = sim.t
            if out["failsafe_t"] is not None:
                out["vx_after"].append((sim.t, sim.truth.vx))
                if sim.t > out["failsafe_t"] + after_hold_s:
                    break
            elif comp.done:
                break
        out.update(status=comp.status, crashed=sim.crashed, mode=sim.mode_name, worst=comp.follow_worst)
        out.update(x=sim.truth.x, vz=sim.truth.vz_up)
    finally:
        comp.close()
        sim.close()
    if fault:
        out["faults"] = read_json_topic(truth, "/faults")
        out["events"] = [str(e.get("text")) for e in read_json_topic(clog, "/events")]
    return out


def faults(out_dir: Path) -> list[str]:
    lines = [
        "| flavor | airframe | hold asked after the fault (s) | the event line | stopped after (s) | "
        "lowest clearance (m) | mode |",
        "|---|---|---|---|---|---|---|",
    ]
    for flavor, preset, physics in FAULT_CASES:
        scn = Scenario(flavor=flavor, preset=preset, physics=physics, mode="attitude", start="airborne",
                       log_messages=False, distance_m=110.0)  # fmt: skip
        r = flight(out_dir, scn, f"frozen@{FAULT_AT:g}")
        said = next((e for e in r["events"] if "attitude not followed" in e), "-")
        if r["failsafe_t"] is None:
            lines.append(f"| {flavor} | {preset} | never | - | - | {r['min_clear']:.1f} | {r['mode']} |")
            continue
        stop = next((t for t, v in r["vx_after"] if abs(v) < 0.5), math.nan) - r["failsafe_t"]
        lines.append(
            f"| {flavor} | {preset} | {r['failsafe_t'] - FAULT_AT:.2f} | {said} | {stop:.2f} | "
            f"{r['min_clear']:.1f} | {r['mode']} |"
        )
    return lines


def families(out_dir: Path, presets: str, seeds: int) -> list[str]:
    from sitl.terrain.families import FAMILIES

    d = math.degrees
    rows: dict[tuple[str, str], list] = {}
    for fam in FAMILIES:
        for pp in presets.split(","):
            preset, physics = pp.split(":")
            for start in ("airborne", "ground"):
                for seed in range(seeds):
                    scn = Scenario(terrain=fam, seed=seed, preset=preset, physics=physics, start=start,
                                   mode="attitude", log_messages=False, distance_m=70.0,
                                   write_companion_log=False, truth_rate_hz=10.0)  # fmt: skip
                    r = flight(out_dir, scn)
                    verdict = r["failsafe_t"] is not None and "not followed" in r["status"]
                    rows.setdefault((preset, start), []).append((r["worst"], verdict, r["status"]))
    lines = [
        "| airframe | start | flights | verdicts | completed | longest not-followed run (s) | "
        "largest error of any cycle (deg) |",
        "|---|---|---|---|---|---|---|",
    ]
    for (preset, start), rs in rows.items():
        done = sum(1 for _w, _v, st in rs if st.startswith("done: holding"))
        lines.append(
            f"| {preset} | {start} | {len(rs)} | {sum(v for _w, v, _s in rs)} | {done} | "
            f"{max(w[0] for w, _v, _s in rs):.2f} | {d(max(w[2] for w, _v, _s in rs)):.1f} |"
        )
    return lines


def digest() -> list[str]:
    import hashlib

    from companion.app import Companion
    from companion.link.memory import pipe_pair
    from sitl.sim import Simulator

    lines = []
    for preset, physics, start in (("thesis", "planar", "airborne"), ("realistic", "full", "ground")):
        scn = Scenario(mode="attitude", preset=preset, physics=physics, start=start, log_messages=False,
                       write_companion_log=False, distance_m=70.0)  # fmt: skip
        a, b = pipe_pair()
        sim = Simulator(sim_config(scn, "pipe", Path("unused.mcap")), [a], truth_log_path="")
        cfg = companion_config(scn, Path("unused.mcap"))
        comp = Companion(cfg, b, log_path="", clock=lambda: sim.t, record_setpoints=True)  # noqa: B023
        h = hashlib.sha256()
        try:
            while not comp.done and sim.t < sim_timeout_s(scn) and not sim.crashed:
                sim.step_period()
                comp.spin_once()
                tr = sim.truth
                h.update(repr((tr.x, tr.alt, tr.vx, tr.pitch)).encode())
            for m in comp.setpoints:
                h.update(m.get_msgbuf())
            lines.append(
                f"{preset} {start}: {len(comp.setpoints)} setpoints, {comp.status[:40]}; {h.hexdigest()[:16]}"
            )
        finally:
            comp.close()
            sim.close()
    return lines


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tools.follow", description=__doc__.splitlines()[0])
    p.add_argument("part", nargs="?", choices=("all", "faults", "families", "digest"), default="all")
    p.add_argument("--presets", default=DEFAULT_PRESETS, help="PRESET:PHYSICS,... for the families")
    p.add_argument("--seeds", type=int, default=2, help="seeds per family, preset and start")
    args = p.parse_args(argv)
    if args.seeds < 1:
        p.error("--seeds must be >= 1")
    for pp in args.presets.split(","):
        if pp.count(":") != 1 or pp.split(":")[1] not in ("planar", "full"):
            p.error(f"--presets: {pp!r} is not PRESET:PHYSICS with PHYSICS planar or full")
    t0 = time.monotonic()
    if args.part == "digest":
        print("\n".join(digest()))
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        if args.part in ("all", "faults"):
            print("\n".join(faults(out)) + "\n")
        if args.part in ("all", "families"):
            print("\n".join(families(out, args.presets, args.seeds)) + "\n")
    print(f"{time.monotonic() - t0:.0f} s wall")
    return 0


if __name__ == "__main__":
    sys.exit(main())
