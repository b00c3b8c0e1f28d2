"""Reproduce the thesis's Tables 3.2, 3.3, 5.1-5.5 and the controller comparison (Figs. 4.4-4.6).

    python -m tools.thesis_tables [--quick] [--jobs N] [--out docs/results] [--doc docs/results.md]

Every flight goes through ``tools.fly.fly`` (SITL + companion over in-memory MAVLink). For each
terrain x beam angle x planner x {without, with} input constraints it records the planner's
``plan_rms``/``plan_rss`` (the planned ``alt_ref`` at the vehicle's ``x`` against ``h(x) + c*``,
from the companion's ``/plan`` topic) and the flight metrics of docs/design.md §6; then the controller
comparison (pid with/without thrust limits, lqi, mpc on the gaussian plan at the thesis's angle),
our methods (qp + pid, qp + mpc) as extra columns, and the oracle ratio ``rms_err / oracle rms``.
Writes ``flights.csv``, ``results.json``, figures (PNG) into ``--out`` and the report ``--doc``.

The thesis states no unit for its table values (docs/design.md §6): tables show our root-sum-square at
the thesis's 100 Hz sampling beside the thesis's numbers; compare orderings and ratios.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import logging
import math
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from tools import thesis_numbers as tn
from tools.fly import BEST_METHOD, THESIS_METHOD, Scenario
from tools.metrics import failed as failure_of
from tools.metrics import plan_metrics
from tools.sweep import run_sweep, write_rows

log = logging.getLogger(__name__)

TERRAINS = ("step", "trapezoid", "ramp", "sine", "step_sine", "double_step")
ANGLES = (50.0, 45.0, 35.0, 25.0, 15.0, 10.0)
PLANNERS = ("linear", "cubic", "gaussian")  # plus "none" at angle 0 (the thesis's vertical sensor)
LIMITS = (False, True)
SAMPLE_DT = 0.01  # s: the thesis's simulation step, at which its root-sum-squares were taken
DU_MAX = 3.0  # N per 0.01 s step: the MPC's rate constraint (B.2 dumax_)
TERRAIN_TITLES = {
    "step": "step (Ch. 3)",
    "trapezoid": "trapezoid",
    "ramp": "ramp",
    "sine": "sinusoidal",
    "step_sine": "combined 1 (step + sine)",
    "double_step": "combined 2 (double step)",
}


@dataclasses.dataclass(frozen=True)
class Setup:
    """What every flight of the tables shares (thesis defaults)."""

    preset: str = "thesis"
    clearance_m: float = 40.0
    speed_mps: float = 10.0
    distance_m: float = 110.0
    # the thesis GUI's default FilterMode = 1 "Ideal Case" (B.1 GUIProp.FilterMode): no sensor noise
    noise: str = "none"
    noise_m: float = 0.5
    filter: str = "none"  # the thesis "low pass" is a no-op (docs/design.md §4): "none" replicates it
    seed: int = 0
    start: str = "airborne"  # the thesis flies from x = 0 already at c* and speed (B.1 Xp(6), Xp(10))
    log_messages: bool = False  # no per-message MAVLink log: the tables need /plan, /command, /truth only
    truth_rate_hz: float = 100.0  # Hz: the thesis's sampling (0.01 s), at which its tables were taken
    # the thesis's PID/LQI/MPC fly its vehicle's whole 0-100 N (no anti-windup for a narrower band): the
    # reproduction flies them so; the companion's default bounds thrust around hover ([safety])
    bounded_authority: bool = False

    def scenario(self, **kw) -> Scenario:
        base = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        return Scenario(mode="attitude", **{**base, **kw})


# ------------------------------------------------------------------ the flight set


def flight_set(
    setup: Setup, quick: bool = False, terrains=TERRAINS, angles=ANGLES
) -> list[tuple[str, Scenario]]:
    """(role, scenario) pairs; a scenario flown for several roles appears once per role."""
    if quick:
        terrains, angles, planners = ("step",), (45.0,), ("gaussian",)
    else:
        planners = PLANNERS
    out: list[tuple[str, Scenario]] = []
    for ter in terrains:
        for lim in LIMITS:
            for ang in angles:
                for pl in planners:
                    out.append(
                        (
                            "table",
                            setup.scenario(
                                terrain=ter, planner=pl, controller="pid", tilt_deg=ang, thrust_limits=lim
                            ),
                        )
                    )
                if not quick or ang == 45.0:
                    out.append(
                        (
                            "ours",
                            setup.scenario(
                                terrain=ter, planner="qp", controller="pid", tilt_deg=ang, thrust_limits=lim
                            ),
                        )
                    )
                # MPC's input constraints are part of the method: fly it once, with them on
                if lim:
                    out.append(
                        (
                            "ours",
                            setup.scenario(
                                terrain=ter,
                                planner=BEST_METHOD[0],
                                controller=BEST_METHOD[1],
                                tilt_deg=ang,
                                thrust_limits=True,
                            ),
                        )
                    )
            out.append(
                (
                    "table",
                    setup.scenario(
                        terrain=ter, planner="none", controller="pid", tilt_deg=0.0, thrust_limits=lim
                    ),
                )
            )
        ang = tn.CONTROLLER_COMPARISON_ANGLE.get(ter, 45.0)
        if ang not in angles:
            ang = angles[0]
        for ctl, lim in (("pid", False), ("pid", True), ("lqi", True), ("mpc", True)):
            out.append(
                (
                    "controllers",
                    setup.scenario(
                        terrain=ter, planner=THESIS_METHOD[0], controller=ctl, tilt_deg=ang, thrust_limits=lim
                    ),
                )
            )
    return out


NOISE_ANGLE = 45.0  # deg: the noise-sensitivity table flies the thesis's usual angle
NOISE_M = 0.5  # m: the thesis's rangefinder noise (uniform +-0.5 m, B.1 FilterMode 2)


def noise_set(setup: Setup, terrains=TERRAINS, quick: bool = False) -> list[tuple[str, Scenario]]:
    """The noise-sensitivity flights: the 45° methods again with uniform ±NOISE_M m rangefinder noise."""
    planners = ("gaussian",) if quick else PLANNERS
    noisy = dataclasses.replace(setup, noise="uniform", noise_m=NOISE_M)
    out = []
    for ter in ("step",) if quick else terrains:
        for lim in LIMITS:
            for pl in (*planners, "none", "qp"):
                ang = 0.0 if pl == "none" else NOISE_ANGLE
                out.append(
                    ("noise", noisy.scenario(terrain=ter, planner=pl, controller="pid", tilt_deg=ang,
                                             thrust_limits=lim))
                )  # fmt: skip
            if lim:
                out.append(
                    ("noise", noisy.scenario(terrain=ter, planner=BEST_METHOD[0], controller=BEST_METHOD[1],
                                             tilt_deg=NOISE_ANGLE, thrust_limits=True))
                )  # fmt: skip
    return out


def noise_table(clean: Results, noisy: Results) -> str:
    """rms clearance error noise-free -> with ±0.5 m noise, per terrain and method (45°, limits on/off)."""
    methods = [(p, "pid") for p in (*PLANNERS, "none", "qp")] + [BEST_METHOD]
    head = ["terrain", "limits"] + [f"{p}+{c}" for p, c in methods]
    lines = ["| " + " | ".join(head) + " |", "|---|---|" + "---:|" * len(methods)]
    for ter in noisy.terrains():
        for lim in LIMITS:
            cells = [ter, "on" if lim else "off"]
            for p, c in methods:
                ang = 0.0 if p == "none" else NOISE_ANGLE
                a, b = clean.val("rms_err", ter, p, c, ang, lim), noisy.val("rms_err", ter, p, c, ang, lim)
                if not math.isfinite(b):
                    cells.append("—")
                    continue
                cells.append(f"{_f(a)} → {_f(b)} (×{_f(b / a if a > 0 else math.nan, 1)})")
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def unique_scenarios(pairs: Sequence[tuple[str, Scenario]]) -> list[Scenario]:
    seen: dict[Scenario, None] = {}
    for _, s in pairs:
        seen.setdefault(s, None)
    return list(seen)


# relative wall cost of a flight per method (measured): the sweep starts the longest first, so no worker
# is left with a long flight at the end while the other idles
_COST = {("qp", "mpc"): 3.8, ("qp", "pid"): 2.3, ("cubic", "pid"): 1.6, ("linear", "pid"): 1.5}


def longest_first(scns: Sequence[Scenario]) -> list[Scenario]:
    return sorted(scns, key=lambda s: -_COST.get((s.planner, s.controller), 1.2))


# ------------------------------------------------------------------ one flight -> one row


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


def table_flight(scn: Scenario, out_dir: str = "out/thesis_tables/flights") -> dict:
    """Fly one scenario -> flight metrics + plan metrics + constraint violations (one table row)."""
    from sitl.dynamics import load_preset
    from sitl.terrain import make_terrain
    from tools.fly import fly

    # one pass over each log: /events, /plan and /command together, /truth once (decoding dominates)
    res = fly(scn, out_dir=out_dir, companion_topics=("/plan", "/command"), until="holding")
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
        v = violations(
            np.array([r["t"] for r in win], float),
            np.array([r["thrust"] for r in win], float),
            pre.thrust_min_n,
            pre.thrust_max_n,
        )
        out.update({f"truth_{k}": val for k, val in v.items()})
    cmds = [c for c in _window_cmd(topics["/command"], res.engage_t) if c.get("thrust_n") is not None]
    if cmds:
        v = violations(
            np.array([c["t"] for c in cmds], float),
            np.array([c["thrust_n"] for c in cmds], float),
            pre.thrust_min_n,
            pre.thrust_max_n,
        )
        out.update({f"cmd_{k}": val for k, val in v.items()})
    return out


def _window_cmd(cmds, t_from):
    return [c for c in cmds if t_from is None or c.get("t", -math.inf) >= t_from]


# ------------------------------------------------------------------ oracle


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


# ------------------------------------------------------------------ tables


def _f(v, nd=2) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    return f"{v:.{nd}f}"


class Results:
    """Index of flight rows by (terrain, planner, controller, angle, limits)."""

    def __init__(self, rows: Sequence[dict], oracle: dict):
        self.rows = list(rows)
        self.oracle = oracle
        self._by = {
            (r["terrain"], r["planner"], r["controller"], float(r["tilt_deg"]), bool(r["thrust_limits"])): r
            for r in rows
        }

    def get(self, terrain, planner, controller, angle, limits) -> dict | None:
        if planner == "none":
            angle = 0.0
        r = self._by.get((terrain, planner, controller, float(angle), bool(limits)))
        return r if r is not None and not r.get("error") else None

    def val(self, key, *k) -> float:
        r = self.get(*k)
        v = None if r is None else r.get(key)
        return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else math.nan

    def ratio(self, terrain, planner, controller, angle, limits) -> float:
        o = self.oracle.get((terrain, bool(limits)))
        v = self.val("rms_err", terrain, planner, controller, angle, limits)
        return v / o["rms_err"] if o and o["rms_err"] > 0 else math.nan

    def terrains(self):
        return [t for t in TERRAINS if any(r["terrain"] == t for r in self.rows)]

    def angles(self, terrain):
        return sorted(
            {float(r["tilt_deg"]) for r in self.rows if r["terrain"] == terrain and r["tilt_deg"] > 0},
            reverse=True,
        )


def _lim_word(lim: bool) -> str:
    return "with input constraints" if lim else "without input constraints"


def planner_table(res: Results, terrain: str, lim: bool, thesis: tn.ThesisTable | None) -> str:
    """Thesis layout: rows = beam angle, columns = planners; ours (plan_rss) | thesis side by side."""
    cols = [*PLANNERS, "none"]
    head = ["Angle (deg)"]
    for p in cols:
        head += [f"{tn.COLUMN_TITLES[p]} ours", "thesis"] if thesis else [f"{tn.COLUMN_TITLES[p]} ours"]
    head += ["qp (ours) plan"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---:|" * len(head)]
    for i, ang in enumerate(res.angles(terrain)):
        cells = [f"{ang:g}"]
        for p in cols:
            show = p != "none" or i == 0
            cells.append(_f(res.val("plan_rss", terrain, p, "pid", ang, lim)) if show else "")
            if thesis:
                tv = thesis.value(p, ang) if show else None
                cells.append(_f(tv, 4) if tv is not None else ("—" if show else ""))
        cells.append(_f(res.val("plan_rss", terrain, "qp", "pid", ang, lim)))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def flight_table(res: Results, terrain: str, lim: bool) -> str:
    """Flown clearance error per planner and angle: rms_err [m] (x oracle), min clearance."""
    cols = [(p, "pid") for p in (*PLANNERS, "none")] + [("qp", "pid")] + ([BEST_METHOD] if lim else [])
    head = ["Angle (deg)"] + [f"{p}+{c} rms [m] (×oracle) / min clear" for p, c in cols]
    lines = ["| " + " | ".join(head) + " |", "|" + "---:|" * len(head)]
    for i, ang in enumerate(res.angles(terrain)):
        cells = [f"{ang:g}"]
        for p, c in cols:
            if p == "none" and i > 0:
                cells.append("")
                continue
            r = res.get(terrain, p, c, ang, lim)
            if r is None:
                cells.append("—")
                continue
            why = failure_of(r)  # not completed / ground contact: the cell says so, not only a number
            mark = f" **FAILED: {why}**" if why else ""
            cells.append(
                f"{_f(r['rms_err'])} (×{_f(res.ratio(terrain, p, c, ang, lim), 1)}) / "
                f"{_f(r['min_clear'], 1)}{mark}"
            )
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def controller_rows(res: Results, terrain: str) -> list[dict]:
    ang = float(tn.CONTROLLER_COMPARISON_ANGLE.get(terrain, 45.0))
    if ang not in res.angles(terrain) and res.angles(terrain):
        ang = res.angles(terrain)[0]
    setups = [
        ("pid, no thrust limits", "gaussian", "pid", False),
        ("pid, thrust limits", "gaussian", "pid", True),
        ("lqi", "gaussian", "lqi", True),
        ("mpc", "gaussian", "mpc", True),
        ("qp + pid (ours)", "qp", "pid", True),
        ("qp + mpc (ours)", "qp", "mpc", True),
    ]
    out = []
    for label, p, c, lim in setups:
        r = res.get(terrain, p, c, ang, lim)
        if r is None:
            continue
        out.append(
            {
                "label": label,
                "terrain": terrain,
                "angle": ang,
                "planner": p,
                "controller": c,
                "limits": lim,
                "ratio": res.ratio(terrain, p, c, ang, lim),
                **r,
            }
        )
    return out


def controller_table(rows: Sequence[dict]) -> str:
    head = [
        "controller",
        "rms_err [m]",
        "×oracle",
        "rss_err@100Hz",
        "max_err [m]",
        "min_clear [m]",
        "∫U dt [N s]",
        "∫U² dt [N² s]",
        "sat_frac",
        "cmd outside 0..100",
        "cmd |dU|>3 steps",
        "applied |dU|>3 steps",
    ]
    lines = ["| " + " | ".join(head) + " |", "|---|" + "---:|" * (len(head) - 1)]
    for r in rows:
        cells = [
            r["label"],
            _f(r.get("rms_err")),
            _f(r.get("ratio"), 1),
            _f(r.get("rss_err"), 1),
            _f(r.get("max_err")),
            _f(r.get("min_clear"), 1),
            _f(r.get("energy"), 1),
            _f(r.get("energy2"), 0),
            _f(r.get("sat_frac"), 3),
            _f(r.get("cmd_outside")),
            _f(r.get("cmd_du_over")),
            _f(r.get("truth_du_over")),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def oracle_table(res: Results) -> str:
    head = [
        "terrain",
        "limits",
        "oracle rms [m]",
        "oracle rss@100Hz",
        "oracle min clear [m]",
        "thesis method (gaussian+pid 45°) rms / ×oracle",
        "best of ours rms / ×oracle",
    ]
    lines = ["| " + " | ".join(head) + " |", "|---|---|" + "---:|" * (len(head) - 2)]
    for ter in res.terrains():
        for lim in LIMITS:
            o = res.oracle.get((ter, lim))
            if o is None:
                continue
            th = res.val("rms_err", ter, *THESIS_METHOD, 45.0, lim)
            ours = [
                (res.val("rms_err", ter, p, c, 45.0, lim), f"{p}+{c}")
                for p, c in (("qp", "pid"), BEST_METHOD)
            ]
            ours = [x for x in ours if math.isfinite(x[0])]
            best = min(ours) if ours else (math.nan, "—")
            lines.append(
                "| "
                + " | ".join(
                    [
                        ter,
                        "on" if lim else "off",
                        _f(o["rms_err"], 3),
                        _f(o["rss_err"], 1),
                        _f(o["min_clear"], 1),
                        f"{_f(th)} / ×{_f(th / o['rms_err'], 1)}",
                        f"{best[1]} {_f(best[0])} / ×{_f(best[0] / o['rms_err'], 1)}",
                    ]
                )
                + " |"
            )
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------ comparisons and findings


def _order(values: dict[str, float]) -> list[str]:
    return [k for k, v in sorted(values.items(), key=lambda kv: kv[1]) if math.isfinite(v)]


def _pairwise_agreement(a: dict[str, float], b: dict[str, float]) -> tuple[int, int]:
    keys = [k for k in a if k in b and math.isfinite(a[k]) and math.isfinite(b[k])]
    agree = total = 0
    for i, k1 in enumerate(keys):
        for k2 in keys[i + 1 :]:
            total += 1
            agree += (a[k1] - a[k2]) * (b[k1] - b[k2]) > 0
    return agree, total


def _spearman(x: Sequence[float], y: Sequence[float]) -> float:
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 3:
        return math.nan
    rx, ry = np.argsort(np.argsort(x[ok])), np.argsort(np.argsort(y[ok]))
    if np.std(rx) == 0 or np.std(ry) == 0:
        return math.nan
    return float(np.corrcoef(rx, ry)[0, 1])


def compare_orderings(res: Results) -> list[dict]:
    """Per thesis table and angle: the thesis's order of planners vs ours (plan_rss)."""
    out = []
    for table in tn.TABLES.values():
        ter = table.terrain
        if ter not in res.terrains():
            continue
        for lim in [table.thrust_limits] if table.thrust_limits is not None else list(LIMITS):
            for ang in table.angles:
                if ang not in res.angles(ter):
                    continue
                th = {p: table.value(p, ang) for p in (*PLANNERS, "none")}
                th = {p: float(v) for p, v in th.items() if v is not None}
                ours = {p: res.val("plan_rss", ter, p, "pid", ang, lim) for p in th}
                agree, total = _pairwise_agreement(th, ours)
                out.append(
                    {
                        "table": table.number,
                        "terrain": ter,
                        "limits": lim,
                        "angle": ang,
                        "thesis_order": _order(th),
                        "our_order": _order(ours),
                        "same_order": _order(th) == _order(ours) and len(_order(ours)) == len(th),
                        "pairs_agree": agree,
                        "pairs": total,
                        "thesis_ratio_to_gaussian": {p: th[p] / th["gaussian"] for p in th},
                        "our_ratio_to_gaussian": {p: ours[p] / ours["gaussian"] for p in ours},
                    }
                )
    return out


ANGLE_CLAIMS = {  # the thesis's stated angle trend of the planning error (§3.6.1, §5.3.3, §5.3.4)
    "step": -1,  # "decreasing errors ... proportional to the increasing angle"
    "sine": +1,  # "proportional to the decrease in the angle"
    "step_sine": +1,
}


def findings(res: Results, orderings: list[dict], ctl: dict[str, list[dict]]) -> list[str]:
    """Plain statements generated from the numbers (no hand-written conclusions)."""
    out: list[str] = []
    # 1. planner orderings vs the thesis
    for table in tn.TABLES.values():
        rows = [o for o in orderings if o["table"] == table.number]
        if not rows:
            continue
        for lim in sorted({o["limits"] for o in rows}):
            rs = [o for o in rows if o["limits"] == lim]
            same = sum(o["same_order"] for o in rs)
            agree = sum(o["pairs_agree"] for o in rs)
            pairs = sum(o["pairs"] for o in rs)
            r45 = next((o for o in rs if o["angle"] == 45.0), rs[0])
            verdict = (
                "reproduces"
                if same == len(rs)
                else ("partly reproduces" if agree > pairs / 2 else "does not reproduce")
            )
            out.append(
                f"Table {table.number} ({table.terrain}, ours {_lim_word(lim)}): our planner ranking "
                f"{verdict} the thesis's — same full order at {same}/{len(rs)} angles, {agree}/{pairs} "
                "planner "
                f"pairs ordered alike. At {r45['angle']:g}°: thesis {' < '.join(r45['thesis_order'])}; "
                f"ours {' < '.join(r45['our_order']) or '—'}."
            )
    # 2. angle trends
    for ter, sign in ANGLE_CLAIMS.items():
        if ter not in res.terrains():
            continue
        angs = res.angles(ter)
        for lim in LIMITS:
            rho = _spearman(angs, [res.val("plan_rss", ter, "gaussian", "pid", a, lim) for a in angs])
            if not math.isfinite(rho):
                continue
            claim = "shrink" if sign < 0 else "grow"
            holds = rho * sign > 0.3
            th = next((t for t in tn.tables_for_terrain(ter) if t.thrust_limits in (lim, None)), None)
            th_rho = _spearman(th.angles, [th.value("gaussian", a) for a in th.angles]) if th else math.nan
            out.append(
                f"Angle trend on {ter} ({_lim_word(lim)}): the thesis says the planning error should {claim} "
                f"with a larger beam angle; our gaussian plan_rss has Spearman ρ = {rho:+.2f} with the angle "
                f"→ the claim {'holds' if holds else 'does not hold'} here (the thesis's own gaussian "
                "column: "
                f"ρ = {th_rho:+.2f})."
            )
    # 3. look-ahead vs the vertical sensor, flown
    for lim in LIMITS:
        wins, total = [], 0
        for ter in res.terrains():
            g = res.val("rms_err", ter, "gaussian", "pid", 45.0, lim)
            v = res.val("rms_err", ter, "none", "pid", 0.0, lim)
            if math.isfinite(g) and math.isfinite(v):
                total += 1
                if g < v:
                    wins.append(ter)
        if total:
            out.append(
                f"Flown ({_lim_word(lim)}): the look-ahead gaussian+pid at 45° has a smaller rms clearance "
                f"error than the vertical sensor on {len(wins)}/{total} terrains"
                f"{' (' + ', '.join(wins) + ')' if wins else ''}."
            )
    # 4. controller claims (Figs. 4.4-4.6)
    for ter, rows in ctl.items():
        by = {r["label"]: r for r in rows}
        free, lim_pid = by.get("pid, no thrust limits"), by.get("pid, thrust limits")
        lqi, mpc = by.get("lqi"), by.get("mpc")
        if free and lim_pid and math.isclose(free["rms_err"], lim_pid["rms_err"], rel_tol=1e-9):
            out.append(
                f"Controllers on {ter}: PID with and without thrust limits fly identically (rms "
                f"{_f(free['rms_err'])} m, ∫U² {_f(free['energy2'], 0)}): its unlimited commands leave "
                f"0..100 N at {_f(free.get('cmd_outside'))} steps, but the thrust that reaches the plant "
                f"stays in {_f(free.get('truth_u_min'), 1)}..{_f(free.get('truth_u_max'), 1)} N — the "
                "companion's SET_ATTITUDE_TARGET encoder clamps the normalised thrust to 0..1 (as any "
                "autopilot does), so the SITL's unclamped research plant never sees them and Fig. 4.4's "
                "better-but-costlier unconstrained PID is not reproduced over MAVLink."
            )
            free = None
        if free and lim_pid:
            better = free["rms_err"] < lim_pid["rms_err"]
            more = free["energy2"] > lim_pid["energy2"]
            out.append(
                f"Controllers on {ter}: PID without limits tracks {'better' if better else 'worse'} "
                "than with "
                f"limits ({_f(free['rms_err'])} vs {_f(lim_pid['rms_err'])} m) and uses "
                f"{'more' if more else 'less'} ∫U² ({_f(free['energy2'], 0)} vs {_f(lim_pid['energy2'], 0)}) "
                f"→ Fig. 4.4's claim {'holds' if better and more else 'does not hold'}; its commands leave "
                f"0..100 N at {_f(free.get('cmd_outside'))} steps."
            )
        limited = [r for r in (lim_pid, lqi, mpc) if r]
        if mpc and len(limited) > 1:
            best = min(limited, key=lambda r: r["rms_err"])
            out.append(
                f"Controllers on {ter}: among the thrust-limited thesis controllers the smallest rms "
                "error is "
                f"{best['label']} ({_f(best['rms_err'])} m; mpc {_f(mpc['rms_err'])} m) → the claim 'MPC is "
                f"best' {'holds' if best is mpc else 'does not hold'}."
            )
        for r in (lqi, mpc):
            if r and r.get("cmd_outside") is not None:
                ok = r["cmd_outside"] == 0
                out.append(
                    f"Controllers on {ter}: {r['label']} commands stay within 0..100 N: "
                    f"{'yes' if ok else 'no (' + str(r['cmd_outside']) + ' samples outside)'}; "
                    f"|dU| > 3 N per step at {_f(r.get('cmd_du_over'))} steps."
                )
    # 5. oracle
    for ter in res.terrains():
        o = res.oracle.get((ter, True))
        if not o:
            continue
        cands = {
            f"{p}+{c}": res.val("rms_err", ter, p, c, 45.0, True)
            for p, c in (THESIS_METHOD, ("qp", "pid"), BEST_METHOD)
        }
        cands = {k: v for k, v in cands.items() if math.isfinite(v)}
        if cands:
            best = min(cands, key=cands.get)
            below = [k for k, v in cands.items() if v < o["rms_err"]]
            out.append(
                f"Oracle on {ter} (limits on, 45°): lower bound {o['rms_err']:.3f} m; best flown {best} "
                f"{cands[best]:.3f} m = ×{cands[best] / o['rms_err']:.1f} the bound"
                + (
                    f"; BELOW the bound: {', '.join(below)} (the bound's model differs from the flight)"
                    if below
                    else ""
                )
                + "."
            )
    return out


# ------------------------------------------------------------------ figures and report


def figures(res: Results, fig_dir: Path, setup: Setup) -> list[tuple[str, Path]]:
    from tools.plot import flight_figure, load_companion, load_truth

    out = []
    lims = (0.0, 100.0)
    try:
        from sitl.dynamics import load_preset

        p = load_preset(setup.preset)
        lims = (p.thrust_min_n, p.thrust_max_n)
    except Exception:  # noqa: BLE001 - figures keep the thesis limits if the preset cannot be read
        pass
    for ter in res.terrains():
        picks = [
            (f"{THESIS_METHOD[0]}+{THESIS_METHOD[1]} 45°", res.get(ter, *THESIS_METHOD, 45.0, True)),
            ("vertical sensor + pid", res.get(ter, "none", "pid", 0.0, True)),
            (f"{BEST_METHOD[0]}+{BEST_METHOD[1]} 45°", res.get(ter, *BEST_METHOD, 45.0, True)),
        ]
        picks = [(lab, r) for lab, r in picks if r is not None]
        if not picks:
            continue
        try:
            truths = [load_truth(r["truth_log"]) for _, r in picks]
            comp = load_companion(picks[0][1]["companion_log"])
            path = flight_figure(
                truths,
                [lab for lab, _ in picks],
                comp,
                setup.clearance_m,
                lims,
                f"{TERRAIN_TITLES.get(ter, ter)}: thesis method vs vertical sensor vs ours "
                f"(input constraints on)",
                fig_dir / f"{ter}.png",
            )
            out.append((f"{ter}: flights", path))
        except (OSError, ValueError, KeyError) as e:
            log.warning("figure for %s failed: %s", ter, e)
    for ter in res.terrains():
        rows = controller_rows(res, ter)
        if not rows:
            continue
        try:
            truths = [load_truth(r["truth_log"]) for r in rows[:4]]
            path = flight_figure(
                truths,
                [r["label"] for r in rows[:4]],
                None,
                setup.clearance_m,
                lims,
                f"{TERRAIN_TITLES.get(ter, ter)}: controllers on the gaussian {rows[0]['angle']:g}° "
                "plan (Figs. 4.4-4.6)",
                fig_dir / f"controllers-{ter}.png",
            )
            out.append((f"{ter}: controllers", path))
        except (OSError, ValueError, KeyError) as e:
            log.warning("controller figure for %s failed: %s", ter, e)
        if ter == "step" or len(out) > 20:
            break
    return out


def split_noise(rows: Sequence[dict], setup: Setup) -> tuple[list[dict], list[dict]]:
    """(the tables' rows at the setup's noise, the noise-sensitivity rows)."""
    same = [r for r in rows if r.get("noise", setup.noise) == setup.noise]
    return same, [r for r in rows if r.get("noise", setup.noise) != setup.noise]


def noise_findings(clean: Results, noisy: Results) -> list[str]:
    out = []
    for lim in LIMITS:
        f = {}
        for p, c in [(p, "pid") for p in (*PLANNERS, "none", "qp")] + [BEST_METHOD]:
            ang = 0.0 if p == "none" else NOISE_ANGLE
            ratios = [
                noisy.val("rms_err", t, p, c, ang, lim) / clean.val("rms_err", t, p, c, ang, lim)
                for t in noisy.terrains()
            ]
            ratios = [x for x in ratios if math.isfinite(x)]
            if ratios:
                f[f"{p}+{c}"] = float(np.median(ratios))
        if f:
            worst, least = max(f, key=f.get), min(f, key=f.get)
            out.append(
                f"Noise ({_lim_word(lim)}, ±{NOISE_M:g} m uniform, {NOISE_ANGLE:g}°): the median over "
                f"terrains of rms(noisy) / rms(noise-free) is ×{f[least]:.1f} for {least} (least) to "
                f"×{f[worst]:.1f} for {worst} (most); "
                + ", ".join(f"{k} ×{v:.1f}" for k, v in f.items())
                + "."
            )
    return out


def report(
    res: Results,
    setup: Setup,
    command: str,
    wall_s: float,
    figs: list[tuple[str, Path]],
    doc_path: Path,
    jobs: int,
    noisy: Results | None = None,
) -> str:
    orderings = compare_orderings(res)
    noisy = noisy if noisy is not None else Results([], res.oracle)
    unclamped = [
        r
        for r in res.rows
        if not r.get("thrust_limits")
        and (r.get("truth_u_min", 0.0) < 0.0 or r.get("truth_u_max", 0.0) > 100.0)
    ]
    free_rows = [r for r in res.rows if not r.get("thrust_limits") and not r.get("error")]
    ctl = {ter: controller_rows(res, ter) for ter in res.terrains()}
    failed = [r for r in (*res.rows, *noisy.rows) if failure_of(r)]
    crashes = [
        r
        for r in (*res.rows, *noisy.rows)
        if not r.get("error") and (r.get("crash") or r.get("ground_contact"))
    ]
    L = [
        "# Results: the thesis's tables reproduced, with the oracle",
        "",
        "Generated by `tools/thesis_tables.py` — do not edit by hand. Regenerate with:",
        "",
        "```",
        command,
        "```",
        "",
        f"{len(res.rows) + len(noisy.rows)} flights ({len(failed)} failed, {len(crashes)} touched the "
        f"ground) in {wall_s:.0f} s wall on {jobs} worker processes.",
        "",
        "## Setup",
        "",
        f"Preset `{setup.preset}`, c* = {setup.clearance_m:g} m, {setup.speed_mps:g} m/s, "
        f"{setup.distance_m:g} m along track, seed {setup.seed}; controller pid (thesis Table 4.1) unless "
        "stated. "
        + (
            "Every flight starts as the thesis's (B.1: `Xp(6) = EleDes`, `Xp(10) = xdot_des`): at x = 0, "
            f"already at c* above the terrain and at {setup.speed_mps:g} m/s, level and trimmed (U = m g), "
            "armed in GUIDED (`sitl --start-airborne`); the companion engages at once, no take-off. "
            if setup.start == "airborne"
            else "Every flight takes off first and engages at rest over x = 0. "
        )
        + (
            "Rangefinder noise: none — the thesis GUI's default `FilterMode = 1` 'Ideal Case' (B.1), so "
            "its tables were most likely flown noise-free; the noise-sensitivity table below repeats the "
            f"45° methods at the thesis's ±{NOISE_M:g} m. "
            if setup.noise == "none"
            else f"Rangefinder noise {setup.noise} ±{setup.noise_m:g} m. "
        )
        + f"Filter `{setup.filter}` (the thesis low-pass is a no-op). "
        "'Without input constraints' = the controller ignores the thrust limits (`thrust_limits=False`) "
        "and the SITL plant applies any thrust, negative included (`sitl --no-thrust-limits`, a research "
        "option: real motors and autopilots clamp; the oracle then drops the limits too). "
        + (
            f"The plant did apply thrust outside 0..100 N in {len(unclamped)}/{len(free_rows)} of those "
            "flights."
            if unclamped
            else (
                f"But in all {len(free_rows)} of those flights the applied thrust stayed within 0..100 N "
                "although the commands left it (`cmd outside`): the companion clamps SET_ATTITUDE_TARGET "
                "thrust to 0..1 before sending, so these flights are in effect constrained at the plant."
                if free_rows
                else ""
            )
        ),
        "",
        "**Units.** The thesis's table values have no unit; their size matches a root-*sum*-square over the "
        "~1100 samples of a flight at 0.01 s (docs/design.md §6). The *ours* columns are `plan_rss`: "
        "root-sum-square of the "
        "planned altitude `alt_ref` minus h(x) + c*, at 100 Hz, over the flight window. Compare "
        "orderings and "
        "ratios, not values.",
        "",
        "## Findings",
        "",
        *[f"- {s}" for s in findings(res, orderings, ctl)],
        *[f"- {s}" for s in noise_findings(res, noisy)],
        "",
        "## Planner tables (thesis Tables 3.2, 3.3, 5.1-5.5)",
        "",
    ]
    for ter in res.terrains():
        tables = tn.tables_for_terrain(ter)
        for lim in LIMITS:
            th = next((t for t in tables if t.thrust_limits in (lim, None)), None)
            cap = f"Table {th.number} — {th.caption}" if th else "no thesis table"
            L += [
                f"### {TERRAIN_TITLES.get(ter, ter)}, {_lim_word(lim)} (thesis: {cap})",
                "",
                planner_table(res, ter, lim, th),
                "",
            ]
            if th and th.thrust_limits is None:
                L += [
                    "(The thesis does not say whether Chapter 5 used input constraints; its numbers are "
                    "shown "
                    "beside both of ours.)",
                    "",
                ]
    L += [
        "## Ordering of planners: thesis vs ours (plan_rss)",
        "",
        "| table | ours | angle | thesis order | our order | pairs alike | thesis ratio cubic/gauss, "
        "linear/gauss | ours |",
        "|---|---|---:|---|---|---:|---|---|",
    ]
    for o in orderings:
        tr, orr = o["thesis_ratio_to_gaussian"], o["our_ratio_to_gaussian"]
        L.append(
            f"| {o['table']} | {'limits' if o['limits'] else 'no limits'} | {o['angle']:g} | "
            f"{' < '.join(o['thesis_order'])} | {' < '.join(o['our_order']) or '—'} | "
            f"{o['pairs_agree']}/{o['pairs']} | {_f(tr.get('cubic'))}, {_f(tr.get('linear'))} | "
            f"{_f(orr.get('cubic'))}, {_f(orr.get('linear'))} |"
        )
    L += ["", "## Flown clearance error (rms [m], ratio to the oracle, min clearance [m])", ""]
    for ter in res.terrains():
        for lim in LIMITS:
            L += [
                f"### {TERRAIN_TITLES.get(ter, ter)}, {_lim_word(lim)}",
                "",
                flight_table(res, ter, lim),
                "",
            ]
    L += [
        "## Controller comparison (thesis Figs. 4.4-4.6; Ch. 5 per-terrain comparisons)",
        "",
        "Gaussian plan at the thesis's angle for that terrain; `cmd` columns are the controller's commanded "
        "thrust (companion `/command`), `applied` is the SITL truth thrust after the plant's clamp, "
        "resampled at 0.01 s.",
        "",
    ]
    for ter, rows in ctl.items():
        if rows:
            L += [
                f"### {TERRAIN_TITLES.get(ter, ter)} ({rows[0]['angle']:g}°)",
                "",
                controller_table(rows),
                "",
            ]
    if noisy.rows:
        L += [
            f"## Noise sensitivity (uniform ±{NOISE_M:g} m, {NOISE_ANGLE:g}°; vertical sensor at 0°)",
            "",
            "rms clearance error [m] noise-free → with the thesis's rangefinder noise (× the noise-free "
            "value). The thesis PID differentiates the error (B.4), so noise that reaches the altitude "
            "reference or the measured clearance is amplified; how much reaches it depends on the planner.",
            "",
            noise_table(res, noisy),
            "",
        ]
    L += [
        "## The oracle (docs/design.md §6)",
        "",
        "One QP over the whole flight (`tools/oracle.py`): exact terrain, the thesis's linearised altitude "
        "dynamics (double integrator at 0.01 s, constant 10 m/s), the flights' thrust limits (none for the "
        "'without input constraints' rows), minimising the "
        "clearance error plus a 1e-4 (U - mg)² effort term. No causal method flying the same model can "
        "beat it; "
        "a ratio near 1 is at the physical limit.",
        "",
        oracle_table(res),
        "",
    ]
    if figs:
        L += ["## Figures", ""]
        for cap, p in figs:
            rel = os.path.relpath(p, doc_path.parent)
            L += [f"![{cap}]({rel})", ""]
    if failed:
        L += ["## Failed flights", ""]
        L += [
            f"- {r['terrain']} {r['planner']}+{r['controller']} {r['tilt_deg']:g}° "
            f"limits={r['thrust_limits']}: "
            f"{r['error']}"
            for r in failed[:40]
        ]
        L.append("")
    return "\n".join(L)


def console_tables(res: Results) -> str:
    parts = []
    for ter in res.terrains():
        for lim in LIMITS:
            th = next((t for t in tn.tables_for_terrain(ter) if t.thrust_limits in (lim, None)), None)
            parts += [
                f"## {ter}, {_lim_word(lim)}" + (f" (thesis Table {th.number})" if th else ""),
                planner_table(res, ter, lim, th),
            ]
    for ter in res.terrains():
        rows = controller_rows(res, ter)
        if rows:
            parts += [f"## controllers, {ter}", controller_table(rows)]
    parts += ["## oracle", oracle_table(res)]
    return "\n".join(parts)


# ------------------------------------------------------------------ CLI


def run(
    quick: bool = False,
    jobs: int | None = None,
    out: str | Path = "docs/results",
    doc: str | Path | None = "docs/results.md",
    flights_dir: str | Path = "out/thesis_tables/flights",
    setup: Setup | None = None,
    terrains=TERRAINS,
    angles=ANGLES,
    progress: bool = True,
    command: str | None = None,
    figs: bool = True,
    from_json: str | Path | None = None,
) -> dict:
    """Fly the set (or, with ``from_json``, re-render from a previous results.json) and write it all."""
    setup = setup or Setup()
    out = Path(out)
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
    command = command or "python -m tools.thesis_tables" + (" --quick" if quick else "")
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
        doc = Path(doc)
        doc.parent.mkdir(parents=True, exist_ok=True)
        md = report(res, setup, command, wall, fig_list, doc, jobs, noisy)
        doc.write_text(md + "\n")
    return {
        "results": res,
        "payload": payload,
        "markdown": md,
        "console": console_tables(res),
        "wall_s": wall,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tools.thesis_tables", description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--quick", action="store_true", help="a small subset (step, 45°, gaussian + vertical sensor)"
    )
    p.add_argument("--jobs", type=int, default=None, help="worker processes (default: all cores)")
    p.add_argument("--out", default="docs/results", help="folder for CSV, JSON and figures")
    p.add_argument("--doc", default="docs/results.md", help="the Markdown report ('' = none)")
    p.add_argument("--flights-dir", default="out/thesis_tables/flights", help="flight logs (MCAP)")
    p.add_argument("--terrains", nargs="+", default=list(TERRAINS), choices=TERRAINS)
    p.add_argument("--angles", nargs="+", type=float, default=list(ANGLES))
    p.add_argument("--filter", default=Setup.filter, help="companion range filter (default none = thesis)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-figures", action="store_true")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument(
        "--from-json", default=None, help="re-render tables and report from a results.json (no flights)"
    )
    a = p.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    cmd = (
        None
        if a.from_json
        else "python -m tools.thesis_tables " + " ".join(argv if argv is not None else sys.argv[1:])
    )
    try:
        r = run(
            a.quick,
            a.jobs,
            a.out,
            a.doc or None,
            a.flights_dir,
            Setup(filter=a.filter, seed=a.seed),
            tuple(a.terrains),
            tuple(a.angles),
            not a.no_progress,
            cmd.strip() if cmd else None,
            not a.no_figures,
            a.from_json,
        )
    except ImportError as e:
        print(f"tools.thesis_tables: {e}", file=sys.stderr)
        return 2
    print(r["console"])
    failed = [x for x in r["results"].rows if failure_of(x)]
    n = len(r["payload"]["flights"])
    for x in failed[:5]:
        print(
            f"failed: {x.get('terrain')} {x.get('planner')}+{x.get('controller')}: {failure_of(x)}",
            file=sys.stderr,
        )
    print(
        f"{n} flights, {len(failed)} failed, {r['wall_s']:.0f} s -> {a.out}",
        file=sys.stderr,
    )
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
