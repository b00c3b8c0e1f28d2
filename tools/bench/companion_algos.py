"""Planner and controller compute time (``python -m tools.bench companion [--out PATH] [--cycles N]``).

A flight at 10 m/s and 40 m clearance over repeated 5 m steps (30 m long, every 60 m) seen by a
45 deg beam at 100 Hz; each cycle adds the beam's hit to a TerrainMap (segments between
consecutive hits, as the terrain stage does) and flies a vertical double integrator. Per-call
wall time (median, p99, max) of every planner's ``plan`` (flown with the ``mpc`` controller), of
every controller's ``update`` (fed the ``qp`` plan), and of the whole ``qp`` + ``mpc`` cycle.
The map also gets each beam's free-space bound (as the filter stage writes it), which the
``envelope`` planner reads. Written as JSON (default ``docs/bench/companion_algos.json``) with the
machine's calibration figure (``machine``: ``tools.bench.machine_info``; compare machines by it).
Targets: mpc p99 <= 1 ms, qp + mpc cycle p99 <= 2 ms, envelope (altitude + speed) plan p99 <= 1.5 ms.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np

from companion.control import CONTROLLERS, VehicleParams
from companion.messages import VehicleState
from companion.planner import PLANNERS, PlannerContext
from companion.terrain import TerrainMap
from tools.bench import machine_info, write_result

DEFAULT_OUT = "docs/bench/companion_algos.json"
DT, SPEED, CLEARANCE, TILT = 0.01, 10.0, 40.0, math.radians(45.0)
PERIOD_M, STEP_START_M, STEP_LEN_M, STEP_H_M = 60.0, 30.0, 30.0, 5.0


def terrain_h(x: float) -> float:
    return STEP_H_M if STEP_START_M <= (x % PERIOD_M) < STEP_START_M + STEP_LEN_M else 0.0


def beam_hit(x: float, alt: float) -> tuple[float, float]:
    """First hit of the tilted beam on the step terrain (vertical faces included)."""
    dx, dz = math.sin(TILT), -math.cos(TILT)
    flat_r = alt / -dz
    # nothing stands higher than STEP_H_M: the beam cannot hit before this range (with a margin,
    # so the marched ranges -- and the hits -- are exactly those of marching from 0)
    r_min = (alt - STEP_H_M) / -dz - 0.1
    r = 0.0
    while r < 70.0:
        if r >= r_min:
            sx = x + r * dx
            if alt + r * dz <= terrain_h(sx):
                return sx, terrain_h(sx)
        r += 0.02
    return x + flat_r * dx, 0.0


def _stats(ts: list[float]) -> dict:
    a = np.asarray(ts) * 1e3
    return {
        "median_ms": round(float(np.median(a)), 4),
        "p99_ms": round(float(np.percentile(a, 99)), 4),
        "max_ms": round(float(a.max()), 4),
        "calls": int(a.size),
    }


def fly(planner_name: str, controller_name: str, cycles: int) -> tuple[list[float], list[float]]:
    """Per-cycle plan and update times (s) of one closed-loop flight."""
    ctx = PlannerContext(clearance_m=CLEARANCE, speed_mps=SPEED, tilt_rad=TILT, dt_s=DT)
    planner = PLANNERS.create(planner_name, ctx=ctx)
    vehicle = VehicleParams.load("thesis")
    ctrl = CONTROLLERS.create(controller_name, vehicle=vehicle, dt=DT)
    terrain = TerrainMap()
    x, alt, vz = 0.0, CLEARANCE, 0.0
    last = None
    t_plan, t_ctrl = [], []
    for k in range(cycles):
        t = k * DT
        hit = beam_hit(x, alt)
        if last is not None and 0.0 < hit[0] - last[0] < 2.0:
            terrain.add_segment(last[0], last[1], hit[0], hit[1])
        else:
            terrain.add_hit(*hit)
        last = hit
        reach = math.hypot(hit[0] - x, alt - hit[1]) - 1.0  # free air up to 1 m short of the hit
        if reach > 0:
            terrain.add_free(x, alt, x + reach * math.sin(TILT), alt - reach * math.cos(TILT))
        terrain.follow(x)
        state = VehicleState(t=t, x=x, alt=alt, vx=SPEED, vz_up=vz)
        t0 = time.perf_counter()
        plan = planner.plan(t, state, terrain)
        t1 = time.perf_counter()
        cmd = ctrl.update(t, state, plan)
        t2 = time.perf_counter()
        t_plan.append(t1 - t0)
        t_ctrl.append(t2 - t1)
        if cmd.mode == "attitude":
            a = cmd.thrust_n / vehicle.mass_kg - vehicle.g
        else:  # position mode: a stiff autopilot stand-in
            a = 4.0 * (cmd.alt - alt) + 4.0 * (cmd.climb - vz)
        alt += vz * DT + 0.5 * a * DT * DT
        vz += a * DT
        x += SPEED * DT
    return t_plan, t_ctrl


def run(cycles: int) -> dict:
    terrain = f"{STEP_H_M} m steps, {STEP_LEN_M} m long every {PERIOD_M} m; 45 deg beam"
    out: dict = {
        "cycles": cycles,
        "dt_s": DT,
        "terrain": terrain,
        "machine": machine_info(),
        "planners": {},
        "controllers": {},
    }
    for name in PLANNERS.names():
        out["planners"][name] = _stats(fly(name, "mpc", cycles)[0])
    cycle = None
    for name in CONTROLLERS.names():
        tp, tc = fly("qp", name, cycles)
        out["controllers"][name] = _stats(tc)
        if name == "mpc":
            cycle = _stats([a + b for a, b in zip(tp, tc, strict=True)])
    out["cycle_qp_mpc"] = cycle
    out["targets"] = {
        "mpc_p99_le_1ms": out["controllers"]["mpc"]["p99_ms"] <= 1.0,
        "qp_plus_mpc_p99_le_2ms": cycle["p99_ms"] <= 2.0,
        "envelope_plan_p99_le_1_5ms": out["planners"]["envelope"]["p99_ms"] <= 1.5,
    }
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.bench companion", description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=DEFAULT_OUT, help=f"JSON output path (default {DEFAULT_OUT})")
    ap.add_argument(
        "--cycles", type=int, default=3000, help="control cycles per flight (>= 2000; default 3000)"
    )
    args = ap.parse_args(argv)
    if args.cycles < 2000:
        ap.error("--cycles must be >= 2000 for a meaningful p99")
    result = run(args.cycles)
    return write_result(args.out, result)


if __name__ == "__main__":
    sys.exit(main())
