"""The envelope report: every airframe preset x clearance x speed x terrain, best method vs thesis method.

    python -m tools.envelope                 # the full grid -> docs/envelope.md + docs/envelope/*.png
    python -m tools.envelope --quick         # a small grid -> out/envelope/ (never the committed docs)
    python -m tools.envelope --dask tcp://scheduler:8786
    python -m tools.envelope --families-only # the random families' section of docs/envelope.md, in place

Grid: every preset (``sitl --list-presets``) x clearance 3, 5, 10, 20, 40 m x speed 5, 10, 15 m/s x terrain
(every built-in profile but ``random``, a building with vertical faces, ``random`` seeds 0-4), each flown by
the best method (``envelope`` + ``mpc``) and the thesis method (``gaussian`` + ``pid``), 45 deg beam, 110 m,
hover start (airborne at the clearance, at rest: the take-off is not the subject, and the planner
accelerates to the asked speed itself), no companion log (the numbers come from the truth), through
``tools.sweep.run_sweep`` (local cores or Dask). Per flight: completed (flew the distance without ground
contact), mean along-track and cruise speed, rms clearance error, min clearance, the ratio of rms_err to the
oracle's (``tools.oracle`` with the airframe's limits, from rest, the speed free, ``w_time``, and the
vertical acceleration within the companion's bounded-authority band, ``scenario_band``) and to the oracle
without that band (``ratio_free``), ground contact.

Cost: the full grid (5 presets, 1950 flights, 975 oracles with the band and 975 without) took 2016 s wall
on 2 idle cores (``python -m tools.envelope --jobs 2``, the committed report); a seeded sample of 30
flights + 12 oracles gave, in CPU time, about 5.8 s per ``envelope`` flight (the low clearances fly slowly
and long), 0.7 s per ``gaussian`` flight, 0.36 s per oracle. ``--presets thesis realistic hexa_spray
quad_fast`` (``thesis_table31`` is ``thesis`` at 1.2 kg) costs a fifth less. ``--render-only`` re-renders
the report from the last run's rows.

The random families (``sitl/terrain/families.py``: take-off on a slope, in a hollow, under a crest, beside a
wall, on dunes; no flat lead-in) get their own section: every family x seeds 0-4 at 40 m and 10 m/s, every
preset, both methods, each flight with its two oracles, per family the median and worst ratio; a flight
that failed (not completed, ground contact, cruise below 95 % of the asked speed, a verdict failure) counts
as worse than any ratio (``flight_failure``). The full run writes it too; ``--families-only`` flies just
those flights and rewrites only the text between ``FAMILIES_BEGIN`` and ``FAMILIES_END`` in
docs/envelope.md (with ``--render-only``: from the last such run's rows, flying nothing). Cost: 250 flights +
250 oracles, 2676 s wall at ``--jobs 2`` on the shared 2-core machine (load 8-11), 18 min CPU.
``--explain TERRAIN SEED`` flies one flight of that scenario again and prints where its error is
(docs/envelope-families.md).
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import logging
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from tools.fly import Scenario

log = logging.getLogger(__name__)

CLEARANCES = (3.0, 5.0, 10.0, 20.0, 40.0)
SPEEDS = (5.0, 10.0, 15.0)
RANDOM_SEEDS = (0, 1, 2, 3, 4)
BEST = ("envelope", "mpc")
THESIS = ("gaussian", "pid")
DISTANCE_M = 110.0
TILT_DEG = 45.0
W_TIME = 1.0  # m^2 per s, the oracle's time weight
ORACLE_DT = 0.05
# the random families' section: every family x these seeds at the thesis scenario, the aim on the ratio
FAMILY_SEEDS = (0, 1, 2, 3, 4)
FAMILY_CLEARANCE_M = 40.0
FAMILY_SPEED_MPS = 10.0
FAMILY_AIM = 1.5  # issue 20: at most 1.5 x the oracle on every family
FAMILIES_BEGIN = "<!-- families:begin (python -m tools.envelope --families-only rewrites to families:end) -->"
FAMILIES_END = "<!-- families:end -->"
BUILDING = "building"
# a 12 m building, 30 m deep, with vertical faces, after 50 m of flat ground
BUILDING_PROFILE = ((0.0, 0.0), (50.0, 0.0), (50.0, 12.0), (80.0, 12.0), (80.0, 0.0), (400.0, 0.0))


def presets() -> list[str]:
    from sitl.dynamics.preset import list_presets

    return list_presets()


def builtin_terrains() -> list[str]:
    from sitl.terrain import PROFILES

    return [n for n, p in PROFILES.items() if n != "random" and p.family is None]  # not the seeded families


def family_names() -> list[str]:
    """The seeded random terrain families (``sitl/terrain/families.py``), in the registry's order."""
    from sitl.terrain import PROFILES

    return [n for n, p in PROFILES.items() if p.family is not None]


# every flight of the report: from a hover at the clearance, the 45 deg beam, the asked distance
GRID_FLIGHT = Scenario(
    start="hover",
    log_messages=False,
    write_companion_log=False,
    truth_rate_hz=50.0,
    distance_m=DISTANCE_M,
    tilt_deg=TILT_DEG,
)


def family_grid(
    preset_names: Sequence[str],
    families: Sequence[str] | None = None,
    seeds: Sequence[int] = FAMILY_SEEDS,
    methods=(BEST, THESIS),
) -> list[Scenario]:
    """Every family x seed x preset x method at the thesis scenario (40 m, 10 m/s), as the grid flies."""
    base = dataclasses.replace(GRID_FLIGHT, clearance_m=FAMILY_CLEARANCE_M, speed_mps=FAMILY_SPEED_MPS)
    return [
        dataclasses.replace(base, preset=p, terrain=f, seed=seed, planner=pl, controller=ct)
        for f in (family_names() if families is None else families)
        for seed in seeds
        for p in preset_names
        for pl, ct in methods
    ]


def write_building(folder: Path) -> str:
    """The building as a ``file:`` terrain CSV in ``folder``; returns the terrain spec."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{BUILDING}.csv"
    path.write_text("distance_m,elevation_m\n" + "".join(f"{x:g},{h:g}\n" for x, h in BUILDING_PROFILE))
    return f"file:{path.resolve()}"


def terrain_label(scn: Scenario) -> str:
    if scn.terrain.startswith("file:"):
        return Path(scn.terrain[5:]).stem
    if scn.terrain == "random" or scn.terrain in family_names():
        return f"{scn.terrain}{scn.seed}"
    return scn.terrain


def grid(
    building: str,
    preset_names: Sequence[str],
    clearances: Sequence[float] = CLEARANCES,
    speeds: Sequence[float] = SPEEDS,
    terrains: Sequence[str] | None = None,
    seeds: Sequence[int] = RANDOM_SEEDS,
    methods=(BEST, THESIS),
    with_building: bool = True,
) -> list[Scenario]:
    ters = [(t, 0) for t in (builtin_terrains() if terrains is None else terrains)]
    ters += ([(building, 0)] if with_building else []) + [("random", s) for s in seeds]
    return [
        dataclasses.replace(
            GRID_FLIGHT, preset=p, clearance_m=c, speed_mps=v, terrain=t, seed=seed, planner=pl, controller=ct
        )
        for p in preset_names
        for c in clearances
        for v in speeds
        for t, seed in ters
        for pl, ct in methods
    ]


def fly_row(scn: Scenario, out_dir: str) -> dict:
    """One flight -> the report's numbers (picklable for the sweep's workers)."""
    from tools.fly import fly

    res = fly(scn, out_dir=out_dir, until="holding")
    m = res.metrics  # with the mission metrics (tools.metrics.mission_metrics)
    contact = bool(m["ground_contact"] or m["crash"])
    for p in (res.truth_log, res.companion_log):  # the numbers are all the report keeps
        Path(p).unlink(missing_ok=True)
    return {
        "completed": bool(m["completed"]) and not contact,
        "mean_speed": m["mean_speed_mps"],
        "cruise_speed": m["cruise_speed_mps"],
        "failure": m["failure"] or "",
        "rms_err": m["rms_err"],
        "min_clear": m["min_clear"],
        "max_err": m["max_err"],
        "contact": contact,
        "flown_m": m["distance_flown_m"],
        "status": res.status,
        "sim_s": res.sim_s,
    }


def oracle_row(key: tuple) -> dict:
    """The oracle of one (preset, clearance, speed, terrain spec, seed, band): ``band`` (up, down m/s^2)
    the bounded-authority band the companion plans within, or None (the airframe's limits only)."""
    from tools.oracle import oracle

    preset, clearance, speed, terrain, seed, band = key
    t0 = time.perf_counter()
    try:
        r = oracle(
            terrain, preset, clearance, speed, DISTANCE_M, dt=ORACLE_DT, seed=seed, limits=True,
            speed_free=True, w_time=W_TIME, betas=(0.0, 0.3, 0.6), eps=1e-5, v0_mps=0.0, band=band,
        )  # fmt: skip
        return {
            "oracle_rms": r.rms_err,
            "oracle_v": (r.x[-1] - r.x[0]) / r.t[-1],
            "oracle_s": time.perf_counter() - t0,
        }
    except Exception as e:  # noqa: BLE001 - one unsolvable oracle must not lose the report
        log.warning("oracle %s: %s", key, e)
        return {"oracle_rms": math.nan, "oracle_v": math.nan, "oracle_s": time.perf_counter() - t0}


def scenario_band(scn: Scenario) -> tuple[float, float] | None:
    """The band (up, down m/s^2) the companion plans the scenario within: its ``[safety]`` band,
    narrowed to the SITL autopilot's hold time as the companion narrows it, then to what a target held in
    level flight at the clearance allows (``companion.safety.authority.level_band``); None when the
    authority is not bounded (position mode, ``bounded_authority`` off) or the config is refused."""
    from companion.cli import config_from_args
    from companion.link.encode import Flavor
    from companion.messages import CommandMode
    from companion.mission import HOLD_PARAMS
    from companion.safety.authority import level_band, narrowed_band
    from sitl.autopilot import FLAVORS
    from tools.fly import companion_args

    if not scn.bounded_authority:  # a config file's key, not a flag of companion_args
        return None
    try:
        cfg = config_from_args(companion_args(scn, "pipe", Path("x.mcap"), lockstep=False))
    except Exception:  # noqa: BLE001 - a refused config flies nothing
        return None
    s = cfg.safety
    if cfg.controller.mode != CommandMode.ATTITUDE or not s.bounded_authority:
        return None
    hold_name = HOLD_PARAMS[Flavor(scn.flavor)][0]  # the hold time the companion reads at start ...
    hold_s = float(FLAVORS[scn.flavor].params[hold_name].value)  # ... the SITL's default
    band = (s.max_accel_up_mps2, s.max_accel_down_mps2)
    if all(cfg.is_derived("safety", k) for k in ("max_accel_up_mps2", "max_accel_down_mps2")):
        band = narrowed_band(band, s.safe_hold_vz_mps, hold_s)
    return tuple(round(b, 6) for b in level_band(s, cfg.mission.clearance_m, hold_s, band))


def _band_key(scn: Scenario) -> tuple:
    return (scn.preset, scn.clearance_m, scn.flavor, scn.mode, scn.bounded_authority)


def _oracle_key(scn: Scenario, band: tuple[float, float] | None) -> tuple:
    return (scn.preset, scn.clearance_m, scn.speed_mps, scn.terrain, scn.seed, band)


def oracles(keys: Sequence[tuple], jobs: int | None, dask) -> dict[tuple, dict]:
    from concurrent.futures import ProcessPoolExecutor

    keys = list(dict.fromkeys(keys))
    if dask is not None:
        from tools.sweep import _dask_client

        client, owned = _dask_client(dask)
        try:
            return dict(zip(keys, client.gather(client.map(oracle_row, keys, pure=False)), strict=True))
        finally:
            if owned:
                client.close()
    if jobs == 1:
        return {k: oracle_row(k) for k in keys}
    with ProcessPoolExecutor(max_workers=jobs) as ex:
        return dict(zip(keys, ex.map(oracle_row, keys, chunksize=4), strict=True))


def start_ok(scn: Scenario) -> bool:
    """Where the guarantee applies: the companion's config and start check accept the scenario. The flight
    starts at rest (``hover``), inside the envelope whatever the clearance and speed: at rest it can stop
    within any distance it sees, and the planner speeds up only as far as what it sees allows."""
    from companion.cli import config_from_args
    from companion.safety import Safety
    from tools.fly import companion_args

    try:
        cfg = config_from_args(companion_args(scn, "pipe", Path("x.mcap"), lockstep=False))
    except Exception:  # noqa: BLE001 - a refused config is the answer
        return False
    m = cfg.mission
    return not Safety(cfg.safety, m.clearance_m, m.tilt_rad, m.max_range_m).start_check()


# ------------------------------------------------------------------ report


def _fmt(v, nd=2) -> str:
    if isinstance(v, bool):
        return "yes" if v else "**no**"
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return f"{v:.{nd}f}"


def summarize(rows: Sequence[dict]) -> list[dict]:
    """Per preset x method: flights, completed, ground contacts (where the guarantee applies), mean ratio."""
    out = []
    keys = sorted({(r["preset"], r["method"]) for r in rows})
    for preset, method in keys:
        rs = [r for r in rows if r["preset"] == preset and r["method"] == method]
        ok = [r for r in rs if not r.get("error")]
        ratios = np.array([r["ratio"] for r in ok if math.isfinite(r.get("ratio", math.nan))])
        out.append(
            {
                "preset": preset,
                "method": method,
                "flights": len(rs),
                "errors": len(rs) - len(ok),
                "applies": sum(1 for r in ok if r["guarantee"]),
                "completed": sum(1 for r in ok if r["completed"]),
                "at_speed": sum(1 for r in ok if at_speed(r)),
                "contacts": sum(1 for r in ok if r["contact"]),
                "contacts_applies": sum(1 for r in ok if r["contact"] and r["guarantee"]),
                # flown as asked (companion.verdict): no failure at all; and the failures of a flight flown to
                # its end by their reason
                "as_asked": sum(
                    1 for r in ok if r["completed"] and not r["contact"] and not r.get("failure")
                ),
                "below_floor": sum(1 for r in ok if r.get("failure", "").startswith("below the floor")),
                "too_high": sum(1 for r in ok if r.get("failure", "").startswith("too high")),
                "slow": sum(1 for r in ok if r.get("failure", "").startswith("slow")),
                "min_clear": min((r["min_clear"] for r in ok), default=math.nan),
                "ratio_median": float(np.median(ratios)) if ratios.size else math.nan,
            }
        )
    return out


def at_speed(r: dict) -> bool:
    """Completed, and at >= 95 % of the asked speed once the start from rest reached it (cruise speed)."""
    return bool(r["completed"]) and r.get("cruise_speed", 0.0) >= 0.95 * r["speed_mps"]


def thesis_scenario(rows: Sequence[dict], preset: str) -> list[dict]:
    """The thesis scenario (40 m, 10 m/s) on the built-in terrains for one preset and the best method."""
    return [
        r
        for r in rows
        if r["preset"] == preset and r["clearance_m"] == 40.0 and r["speed_mps"] == 10.0
        and r["method"] == "+".join(BEST) and r["terrain_label"] in builtin_terrains()
    ]  # fmt: skip


def markdown(
    rows: Sequence[dict],
    wall_s: float,
    command: str,
    plots: dict[str, str],
    families: tuple[float, str] | None = None,
) -> str:
    """The report; the random families' rows (``family`` set) go to their own section (between
    ``FAMILIES_BEGIN`` / ``FAMILIES_END``; ``families`` = its wall time and command, default the run's),
    not into the grid's tables."""
    best, thesis = "+".join(BEST), "+".join(THESIS)
    fam_rows = [r for r in rows if r.get("family")]
    rows = [r for r in rows if not r.get("family")]
    lines = [
        "# The envelope: every airframe, clearance, speed and terrain",
        "",
        f"Regenerated by `{command}` in {wall_s / 60:.1f} min wall ({len(rows)} flights + their oracles). "
        f"Best method `{best}` (altitude and speed planned together, `companion/planner/envelope.py`), "
        "thesis "
        f"method `{thesis}`. Every flight: {TILT_DEG:g}° beam, {DISTANCE_M:g} m asked, hover start "
        "(airborne at the clearance, at rest; the companion accelerates), "
        "thesis noise (±0.5 m uniform), seed 0 (the `random` terrain's seed is its own).",
        "",
        "Columns: *completed* = flew the asked distance without touching the ground; *v* = mean along-track "
        "speed over the whole flight from rest / cruise speed (m/s, from first reaching 95 % of the asked "
        "speed to the end; 0: never reached it) -- the envelope planner slows where it cannot see far "
        "enough or climb in time, so a row below the asked speed is the guarantee at work, not a fault "
        "hidden; *at ≥95 % speed* counts completed flights whose cruise speed is at least 95 % of the asked; "
        "*rms* = rms clearance error (m); *min* = minimum clearance (m); *×or* = rms / the oracle's "
        "(`tools/oracle.py`: whole flight known, same airframe limits, from rest, speed free, time weight "
        f"{W_TIME:g} m²/s, and the vertical acceleration within the companion's bounded-authority band -- "
        "the band in which no target held for the autopilot's timeout, GUID_TIMEOUT 3 s here, brings the "
        "vehicle below the floor, which the companion plans within; the oracle may trade speed for rms "
        "through its time weight); *×free* (thesis-scenario table) = rms / the oracle without that band, "
        "the thesis's problem; *contact* = ground contact. *applies* = the speed-planning guarantee "
        "applies: every scenario the companion's config and start check accept (from rest the vehicle is "
        "inside the envelope whatever the clearance and speed).",
        "",
        "## Summary",
        "",
        "*flown as asked* = no failure of any kind (`companion/verdict.py`): completed, no contact, never "
        "below the floor (`min_clearance_m`, 0.25 × the clearance), never more than max(2 m, 0.5 × the "
        "clearance) too high for over 5 s, cruise at ≥ 90 % of the asked speed; *below floor* / *too high* / "
        "*slow* count the flights flown to their end that failed for that reason (the most severe one).",
        "",
        "| preset | method | flights | guarantee applies | completed | flown as asked | below floor "
        "| too high | slow | at ≥95 % speed | ground contacts (where it applies) | min clearance [m] "
        "| median ×oracle |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for s in summarize(rows):
        lines.append(
            f"| {s['preset']} | {s['method']} | {s['flights']} | {s['applies']} | {s['completed']} | "
            f"{s['as_asked']} | {s['below_floor']} | {s['too_high']} | {s['slow']} | "
            f"{s['at_speed']} | {s['contacts']} ({s['contacts_applies']}) | {_fmt(s['min_clear'])} | "
            f"{_fmt(s['ratio_median'])} |"
        )
    errors = [r for r in rows if r.get("error")]
    if errors:
        lines += ["", f"{len(errors)} flights raised: " + "; ".join(sorted({r["error"] for r in errors})[:5])]
    lines += ["", "## The thesis scenario (40 m, 10 m/s): best method / oracle", ""]
    ps = sorted({r["preset"] for r in rows})
    ters = builtin_terrains()
    lines += ["| terrain | " + " | ".join(ps) + " |", "|---|" + "---:|" * len(ps)]
    for ter in ters:
        cells = []
        for p in ps:
            r = next((r for r in thesis_scenario(rows, p) if r["terrain_label"] == ter), None)
            if r is None or r.get("error"):
                cells.append("-" if r is None else "error")
            else:
                cells.append(
                    f"{_fmt(r['ratio'])} ({_fmt(r['rms_err'])} / {_fmt(r['oracle_rms'])}); "
                    f"×free {_fmt(r.get('ratio_free'))}"
                )
        lines.append(f"| {ter} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "Cells: ×or (flown rms / the oracle's within the bounded-authority band, m); ×free (/ the oracle "
        "without it). The target is ×or <= 1.25.",
        "",
    ]
    if fam_rows:
        fw, fc = families if families is not None else (wall_s, command)
        lines += [FAMILIES_BEGIN, families_markdown(fam_rows, fw, fc).rstrip(), FAMILIES_END, ""]
    for p in ps:
        lines += [f"## {p}", ""]
        if p in plots:
            lines += [f"![{p}]({plots[p]})", ""]
        lines += [
            "| clearance [m] | speed [m/s] | terrain | applies | "
            + " | ".join(
                f"{m} {c}" for m in (best, thesis) for c in ("completed", "v", "rms", "min", "×or", "contact")
            )
            + " |",
            "|---:|---:|---|---|" + "---|---:|---:|---:|---:|---|" * 2,
        ]
        keyed: dict[tuple, dict[str, dict]] = {}
        for r in rows:
            if r["preset"] == p:
                keyed.setdefault((r["clearance_m"], r["speed_mps"], r["terrain_label"]), {})[r["method"]] = r
        for (c, v, ter), by in sorted(keyed.items(), key=lambda kv: (kv[0][0], kv[0][1], kv[0][2])):
            any_r = next(iter(by.values()))
            cells = [f"{c:g}", f"{v:g}", ter, "yes" if any_r["guarantee"] else "no"]
            for m in (best, thesis):
                r = by.get(m)
                if r is None or r.get("error"):
                    cells += ["error"] + ["-"] * 5
                    continue
                cells += [
                    _fmt(r["completed"]), f"{_fmt(r['mean_speed'], 1)}/{_fmt(r.get('cruise_speed'), 1)}",
                    _fmt(r["rms_err"]), _fmt(r["min_clear"]),
                    _fmt(r["ratio"], 1), "**CONTACT**" if r["contact"] else "0",
                ]  # fmt: skip
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines) + "\n"


def flight_failure(r: dict) -> str:
    """Why a flight of the families' table failed ('' if it did not): a flight that raised, touched the
    ground, did not fly the asked distance, cruised below 95 % of the asked speed (``at_speed``; 0: never
    reached it), failed the verdict (below the floor, too high) or has no oracle to compare with. A failed
    flight counts as worse than any ratio: its rms, however low, is not what was asked."""
    if r.get("error"):
        return "error"
    if r["contact"]:
        return "ground contact"
    if not r["completed"]:
        return f"not completed ({_fmt(r.get('flown_m'), 0)} m)"
    if not at_speed(r):
        return f"slow (cruise {_fmt(r.get('cruise_speed'), 1)} of {r['speed_mps']:g} m/s)"
    if r.get("failure"):
        return r["failure"].split(":")[0]
    if not math.isfinite(r.get("ratio", math.nan)):
        return "no oracle"
    return ""


def _judged(rs: Sequence[dict], key: str) -> np.ndarray:
    """The rows' ``key`` ratios, a failed flight (``flight_failure``) as +inf: worse than any ratio."""
    return np.array([math.inf if flight_failure(r) else r[key] for r in rs], dtype=float)


def family_summary(rows: Sequence[dict]) -> list[dict]:
    """Per family x preset x method of the families' rows: flights, completed, at speed, contacts, failed,
    min clearance, the median and worst ``ratio`` (×or) and ``ratio_free`` (×free) with failed flights as
    +inf, the worst ratio of the flights that did not fail, and whether the aim (every flight flown as
    asked, worst ×or <= ``FAMILY_AIM``) is met."""
    fam_rows = [r for r in rows if r.get("family")]
    order = {f: i for i, f in enumerate(family_names())}
    keys = sorted(
        {(r["family"], r["preset"], r["method"]) for r in fam_rows}, key=lambda k: (order.get(k[0], 99), k)
    )
    out = []
    for fam, preset, method in keys:
        rs = [r for r in fam_rows if (r["family"], r["preset"], r["method"]) == (fam, preset, method)]
        ok = [r for r in rs if not r.get("error")]
        failed = [r for r in rs if flight_failure(r)]
        ratio, free = _judged(rs, "ratio"), _judged(rs, "ratio_free")
        free_missing = [r["terrain_label"] for r, f in zip(rs, free, strict=True) if np.isnan(f)]
        free = free[~np.isnan(free)]  # an oracle without the band that did not solve: left out, footnoted
        passed = [r["ratio"] for r in rs if not flight_failure(r)]
        worst = float(ratio.max())
        out.append(
            {
                "family": fam, "preset": preset, "method": method, "flights": len(rs),
                "seeds": sorted(r["seed"] for r in rs),
                "completed": sum(1 for r in ok if r["completed"]),
                "at_speed": sum(1 for r in ok if at_speed(r)),
                "contacts": sum(1 for r in ok if r["contact"]),
                "failed": len(failed),
                "failures": sorted({flight_failure(r).split(" (")[0] for r in failed}),
                "min_clear": min((r["min_clear"] for r in ok), default=math.nan),
                "ratio_median": float(np.median(ratio)), "ratio_worst": worst,
                "free_median": float(np.median(free)) if free.size else math.nan,
                "free_worst": float(free.max()) if free.size else math.nan, "free_missing": free_missing,
                "ratio_worst_passed": max(passed, default=math.nan),
                "meets": not failed and worst <= FAMILY_AIM,
            }
        )  # fmt: skip
    return out


def _ratio_cell(v: float) -> str:
    return "**fail**" if v == math.inf else _fmt(v)


def families_markdown(rows: Sequence[dict], wall_s: float, command: str) -> str:
    """The random families' section of docs/envelope.md (without its markers)."""
    from sitl.terrain.families import FAMILIES

    best, thesis = "+".join(BEST), "+".join(THESIS)
    fam_rows = [r for r in rows if r.get("family")]
    summ = family_summary(fam_rows)
    fams = [f for f in family_names() if any(s["family"] == f for s in summ)]
    ps = sorted({r["preset"] for r in fam_rows})
    seeds = sorted({r["seed"] for r in fam_rows})
    lines = [
        f"## The random families ({FAMILY_CLEARANCE_M:g} m, {FAMILY_SPEED_MPS:g} m/s): ratio to the oracle",
        "",
        f"Regenerated by `{command}`: {wall_s / 60:.1f} min wall for this section ({len(fam_rows)} flights + "
        "their oracles). On its own: `python -m tools.envelope --families-only --jobs 2` rewrites just this "
        "section in place (the full run writes it too). Every family of `sitl/terrain/families.py` "
        f"(no flat lead-in: the feature is at the take-off spot) x seeds {', '.join(map(str, seeds))} "
        "(`--terrain NAME --seed N`; the seed also seeds the noise) x every preset, at "
        f"{FAMILY_CLEARANCE_M:g} m and {FAMILY_SPEED_MPS:g} m/s, flown as the grid above (hover start, "
        f"{TILT_DEG:g}° beam, {DISTANCE_M:g} m asked) by the best method `{best}` and the thesis method "
        f"`{thesis}`, each against the same oracles (×or: within the bounded-authority band; ×free: "
        f"without it). The aim (issue 20): ×or at most {FAMILY_AIM:g} on every family.",
        "",
        "A flight *fails* when it raised, touched the ground, did not fly the asked distance, cruised below "
        "95 % of the asked speed (cruise 0: never reached it), failed the verdict (below the floor, too "
        "high) or has no oracle; a failed flight counts as worse than any ratio (**fail**) in the median "
        "and the worst, whatever its rms, and a family meets the aim only when none of its flights failed "
        f"and its worst ×or is at most {FAMILY_AIM:g}.",
        "",
        "| family | what |",
        "|---|---|",
        *[f"| {f} | {FAMILIES[f][1]} |" for f in fams],
        "",
    ]
    for method in (best, thesis):
        ms = [s for s in summ if s["method"] == method]
        if not ms:
            continue
        meets = [f for f in fams if all(s["meets"] for s in ms if s["family"] == f)]
        misses = [f for f in fams if f not in meets]

        def _why(f: str, ms=ms) -> str:
            parts = []
            for s in (s for s in ms if s["family"] == f and not s["meets"]):
                w = f"worst ×or {_fmt(s['ratio_worst'])}" if not s["failed"] else (
                    f"{s['failed']}/{s['flights']} failed ({', '.join(s['failures'])}), worst ×or of the "
                    f"rest {_fmt(s['ratio_worst_passed'])}"
                )  # fmt: skip
                parts.append(f"{s['preset']}: median ×or {_ratio_cell(s['ratio_median'])}, {w}")
            return f"**{f}** ({'; '.join(parts)})"

        lines += [
            f"**{method}** meets the {FAMILY_AIM:g} x aim on every preset on: "
            + (", ".join(meets) if meets else "no family")
            + ". Not on: " + ("; ".join(_why(f) for f in misses) if misses else "none") + ".",
            "",
        ]  # fmt: skip
    lines += [
        "| family | preset | method | flights | completed | at ≥95 % speed | contacts | failed | "
        "min clearance [m] | median ×or | worst ×or | median ×free | worst ×free | ≤ 1.5 × |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for s in summ:
        dag = "†" if s["free_missing"] else ""
        lines.append(
            f"| {s['family']} | {s['preset']} | {s['method']} | {s['flights']} | {s['completed']} | "
            f"{s['at_speed']} | {s['contacts']} | {s['failed']} | {_fmt(s['min_clear'])} | "
            f"{_ratio_cell(s['ratio_median'])} | {_ratio_cell(s['ratio_worst'])} | "
            f"{_ratio_cell(s['free_median'])}{dag} | {_ratio_cell(s['free_worst'])}{dag} | "
            f"{'yes' if s['meets'] else '**no**'} |"
        )
    missing = sorted({f"{s['preset']} {t}" for s in summ for t in s["free_missing"]})
    if missing:
        lines += [
            "",
            "† ×free over the flights whose oracle without the band solved: it did not for "
            f"{', '.join(missing)} (`tools.oracle`'s QP, see the run's warnings); ×or is unaffected.",
        ]
    lines += [
        "",
        f"### Every flight of `{best}`",
        "",
        "Cells: ×or (flown rms / the oracle's within the band, m); ×free; a failed flight starts with "
        "**FAIL** and its reason.",
        "",
        "| terrain | " + " | ".join(ps) + " |",
        "|---|" + "---|" * len(ps),
    ]
    by = {(r["terrain_label"], r["preset"]): r for r in fam_rows if r["method"] == best}
    labels = sorted({(fams.index(r["family"]), r["seed"], r["terrain_label"]) for r in fam_rows})
    for *_, t in labels:
        cells = []
        for p in ps:
            r = by.get((t, p))
            if r is None:
                cells.append("-")
                continue
            why = flight_failure(r)
            cell = "" if r.get("error") else (
                f"{_fmt(r['ratio'])} ({_fmt(r['rms_err'])} / {_fmt(r['oracle_rms'])}); "
                f"×free {_fmt(r.get('ratio_free'))}; min {_fmt(r['min_clear'], 1)}"
            )  # fmt: skip
            cells.append(f"**FAIL** {why}; {cell}" if why else cell)
        lines.append(f"| {t} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def replace_section(text: str, section: str) -> str:
    """``text`` with the families' section (between ``FAMILIES_BEGIN`` and ``FAMILIES_END``) replaced by
    ``section``; without the markers, inserted before the first ``## `` heading after the thesis scenario's
    (or at the end)."""
    block = f"{FAMILIES_BEGIN}\n{section.rstrip()}\n{FAMILIES_END}\n"
    i = text.find(FAMILIES_BEGIN)
    if i >= 0:
        j = text.find(FAMILIES_END, i)
        if j < 0:
            raise ValueError(f"{FAMILIES_BEGIN!r} without {FAMILIES_END!r}")
        j += len(FAMILIES_END)
        return text[:i] + block + text[j:].removeprefix("\n")
    k = text.find("\n## The thesis scenario")
    k = text.find("\n## ", k + 1) if k >= 0 else -1
    if k < 0:
        return text.rstrip("\n") + "\n\n" + block
    return text[: k + 1] + block + "\n" + text[k + 1 :]


SEGMENTS_M = (0.0, 20.0, 40.0, 70.0, DISTANCE_M)  # along-track pieces of ``explain_flight``


def explain_flight(scn: Scenario, out_dir: str, edges: Sequence[float] = SEGMENTS_M) -> dict:
    """Where one flight's clearance error is, beside its oracle's (with the band): the flight is flown again
    (best method unless ``scn`` says otherwise) with its truth log, and per along-track piece ``edges``
    (the first 40 m at 40 m are the ground a 45 deg beam never saw from the start) the share of the squared
    error, its rms and max, the mean speed there; the oracle's rms, max and mean speed on the same piece."""
    from companion.log.reader import read_json_topic
    from tools.fly import fly
    from tools.oracle import oracle

    res = fly(scn, out_dir=out_dir, until="holding")
    rows = read_json_topic(res.truth_log, "/truth")
    for p in (res.truth_log, res.companion_log):
        Path(p).unlink(missing_ok=True)
    x, c, vx = (np.array([r[k] for r in rows], dtype=float) for k in ("x", "clearance", "vx"))
    sel = (x >= edges[0]) & (x <= edges[-1])
    x, e, vx = x[sel], c[sel] - scn.clearance_m, vx[sel]
    o = oracle(
        scn.terrain, scn.preset, scn.clearance_m, scn.speed_mps, scn.distance_m, dt=ORACLE_DT, seed=scn.seed,
        limits=True, speed_free=True, w_time=W_TIME, betas=(0.0, 0.3, 0.6), eps=1e-5, v0_mps=0.0,
        band=scenario_band(scn),
    )  # fmt: skip
    oe = o.alt - o.terrain - scn.clearance_m
    ov = np.gradient(o.x, o.t)
    pieces = []
    for i, (a, b) in enumerate(zip(edges, edges[1:], strict=False)):
        last = i == len(edges) - 2
        m = (x >= a) & ((x <= b) if last else (x < b))
        mo = (o.x >= a) & ((o.x <= b) if last else (o.x < b))
        if not m.any():  # the flight never got there (e.g. it stalled at the start)
            pieces.append({"from_m": a, "to_m": b, "share": 0.0, "rms": math.nan, "max": math.nan,
                           "v": math.nan, "oracle_rms": math.nan, "oracle_max": math.nan,
                           "oracle_v": math.nan})  # fmt: skip
            continue
        pieces.append(
            {
                "from_m": a, "to_m": b, "share": float(np.sum(e[m] ** 2) / np.sum(e**2)),
                "rms": float(np.sqrt(np.mean(e[m] ** 2))), "max": float(np.abs(e[m]).max()),
                "v": float(np.mean(vx[m])), "oracle_rms": float(np.sqrt(np.mean(oe[mo] ** 2))),
                "oracle_max": float(np.abs(oe[mo]).max()), "oracle_v": float(np.mean(ov[mo])),
            }
        )  # fmt: skip
    m = res.metrics
    return {
        "rms_err": float(np.sqrt(np.mean(e**2))), "metrics_rms": m["rms_err"], "oracle_rms": o.rms_err,
        "mean_speed": m["mean_speed_mps"], "cruise_speed": m["cruise_speed_mps"],
        "oracle_mean_speed": float((o.x[-1] - o.x[0]) / o.t[-1]), "failure": m["failure"] or "",
        "pieces": pieces,
    }  # fmt: skip


def plot_preset(rows: Sequence[dict], preset: str, path: Path) -> None:
    """Clearance vs speed per method, coloured by the minimum clearance over every terrain (thesis-style)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    cmap = plt.get_cmap("RdYlGn")
    for ax, method in zip(axes, ("+".join(BEST), "+".join(THESIS)), strict=True):
        rs = [r for r in rows if r["preset"] == preset and r["method"] == method and not r.get("error")]
        cells: dict[tuple, list] = {}
        for r in rs:
            cells.setdefault((r["speed_mps"], r["clearance_m"]), []).append(r)
        for (v, c), group in cells.items():
            mc = min(r["min_clear"] for r in group)
            contacts = sum(1 for r in group if r["contact"])
            done = sum(1 for r in group if r["completed"])
            ax.scatter([v], [c], s=900, c=[cmap(min(max(mc / c, 0.0), 1.0))], edgecolors="k", marker="s")
            ax.annotate(f"{mc:.1f}\n{done}/{len(group)}" + (f"\n{contacts}x!" if contacts else ""), (v, c),
                        ha="center", va="center", fontsize=7)  # fmt: skip
        ax.set_title(f"{preset}: {method}")
        ax.set_xlabel("speed [m/s]")
        ax.set_yscale("log")
        ax.set_yticks(CLEARANCES, [f"{c:g}" for c in CLEARANCES])
        ax.yaxis.set_minor_locator(matplotlib.ticker.NullLocator())
        ax.set_xticks(SPEEDS)
        ax.set_xlim(2.5, 17.5)
        ax.set_ylim(2.2, 55)
    axes[0].set_ylabel("clearance [m]")
    fig.suptitle("min clearance [m] / completed (colour: min clearance / clearance)", fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def run(
    scenarios: Sequence[Scenario], out_dir: Path, jobs: int | None, dask, progress: bool = True
) -> list[dict]:
    from tools.sweep import run_sweep

    flights = out_dir / "flights"
    rows = run_sweep(
        scenarios, functools.partial(fly_row, out_dir=str(flights)), jobs=jobs, dask=dask, progress=progress
    )
    bands: dict[tuple, tuple[float, float] | None] = {}  # the band depends on these fields only
    for scn in scenarios:
        if _band_key(scn) not in bands:
            bands[_band_key(scn)] = scenario_band(scn)
    band_of = [bands[_band_key(s)] for s in scenarios]
    keys = [_oracle_key(s, b) for s, b in zip(scenarios, band_of, strict=True)]
    keys += [_oracle_key(s, None) for s in scenarios]
    orc = oracles(keys, jobs, dask)
    applies = {}
    fams = set(family_names())
    for scn, band, r in zip(scenarios, band_of, rows, strict=True):
        r["method"] = f"{scn.planner}+{scn.controller}"
        r["terrain_label"] = terrain_label(scn)
        r["family"] = scn.terrain if scn.terrain in fams else ""
        r["band"] = band
        r.update(orc[_oracle_key(scn, band)])
        r["oracle_free_rms"] = orc[_oracle_key(scn, None)]["oracle_rms"]
        ok = not r.get("error")
        r["ratio"] = r["rms_err"] / r["oracle_rms"] if ok and r["oracle_rms"] > 0 else math.nan
        r["ratio_free"] = r["rms_err"] / r["oracle_free_rms"] if ok and r["oracle_free_rms"] > 0 else math.nan
        k = (scn.preset, scn.clearance_m, scn.speed_mps)
        if k not in applies:
            applies[k] = start_ok(scn)
        r["guarantee"] = applies[k]
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tools.envelope", description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--quick", action="store_true", help="a small grid, written to --out (default out/envelope)"
    )
    p.add_argument(
        "--out", default=None, help="folder of the report (default docs/, or out/envelope with --quick)"
    )
    p.add_argument("--jobs", type=int, default=None, help="local worker processes (default all cores)")
    p.add_argument("--dask", default=None, metavar="SCHEDULER_ADDRESS", help="run on a Dask cluster")
    p.add_argument("--presets", nargs="*", default=None, help="presets (default: all)")
    p.add_argument("--terrains", nargs="*", default=None, help="built-in terrains (default: all but random)")
    p.add_argument("--seeds", nargs="*", type=int, default=None, help="random terrain seeds (default 0-4)")
    p.add_argument("--no-building", action="store_true", help="leave out the building")
    p.add_argument(
        "--families-only", action="store_true",
        help="fly only the random families (40 m, 10 m/s) and rewrite only their section of "
        "<out>/envelope.md in place",
    )  # fmt: skip
    p.add_argument(
        "--families", nargs="*", default=None,
        help="random terrain families (default: all; with --quick: none unless named)",
    )  # fmt: skip
    p.add_argument(
        "--family-seeds", nargs="*", type=int, default=None, help="the families' seeds (default 0-4)"
    )
    p.add_argument(
        "--explain", nargs=2, metavar=("TERRAIN", "SEED"), default=None,
        help="fly one flight of the families' scenario (40 m, 10 m/s, the first --presets, best method) "
        "and print where its error is beside its oracle's, per along-track piece",
    )  # fmt: skip
    p.add_argument("--no-progress", action="store_true")
    p.add_argument(
        "--render-only", action="store_true",
        help="re-render the report from the last run's rows (out/envelope/envelope.json, families.json), "
        "flying nothing",
    )  # fmt: skip
    a = p.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    try:
        names = a.presets or presets()
        unknown = sorted(set(names) - set(presets()))
        if unknown:
            raise ValueError(f"unknown preset {unknown[0]!r}; choose from {', '.join(presets())}")
        fams = family_names() if a.families is None else a.families
        unknown = sorted(set(fams) - set(family_names()))
        if unknown:
            raise ValueError(f"unknown family {unknown[0]!r}; choose from {', '.join(family_names())}")
        if a.families_only and not fams:
            raise ValueError("--families-only with no family")
    except ValueError as e:
        print(f"tools.envelope: error: {e}", file=sys.stderr)
        return 2
    fam_seeds = FAMILY_SEEDS if a.family_seeds is None else tuple(a.family_seeds)
    if a.explain:
        return _explain(a.explain, names[0])
    if a.quick and a.families is None:
        fams = []  # the quick grid flies no family unless named
    out = Path(a.out) if a.out else (Path("out/envelope") if a.quick else Path("docs"))
    if a.quick and out.resolve().is_relative_to(Path("docs").resolve()):
        print("tools.envelope: error: --quick never writes into docs/ (use --out out/...)", file=sys.stderr)
        return 2
    work = Path("out/envelope") if not a.quick else out
    cmd = ("python -m tools.envelope " + " ".join(argv if argv is not None else sys.argv[1:])).strip()
    if a.render_only:
        try:
            fam_meta, fam_rows = _load_families(work)
            if a.families_only:
                if fam_meta is None:
                    raise OSError(f"no {work / 'families.json'}")
                return _families_report(fam_rows, fam_meta["wall_s"], fam_meta["command"], out)
            meta = json.loads((work / "envelope-run.json").read_text())
            rows = json.loads((work / "envelope.json").read_text())
        except (OSError, ValueError) as e:
            print(f"tools.envelope: error: --render-only: no recorded run in {work}: {e}", file=sys.stderr)
            return 2
        fam = (fam_meta["wall_s"], fam_meta["command"]) if fam_meta else None
        return _report([*rows, *fam_rows], meta["wall_s"], meta["command"], out, fam)
    if a.families_only:
        fam_rows, fam_wall = run_families(
            names, fams, fam_seeds, work, a.jobs, a.dask, not a.no_progress, cmd
        )
        return _families_report(fam_rows, fam_wall, cmd, out)
    building = write_building(work / "terrains")
    if a.quick:
        scns = grid(building, names[:2] if not a.presets else names, (5.0, 40.0), (10.0,), ("step",), (1,))
    else:
        seeds = RANDOM_SEEDS if a.seeds is None else tuple(a.seeds)
        scns = grid(building, names, terrains=a.terrains, seeds=seeds, with_building=not a.no_building)
    # the thesis scenario (40 m, 10 m/s) over every built-in terrain, best method: the oracle-ratio table
    scns += [s for s in grid(building, names, (40.0,), (10.0,), None, (), (BEST,), False) if s not in scns]
    t0 = time.perf_counter()
    rows = run(scns, work, a.jobs, a.dask, progress=not a.no_progress)
    from tools.sweep import write_rows

    write_rows(rows, json_path=work / "envelope.json")
    fam_rows, fam_wall = (
        run_families(names, fams, fam_seeds, work, a.jobs, a.dask, not a.no_progress, cmd)
        if fams
        else ([], 0.0)
    )
    wall = time.perf_counter() - t0
    (work / "envelope-run.json").write_text(json.dumps({"wall_s": wall, "command": cmd}) + "\n")
    return _report([*rows, *fam_rows], wall, cmd, out, (fam_wall, cmd) if fam_rows else None)


def _explain(arg: Sequence[str], preset: str) -> int:
    from sitl.terrain import PROFILES

    name, seed = arg
    if name not in PROFILES or not seed.lstrip("-").isdigit():
        print(
            f"tools.envelope: error: --explain {name} {seed}: a terrain of {', '.join(PROFILES)} and an "
            "integer seed",
            file=sys.stderr,
        )
        return 2
    base = family_grid([preset], [family_names()[0]], (0,), (BEST,))[0]
    scn = dataclasses.replace(base, terrain=name, seed=int(seed))
    r = explain_flight(scn, "out/envelope/explain")
    print(
        f"{name}{seed} {preset} {'+'.join(BEST)}: rms {r['rms_err']:.3f} m, oracle {r['oracle_rms']:.3f} m, "
        f"x{r['rms_err'] / r['oracle_rms']:.2f}; mean speed {r['mean_speed']:.2f} m/s (cruise "
        f"{r['cruise_speed']:.2f}), oracle's {r['oracle_mean_speed']:.2f}; failure: {r['failure'] or '-'}"
    )
    for q in r["pieces"]:
        if not math.isfinite(q["rms"]):
            print(f"  x {q['from_m']:5.1f}-{q['to_m']:5.1f} m: not flown")
            continue
        print(
            f"  x {q['from_m']:5.1f}-{q['to_m']:5.1f} m: {100 * q['share']:3.0f} % of the squared error, rms "
            f"{q['rms']:.2f} m (max {q['max']:.2f}) at {q['v']:.1f} m/s; oracle rms {q['oracle_rms']:.2f} m "
            f"(max {q['oracle_max']:.2f}) at {q['oracle_v']:.1f} m/s"
        )
    return 0


def run_families(
    preset_names: Sequence[str],
    families: Sequence[str],
    seeds: Sequence[int],
    work: Path,
    jobs: int | None,
    dask,
    progress: bool,
    command: str,
) -> tuple[list[dict], float]:
    """Fly the random families' grid (``family_grid``, both methods) with their oracles; the rows and the
    wall time, recorded in ``work``/families.json and families-run.json (for ``--render-only``)."""
    from tools.sweep import write_rows

    t0 = time.perf_counter()
    rows = run(family_grid(preset_names, families, seeds), work, jobs, dask, progress=progress)
    wall = time.perf_counter() - t0
    write_rows(rows, json_path=work / "families.json")
    (work / "families-run.json").write_text(json.dumps({"wall_s": wall, "command": command}) + "\n")
    return rows, wall


def _load_families(work: Path) -> tuple[dict | None, list[dict]]:
    if not (work / "families.json").exists():
        return None, []
    meta = json.loads((work / "families-run.json").read_text())
    return meta, json.loads((work / "families.json").read_text())


def _families_report(rows: list[dict], wall: float, cmd: str, out: Path) -> int:
    """Rewrite only the families' section of ``out``/envelope.md (created if missing); summary on stdout."""
    md = out / "envelope.md"
    text = md.read_text() if md.exists() else "# The envelope: every airframe, clearance, speed and terrain\n"
    out.mkdir(parents=True, exist_ok=True)
    try:
        md.write_text(replace_section(text, families_markdown(rows, wall, cmd)))
    except ValueError as e:
        print(f"tools.envelope: error: {md}: {e}", file=sys.stderr)
        return 2
    _print_families(rows)
    print(f"{len(rows)} flights in {wall:.0f} s -> {md} (the families' section)", file=sys.stderr)
    return 0


def _print_families(rows: Sequence[dict]) -> None:
    for s in family_summary(rows):
        print(
            f"{s['family']:>14} {s['preset']:>14} {s['method']:>14}: {s['failed']}/{s['flights']} failed "
            f"({', '.join(s['failures']) or '-'}), contacts {s['contacts']}, min clearance "
            f"{s['min_clear']:.2f} m, x oracle median {_ratio_cell(s['ratio_median'])} worst "
            f"{_ratio_cell(s['ratio_worst'])}, aim {FAMILY_AIM:g} {'met' if s['meets'] else 'NOT met'}"
        )


def _report(
    rows: list[dict], wall: float, cmd: str, out: Path, families: tuple[float, str] | None = None
) -> int:
    """docs/envelope.md (or ``out``) and the plots from the rows; the summary on stdout."""
    plots = {}
    name = "envelope"
    grid_rows = [r for r in rows if not r.get("family")]
    for pr in sorted({r["preset"] for r in grid_rows}):
        rel = f"{name}/{pr}.png"
        try:
            plot_preset(grid_rows, pr, out / rel)
            plots[pr] = rel
        except ImportError:
            log.warning("no matplotlib: no plots")
    md = markdown(rows, wall, cmd, plots, families)
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{name}.md").write_text(md)
    for s in summarize(grid_rows):
        print(
            f"{s['preset']:>14} {s['method']:>16}: {s['completed']}/{s['flights']} completed, "
            f"{s['as_asked']} flown as asked (below floor {s['below_floor']}, too high {s['too_high']}, "
            f"slow {s['slow']}), {s['at_speed']} at speed, contacts {s['contacts']} "
            f"({s['contacts_applies']} where it applies), min clearance {s['min_clear']:.2f} m, "
            f"median x oracle {s['ratio_median']:.2f}"
        )
    _print_families(rows)
    print(f"{len(rows)} flights in {wall:.0f} s -> {out / (name + '.md')}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
