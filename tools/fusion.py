"""Two rangefinders fused into one map against either alone (issue 20 part 3): ``python -m tools.fusion``.

**The map** (open loop, fast): a vehicle flown along a seeded family (``sitl.terrain.families``) at
``CLEARANCE_M`` above the highest ground within ``LOOK_M``, ``SPEED_MPS`` forward, pitched ``PITCH_RAD``
nose down, carries the SITL's own beams -- the main ideal 45 deg beam (100 Hz, +-0.5 m uniform, 70 m: id 0)
and a Benewake TF03 straight down (its preset: 100 Hz, 180 m: id 1) -- and the samples go straight into
the companion's estimators (no link, no control): the 45 deg beam alone (``TerrainEstimator``), the down
beam alone, and both fused (:class:`companion.filter.fusion.FusedEstimator`, one map). Every cycle from
``MEASURE_FROM_M`` on (the 45 deg beam's footprint has reached the ground it flies over), for each map:

* ``unknown_ahead``: the fraction of cells unknown in ``[x, x + AHEAD_M]`` (what the planners' look-ahead
  rules read: an unknown cell is a wall);
* ``unknown_below``: the fraction unknown in ``[x - BELOW_M, x]`` (the ground under the vehicle: the safety's
  "ground below", the held target's floor; a crest's far side the tilted beam never saw);
* ``rms_ahead_m``, ``rms_below_m``: the rms of (cell mean - true height) over the known cells of each window
  (``nan``: none known).

**The flights** (``--flights``, closed loop, ``tools.fly`` in-process): the same family and seed flown by the
companion three times -- 45 deg alone, down alone (tilt 0), and 45 deg + ``tf03@0`` fused (``[ingest]
sensors = "0,1=tf03"``) -- each's rms clearance error, lowest clearance and ground contact.
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from companion.filter.estimator import FilterConfig, TerrainEstimator
from companion.filter.fusion import FusedEstimator
from companion.messages import Attitude, Position, RangeSample
from companion.terrain.map import TerrainMap

FAMILIES = ("slope_takeoff", "hollow", "crest", "wall_takeoff", "dunes")
SEEDS = (1, 2, 3)
CLEARANCE_M = 30.0  # m above the highest ground within LOOK_M either side
LOOK_M = 15.0
SPEED_MPS = 10.0
PITCH_RAD = -0.08  # nose down, flying forward
DT_S = 0.01  # s, the cycle (100 Hz)
MEASURE_FROM_M = 45.0  # m flown before measuring: the 45 deg beam's footprint is past the start
DISTANCE_M = 160.0
AHEAD_M = 20.0  # m: the look-ahead window (the qp/envelope wall rule needs 16.9 m at 10 m/s)
BELOW_M = 10.0  # m behind the vehicle: the ground under it
MAIN_TILT_DEG = 45.0
DOWN_MODEL = "tf03"
KINDS = ("45", "down", "fused")


def _beams(seed: int):
    """The SITL's main ideal 45 deg beam (id 0) and a TF03 straight down (id 1), seeded as the SITL seeds
    them (``sitl.sim``: the main beam ``seed``, extra beam ``i`` ``[seed, i]``)."""
    from companion import rangefinders
    from sitl.rangefinder import Rangefinder, RangefinderConfig

    main = Rangefinder(RangefinderConfig(tilt_rad=math.radians(MAIN_TILT_DEG)), seed=seed)
    m = rangefinders.get(DOWN_MODEL)
    down_cfg = RangefinderConfig(
        tilt_rad=0.0, min_m=m.min_m, max_m=m.max_m, rate_hz=m.rate_hz, noise="none", noise_m=0.0,
        model=DOWN_MODEL,
    )  # fmt: skip
    down = Rangefinder(down_cfg, seed=[seed, 1])
    main_var = 0.5**2 / 3.0  # the covariance the SITL sends for +-0.5 m uniform noise
    return [(0, main, MAIN_TILT_DEG, main_var, None), (1, down, 0.0, None, m)]


def map_run(family: str, seed: int, distance_m: float = DISTANCE_M) -> dict[str, dict[str, float]]:
    """The open-loop comparison of one family and seed over ``distance_m`` (module doc):
    ``{kind: {metric: value}}``."""
    from sitl.dynamics.truth import planar_truth
    from sitl.terrain import make_terrain

    terrain = make_terrain(family, seed=seed)
    cfg = FilterConfig()
    # one beam: the map as always; fused: weighted by each hit's variance, as the pipeline builds it
    maps = {k: TerrainMap(0.1, 120.0, 60.0, weighted=k == "fused") for k in KINDS}
    est = {
        "45": TerrainEstimator(cfg, maps["45"]),
        "down": TerrainEstimator(cfg, maps["down"]),
        "fused": FusedEstimator(cfg, maps["fused"], (0, 1)),
    }
    feeds = {0: ("45", "fused"), 1: ("down", "fused")}
    beams = _beams(seed)
    look = np.arange(-LOOK_M, LOOK_M + 0.01, 0.5)
    stats = {k: {"ahead": [], "below": [], "err2a": 0.0, "na": 0, "err2b": 0.0, "nb": 0} for k in KINDS}
    t, x = 0.0, 0.0
    while x < distance_m:
        t += DT_S
        x += SPEED_MPS * DT_S
        alt = float(np.max(terrain.heights(x + look))) + CLEARANCE_M
        truth = planar_truth(x, alt, SPEED_MPS, 0.0, PITCH_RAD, 0.0, 0.0)
        pos = Position(t, x, 0.0, -alt, SPEED_MPS, 0.0, 0.0)
        att = Attitude(t, 0.0, PITCH_RAD, 0.0)
        for sid, rf, tilt, var, model in beams:
            if not rf.due(t):
                continue
            r = rf.sample(t, truth, terrain)
            a = math.radians(tilt)
            d = r.distance_m
            v = var if var is not None else (model.variance_m2(d) if d is not None else 0.0)
            cfg_rf = rf.config
            sample = RangeSample(
                t=t, distance_m=d, min_m=cfg_rf.min_m, max_m=cfg_rf.max_m,
                beam_body=(math.sin(a), 0.0, math.cos(a)), sensor_id=sid, variance=v,
            )  # fmt: skip
            for k in feeds[sid]:
                est[k].on_range(sample, att, pos)
        for k in KINDS:
            est[k].tick(t)
        if x < MEASURE_FROM_M:
            continue
        for k in KINDS:
            s = stats[k]
            ahead = maps[k].window(x, x + AHEAD_M)
            below = maps[k].window(x - BELOW_M, x)
            s["ahead"].append(1.0 - ahead.known.mean())
            s["below"].append(1.0 - below.known.mean())
            for name, w in (("a", ahead), ("b", below)):
                if w.known.any():
                    e = w.h[w.known] - terrain.heights(w.s[w.known])
                    s["err2" + name] += float(np.sum(e * e))
                    s["n" + name] += int(w.known.sum())
    out = {}
    for k in KINDS:
        s = stats[k]
        out[k] = {
            "unknown_ahead": float(np.mean(s["ahead"])),
            "unknown_below": float(np.mean(s["below"])),
            "rms_ahead_m": math.sqrt(s["err2a"] / s["na"]) if s["na"] else float("nan"),
            "rms_below_m": math.sqrt(s["err2b"] / s["nb"]) if s["nb"] else float("nan"),
            "healthy": bool(est[k].health.healthy),
        }
    return out


def scenarios(family: str, seed: int, distance_m: float = 70.0):
    """The three flights of ``--flights``: 45 deg alone, down alone, fused (module doc)."""
    from tools.fly import Scenario

    base = dict(terrain=family, seed=seed, distance_m=distance_m, log_messages=False)
    return {
        "45": Scenario(**base),
        "down": Scenario(**base, tilt_deg=0.0),
        "fused": Scenario(**base, extra_beams=f"{DOWN_MODEL}@0", sensors=f"0,1={DOWN_MODEL}"),
    }


def flights(family: str, seed: int, out_dir: str = "out/fusion") -> dict[str, dict]:
    from tools.fly import fly

    out = {}
    for k, scn in scenarios(family, seed).items():
        m = fly(scn, out_dir).metrics
        out[k] = {key: m.get(key) for key in ("completed", "rms_err", "min_clear", "ground_contact")}
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tools.fusion", description=__doc__.splitlines()[0])
    p.add_argument("--families", default=",".join(FAMILIES))
    p.add_argument("--seeds", default=",".join(map(str, SEEDS)))
    p.add_argument("--flights", action="store_true", help="also fly the three closed-loop flights")
    p.add_argument("--flight-seeds", default=None, help="the seeds flown (default: --seeds)")
    a = p.parse_args(argv)
    fams = [f for f in a.families.split(",") if f]
    try:
        seeds = [int(s) for s in a.seeds.split(",") if s]
        flight_seeds = seeds if a.flight_seeds is None else [int(s) for s in a.flight_seeds.split(",") if s]
    except ValueError:
        print("tools.fusion: error: --seeds and --flight-seeds must be integers", file=sys.stderr)
        return 2
    bad = [f for f in fams if f not in FAMILIES]
    if bad:
        print(
            f"tools.fusion: error: unknown family {bad[0]!r}: one of {', '.join(FAMILIES)}", file=sys.stderr
        )
        return 2
    print(
        "| family | seed | unknown ahead 45 / down / fused | unknown below 45 / down / fused "
        "| rms ahead m 45 / down / fused | rms below m 45 / down / fused |"
    )
    print("|---|---|---|---|---|---|")
    for f in fams:
        for s in seeds:
            r = map_run(f, s)
            ua = " / ".join(f"{r[k]['unknown_ahead']:.3f}" for k in KINDS)
            ub = " / ".join(f"{r[k]['unknown_below']:.3f}" for k in KINDS)
            ra = " / ".join(f"{r[k]['rms_ahead_m']:.3f}" for k in KINDS)
            rb = " / ".join(f"{r[k]['rms_below_m']:.3f}" for k in KINDS)
            print(f"| {f} | {s} | {ua} | {ub} | {ra} | {rb} |", flush=True)
    if a.flights:
        print(
            "\n| family | seed | rms clearance m 45 / down / fused | min clearance m 45 / down / fused "
            "| contact |"
        )
        print("|---|---|---|---|---|")
        for f in fams:
            for s in flight_seeds:
                r = flights(f, s)
                rms = " / ".join(f"{r[k]['rms_err']:.2f}" for k in KINDS)
                mc = " / ".join(f"{r[k]['min_clear']:.1f}" for k in KINDS)
                contact = " / ".join("yes" if r[k]["ground_contact"] else "no" for k in KINDS)
                print(f"| {f} | {s} | {rms} | {mc} | {contact} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
