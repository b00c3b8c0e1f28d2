"""Plain statements generated from the numbers (no hand-written conclusions)."""

from __future__ import annotations

import math

import numpy as np

from tools import thesis_numbers as tn
from tools.fly import BEST_METHOD, THESIS_METHOD
from tools.thesis.experiments import LIMITS, NOISE_ANGLE, NOISE_M, PLANNERS
from tools.thesis.statistics import Results, spearman


def fmt(v, nd=2) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    return f"{v:.{nd}f}"


def lim_word(lim: bool) -> str:
    return "with input constraints" if lim else "without input constraints"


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
                f"Table {table.number} ({table.terrain}, ours {lim_word(lim)}): our planner ranking "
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
            rho = spearman(angs, [res.val("plan_rss", ter, "gaussian", "pid", a, lim) for a in angs])
            if not math.isfinite(rho):
                continue
            claim = "shrink" if sign < 0 else "grow"
            holds = rho * sign > 0.3
            th = next((t for t in tn.tables_for_terrain(ter) if t.thrust_limits in (lim, None)), None)
            th_rho = spearman(th.angles, [th.value("gaussian", a) for a in th.angles]) if th else math.nan
            out.append(
                f"Angle trend on {ter} ({lim_word(lim)}): the thesis says the planning error should {claim} "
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
                f"Flown ({lim_word(lim)}): the look-ahead gaussian+pid at 45° has a smaller rms clearance "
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
                f"{fmt(free['rms_err'])} m, ∫U² {fmt(free['energy2'], 0)}): its unlimited commands leave "
                f"0..100 N at {fmt(free.get('cmd_outside'))} steps, but the thrust that reaches the plant "
                f"stays in {fmt(free.get('truth_u_min'), 1)}..{fmt(free.get('truth_u_max'), 1)} N — the "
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
                f"limits ({fmt(free['rms_err'])} vs {fmt(lim_pid['rms_err'])} m) and uses "
                f"{'more' if more else 'less'} ∫U² ({fmt(free['energy2'], 0)} vs "
                f"{fmt(lim_pid['energy2'], 0)}) "
                f"→ Fig. 4.4's claim {'holds' if better and more else 'does not hold'}; its commands leave "
                f"0..100 N at {fmt(free.get('cmd_outside'))} steps."
            )
        limited = [r for r in (lim_pid, lqi, mpc) if r]
        if mpc and len(limited) > 1:
            best = min(limited, key=lambda r: r["rms_err"])
            out.append(
                f"Controllers on {ter}: among the thrust-limited thesis controllers the smallest rms "
                "error is "
                f"{best['label']} ({fmt(best['rms_err'])} m; mpc {fmt(mpc['rms_err'])} m) → the claim "
                "'MPC is "
                f"best' {'holds' if best is mpc else 'does not hold'}."
            )
        for r in (lqi, mpc):
            if r and r.get("cmd_outside") is not None:
                ok = r["cmd_outside"] == 0
                out.append(
                    f"Controllers on {ter}: {r['label']} commands stay within 0..100 N: "
                    f"{'yes' if ok else 'no (' + str(r['cmd_outside']) + ' samples outside)'}; "
                    f"|dU| > 3 N per step at {fmt(r.get('cmd_du_over'))} steps."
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
                f"Noise ({lim_word(lim)}, ±{NOISE_M:g} m uniform, {NOISE_ANGLE:g}°): the median over "
                f"terrains of rms(noisy) / rms(noise-free) is ×{f[least]:.1f} for {least} (least) to "
                f"×{f[worst]:.1f} for {worst} (most); "
                + ", ".join(f"{k} ×{v:.1f}" for k, v in f.items())
                + "."
            )
    return out


STANDOUT = 3.0  # a plan_rss this many times its column's median over the angles stands out


def standouts(res: Results, clearance_m: float, factor: float = STANDOUT) -> list[str]:
    """The planner-table rows far above the rest of their column, each with what the flight shows: the
    rangefinder's answers without a return, the failsafe that took over, how far the flight got."""
    out = [s for s in [widest_angle(res)] if s]
    for ter in res.terrains():
        angs = res.angles(ter)
        for lim in LIMITS:
            for ang in angs:
                cells = []
                for p in (*PLANNERS, "qp"):
                    col = [res.val("plan_rss", ter, p, "pid", a, lim) for a in angs]
                    col = [v for v in col if math.isfinite(v)]
                    v = res.val("plan_rss", ter, p, "pid", ang, lim)
                    if len(col) >= 3 and math.isfinite(v) and v > factor * float(np.median(col)):
                        cells.append((p, v, float(np.median(col))))
                if cells:
                    out.append(_standout(res, ter, lim, ang, cells, clearance_m))
    return out


def _standout(res: Results, ter: str, lim: bool, ang: float, cells, clearance_m: float) -> str:
    def near(p: str) -> float:  # the next smaller angle's value, the row it stands out against
        smaller = [a for a in res.angles(ter) if a < ang]
        return res.val("plan_rss", ter, p, "pid", max(smaller), lim) if smaller else math.nan

    nxt = max([a for a in res.angles(ter) if a < ang], default=math.nan)
    head = (
        f"{ter}, {lim_word(lim)}, {ang:g}°: plan_rss "
        + ", ".join(
            f"{p} {fmt(v, 1)} (×{fmt(v / m, 1)} its column's median"
            + (f", ×{fmt(v / near(p), 1)} the {nxt:g}° row" if math.isfinite(near(p)) else "")
            + ")"
            for p, v, m in cells
        )
        + "."
    )
    why = []
    rows = [res.get(ter, p, "pid", ang, lim) for p, _, _ in cells]
    lost = [r for r in rows if r and r.get("range_lost_n")]
    if lost:
        r0 = lost[0]
        reach = (r0.get("range_max_m") or math.nan) * math.cos(math.radians(ang))
        xs = ", ".join(f"{r['planner']} {fmt(r.get('range_lost_x'), 1)}" for r in lost)
        why.append(
            "The flights show why: the rangefinder answered without a return (out of range) for "
            + ", ".join(f"{r['planner']} {r['range_lost_n']}/{r['range_n']}" for r in lost)
            + f" of its answers, first at x = {xs} m with the vehicle {fmt(r0.get('range_lost_alt'), 1)} m "
            f"high. A {fmt(r0.get('range_max_m'), 0)} m rangefinder tilted {ang:g}° reaches ground at most "
            f"{fmt(r0.get('range_max_m'), 0)} × cos {ang:g}° = {fmt(reach, 1)} m below the vehicle, only "
            f"{fmt(reach - clearance_m, 1)} m more than c* = {clearance_m:g} m: once the vehicle is that "
            "much higher above the ground the beam points at (on top of a raised part while the beam looks "
            "past its far edge, or overshooting a climb), the planner sees nothing ahead."
        )
    fs = [r for r in rows if r and r.get("failsafe")]
    if fs:
        why.append(
            "The companion's safety then took over ("
            + ", ".join(
                f"{r['planner']}: {r['failsafe']}, the plan held for {r.get('plan_hold_n', '—')}/"
                f"{r.get('plan_n', '—')} samples, flew {fmt(r.get('distance_flown_m'), 1)} m"
                for r in fs
            )
            + "): the held plan's altitude stays at the hold while the terrain under the vehicle changes, "
            "and plan_rss counts every held sample."
        )
    if not why and all(r and "range_n" in r for r in rows):
        why.append(
            "No rangefinder dropout and no failsafe: the vehicle itself left the plan — "
            + "; ".join(
                f"{r['planner']}: min clearance {fmt(r.get('min_clear'), 1)} m (max error "
                f"{fmt(r.get('max_err'), 1)} m), applied thrust {fmt(r.get('truth_u_min'), 0)}.."
                f"{fmt(r.get('truth_u_max'), 0)} N, mean speed {fmt(r.get('mean_speed_mps'), 1)} m/s"
                for r in rows
            )
            + (
                "; without input constraints the research plant applies whatever thrust the controller asks "
                "(negative included), so the PID's response to the terrain throws the vehicle off its plan."
                if not lim
                else "."
            )
        )
    return head + " " + " ".join(why)


def widest_angle(res: Results) -> str | None:
    """The widest beam angle against the next: how much larger the thesis planners' plan_rss is there,
    and how many of its flights lost the rangefinder's return or ended in a failsafe."""
    angs = sorted({a for t in res.terrains() for a in res.angles(t)}, reverse=True)
    if len(angs) < 2:
        return None
    wide, nxt = angs[0], angs[1]
    ratios, n, lost, fs, lost_nxt = [], 0, 0, 0, 0
    for ter in res.terrains():
        for lim in LIMITS:
            for p in PLANNERS:
                a, b = res.get(ter, p, "pid", wide, lim), res.get(ter, p, "pid", nxt, lim)
                if a is None or b is None or "range_n" not in a:
                    continue
                n += 1
                lost += bool(a.get("range_lost_n"))
                fs += bool(a.get("failsafe"))
                lost_nxt += bool(b.get("range_lost_n"))
                if b.get("plan_rss"):
                    ratios.append(a["plan_rss"] / b["plan_rss"])
    if not n or not ratios:
        return None
    return (
        f"At {wide:g}° the thesis planners' plan_rss is ×{min(ratios):.1f} to ×{max(ratios):.1f} (median "
        f"×{float(np.median(ratios)):.1f}) the {nxt:g}° row over all terrains and both constraint settings; "
        f"{lost}/{n} of the {wide:g}° flights lost the rangefinder's return (out of range) at some point "
        f"(against {lost_nxt}/{n} at {nxt:g}°) and {fs}/{n} ended in the companion's terrain failsafe"
        + (
            ": an answer without a return tells the terrain estimator that the whole beam crossed free air "
            "(a free-space bound under it, a good reading for the sensor's health), not that the sensor "
            "failed, so the planner flies on what it has seen."
            if lost and not fs
            else "."
        )
    )
