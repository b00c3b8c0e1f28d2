"""The reliability report: ``python -m tools.reliability`` regenerates ``docs/reliability.md``.

* The fault matrix, flown on the sweep runner (``tools.sweep.run_sweep``, in-process flights): every
  fault of ``FAULTS`` x output mode x flavor x terrain x airframe, starting airborne at the planned
  clearance, with the fault ``FAULT_AT_S`` into a ``DISTANCE_M`` cruise. The faults: the rangefinder's
  (``sitl --rf-fault``, deterministic per seed, recorded in the truth log's ``/faults``), the link's
  (``sitl.linkfaults`` on both directions of the in-process link, seeded, recorded in ``/link_faults``)
  and stalls of the companion (it is not run for the stall while the SITL flies on and the reports queue,
  as in ``tests/test_stalls.py``). Per flight: the minimum clearance, the
  largest altitude above the plan (clearance - c*), what the companion did (its safety states from the
  fault's start, and its final state), and how long after the fault's end it was back to ``nominal``.
  A flight fails when it touched the ground or climbed more than ``FLY_AWAY_M`` above the plan.
* The fuzz counts: the recorded 10^6-frame run (``python -m tools.fuzz --out docs/reliability/fuzz.json``).
* The signing test: ``signing_attack`` -- a signed flight while unsigned and wrongly signed setpoints and
  disarms are injected (the same function ``tests/companion/test_signing.py`` asserts on).
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import hashlib
import json
import math
import os
import platform
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from tools.fly import Scenario

FAULT_AT_S = 8.0  # s after the start: the vehicle is in cruise, over the step terrain's first edges
DISTANCE_M = 250.0
FLY_AWAY_M = 30.0  # m above the plan: a fly-away
RECOVER_TOL_M = 3.0  # m: back within this of the planned clearance counts as recovered
FAULTS = (  # (label, spec with {t} for the start)
    ("none", ""),
    ("dropout 0.1 s", "dropout@{t}+0.1"),
    ("dropout 1 s", "dropout@{t}+1"),
    ("dropout 10 s", "dropout@{t}+10"),
    ("no return 5 s", "no_return@{t}+5"),
    ("spikes +-20 m, 3 s", "spike@{t}+3:20"),
    ("stuck 5 s", "stuck@{t}+5"),
    ("NaN/inf/out-of-range fields 3 s", "bad_fields@{t}+3"),
    ("wrong orientation 5 s", "wrong_orientation@{t}+5"),
    ("rate 100 -> 5 Hz, 10 s", "rate@{t}+10:5"),
    # the link (both directions, from the fault's start to the end of the flight, or the outage's window)
    ("link: loss 5 %", "link:loss=0.05,from={t}"),
    ("link: latency 30 ms", "link:latency=0.03,from={t}"),
    ("link: jitter 0-50 ms", "link:jitter=0.05,from={t}"),
    ("link: reorder 5 %", "link:reorder=0.05,from={t}"),
    ("link: duplication 5 %", "link:dup=0.05,from={t}"),
    ("link: garbage bursts 2 %", "link:garbage=0.02,from={t}"),
    ("link: outage 2 s", "link:outage={t}+2"),
    # the autopilot reboots mid-flight (a watchdog reset: silent for the gap, then a new boot)
    ("autopilot reboot 0.3 s", "reboot:{t}+0.3"),  # longer unpowered gaps fall out of the sky whatever
    # the companion process stalls (a GC pause, a blocked write, CPU starvation)
    *((f"companion stall {s:g} s", f"stall:{s:g}") for s in (0.2, 1.0, 5.0)),  # 0.5 and 2 s: tests
)
TOPICS = ("/safety", "/state")
ENDED = (
    "holding",
    "done",
    "failsafe",
    "closed",
)  # the end of the mission (a failsafe is said as "asked ... to hold")


@dataclass(frozen=True)
class StallScenario(Scenario):
    """A flight whose companion is not run for ``stall_s`` from ``FAULT_AT_S`` (the SITL flies on)."""

    stall_s: float = 0.0


def scenarios(presets, terrains, modes, flavors, faults=FAULTS) -> list[tuple[str, Scenario]]:
    out = []
    for label, spec in faults:
        for preset in presets:
            for terrain in terrains:
                for mode in modes:
                    for flavor in flavors:
                        spec_t = spec.format(t=FAULT_AT_S)
                        kw = dict(
                            terrain=terrain, preset=preset, flavor=flavor, mode=mode,
                            controller="mpc" if mode == "attitude" else "position",
                            start="airborne", distance_m=DISTANCE_M, log_messages=False, truth_rate_hz=50.0,
                        )  # fmt: skip
                        if spec_t.startswith("stall:"):
                            scn = StallScenario(**kw, stall_s=float(spec_t[len("stall:") :]))
                        elif spec_t.startswith("reboot:"):
                            scn = Scenario(**kw, reboot=spec_t[len("reboot:") :])
                        elif spec_t.startswith("link:"):
                            scn = Scenario(**kw, link_faults=spec_t[len("link:") :])
                        else:
                            scn = Scenario(**kw, rf_faults=spec_t)
                        out.append((label, scn))
    return out


def _fault_window(scn: Scenario) -> tuple[float, float] | None:
    """(start, end) s of the scenario's fault; end = inf for a link fault that lasts to the flight's end."""
    if isinstance(scn, StallScenario):
        return FAULT_AT_S, FAULT_AT_S + scn.stall_s
    if scn.reboot:
        from sitl.autopilot.reboot import parse_reboot

        rb = parse_reboot(scn.reboot)
        return rb.at_s, rb.at_s + rb.gap_s
    if scn.link_faults:
        from sitl.linkfaults import LinkFaults

        lf = LinkFaults.parse(scn.link_faults)
        if lf.outages:
            return min(a for a, _ in lf.outages), max(a + d for a, d in lf.outages)
        return lf.start_s, math.inf
    if not scn.rf_faults:
        return None
    from sitl.rangefinder.faults import parse_fault

    f = parse_fault(scn.rf_faults)
    return f.start_s, f.end_s


def analyse(scn: Scenario, rows: list[dict], topics: dict, status: str, engage_t) -> dict:
    """The matrix's numbers for one flight (``rows``: /truth; ``topics``: the companion's /safety, /state)."""
    t0 = engage_t or 0.0
    flown = [r for r in rows if r["t"] >= t0]
    c_star = scn.clearance_m
    min_clear = min(r["clearance"] for r in flown)
    above = max(r["clearance"] - c_star for r in flown)
    crashed = any(r.get("crashed") for r in rows) or min_clear <= 0.0
    win = _fault_window(scn)
    safety = topics.get("/safety", [])
    mission = topics.get("/state", [])
    states = [r["state"] for r in mission]
    did, recover = "nominal throughout", "-"
    if win is not None:
        recover = None
        during = [r["state"] for r in safety if r["t"] >= win[0]]
        seen = list(dict.fromkeys(during))  # in order, once each
        did = " -> ".join(seen) if seen and seen != ["nominal"] else "nominal throughout"
        # what the companion as a whole did: stale holds, link loss (not the end of the mission)
        went = [r["state"] for r in mission if r["t"] >= win[0] and r["state"] not in ("engaged", *ENDED)]
        if went:
            went = list(dict.fromkeys(went))
            did = ("" if did == "nominal throughout" else did + "; ") + "companion " + " -> ".join(went)
        if "failsafe" in states:
            did += "; asked the autopilot to hold"
        last_bad = [r["t"] for r in safety if r["t"] >= win[0] and r["state"] != "nominal"]
        last_bad += [r["t"] for r in mission if r["t"] >= win[0] and r["state"] not in ("engaged", *ENDED)]
        ended_ok = not mission or mission[-1]["state"] in ("engaged", *ENDED)
        if win[1] == math.inf:
            recover = "-"  # it lasts to the end of the flight
        elif not last_bad:
            recover = 0.0  # it never left nominal
        elif ended_ok:
            # after the last departure: engaged and nominal again, the clearance within RECOVER_TOL_M
            t_bad = max(win[1], *last_bad)
            engaged = [r["t"] for r in mission if r["t"] >= t_bad and r["state"] == "engaged"]
            t_eng = engaged[0] if engaged else t_bad
            before = [r["state"] for r in safety if r["t"] <= t_eng]
            nominal = [t_eng] if before and before[-1] == "nominal" else []
            nominal += [r["t"] for r in safety if r["t"] >= t_eng and r["state"] == "nominal"]
            if nominal:
                ok = [
                    r["t"]
                    for r in flown
                    if r["t"] >= nominal[0] and abs(r["clearance"] - c_star) <= RECOVER_TOL_M
                ]
                recover = (ok[0] - win[1]) if ok else None
    x0 = flown[0]["x"] if flown else 0.0
    return {
        "min_clear": min_clear,
        "max_above_plan": above,
        "crashed": crashed,
        "fly_away": above > FLY_AWAY_M,
        "flown_m": (flown[-1]["x"] - x0) if flown else 0.0,
        "did": did,
        "recover_s": recover,
        "final": status,
    }


def px4_hold(sim) -> None:
    """PX4 with COM_OBL_RC_ACT = 5: an offboard loss holds (what the companion advises in attitude mode;
    PX4's default returns home, and position mode does not check it)."""
    if sim.autopilot.flavor.name == "px4":
        sim.autopilot.params["COM_OBL_RC_ACT"] = 5


def fly_case(scn: Scenario, out_dir: str = "out/reliability") -> dict:
    """The sweep's flight function: one in-process flight -> ``analyse``'s numbers."""
    from tools.fly import fly

    if isinstance(scn, StallScenario):
        return fly_stall(scn, out_dir)
    res = fly(scn, out_dir=out_dir, transport="pipe", companion_topics=TOPICS, sim_setup=px4_hold)
    return analyse(scn, res.truth_rows, res.extra.get("topics", {}), res.status, res.engage_t)


def fly_stall(scn: StallScenario, out_dir: str = "out/reliability") -> dict:
    """An in-process flight whose companion is not run for ``scn.stall_s`` from ``FAULT_AT_S``: the SITL
    flies the last setpoint on and the reports queue in the link."""
    from companion.app import Companion
    from companion.link.memory import pipe_pair
    from companion.log.reader import read_json_topic
    from sitl.sim import Simulator
    from tools.fly import companion_config, sim_config, sim_timeout_s

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    base = Scenario(**{f.name: getattr(scn, f.name) for f in dataclasses.fields(Scenario)})
    name = f"{base.slug()}-stall{scn.stall_s:g}"
    truth, clog = out / f"{name}-truth.mcap", out / f"{name}-companion.mcap"
    a, b = pipe_pair()
    sim = Simulator(sim_config(scn, "pipe", truth), [a], truth_log_path=str(truth))
    px4_hold(sim)
    comp = Companion(companion_config(scn, clog), b, log_path=clog, clock=lambda: sim.t, keep_topics=TOPICS)
    t0, t1 = FAULT_AT_S, FAULT_AT_S + scn.stall_s
    try:
        while not comp.done and sim.t < sim_timeout_s(scn) + scn.stall_s:
            sim.step_period()
            if not t0 <= sim.t < t1:
                comp.spin_once()
    finally:
        comp.close()
        sim.close()
    topics = {t: comp.log.mcap.kept(t) for t in TOPICS}
    return analyse(scn, read_json_topic(truth, "/truth"), topics, comp.status, comp.engaged_t)


# --- signing ----------------------------------------------------------------------------------------
WRONG_KEY = hashlib.sha256(b"not the key").digest()


def _attack_frames(seq: int) -> list[bytes]:
    """An attacker on the link posing as the companion (1:191): a setpoint 30 m below the origin and a
    forced disarm, each unsigned and signed with the wrong key."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    out = []
    for key in (None, WRONG_KEY):
        mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
        mav.seq = seq & 0xFF
        if key is not None:
            mav.signing.secret_key, mav.signing.sign_outgoing = key, True
            mav.signing.timestamp = 10**12 + seq
        dive = mavlink.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, 1, 0b0000_1111_1111_1000, 0.0, 0.0, 30.0, 0, 0, 0, 0, 0, 0, 0, 0
        )
        disarm = mavlink.MAVLink_command_long_message(1, 1, 400, 0, 0, 21196, 0, 0, 0, 0, 0)
        out += [bytes(dive.pack(mav)), bytes(disarm.pack(mav))]
    return out


def signing_attack(out_dir, key: bytes, every: int = 5, distance_m: float = 60.0) -> dict:
    """Both programs signed (``--require-signing``), flying ``distance_m`` in position mode over flat ground;
    every ``every`` periods 2 unsigned + 2 wrongly signed attack frames go into the SITL and one unsigned
    fake LOCAL_POSITION_NED ("you are at 500 m") into the companion. Returns the counts and the flight."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    from companion.app import Companion
    from companion.cli import config_from_args
    from companion.link import signing
    from companion.link.memory import pipe_pair
    from companion.log.reader import read_json_topic
    from sitl import cli as sitl_cli
    from sitl import signing as sitl_signing
    from sitl.sim import Simulator
    from tools.fly import companion_args, sitl_args

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    scn = Scenario(
        start="airborne", mode="position", controller="position", distance_m=distance_m, terrain="flat"
    )
    truth = out_dir / "signing-truth.mcap"
    a, b = pipe_pair()
    sim_args = sitl_cli.build_parser().parse_args(sitl_args(scn, "pipe", truth, lockstep=False))
    sim = Simulator(sitl_cli.config_from_args(sim_args), [a], truth_log_path=str(truth))
    cfg = signing.SigningConfig(key, require=True, source="reliability")
    sitl_signing.enable(sim, cfg)
    comp_cfg = config_from_args(
        companion_args(scn, "pipe", out_dir / "signing-companion.mcap", lockstep=False)
    )
    comp = Companion(comp_cfg, b, log_path=None, clock=lambda: sim.t)
    unsigned_before = comp.link.counters["out"]  # its first heartbeat and STATUSTEXT, sent before the key
    signing.apply(comp.link.mav, cfg)
    spoof = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    rounds = 0
    try:
        while not comp.done and sim.t < 30.0 and comp.state not in ("holding", "failsafe"):
            sim.step_period()
            if sim.period % every == 0:
                for frame in _attack_frames(sim.period):
                    b.write(frame)  # into the SITL's input, as if the companion had sent it
                lpn = mavlink.MAVLink_local_position_ned_message(int(sim.t * 1000), 0, 0, -500.0, 0, 0, 0)
                a.write(bytes(lpn.pack(spoof)))  # into the companion's input
                rounds += 1
            comp.spin_once()
    finally:
        comp.close()
        sim.close()
    rows = read_json_topic(truth, "/truth")
    flown = [r for r in rows if r["t"] >= (comp.engaged_t or 0.0)]
    return {
        "rounds": rounds,
        "attack_frames_to_sitl": 4 * rounds,
        "fake_positions_to_companion": rounds,
        "unsigned_before_key": unsigned_before,
        "sitl": sitl_signing.counts(sim),
        "companion": signing.counts(comp.link.mav),
        "companion_bad_data": comp.link.counters["bad_data"],
        "state": comp.state,
        "status": comp.status,
        "flown_m": max(r["x"] for r in flown) - flown[0]["x"] if flown else 0.0,
        "min_clear": min(r["clearance"] for r in flown) if flown else None,
        "always_armed": all(r["armed"] for r in flown),
        "crashed": any(r["crashed"] for r in rows),
    }


# --- the report -----------------------------------------------------------------------------------------
def _fmt(v, nd=1) -> str:
    if v is None:
        return "never"
    if v == "-":
        return v
    if isinstance(v, float):
        return f"{v:.{nd}f}"
    return str(v)


def _verdict(r: dict) -> str:
    """ok: flew the whole distance; held: handed the vehicle to the autopilot's hold (a safe outcome of a
    fault); FAIL: touched the ground, flew away, or neither finished nor handed back (short)."""
    if r.get("error"):
        return "ERROR"
    if r["crashed"] or r["fly_away"]:
        return "FAIL"
    if r["final"].startswith("done: safety hold"):
        return "held"
    if r["final"].startswith("done: holding") and r["flown_m"] >= DISTANCE_M - 1.0:
        return "ok"
    return f"FAIL (short: {r['flown_m']:.0f} m)"


def _family(label: str) -> str:
    if label.startswith("link:"):
        return "link"
    if label.startswith("companion stall"):
        return "companion stall"
    if label.startswith("autopilot reboot"):
        return "autopilot reboot"
    return "rangefinder" if label != "none" else "none"


def render(rows: list[dict], fuzz: dict | None, sign: dict | None, command: str, wall_s: float) -> str:
    n = len(rows)
    verdicts = [_verdict(r) for r in rows]
    fails = [v for v in verdicts if v not in ("ok", "held")]
    held = verdicts.count("held")
    worst = min((r["min_clear"] for r in rows if not r.get("error")), default=None)
    above = max((r["max_above_plan"] for r in rows if not r.get("error")), default=None)
    lines = [
        "# Reliability",
        "",
        f"Regenerated by `{command}` ({wall_s:.0f} s wall on {platform.machine()}, {os.cpu_count()} cores).",
        "",
        "## Summary",
        "",
        f"- Fault matrix: {n} flights: {n - len(fails) - held} flew the whole {DISTANCE_M:g} m, {held} "
        f"handed the vehicle to the autopilot's hold, {len(fails)} failed (ground contact, a climb of more "
        f"than {FLY_AWAY_M:g} m above the plan, an error, or short of the distance without a hold). Lowest "
        f"clearance {_fmt(worst)} m; largest altitude above the plan {_fmt(above)} m; no ground contact in "
        f"{sum(not r.get('error') and not r['crashed'] for r in rows)} of {n}.",
    ]
    for preset in dict.fromkeys(r["preset"] for r in rows):
        vs = [v for r, v in zip(rows, verdicts, strict=True) if r["preset"] == preset]
        short = sum(v.startswith("FAIL (short") for v in vs)
        lines.append(
            f"  - {preset}: {vs.count('ok')} ok, {vs.count('held')} held, "
            f"{len(vs) - vs.count('ok') - vs.count('held')} failed ({short} short of the distance)."
        )
    for fam in ("rangefinder", "link", "autopilot reboot", "companion stall"):
        ix = [i for i, r in enumerate(rows) if _family(r["fault"]) == fam]
        if not ix:
            continue
        vs = [verdicts[i] for i in ix]
        ok = [rows[i] for i in ix if not rows[i].get("error")]
        lines.append(
            f"  - {fam} faults: {len(ix)} flights, {vs.count('ok')} ok, {vs.count('held')} held, "
            f"{len(vs) - vs.count('ok') - vs.count('held')} failed; lowest clearance "
            f"{_fmt(min((r['min_clear'] for r in ok), default=None))} m, largest altitude above the plan "
            f"{_fmt(max((r['max_above_plan'] for r in ok), default=None))} m."
        )
    px4_falls = [
        r for r, v in zip(rows, verdicts, strict=True)
        if v == "FAIL" and _family(r["fault"]) == "autopilot reboot" and r["flavor"] == "px4" and r["crashed"]
    ]  # fmt: skip
    if px4_falls:
        lines.append(
            f"  - {len(px4_falls)} of the failures are PX4 reboots: PX4 has no in-air restore, its new boot "
            "is disarmed and nothing drives the motors, so the vehicle falls. The companion sees the reboot, "
            "leaves the vehicle to the autopilot and never arms it by itself (tests/test_reboot.py); only a "
            "forced arm in the air could catch it, which is the pilot's call, not the companion's."
        )
    for preset in dict.fromkeys(r["preset"] for r in rows):
        base = [
            v for r, v in zip(rows, verdicts, strict=True) if r["preset"] == preset and r["fault"] == "none"
        ]
        short = [v for v in base if v.startswith("FAIL (short")]
        if short:
            lines.append(
                f"  - {preset}: {len(short)} of {len(base)} flights *without a fault* are short of the "
                "distance too: its failures are the airframe's baseline (it does not fly the distance within "
                "the runner's time budget), not reactions to the faults."
            )
    if fuzz:
        for res in fuzz["results"]:
            lines.append(
                f"- Fuzz ({res['target']}): {res['frames']:,} frames, {res['escaped']} exceptions escaped, "
                f"bad input counted: {res['counted']}; resident memory {res['rss_mb_start']:.0f} -> "
                f"{res['rss_mb_end']:.0f} MB after warm-up."
            )
    if sign:
        s, c = sign["sitl"], sign["companion"]
        lines.append(
            f"- Signing: {sign['attack_frames_to_sitl']} unsigned/wrongly signed setpoints and disarms "
            f"rejected by the SITL (rejected {s['rejected']} = 4 x {sign['rounds']} + "
            f"{sign['unsigned_before_key']} sent before the key; bad signatures {s['bad_signature']}), "
            f"{c['rejected']} fake positions rejected by the companion, while the signed flight flew "
            f"{sign['flown_m']:.1f} m (min clearance "
            f"{sign['min_clear']:.1f} m, armed throughout: {sign['always_armed']}, final: {sign['state']})."
        )
    lines += [
        "",
        "## Fault matrix",
        "",
        f"Each flight starts airborne at the planned clearance (40 m) and flies {DISTANCE_M:g} m at 10 m/s; "
        f"the fault starts {FAULT_AT_S:g} s in. Rangefinder faults: `sitl --rf-fault`, recorded on the "
        "truth log's `/faults`. Link faults (`link: ...`): `sitl.linkfaults` on both directions of the "
        "link, seeded, recorded on `/link_faults`; all but the outage last to the end of the flight. "
        "Autopilot reboots: `sitl --reboot-at T+D` (silent for D s, then a new boot). "
        "Companion stalls: the companion is not run for the stall while the SITL flies the last setpoint "
        "on and the reports queue (a GC pause, a blocked write, CPU starvation); PX4 flies with "
        "COM_OBL_RC_ACT = 5 (an offboard loss holds, as the companion advises). "
        "'did' lists the companion's safety states from the fault's start, then its own states other than "
        "engaged (`stale`: it stopped commanding and asked the autopilot to hold), and whether a failsafe "
        f"asked the autopilot to hold; 'recovered' is the time from the fault's end until it was engaged and "
        f"nominal again and within {RECOVER_TOL_M:g} m of the planned clearance ('never': it handed the "
        "vehicle to the autopilot's hold, or the flight ended first; '-': the fault lasts to the end).",
        "",
        "| fault | airframe | terrain | mode | flavor | flown [m] | min clear [m] | max above plan [m] | did "
        "| recovered [s] | final | verdict |",
        "|---|---|---|---|---|---:|---:|---:|---|---:|---|---|",
    ]
    for r, v in zip(rows, verdicts, strict=True):
        if r.get("error"):
            lines.append(
                f"| {r['fault']} | {r['preset']} | {r['terrain']} | {r['mode']} | {r['flavor']} | | | | "
                f"{r['error'][:80]} | | | ERROR |"
            )
            continue
        lines.append(
            f"| {r['fault']} | {r['preset']} | {r['terrain']} | {r['mode']} | {r['flavor']} | "
            f"{_fmt(r['flown_m'], 0)} | {_fmt(r['min_clear'])} | {_fmt(r['max_above_plan'])} | {r['did']} | "
            f"{_fmt(r['recover_s'])} | "
            f"{r['final'].replace('|', '/')[:60]} | {v} |"
        )
    if fuzz:
        lines += [
            "",
            "## Fuzz",
            "",
            f"`{fuzz['command']}` ({fuzz['wall_s']:.0f} s wall, peak resident memory "
            f"{fuzz['max_rss_mb']:.0f} MB):",
            "",
            "```json",
            json.dumps(fuzz["results"], indent=1),
            "```",
        ]
    if sign:
        lines += ["", "## Signing", "", "```json", json.dumps(sign, indent=1), "```"]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    from tools.sweep import run_sweep

    p = argparse.ArgumentParser(prog="python -m tools.reliability", description=__doc__.splitlines()[0])
    p.add_argument("--presets", default="thesis,realistic")
    p.add_argument("--terrains", default="step,random")
    p.add_argument("--modes", default="attitude,position")
    p.add_argument("--flavors", default="ardupilot,px4")
    p.add_argument("--faults", default="", help="comma-separated fault labels (default: all of FAULTS)")
    p.add_argument("--jobs", type=int, default=None, help="worker processes (default: all cores)")
    p.add_argument("--fuzz", default="docs/reliability/fuzz.json", help="the recorded fuzz run's JSON")
    p.add_argument("--out", default="docs/reliability.md")
    p.add_argument("--work-dir", default="out/reliability")
    p.add_argument(
        "--render-only", action="store_true", help="re-render the report from the recorded matrix JSON"
    )
    a = p.parse_args(argv)
    raw = Path(a.out).with_suffix("") / "matrix.json"
    split = lambda s: [v for v in s.split(",") if v]  # noqa: E731
    faults = FAULTS
    if a.faults:
        known = dict(FAULTS)
        bad = [f for f in split(a.faults) if f not in known]
        if bad:
            p.error(f"unknown fault {bad[0]!r}; choose from: {', '.join(known)}")
        faults = tuple((f, known[f]) for f in split(a.faults))
    command = ("python -m tools.reliability " + " ".join(argv if argv is not None else sys.argv[1:])).strip()
    if a.render_only:
        rec = json.loads(raw.read_text())
        rows, command, wall = rec["rows"], rec["command"], rec["wall_s"]
    else:
        cases = scenarios(split(a.presets), split(a.terrains), split(a.modes), split(a.flavors), faults)
        t0 = time.perf_counter()
        fly_fn = functools.partial(fly_case, out_dir=a.work_dir)
        rows = run_sweep([s for _, s in cases], fly_fn=fly_fn, jobs=a.jobs, label="faulted flights")
        for (label, _), row in zip(cases, rows, strict=True):
            row["fault"] = label
            row.pop("traceback", None)
        wall = time.perf_counter() - t0
        raw.parent.mkdir(parents=True, exist_ok=True)
        raw.write_text(json.dumps({"command": command, "wall_s": wall, "rows": rows}, indent=1) + "\n")
    sign = signing_attack(a.work_dir, hashlib.sha256(b"reliability report key").digest())
    fuzz = json.loads(Path(a.fuzz).read_text()) if a.fuzz and Path(a.fuzz).exists() else None
    text = render(rows, fuzz, sign, command, wall)
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(text)
    print(text.split("## Fault matrix")[0])
    return 0


__all__ = [
    "FAULTS",
    "StallScenario",
    "analyse",
    "fly_case",
    "fly_stall",
    "main",
    "render",
    "scenarios",
    "signing_attack",
]

if __name__ == "__main__":
    sys.exit(main())
