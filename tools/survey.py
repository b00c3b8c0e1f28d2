"""The survey benchmark (issue 19 part 6): ``python -m tools.survey`` -> ``docs/survey.md`` (+ JSON, PNG).

A lawnmower (``tools.survey_flight.pattern_for``: ``LINES`` lines due north, ``SPACING_M`` apart, ``LENGTH_M``
long, each next one to the east) over seeded 2-D fields (``FIELDS``: a hillside sloping across the lines,
rolling hills, a ridge crossing at 60 deg; ``--fields`` takes any ``sitl --field`` spec too), at terrain-frame
heights ``HEIGHTS_M``, speeds ``SPEEDS_MPS``, in a steady wind ``WINDS_MPS`` from the west (across the
lines), flown in-process (``tools.survey_flight``) by

* ``auto``: the emulated autopilot's own AUTO, its rangefinder looking straight down (ArduCopter: the
  terrain-frame waypoints followed with its surface tracking; PX4 refuses terrain frames and flies the
  heights above home as given) -- the baseline;
* ``companion-position`` / ``companion-attitude``: the companion (``[mission] plan = "lawnmower"``, the
  45 deg beam, the envelope look-ahead) with position or attitude output,

each in both flavors (``ardupilot``, ``px4``). A flight is **failed** (and shown and counted as such, never
averaged) when the mission was not flown to its end (the reason ``tools.survey_flight`` gives), when it
touched the ground (lowest clearance under ``CONTACT_M``), when a line was not flown, or when its mean speed
on the lines is under ``SLOW_FRACTION`` of the asked speed (too slow). Every companion row carries the ratio
of its clearance rms to the ``auto`` row of the same flavor, field, height, speed and wind.

    python -m tools.survey [--quick | --full] [--fields F;F] [--heights 3,5,20] [--speeds 3,7,12]
        [--winds 0,5,10] [--methods auto,companion-position,companion-attitude] [--flavors ardupilot,px4]
        [--workers 2] [--out docs/survey.md] [--no-png]

The flights are seeded (the field's ``--seed``, the sensor noise), so the same command writes the same
tables; only the wall times differ.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from tools.survey_flight import CONTACT_M, fly_auto, fly_companion, pattern_for

FIELDS = (
    ("hillside", "hillside:lead_m=0"),
    ("hills", "hills:lead_m=5,length_m=70,width_m=80,count=6,height_m=3"),
    ("ridge", "ridge:at_m=30,angle_deg=60,height_m=4,half_width_m=10,lead_m=5,length_m=70,width_m=80"),
)
SEED = 1
HEIGHTS_M = (3.0, 5.0, 20.0)
SPEEDS_MPS = (3.0, 7.0, 12.0)
WINDS_MPS = (0.0, 5.0, 10.0)
WIND_FROM_DEG = 270.0  # from the west: across the lines (due north)
METHODS = ("auto", "companion-position", "companion-attitude")
FLAVORS = ("ardupilot", "px4")
LINES, SPACING_M, LENGTH_M = 4, 8.0, 40.0
MAX_S = 400.0  # s of simulated time per flight: not flown to its end by then = failed
SLOW_FRACTION = 0.5  # mean speed on the lines under this fraction of the asked speed: too slow (failed)
QUICK = {"heights": (5.0,), "speeds": (7.0,), "winds": (5.0,)}
PATH_EVERY = 20  # samples (100 Hz): the flown path kept for the picture at 5 Hz


def wind_spec(w: float) -> str:
    return "" if w == 0 else f"{w:g}@{WIND_FROM_DEG:g}"


def fly_one(spec: dict) -> dict:
    """One flight of the grid: ``spec`` = field (name), field_spec, seed, height, speed, wind, flavor,
    method, lines, spacing, length, max_s, slow_fraction. Returns the row (see :func:`make_row`) with
    ``path``: (x, y, clearance) at 5 Hz, and ``wall_s``."""
    t0 = time.perf_counter()
    pattern = pattern_for(spec["lines"], spec["spacing"], spec["length"], spec["height"], spec["speed"])
    kw = dict(flavor=spec["flavor"], field_spec=spec["field_spec"], wind=wind_spec(spec["wind"]),
              seed=spec["seed"], max_s=spec["max_s"])  # fmt: skip
    try:
        if spec["method"] == "auto":
            f = fly_auto(pattern, **kw)
        else:
            f = fly_companion(pattern, mode=spec["method"].split("-", 1)[1], **kw)
    except Exception as e:  # a flight that could not be flown is a failed row, with the reason
        row = make_row(spec, None, error=f"{type(e).__name__}: {e}")
    else:
        row = make_row(spec, f)
        row["path"] = [(round(x, 2), round(y, 2), round(c, 3)) for _, x, y, c in f.samples[::PATH_EVERY]]
    row["wall_s"] = time.perf_counter() - t0
    return row


def make_row(spec: dict, flight, error: str = "") -> dict:
    """The table's row of one flight (``flight``: a ``tools.survey_flight.SurveyFlight``, None when it
    raised ``error``): the grid's key, ``complete`` and ``failed`` (the reasons), and the totals."""
    key = {k: spec[k] for k in ("field", "field_spec", "seed", "height", "speed", "wind", "flavor", "method",
                                "lines", "spacing", "length")}  # fmt: skip
    if flight is None:
        return {**key, "complete": False, "failed": [error], "status": error, "sim_s": 0.0}
    m, t = flight.metrics, flight.metrics["total"]
    failed = list(m["failed"])
    if flight.crashed:
        failed.append("crashed")  # into the ground: the simulator stops the flight there
    if t["ground_contact"]:
        failed.append(f"ground contact (lowest {t['lowest_clearance_m']:.2f} m)")
    asked = spec["speed"]
    slow = spec.get("slow_fraction", SLOW_FRACTION)
    if t["lines_time_s"] > 0 and t["mean_speed_mps"] < slow * asked:
        failed.append(f"too slow: {t['mean_speed_mps']:.2f} of {asked:g} m/s on the lines")
    failed = list(dict.fromkeys(failed))
    return {
        **key,
        "complete": not failed,
        "failed": failed,
        "status": flight.status,
        "sim_s": flight.sim_s,
        **{k: t[k] for k in ("clearance_rms_m", "clearance_err_min_m", "clearance_err_max_m",
                             "lowest_clearance_m", "ground_contact", "cross_track_rms_m", "cross_track_max_m",
                             "time_s", "lines_time_s", "mean_speed_mps", "within_band")},
    }  # fmt: skip


def contact(row: dict) -> bool:
    """Ground contact: under ``CONTACT_M`` in the samples, or the simulator's crash (it stops the flight)."""
    return bool(row.get("ground_contact")) or "crashed" in row["failed"]


def match_key(row: dict) -> tuple:
    return tuple(
        row[k] for k in ("field", "seed", "height", "speed", "wind", "flavor", "lines", "spacing", "length")
    )


def add_ratios(rows: list[dict]) -> list[dict]:
    """Every companion row's ``ratio``: its clearance rms over the ``auto`` row's with the same
    :func:`match_key` (None: no such row, or either rms not a number); ``ratio_both_complete``: both flights
    complete. AUTO rows get no ratio."""
    auto = {match_key(r): r for r in rows if r["method"] == "auto"}
    for r in rows:
        if r["method"] == "auto":
            continue
        b = auto.get(match_key(r))
        c_rms, b_rms = r.get("clearance_rms_m", math.nan), (b or {}).get("clearance_rms_m", math.nan)
        ok = b is not None and math.isfinite(c_rms) and math.isfinite(b_rms) and b_rms > 0
        r["ratio"] = c_rms / b_rms if ok else None
        r["ratio_both_complete"] = bool(ok and r["complete"] and b["complete"])
    return rows


def method_name(row: dict) -> str:
    return f"{row['method']} ({row['flavor']})"


def summary(rows: list[dict]) -> list[dict]:
    """Per method and flavor: flights, complete, failed, ground contacts, the median clearance rms over the
    complete flights, the median ratio over the companion rows whose flight and AUTO's both completed."""
    out = []
    for meth in METHODS:
        for fl in FLAVORS:
            rs = [r for r in rows if r["method"] == meth and r["flavor"] == fl]
            if not rs:
                continue
            done = [r for r in rs if r["complete"]]
            flown = [r["clearance_rms_m"] for r in rs if math.isfinite(r.get("clearance_rms_m", math.nan))]
            ratios = [r["ratio"] for r in rs if r.get("ratio_both_complete")]
            ratios_all = [r["ratio"] for r in rs if r.get("ratio") is not None]
            out.append({
                "method": meth, "flavor": fl, "flights": len(rs), "complete": len(done),
                "failed": len(rs) - len(done), "contacts": sum(contact(r) for r in rs),
                "too_slow": sum(any(f.startswith("too slow") for f in r["failed"]) for r in rs),
                "median_rms_m": statistics.median(r["clearance_rms_m"] for r in done) if done else None,
                "median_rms_all_m": statistics.median(flown) if flown else None,
                "median_ratio": statistics.median(ratios) if ratios else None, "ratios": len(ratios),
                "ratio_le_half": sum(x <= 0.5 for x in ratios),
                "median_ratio_all": statistics.median(ratios_all) if ratios_all else None,
                "ratios_all": len(ratios_all), "ratio_all_le_half": sum(x <= 0.5 for x in ratios_all),
            })  # fmt: skip
    return out


def grid(fields, heights, speeds, winds, methods, flavors, *, seed: int = SEED, lines: int = LINES,
         spacing: float = SPACING_M, length: float = LENGTH_M, max_s: float = MAX_S,
         slow_fraction: float = SLOW_FRACTION) -> list[dict]:  # fmt: skip
    """The specs of the grid, in the table's order."""
    return [
        dict(
            field=name,
            field_spec=fs,
            seed=seed,
            height=h,
            speed=v,
            wind=w,
            flavor=fl,
            method=m,
            lines=lines,
            spacing=spacing,
            length=length,
            max_s=max_s,
            slow_fraction=slow_fraction,
        )  # fmt: skip
        for name, fs in fields
        for h in heights
        for v in speeds
        for w in winds
        for fl in flavors
        for m in methods
    ]


def run(specs: list[dict], workers: int = 1, progress=None) -> list[dict]:
    """Fly every spec (a process pool of ``workers``; 1: in this process); rows in the specs' order."""
    if workers <= 1:
        rows = []
        for s in specs:
            rows.append(fly_one(s))
            if progress:
                progress(rows[-1], len(rows), len(specs))
        return add_ratios(rows)
    rows = [None] * len(specs)
    with ProcessPoolExecutor(max_workers=workers) as ex:
        futs = {ex.submit(fly_one, s): i for i, s in enumerate(specs)}
        from concurrent.futures import as_completed

        for n, fut in enumerate(as_completed(futs), 1):
            rows[futs[fut]] = fut.result()
            if progress:
                progress(rows[futs[fut]], n, len(specs))
    return add_ratios(rows)


# ---------------------------------------------------------------- the page
def _f(v, fmt: str = ".3f") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return format(v, fmt)


def result_cell(row: dict) -> str:
    return "complete" if row["complete"] else "**FAILED**: " + "; ".join(row["failed"])


def markdown(rows: list[dict], *, command: str, wall_s: float, workers: int, grid_desc: str,
             full_size: int, picture: str | None, picture_note: str, load: str = "") -> str:  # fmt: skip
    s = summary(rows)
    out = [
        "# The survey benchmark (issue 19 part 6)",
        "",
        "Generated by `tools/survey.py` (its docstring says how each flight is flown and judged); "
        "do not edit by hand. What the runs show, which runs were made and how long each took: "
        "[missions.md](missions.md#the-survey-benchmark-issue-19-part-6).",
        "",
        f"    {command}",
        "",
        f"{len(rows)} flights ({grid_desc}) in **{wall_s:.0f} s** wall time with {workers} worker(s) "
        f"(load average at the start: {load or _load()}). The full grid (`--full`) is {full_size} flights"
        + (
            ": this page is all of it."
            if len(rows) == full_size
            else f"; this page is the subset above ({len(rows)} of {full_size})."
        )  # fmt: skip
        + " The same command gives the same tables (seeded); only the wall times differ.",
        "",
        f"The pattern: {LINES} lines due north, {SPACING_M:g} m apart, {LENGTH_M:g} m long, from 10 m north "
        f"of home, each next one to the east (`tools.survey_flight.pattern_for`); take-off, the lines, RTL. "
        f"Measured on each line's part 5 m or more from its ends and within half a spacing of it, from the "
        f"truth at 100 Hz (`tools.survey_flight.mission_metrics`). Wind: steady, from {WIND_FROM_DEG:g} deg "
        f"(across the lines). The realistic quad, full physics, the rangefinder gaussian 0.02 m; AUTO's "
        f"beam straight down, the companion's 45 deg forward. A flight is **failed** when not flown to its "
        f"end (within {MAX_S:g} s of simulated time), on ground contact (under {CONTACT_M:g} m), a line not "
        f"flown, or too slow (under {SLOW_FRACTION:g} x the asked speed on the lines); the medians below are "
        f"over the complete flights only, and the failed ones are counted beside them. ratio = the "
        f"companion's clearance rms / AUTO's on the same flavor, field, height, speed and wind (the issue's "
        f"bar: at most 0.5); PX4's AUTO refuses terrain frames and flies the heights above home.",
        "",
        "## Summary",
        "",
        "| method | flights | complete | failed | of them too slow | ground contacts | "
        "median clearance rms m: complete / all flown | median ratio: both complete / all | "
        "ratio <= 0.5: both complete / all |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in s:
        if r["method"] == "auto":
            ratio = half = "-"
        else:
            ratio = (
                f"{_f(r['median_ratio'])} (of {r['ratios']}) / "
                f"{_f(r['median_ratio_all'])} (of {r['ratios_all']})"
            )
            half = f"{r['ratio_le_half']} of {r['ratios']} / {r['ratio_all_le_half']} of {r['ratios_all']}"
        out.append(
            f"| {r['method']} ({r['flavor']}) | {r['flights']} | {r['complete']} | {r['failed']} | "
            f"{r['too_slow']} | {r['contacts']} | {_f(r['median_rms_m'])} / {_f(r['median_rms_all_m'])} | "
            f"{ratio} | {half} |"
        )
    out += [
        "",
        '"all flown": every flight with a clearance rms, the failed ones included (they are failed all the '
        'same: the columns before say how many and why); "both complete": the companion\'s flight and '
        "AUTO's on the same mission both complete.",
    ]
    out += ["", "## The fields", ""]
    for name, spec in sorted({(r["field"], r["field_spec"]) for r in rows}):
        out.append(f'* `{name}`: `--field "{spec}" --seed {rows[0]["seed"]}`')
    if picture:
        out += ["", "## One mission, top-down", "", picture_note, "", f"![survey]({picture})"]
    elif picture_note:
        out += ["", "## One mission, top-down", "", picture_note]
    out += [
        "",
        "## Every flight",
        "",
        "| field | height m | speed m/s | wind m/s | method | result | clearance rms m | err min / max m | "
        "lowest m | cross-track rms / max m | time s | speed on the lines m/s | within +-0.5 m | ratio |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        ratio = "" if r["method"] == "auto" else _f(r.get("ratio"))
        g = r.get
        band = _f(100 * r["within_band"] if "within_band" in r else None, ".1f")
        out.append(
            f"| {r['field']} | {r['height']:g} | {r['speed']:g} | {r['wind']:g} | {method_name(r)} | "
            f"{result_cell(r)} | {_f(g('clearance_rms_m'))} | {_f(g('clearance_err_min_m'), '+.2f')} / "
            f"{_f(g('clearance_err_max_m'), '+.2f')} | {_f(g('lowest_clearance_m'), '.2f')} | "
            f"{_f(g('cross_track_rms_m'))} / {_f(g('cross_track_max_m'))} | {_f(g('time_s'), '.1f')} | "
            f"{_f(g('mean_speed_mps'), '.2f')} | {band} % | {ratio} |"
        )
    return "\n".join(out) + "\n"


def _load() -> str:
    try:
        return " ".join(f"{x:.1f}" for x in os.getloadavg())
    except OSError:
        return "unknown"


def representative(rows: list[dict]) -> tuple[dict | None, dict | None]:
    """The companion (position, ardupilot) and AUTO (ardupilot) flights of one mission: the first field's,
    nearest 5 m, 7 m/s, 5 m/s of wind in the grid."""
    comp = [
        r for r in rows if r["method"] == "companion-position" and r["flavor"] == "ardupilot" and "path" in r
    ]
    if not comp:
        return None, None
    first = comp[0]["field"]
    comp = [r for r in comp if r["field"] == first]
    c = min(comp, key=lambda r: (abs(r["height"] - 5), abs(r["speed"] - 7), abs(r["wind"] - 5)))
    a = next(
        (r for r in rows if r["method"] == "auto" and match_key(r) == match_key(c) and "path" in r), None
    )
    return c, a


def picture(rows: list[dict], path: Path) -> tuple[str | None, str]:
    """The top-down PNG of :func:`representative` (None and the reason when it cannot be drawn)."""
    c, a = representative(rows)
    if c is None:
        return None, "No companion (position, ardupilot) flight in this grid: no picture."
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None, "matplotlib is not installed: no picture."
    import numpy as np

    from sitl.terrain import make_field

    field = make_field(c["field_spec"], c["seed"])
    pattern = pattern_for(c["lines"], c["spacing"], c["length"], c["height"], c["speed"])
    xs = np.arange(-5.0, 10.0 + c["length"] + 10.0, 0.5)
    ys = np.arange(-10.0, (c["lines"] - 1) * c["spacing"] + 10.0, 0.5)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    H = np.asarray(field.heights(X.ravel(), Y.ravel())).reshape(X.shape)
    flights = [(c, "companion, position output")] + ([(a, "ArduCopter AUTO, rangefinder down")] if a else [])
    fig, axes = plt.subplots(1, len(flights), figsize=(6.0 * len(flights), 6.0), squeeze=False)
    for ax, (r, title) in zip(axes[0], flights, strict=True):
        im = ax.pcolormesh(ys, xs, H, shading="auto", cmap="terrain")  # east across, north up
        for (n0, e0), (n1, e1) in pattern.lines:
            ax.plot([e0, e1], [n0, n1], "k--", lw=1.0)
        p = np.array(r["path"])
        sc = ax.scatter(p[:, 1], p[:, 0], c=p[:, 2] - r["height"], s=4, cmap="coolwarm", vmin=-1.5, vmax=1.5)
        ax.set_title(f"{title}\nclearance rms {r['clearance_rms_m']:.3f} m, cross-track rms "
                     f"{r['cross_track_rms_m']:.3f} m")  # fmt: skip
        ax.set_xlabel("east, m")
        ax.set_ylabel("north, m")
        ax.set_aspect("equal")
        fig.colorbar(im, ax=ax, shrink=0.6, label="ground height, m")
        fig.colorbar(sc, ax=ax, shrink=0.6, label="clearance error, m")
    fig.suptitle(
        f"{c['field']} (seed {c['seed']}), {c['height']:g} m, {c['speed']:g} m/s, "
        f"wind {c['wind']:g} m/s from the west"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=90, bbox_inches="tight")
    plt.close(fig)
    note = (
        f"`{c['field']}`, {c['height']:g} m above the ground, {c['speed']:g} m/s, {c['wind']:g} m/s from "
        f"the west, ArduPilot flavor: the field's height map, the pattern (dashed) and the flown paths "
        f"(from the engagement / AUTO's take-off to the end, at 5 Hz) coloured by the clearance error."
    )
    return path.name, note


# ---------------------------------------------------------------- the command
def _floats(text: str, what: str) -> tuple[float, ...]:
    try:
        vals = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise ValueError(f"--{what} must be numbers separated by commas, got {text!r}") from None
    if not vals or any(not math.isfinite(v) or v < 0 for v in vals):
        raise ValueError(f"--{what} must be finite numbers >= 0, got {text!r}")
    if what != "winds" and any(v == 0 for v in vals):
        raise ValueError(f"--{what} must be > 0, got {text!r}")
    return vals


def _choices(text: str, allowed: tuple[str, ...], what: str) -> tuple[str, ...]:
    vals = tuple(v.strip() for v in text.split(",") if v.strip())
    bad = [v for v in vals if v not in allowed]
    if bad or not vals:
        raise ValueError(
            f"--{what}: unknown {bad[0]!r} (one of {', '.join(allowed)})" if bad else f"--{what} is empty"
        )
    return vals


def _fields(text: str | None) -> tuple[tuple[str, str], ...]:
    """``name`` of ``FIELDS`` or any ``sitl --field`` spec, separated by ``;``; each must build."""
    from sitl.terrain import make_field

    if text is None:
        return FIELDS
    known = dict(FIELDS)
    out = []
    for item in (v.strip() for v in text.split(";")):
        if not item:
            continue
        spec = known.get(item, item)
        make_field(spec, SEED)  # raises ValueError naming what is wrong
        out.append((item if item in known else spec.split(":", 1)[0], spec))
    if not out:
        raise ValueError("--fields is empty")
    return tuple(out)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tools.survey", description=__doc__.splitlines()[0])
    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "--quick", action="store_true", help="a small subset: every field at 5 m, 7 m/s, 5 m/s wind"
    )
    g.add_argument("--full", action="store_true", help="the whole grid (the default)")
    p.add_argument(
        "--fields", default=None, help="names of the built-in fields or sitl --field specs, ';'-separated"
    )
    p.add_argument("--heights", default=None)
    p.add_argument("--speeds", default=None)
    p.add_argument("--winds", default=None, help="m/s, from the west (across the lines)")
    p.add_argument("--methods", default=",".join(METHODS))
    p.add_argument("--flavors", default=",".join(FLAVORS))
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out", default="docs/survey.md", help="the page; the JSON and the PNG beside it")
    p.add_argument("--no-png", action="store_true")
    p.add_argument(
        "--from-json", default=None, metavar="JSON", help="write the page of a run's JSON, no flights"
    )
    a = p.parse_args(argv)
    try:
        if a.workers < 1:
            raise ValueError(f"--workers must be >= 1, got {a.workers}")
        base = QUICK if a.quick else {"heights": HEIGHTS_M, "speeds": SPEEDS_MPS, "winds": WINDS_MPS}
        fields = _fields(a.fields)
        heights = _floats(a.heights, "heights") if a.heights else base["heights"]
        speeds = _floats(a.speeds, "speeds") if a.speeds else base["speeds"]
        winds = _floats(a.winds, "winds") if a.winds else base["winds"]
        methods = _choices(a.methods, METHODS, "methods")
        flavors = _choices(a.flavors, FLAVORS, "flavors")
        out = Path(a.out)
        if out.suffix != ".md":
            raise ValueError(f"--out must be a .md file, got {a.out!r}")
        if not out.parent.is_dir():
            raise ValueError(f"--out: no directory {str(out.parent)!r}")
    except ValueError as e:
        print(f"tools.survey: error: {e}", file=sys.stderr)
        return 2
    if a.from_json:
        return _from_json(a.from_json, out, a.no_png)
    specs = grid(fields, heights, speeds, winds, methods, flavors)
    full_size = len(FIELDS) * len(HEIGHTS_M) * len(SPEEDS_MPS) * len(WINDS_MPS) * len(METHODS) * len(FLAVORS)
    desc = (f"fields {', '.join(n for n, _ in fields)}; heights {', '.join(f'{v:g}' for v in heights)} m; "
            f"speeds {', '.join(f'{v:g}' for v in speeds)} m/s; winds {', '.join(f'{v:g}' for v in winds)} "
            f"m/s; {', '.join(methods)}; {', '.join(flavors)}")  # fmt: skip
    cmd = "python -m tools.survey " + " ".join(
        (f"'{x}'" if (" " in x or ";" in x) else x) for x in (argv if argv is not None else sys.argv[1:])
    )
    print(f"{len(specs)} flights: {desc}", file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    load = _load()

    def progress(row, n, total):
        print(f"[{n}/{total}] {row['field']} {row['height']:g} m {row['speed']:g} m/s wind {row['wind']:g} "
              f"{method_name(row)}: {result_cell(row)} rms {_f(row.get('clearance_rms_m'))} "
              f"({row['wall_s']:.1f} s)", file=sys.stderr, flush=True)  # fmt: skip

    rows = run(specs, a.workers, progress)
    wall = time.perf_counter() - t0
    png, note = (None, "") if a.no_png else picture(rows, out.with_suffix(".png"))
    text = markdown(rows, command=cmd.strip(), wall_s=wall, workers=a.workers, grid_desc=desc,
                    full_size=full_size, picture=png, picture_note=note, load=load)  # fmt: skip
    out.write_text(text)
    c, b = representative(rows)
    keep = {id(c), id(b)}
    js = {
        "command": cmd.strip(), "wall_s": wall, "workers": a.workers, "load_at_start": load, "grid": desc,
        "full_size": full_size, "summary": summary(rows),
        "rows": [{k: v for k, v in r.items() if k != "path" or id(r) in keep} for r in rows],
    }  # fmt: skip
    out.with_suffix(".json").write_text(json.dumps(js, indent=1, default=float) + "\n")
    print(f"wrote {out} ({len(rows)} flights, {wall:.0f} s)", file=sys.stderr)
    return 0


def _from_json(path: str, out: Path, no_png: bool) -> int:
    try:
        js = json.loads(Path(path).read_text())
        rows = js["rows"]
    except (OSError, ValueError, KeyError, TypeError) as e:
        print(f"tools.survey: error: --from-json {path}: {type(e).__name__}: {e}", file=sys.stderr)
        return 2
    try:
        png, note = (None, "") if no_png else picture(rows, out.with_suffix(".png"))
        text = markdown(
            rows, command=js["command"], wall_s=js["wall_s"], workers=js["workers"], grid_desc=js["grid"],
            full_size=js["full_size"], picture=png, picture_note=note, load=js["load_at_start"],
        )  # fmt: skip
    except (KeyError, TypeError) as e:
        print(f"tools.survey: error: --from-json {path}: a row without {e}", file=sys.stderr)
        return 2
    out.write_text(text)
    if out.with_suffix(".json") != Path(path):
        out.with_suffix(".json").write_text(json.dumps({**js, "summary": summary(rows)}, indent=1) + "\n")
    print(f"wrote {out} from {path} ({len(rows)} flights)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
