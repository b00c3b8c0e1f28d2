"""The Markdown: the thesis-layout tables, the controller and oracle tables, and docs/results.md."""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path

from tools import thesis_numbers as tn
from tools.fly import BEST_METHOD, THESIS_METHOD
from tools.metrics import failed as failure_of
from tools.thesis.experiments import LIMITS, NOISE_ANGLE, NOISE_M, PLANNERS, TERRAIN_TITLES, Setup
from tools.thesis.findings import STANDOUT, findings, fmt, lim_word, noise_findings, standouts
from tools.thesis.statistics import Results, compare_orderings, controller_rows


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
                cells.append(f"{fmt(a)} → {fmt(b)} (×{fmt(b / a if a > 0 else math.nan, 1)})")
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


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
            cells.append(fmt(res.val("plan_rss", terrain, p, "pid", ang, lim)) if show else "")
            if thesis:
                tv = thesis.value(p, ang) if show else None
                cells.append(fmt(tv, 4) if tv is not None else ("—" if show else ""))
        cells.append(fmt(res.val("plan_rss", terrain, "qp", "pid", ang, lim)))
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
                f"{fmt(r['rms_err'])} (×{fmt(res.ratio(terrain, p, c, ang, lim), 1)}) / "
                f"{fmt(r['min_clear'], 1)}{mark}"
            )
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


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
            fmt(r.get("rms_err")),
            fmt(r.get("ratio"), 1),
            fmt(r.get("rss_err"), 1),
            fmt(r.get("max_err")),
            fmt(r.get("min_clear"), 1),
            fmt(r.get("energy"), 1),
            fmt(r.get("energy2"), 0),
            fmt(r.get("sat_frac"), 3),
            fmt(r.get("cmd_outside")),
            fmt(r.get("cmd_du_over")),
            fmt(r.get("truth_du_over")),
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
                        fmt(o["rms_err"], 3),
                        fmt(o["rss_err"], 1),
                        fmt(o["min_clear"], 1),
                        f"{fmt(th)} / ×{fmt(th / o['rms_err'], 1)}",
                        f"{best[1]} {fmt(best[0])} / ×{fmt(best[0] / o['rms_err'], 1)}",
                    ]
                )
                + " |"
            )
    return "\n".join(lines) + "\n"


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
    stand = standouts(res, setup.clearance_m)
    L = [
        "# Results: the thesis's tables reproduced, with the oracle",
        "",
        "Generated by `tools/thesis/` (the report: `tools/thesis/report.py`) — do not edit by hand. "
        "Regenerate with:",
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
        "## Rows that stand out",
        "",
        "Planner-table rows whose plan_rss is more than "
        f"{STANDOUT:g}× the median of its column (the same planner over the angles), with what those "
        "flights' logs show (the companion's /range and /plan topics).",
        "",
        *([f"- {s}" for s in stand] or ["- None."]),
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
                f"### {TERRAIN_TITLES.get(ter, ter)}, {lim_word(lim)} (thesis: {cap})",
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
            f"{o['pairs_agree']}/{o['pairs']} | {fmt(tr.get('cubic'))}, {fmt(tr.get('linear'))} | "
            f"{fmt(orr.get('cubic'))}, {fmt(orr.get('linear'))} |"
        )
    L += ["", "## Flown clearance error (rms [m], ratio to the oracle, min clearance [m])", ""]
    for ter in res.terrains():
        for lim in LIMITS:
            L += [
                f"### {TERRAIN_TITLES.get(ter, ter)}, {lim_word(lim)}",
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
                f"## {ter}, {lim_word(lim)}" + (f" (thesis Table {th.number})" if th else ""),
                planner_table(res, ter, lim, th),
            ]
    for ter in res.terrains():
        rows = controller_rows(res, ter)
        if rows:
            parts += [f"## controllers, {ter}", controller_table(rows)]
    parts += ["## oracle", oracle_table(res)]
    return "\n".join(parts)
