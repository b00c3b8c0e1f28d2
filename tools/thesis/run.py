"""Execution: fly one scenario into one table row (on ``tools.fly``), the oracle bounds, and the whole
run on ``tools.sweep`` (fly, then write CSV, JSON, figures and the report)."""

from __future__ import annotations

import bisect
import dataclasses
import functools
import json
import math
import os
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from tools import thesis_numbers as tn
from tools.fly import Scenario
from tools.metrics import plan_metrics
from tools.sweep import run_sweep, write_rows
from tools.thesis.experiments import (
    ANGLES,
    DU_MAX,
    LIMITS,
    NOISE_M,
    SAMPLE_DT,
    TERRAINS,
    Setup,
    flight_set,
    longest_first,
    noise_set,
    split_noise,
    unique_scenarios,
)
from tools.thesis.figures import figures
from tools.thesis.report import console_tables, report
from tools.thesis.statistics import Results, compare_orderings, controller_rows

REPO = Path(__file__).resolve().parents[2]
FULL_OUT, FULL_DOC = Path("docs/results"), Path("docs/results.md")  # the committed report (full run only)
QUICK_OUT, QUICK_DOC = Path("out/thesis/results"), Path("out/thesis/results.md")
FLIGHTS_DIR = Path("out/thesis/flights")


class CommittedDocsError(ValueError):
    """A quick (partial) run was asked to write into the committed docs/."""


def in_docs(path: str | Path) -> bool:
    """Whether ``path`` is inside this repository's docs/ folder (the committed results)."""
    return Path(path).resolve().is_relative_to(REPO / "docs")


def outputs(quick: bool, out: str | Path | None, doc: str | Path | None) -> tuple[Path, Path | None]:
    """Where a run writes (``doc=None``: the default report; ``doc=""``: none); a quick run never
    writes into docs/, only a full run writes docs/results.md and docs/results/ (the defaults)."""
    out = Path(out) if out is not None else (QUICK_OUT if quick else FULL_OUT)
    doc = None if doc == "" else Path(doc) if doc is not None else (QUICK_DOC if quick else FULL_DOC)
    if quick:
        for p in (out, doc):
            if p is not None and in_docs(p):
                raise CommittedDocsError(f"--quick writes to out/, never to the committed docs/ ({p})")
    return out, doc


def at_rate(rows: Sequence[dict], dt: float = SAMPLE_DT, key: str = "t") -> list[dict]:
    """The first row of every ``dt`` bin: the log resampled to the thesis's 100 Hz."""
    out, next_t = [], -math.inf
    for r in rows:
        t = r.get(key)
        if t is None:
            continue
        if t >= next_t - 1e-9:
            out.append(r)
            next_t = (math.floor(t / dt + 1e-9) + 1) * dt
    return out


def violations(
    t: np.ndarray,
    u: np.ndarray,
    lo: float,
    hi: float,
    du_max: float = DU_MAX,
    dt: float = SAMPLE_DT,
    tol: float = 1e-6,
) -> dict:
    """Input-constraint violations of a thrust series: samples outside [lo, hi], and 0.01 s steps
    with |dU| > du_max (the series resampled at ``dt`` by sample-and-hold)."""
    ok = np.isfinite(u)
    t, u = t[ok], u[ok]
    if t.size < 2:
        return {"n": int(t.size), "outside": 0, "outside_frac": math.nan, "du_over": 0, "du_max": math.nan}
    outside = (u < lo - tol) | (u > hi + tol)
    grid = np.arange(t[0], t[-1], dt)
    idx = np.clip(np.searchsorted(t, grid + 1e-9, side="right") - 1, 0, t.size - 1)
    du = np.abs(np.diff(u[idx]))
    return {
        "n": int(t.size),
        "outside": int(outside.sum()),
        "outside_frac": float(outside.mean()),
        "du_over": int((du > du_max + tol).sum()),
        "du_max": float(du.max()) if du.size else 0.0,
        "u_min": float(u.min()),
        "u_max": float(u.max()),
    }


def _window(rows, x_to: float, t_from: float | None, t_key: str = "t"):
    return [
        r
        for r in rows
        if r.get("x") is not None
        and 0.0 <= r["x"] <= x_to
        and (t_from is None or (r.get(t_key) is not None and r[t_key] >= t_from))
    ]


def _limit_violations(prefix: str, times, thrusts, pre) -> dict:
    """``violations`` of the preset's thrust range, its keys prefixed (``truth_`` flown, ``cmd_`` asked)."""
    v = violations(np.array(times, float), np.array(thrusts, float), pre.thrust_min_n, pre.thrust_max_n)
    return {f"{prefix}_{k}": val for k, val in v.items()}


def table_flight(scn: Scenario, out_dir: str | Path = FLIGHTS_DIR) -> dict:
    """Fly one scenario -> flight metrics + plan metrics + constraint violations (one table row)."""
    from sitl.dynamics import load_preset
    from sitl.terrain import make_terrain
    from tools.fly import fly

    # one pass over each log: /events, /plan, /command and /range together, /truth once (decoding dominates)
    res = fly(scn, out_dir=str(out_dir), companion_topics=("/plan", "/command", "/range"), until="holding")
    pre = load_preset(scn.preset)
    ter = make_terrain(scn.terrain, scn.seed)
    out = {
        **res.metrics,
        "status": res.status,
        "sim_s": res.sim_s,
        "wall_s": res.wall_s,
        "engage_t": res.engage_t,
        "truth_log": str(res.truth_log),
        "companion_log": str(res.companion_log),
    }
    topics = res.extra["topics"]
    plans = _window(topics["/plan"], scn.distance_m, res.engage_t)
    plans = at_rate([p for p in plans if p.get("alt_ref") is not None])
    pm = plan_metrics([p["x"] for p in plans], [p["alt_ref"] for p in plans], ter.heights, scn.clearance_m)
    out.update(pm, plan_n=len(plans))
    win = _window(res.truth_rows, scn.distance_m, res.engage_t)
    if len(win) >= 2:
        out.update(_limit_violations("truth", [r["t"] for r in win], [r["thrust"] for r in win], pre))
    cmds = [c for c in _window_cmd(topics["/command"], res.engage_t) if c.get("thrust_n") is not None]
    if cmds:
        out.update(_limit_violations("cmd", [c["t"] for c in cmds], [c["thrust_n"] for c in cmds], pre))
    out.update(range_losses(topics["/range"], win, res.engage_t))
    out.update(
        plan_hold_n=sum(1 for p in plans if p.get("speed_ref") == 0.0), failsafe=failsafe_of(res.status)
    )
    return out


def failsafe_of(status: str) -> str | None:
    """The safety's reason when a flight ended in a failsafe (``failsafe: ... (terrain_failsafe)``)."""
    if not status.startswith("failsafe"):
        return None
    return status[status.rfind("(") + 1 : status.rfind(")")] if status.endswith(")") else "failsafe"


def range_losses(ranges: Sequence[dict], truth: Sequence[dict], t_from: float | None) -> dict:
    """Rangefinder answers without a return (out of range) over the flight window, and where the first
    was: the vehicle's x and altitude then (truth), with the sensor's maximum range."""
    if not truth:
        return {}
    t_end = truth[-1]["t"]
    win = [r for r in _window_cmd(ranges, t_from) if r.get("t", math.inf) <= t_end]
    lost = [r for r in win if r.get("distance_m") is None]
    out = {
        "range_n": len(win),
        "range_lost_n": len(lost),
        "range_max_m": win[0].get("max_m") if win else None,
    }
    if lost:
        ts = [r["t"] for r in truth]
        at = truth[min(bisect.bisect_left(ts, lost[0]["t"]), len(truth) - 1)]
        out.update(range_lost_x=at["x"], range_lost_alt=at["alt"], range_lost_clearance=at["clearance"])
    return out


def _window_cmd(cmds, t_from):
    return [c for c in cmds if t_from is None or c.get("t", -math.inf) >= t_from]


def oracle_bounds(setup: Setup, terrains: Sequence[str]) -> dict[tuple[str, bool], dict]:
    from tools.oracle import oracle

    out = {}
    for ter in terrains:
        for lim in LIMITS:
            r = oracle(
                ter,
                setup.preset,
                setup.clearance_m,
                setup.speed_mps,
                setup.distance_m,
                SAMPLE_DT,
                setup.seed,
                # without constraints the SITL plant applies any thrust (--no-thrust-limits), like the
                # thesis's model: the bound drops them too
                thrust_limits=lim,
            )
            out[(ter, lim)] = {
                "terrain": ter,
                "thrust_limits": lim,
                "rms_err": r.rms_err,
                "rss_err": r.rss_err,
                "min_clear": r.min_clear,
                "max_err": r.max_err,
                "energy": r.energy,
                "energy2": r.metrics["energy2"],
                "sat_frac": r.sat_frac,
                "solve_s": r.solve_s,
            }
    return out


def run(
    quick: bool = False,
    jobs: int | None = None,
    out: str | Path | None = None,
    doc: str | Path | None = None,
    flights_dir: str | Path = FLIGHTS_DIR,
    setup: Setup | None = None,
    terrains=TERRAINS,
    angles=ANGLES,
    progress: bool | None = None,
    command: str | None = None,
    figs: bool = True,
    from_json: str | Path | None = None,
) -> dict:
    """Fly the set (or, with ``from_json``, re-render from a previous results.json) and write it all.

    ``out``/``doc``: see ``outputs`` (defaults: docs/ for a full run, out/thesis/ for ``quick``);
    ``progress``: a bar on stderr (``None``: when stderr is a terminal)."""
    setup = setup or Setup()
    out, doc = outputs(quick, out, doc)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    jobs = jobs or os.cpu_count() or 1
    if from_json is not None:
        old = json.loads(Path(from_json).read_text())
        rows, wall, jobs = old["flights"], float(old["wall_s"]), int(old["jobs"])
        command = command or old.get("command")
        setup = Setup(**old["setup"])
    else:
        scns = longest_first(
            unique_scenarios(flight_set(setup, quick, terrains, angles) + noise_set(setup, terrains, quick))
        )
        rows = run_sweep(
            scns,
            functools.partial(table_flight, out_dir=str(flights_dir)),
            jobs=jobs,
            progress=progress,
            label="thesis flights",
        )
        wall = time.perf_counter() - t0
    used = sorted({r["terrain"] for r in rows}, key=TERRAINS.index)
    orc = oracle_bounds(setup, used)
    main_rows, noisy_rows = split_noise(rows, setup)
    res = Results(main_rows, orc)
    noisy = Results(noisy_rows, orc)
    write_rows(rows, out / "flights.csv", None)
    fig_list = figures(res, out, setup) if figs else []
    command = command or "python -m tools.thesis" + (" --quick" if quick else "")
    payload = {
        "command": command,
        "wall_s": wall,
        "jobs": jobs,
        "setup": dataclasses.asdict(setup),
        "flights": rows,
        "oracle": list(orc.values()),
        "orderings": compare_orderings(res),
        "noise_m": NOISE_M,
        "controllers": {t: controller_rows(res, t) for t in res.terrains()},
        "thesis": {
            k: {
                "caption": t.caption,
                "terrain": t.terrain,
                "thrust_limits": t.thrust_limits,
                "values": {str(a): v for a, v in t.values.items()},
            }
            for k, t in tn.TABLES.items()
        },
    }
    (out / "results.json").write_text(json.dumps(payload, indent=1, default=str) + "\n")
    md = None
    if doc is not None:
        doc.parent.mkdir(parents=True, exist_ok=True)
        md = report(res, setup, command, wall, fig_list, doc, jobs, noisy)
        doc.write_text(md + "\n")
    return {
        "results": res,
        "payload": payload,
        "markdown": md,
        "console": console_tables(res),
        "out": out,
        "doc": doc,
        "wall_s": wall,
    }
