"""Every detector and failsafe on the seeded families with no flat lead-in: ``python -m tools.families``
regenerates ``docs/families.md``.

``sitl.terrain.families`` puts a hillside, a hollow, a crest, a vertical face or dunes at the take-off
spot. Each flight takes off there (lockstep, in-process: ``tools.fly``) and flies ``DISTANCE_M`` on; it is
audited by :func:`audit` (the same function ``tests/test_terrain_families.py`` asserts on): a *false
alarm* is any claim of a fault that is not there -- a misorientation, a stuck or unhealthy rangefinder,
sensor loss, too-high, the terrain failsafe or a failsafe hold -- or a ``low_clearance`` climb that began
with the true clearance below the vehicle (the highest ground within the safety's ``below_m`` +
``POS_TOL_M``) above the floor + ``LOW_TOL_M``; the flight must complete
with no ground contact. The report counts per family: flights, completed, false alarms, ground contacts
and the lowest true clearance (over the flight, as ``tools.metrics`` measures it).

The configurations (``CONFIGS``): the 45 deg beam with ``qp`` at 40 m and with ``envelope`` low (5 and
10 m; only ``envelope`` guarantees not to fly into ground it has not seen: ``qp`` flies the asked speed),
and a beam straight down at 40 m with ``qp`` in both output modes (a down beam sees nothing ahead; and
``envelope`` taking off with one climbs to the ceiling and never leaves, on flat ground too).
"""

from __future__ import annotations

import argparse
import functools
import json
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

from tools.fly import Scenario

DISTANCE_M = 70.0
LOW_TOL_M = 1.0  # m: the map's heights carry the 0.5 m range noise (median-filtered)
POS_TOL_M = 0.5  # m along track: and so do its positions (a face is mapped within the range noise of it)
FALSE_ALARMS = (  # event text that claims a fault
    "misoriented",
    "rangefinder stuck",
    "-> unhealthy",
    "-> sensor_lost",
    "-> too_high",
    "-> terrain_failsafe",
    "failsafe:",
    "no ground in reach",
    "-> no_ground",
)
# (tilt deg, clearance m, output mode, planner)
CONFIGS = (
    (45.0, 40.0, "attitude", "qp"),
    (45.0, 10.0, "position", "envelope"),
    (45.0, 5.0, "attitude", "envelope"),
    (0.0, 40.0, "position", "qp"),
    (0.0, 40.0, "attitude", "qp"),
)


def scenario(family: str, seed: int, tilt: float, clearance: float, mode: str, planner: str) -> Scenario:
    """The flight: both flavors alternate with the seed."""
    return Scenario(
        terrain=family, seed=seed, tilt_deg=tilt, clearance_m=clearance, mode=mode, planner=planner,
        distance_m=DISTANCE_M, flavor=("ardupilot", "px4")[seed % 2], log_messages=False,
    )  # fmt: skip


def audit(
    scn: Scenario, events: list[tuple[float, str]], rows: list[dict], metrics: dict, status: str
) -> dict:
    """The audit of one flight: ``false_alarms`` (event texts), ``completed``, ``ground_contact``,
    ``min_clear`` (m) and ``status``. ``events``: the companion's (t, text); ``rows``: its truth rows."""
    from sitl.terrain import make_terrain
    from tools.fly import companion_config

    false = [text for _t, text in events if any(k in text for k in FALSE_ALARMS)]
    cfg = companion_config(scn, Path("x.mcap")).safety
    terrain = make_terrain(scn.terrain, seed=scn.seed)
    ts = np.array([row["t"] for row in rows])
    for t, text in events:
        if "-> low_clearance" in text:  # real only if the true clearance below was under the floor
            row = rows[min(int(np.searchsorted(ts, t)), len(rows) - 1)]
            x = row["x"]
            w = cfg.below_m + POS_TOL_M
            below = float(terrain.heights(np.linspace(x - w, x + w, 61)).max())
            if row["alt"] - below >= cfg.min_clearance_m + LOW_TOL_M:
                false.append(f"{text} (true clearance {row['alt'] - below:.1f} m)")
    return {
        "false_alarms": false,
        "completed": bool(metrics["completed"]) and status.startswith("done: holding"),
        "ground_contact": bool(metrics["ground_contact"]),
        "min_clear": metrics["min_clear"],
        "status": status,
        "failure": metrics.get("failure") or "",  # the verdict's (tools.metrics): "" = flown as asked
    }


def fly_and_audit(scn: Scenario, out_dir: str | Path = "out/families") -> dict:
    from tools.fly import fly

    r = fly(scn, out_dir, companion_topics=("/events",))
    events = [(e.get("t", e.get("_t")), e["text"]) for e in r.extra["topics"]["/events"]]
    return audit(scn, events, r.truth_rows, r.metrics, r.status)


def _counts(label: str, rs: list[dict]) -> str:
    return (
        f"| {label} | {len(rs)} | {sum(r['completed'] for r in rs)} "
        f"| {sum(not r.get('failure') for r in rs)} | {sum(bool(r['false_alarms']) for r in rs)} "
        f"| {sum(r['ground_contact'] for r in rs)} "
        f"| {min(r['min_clear'] for r in rs):.2f} |"
    )


def _config(c) -> str:
    return f"{c[0]:g} deg, {c[1]:g} m, {c[2]}, `{c[3]}`"


def render(rows: list[dict], command: str, wall_s: float) -> str:
    head = "flights | completed | flown as asked | false alarms | ground contacts | lowest clearance (m) |"
    out = [
        "# Detectors and failsafes on ground nobody here designed",
        "",
        f"Generated by `{command}` ({len(rows)} flights, {wall_s / 60:.1f} min wall); `tools/families.py` "
        "says what counts as a false alarm. Each flight takes off where the family's feature starts "
        f"(`sitl.terrain.families`, no flat lead-in) and flies {DISTANCE_M:g} m at 10 m/s.",
        "",
        f"| family | {head}",
        "|---|---|---|---|---|---|---|",
    ]
    fams: dict[str, list[dict]] = defaultdict(list)
    for row in rows:
        fams[row["family"]].append(row)
    out += [_counts(f"`{fam}`", rs) for fam, rs in fams.items()]
    out += ["", f"| configuration (beam, clearance, mode, planner) | {head}", "|---|---|---|---|---|---|---|"]
    for c in CONFIGS:
        rs = [r for r in rows if tuple(r["config"]) == c]
        if rs:
            out.append(_counts(_config(c), rs))
    bad = [r for r in rows if r["false_alarms"] or r["ground_contact"] or not r["completed"]]
    out += ["", "Flights that failed the audit:" if bad else "No flight failed the audit.", ""]
    if any(r.get("failure") for r in rows):  # the audit is of the detectors; the verdict is said too
        why = defaultdict(int)
        for r in rows:
            if r.get("failure"):
                why[r["failure"].split(":")[0]] += 1
        out.insert(
            len(out) - 1,
            "Not flown as asked (`companion/verdict.py`, the most severe reason; a planner's matter, not a "
            "detector's): " + ", ".join(f"{k} {n}" for k, n in sorted(why.items())) + ".",
        )
    for r in bad:
        what = "; ".join(r["false_alarms"]) or ("ground contact" if r["ground_contact"] else r["status"])
        out.append(
            f"* `{r['family']}` seed {r['seed']}, {_config(r['config'])}: {what} "
            f"(lowest clearance {r['min_clear']:.2f} m)"
        )
    return "\n".join(out) + "\n"


def main(argv: list[str] | None = None) -> int:
    from sitl.terrain.families import FAMILIES
    from tools.sweep import run_sweep

    p = argparse.ArgumentParser(prog="python -m tools.families", description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=6, help="seeds per family and configuration")
    p.add_argument("--first-seed", type=int, default=100)
    p.add_argument("--jobs", type=int, default=None, help="worker processes (default: all cores)")
    p.add_argument("--out", default="docs/families.md")
    p.add_argument("--work-dir", default="out/families")
    a = p.parse_args(argv)
    if a.seeds < 1:
        p.error("--seeds must be >= 1")
    command = ("python -m tools.families " + " ".join(argv if argv is not None else sys.argv[1:])).strip()
    cases = [
        (fam, seed, c)
        for fam in FAMILIES
        for c in CONFIGS
        for seed in range(a.first_seed, a.first_seed + a.seeds)
    ]
    t0 = time.perf_counter()
    fly_fn = functools.partial(fly_and_audit, out_dir=a.work_dir)  # picklable: the sweep's workers
    rows = run_sweep([scenario(f, s, *c) for f, s, c in cases], fly_fn=fly_fn, jobs=a.jobs, label="families")
    wall = time.perf_counter() - t0
    out = []
    for (fam, seed, c), row in zip(cases, rows, strict=True):
        if row.get("error"):
            print(f"tools.families: {fam} seed {seed} {c}: {row['error']}", file=sys.stderr)
            return 1
        out.append({"family": fam, "seed": seed, "config": list(c), **{k: row[k] for k in _KEYS}})
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(render(out, command, wall))
    Path(a.work_dir).mkdir(parents=True, exist_ok=True)
    (Path(a.work_dir) / "families.json").write_text(json.dumps(out, indent=1) + "\n")
    print(f"tools.families: wrote {a.out} ({len(out)} flights, {wall:.0f} s)", file=sys.stderr)
    return 0


_KEYS = ("false_alarms", "completed", "ground_contact", "min_clear", "status", "failure")


if __name__ == "__main__":
    sys.exit(main())
