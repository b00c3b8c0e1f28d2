"""One lawnmower mission over the SITL's 2-D world, flown in-process (lockstep: the simulator steps one
period, the companion answers), by the companion (``[mission] plan``: leg by leg, look-ahead terrain
following) or by the emulated autopilot's own AUTO (the baseline: ArduCopter's terrain-frame waypoints and
its downward rangefinder; PX4's AUTO flies the altitudes above home as given), and measured from the truth.

* ``fly_companion(...)`` / ``fly_auto(...)`` -> a :class:`SurveyFlight`: the truth every period
  (t, x, y, clearance above the ground under the vehicle) from the companion's engagement / AUTO's start,
  whether the mission was flown to its end, and ``metrics`` (:func:`mission_metrics`).
* ``mission_metrics(samples, pattern, asked_m)``: per line of the pattern and in total -- clearance error
  rms / min / max against the asked height, ground contact, cross-track rms / max, time, mean speed, the
  fraction of the samples within +-0.5 m of the asked height -- on each line's part ``trim_m`` or more from
  both ends and within half a spacing of it (the turns are the autopilot's or the companion's business).
  A mission not flown to its end is ``failed`` with the reason. Per line also where the vehicle first flies
  ``REACH_FRACTION`` of the asked speed along it (``reach_m`` from the line's start, None: never) and how
  long after it left the line's first metre (``reach_s``, the turn's hold not counted): the corner's cost
  on the line.

    python -m tools.survey_flight [--who companion|auto|both] [--flavor ardupilot] [--mode position]
        [--lines 6] [--spacing 10] [--length 40] [--height 10] [--speed 7] [--wind 7@270]
        [--field hillside] [--seed 1] [--extra-beam tf03@0 --sensors 0,1=tf03] [--json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from dataclasses import dataclass, field

from companion.missionfile import MissionFileError
from tools.mission import Gcs, Pattern, lawnmower, lawnmower_pattern

BAND_M = 0.5  # m: "within the asked height" (the spraying figure)
CONTACT_M = 0.05  # m above the ground: a sample this low is ground contact
TRIM_M = 5.0  # m of each line's ends left to the turns
REACH_FRACTION = 0.95  # of the asked speed: a line's ``reach_m`` / ``reach_s``
SPEED_WINDOW_S = 0.1  # s over which the along-track speed is taken for them


@dataclass
class SurveyFlight:
    who: str
    status: str
    complete: bool  # flown to the mission's end (companion: every leg, then the hold; AUTO: landed, disarmed)
    crashed: bool
    samples: list = field(repr=False)  # (t, x, y, clearance) from the engagement / the mission's start
    metrics: dict = field(default_factory=dict)
    sim_s: float = 0.0


def mission_metrics(samples, pattern: Pattern, asked_m: float, complete: bool = True, why: str = "",
                    trim_m: float = TRIM_M) -> dict:  # fmt: skip
    """``samples``: (t, x, y, clearance m) in time order. See the module docstring."""
    band = 0.5 * pattern.spacing_m
    lines, all_err, all_e, contact_any = [], [], [], False
    for a, b in pattern.lines:
        ux, uy = b[0] - a[0], b[1] - a[1]
        length = math.hypot(ux, uy)
        ux, uy = ux / length, uy / length
        err, es, ts, ss = [], [], [], []
        on = []  # (t, s) within half a spacing of the line, from 1 m before its start to its end
        for t, x, y, c in samples:
            s = (x - a[0]) * ux + (y - a[1]) * uy
            e = -(x - a[0]) * uy + (y - a[1]) * ux
            if -1.0 <= s <= length and abs(e) < band:
                on.append((t, s))
            if trim_m <= s <= length - trim_m and abs(e) < band:
                err.append(c - asked_m)
                es.append(e)
                ts.append(t)
                ss.append(s)
        if not err:
            lines.append({"samples": 0})
            continue
        contact = min(c for c in (asked_m + v for v in err)) < CONTACT_M
        contact_any |= contact
        span_t = ts[-1] - ts[0]
        lines.append(
            {
                "samples": len(err),
                "clearance_rms_m": _rms(err),
                "clearance_err_min_m": min(err),
                "clearance_err_max_m": max(err),
                "ground_contact": contact,
                "cross_track_rms_m": _rms(es),
                "cross_track_max_m": max(abs(v) for v in es),
                "time_s": span_t,
                "mean_speed_mps": (max(ss) - min(ss)) / span_t if span_t > 0 else 0.0,
                "within_band": sum(abs(v) <= BAND_M for v in err) / len(err),
                **_reach(on, REACH_FRACTION * pattern.speed_mps),
            }
        )
        all_err += err
        all_e += es
    # ground contact anywhere from the start to the end of the samples (the turns too)
    low = min((c for _, _, _, c in samples), default=math.inf)
    contact_any |= low < CONTACT_M
    flown = [ln for ln in lines if ln["samples"]]
    failed = [] if complete else [why or "not flown to its end"]
    if len(flown) < len(lines):
        failed.append(f"{len(lines) - len(flown)} of {len(lines)} lines not flown")
    total = {
        "clearance_rms_m": _rms(all_err) if all_err else math.nan,
        "clearance_err_min_m": min(all_err, default=math.nan),
        "clearance_err_max_m": max(all_err, default=math.nan),
        "lowest_clearance_m": low,
        "ground_contact": contact_any,
        "cross_track_rms_m": _rms(all_e) if all_e else math.nan,
        "cross_track_max_m": max((abs(v) for v in all_e), default=math.nan),
        "time_s": samples[-1][0] - samples[0][0] if samples else 0.0,
        "lines_time_s": sum(ln["time_s"] for ln in flown),
        "mean_speed_mps": (
            sum(ln["mean_speed_mps"] * ln["time_s"] for ln in flown)
            / max(sum(ln["time_s"] for ln in flown), 1e-9)
        ),  # fmt: skip
        "within_band": sum(abs(v) <= BAND_M for v in all_err) / len(all_err) if all_err else 0.0,
    }
    return {"lines": lines, "total": total, "complete": not failed, "failed": failed}


def _reach(on, speed: float) -> dict:
    """``reach_m``: the along-track position where the speed along the line (over ``SPEED_WINDOW_S``) first
    reaches ``speed``; ``reach_s``: the time from the last sample before it in the line's first metre (the
    vehicle leaving the corner) to there. None both when it never does."""
    left_t, j = None, 0
    for t, s in on:
        if s < 1.0:
            left_t = t
        while on[j][0] < t - SPEED_WINDOW_S:
            j += 1
        t0, s0 = on[j]
        if left_t is not None and t - t0 >= 0.5 * SPEED_WINDOW_S and (s - s0) / (t - t0) >= speed:
            return {"reach_m": s, "reach_s": t - left_t}
    return {"reach_m": None, "reach_s": None}


def _rms(v) -> float:
    return math.sqrt(sum(x * x for x in v) / len(v))


def pattern_for(lines: int, spacing: float, length: float, height: float, speed: float) -> Pattern:
    """Lines due north from 10 m north of home, each next one ``spacing`` to the east (down the hillside,
    which rises to the track's left)."""
    return lawnmower_pattern(lines, 0.0, spacing, length, height, speed, terrain=True, start=(10.0, 0.0))


def _sim(flavor: str, field_spec: str, wind: str, seed: int, tilt_deg: float, orientation: str, pipe_end,
         airborne_m: float | None = None, extra_beams: tuple[str, ...] = ()):  # fmt: skip
    from sitl.sim import SimConfig, Simulator

    air = {} if airborne_m is None else {"start_airborne": True, "start_alt_m": airborne_m}
    cfg = SimConfig(
        flavor=flavor, preset="realistic", physics="full", terrain="flat", field_spec=field_spec, wind=wind,
        seed=seed, noise="gaussian", noise_m=0.02, tilt_deg=tilt_deg, orientation=orientation, lockstep=False,
        extra_beams=tuple(extra_beams), **air,
    )  # fmt: skip
    return Simulator(cfg, pipe_end if isinstance(pipe_end, list) else [pipe_end])


def companion_setup(pattern: Pattern, *, flavor: str = "ardupilot", mode: str = "position",
                    field_spec: str = "hillside", wind: str = "", seed: int = 1, tilt_deg: float = 45.0,
                    airborne: bool = False, source: str = "file", extra_beams: tuple[str, ...] = (),
                    sensors: str | None = None):  # fmt: skip
    """The SITL and the companion of :func:`fly_companion`, built and joined (the GCS's upload done when
    ``source`` is "autopilot"), not yet flown: ``(sim, comp)``. Step them as ``fly_companion`` does."""
    from companion.app import Companion
    from companion.config import load_config
    from companion.link.memory import pipe_pair
    from sitl.autopilot.geo import HOME_LAT_DEG, HOME_LON_DEG

    a, b = pipe_pair()
    g_a, g_b = pipe_pair()
    sim = _sim(
        flavor,
        field_spec,
        wind,
        seed,
        tilt_deg,
        "custom",
        [a, g_a],
        pattern.alt_m if airborne else None,
        extra_beams,
    )
    try:
        items = lawnmower(HOME_LAT_DEG, HOME_LON_DEG, pattern)
        if source == "autopilot":  # the GCS uploads; the companion gets no items but downloads them

            def pump() -> float:
                sim.step_period()
                return sim.period_dt

            gcs = Gcs(g_b, pump)
            gcs.wait(("NONE",), 0.2)
            up = gcs.upload(items, home_item=flavor == "ardupilot")
            if up.ack != 0:
                raise RuntimeError(f"upload refused: MISSION_ACK {up.ack}")
        controller = "position" if mode == "position" else "mpc"
        cfg = load_config(None, {
            "link": {"connect": "pipe", "sysid": 1},
            "mission": {"clearance_m": pattern.alt_m, "speed_mps": pattern.speed_mps, "tilt_deg": tilt_deg,
                        "auto_takeoff": not airborne,
                        "plan": "lawnmower" if source == "file" else "autopilot", "max_range_m": 70.0},
            "controller": {"name": controller, "mode": mode},
            "vehicle": {"airframe": "realistic"},
            "log": {"path": ""},
            "ingest": {"sensors": sensors},
        })  # fmt: skip
        given = items if source == "file" else None
        comp = Companion(cfg, b, log_path="", clock=lambda: sim.t, mission_items=given)
    except BaseException:
        sim.close()
        raise
    return sim, comp


def companion_running(sim, comp, max_s: float) -> bool:
    """The companion's mission is still going (fly_companion's loop condition)."""
    return not comp.done and sim.t < max_s and comp.state not in ("holding", "failsafe")


def fly_companion(pattern: Pattern, *, flavor: str = "ardupilot", mode: str = "position",
                  field_spec: str = "hillside", wind: str = "", seed: int = 1, tilt_deg: float = 45.0,
                  max_s: float = 400.0, airborne: bool = False, source: str = "file",
                  extra_beams: tuple[str, ...] = (), sensors: str | None = None) -> SurveyFlight:  # fmt: skip
    """The companion flies ``pattern`` (its items as a GCS would have planned them) from an auto take-off
    (``airborne``: from the SITL's start in the air at the pattern's height, in GUIDED / OFFBOARD, over
    home: the take-off's 8 s left out). ``source``: "file" -- the items handed over as a mission file's;
    "autopilot" -- a GCS (tools.mission.Gcs, on a second link) uploads them first, and the companion
    downloads them (``--mission autopilot``). ``extra_beams`` (``sitl --extra-beam``) and ``sensors`` (the
    companion's ``[ingest] sensors``, None: one beam): several rangefinders fused (docs/fusion.md)."""
    sim, comp = companion_setup(pattern, flavor=flavor, mode=mode, field_spec=field_spec, wind=wind,
                                seed=seed, tilt_deg=tilt_deg, airborne=airborne, source=source,
                                extra_beams=extra_beams, sensors=sensors)  # fmt: skip
    rows = []
    try:
        while companion_running(sim, comp, max_s):
            sim.step_period()
            comp.spin_once()
            if comp.state == "engaged":
                tr = sim.truth
                rows.append((sim.t, tr.x, tr.y, tr.alt - sim.terrain_h))
            if sim.crashed:
                break
    finally:
        comp.close()
        sim.close()
    return companion_result(sim, comp, rows, pattern)


def companion_result(sim, comp, rows, pattern: Pattern) -> SurveyFlight:
    """A finished (closed) companion flight judged: :class:`SurveyFlight` with its mission metrics."""
    complete = comp.mission.flown and comp.state == "holding"
    why = "" if complete else f"the companion stopped in {comp.state}: {comp.status}"
    f = SurveyFlight("companion", comp.status, complete, sim.crashed, rows, sim_s=sim.t)
    f.metrics = mission_metrics(rows, pattern, pattern.alt_m, complete and not sim.crashed, why)
    f.metrics["legs"] = comp.mission.legs_flown
    f.metrics["downloaded"] = comp.download is not None and comp.download.done
    # its own (companion.verdict) -- given only for a mission that ended: a flight cut short (a crash, the
    # time limit) was judged on what it flew so far, which may read "flown as asked" (the ridge crash did)
    ended = complete and not sim.crashed
    f.metrics["companion_verdict"] = (
        (comp.not_as_asked or "flown as asked")
        if ended
        else f"none: the mission did not end ({'crashed' if sim.crashed else 'stopped in ' + comp.state})"
    )
    return f


def auto_setup(pattern: Pattern, *, flavor: str = "ardupilot", field_spec: str = "hillside", wind: str = "",
               seed: int = 1, on_period=None):  # fmt: skip
    """The SITL of :func:`fly_auto` with the GCS script's mission uploaded and started: ``(sim, gcs,
    started)``; ``gcs.wait(("NONE",), dt)`` flies it on. ``on_period()`` is called after every period."""
    from companion.link.memory import pipe_pair
    from sitl.autopilot.geo import HOME_LAT_DEG, HOME_LON_DEG

    a, b = pipe_pair()
    sim = _sim(flavor, field_spec, wind, seed, 0.0, "pitch270", a)

    def pump() -> float:
        sim.step_period()
        if on_period is not None:
            on_period()
        return sim.period_dt

    gcs = Gcs(b, pump)
    try:
        gcs.wait(("NONE",), 1.1)  # the position estimate
        # PX4 refuses terrain frames: its AUTO gets the heights above home (and flies them as given)
        planned = pattern if flavor == "ardupilot" else dataclasses.replace(pattern, terrain=False)
        items = lawnmower(HOME_LAT_DEG, HOME_LON_DEG, planned)
        up = gcs.upload(items, home_item=flavor == "ardupilot")
        acks = gcs.start(flavor)
    except BaseException:
        sim.close()
        raise
    started = up.ack == 0 and all(x is not None and x.result == 0 for x in acks)
    return sim, gcs, started


def auto_running(sim, gcs, max_s: float) -> bool:
    """AUTO is still flying (fly_auto's loop condition, once started)."""
    return sim.autopilot.armed and gcs.t < max_s and not sim.crashed


def fly_auto(pattern: Pattern, *, flavor: str = "ardupilot", field_spec: str = "hillside", wind: str = "",
             seed: int = 1, max_s: float = 400.0) -> SurveyFlight:  # fmt: skip
    """The autopilot's own AUTO flies ``pattern`` (uploaded by the GCS script), its rangefinder looking down
    (what ArduCopter's surface tracking reads)."""
    rows = []
    on = [False]
    box = []

    def record() -> None:
        if on[0]:
            sim = box[0]
            tr = sim.truth
            rows.append((sim.t, tr.x, tr.y, tr.alt - sim.terrain_h))

    sim, gcs, started = None, None, False
    try:
        sim, gcs, started = auto_setup(pattern, flavor=flavor, field_spec=field_spec, wind=wind, seed=seed,
                                       on_period=record)  # fmt: skip
        box.append(sim)
        on[0] = started
        while started and auto_running(sim, gcs, max_s):
            gcs.wait(("NONE",), 1.0)
    finally:
        if sim is not None:
            sim.close()
    return auto_result(sim, started, rows, pattern)


def auto_trim(rows: list) -> list:
    """The pattern's samples: from AUTO's take-off (once 1 m up) to the RTL's landing (from its last time
    1 m up): the take-off and the landing are not ground contact."""
    begin, end = 0, len(rows)
    while begin < end and rows[begin][3] < 1.0:
        begin += 1
    while end > begin and rows[end - 1][3] < 1.0:
        end -= 1
    return rows[begin:end]


def auto_result(sim, started: bool, rows: list, pattern: Pattern) -> SurveyFlight:
    """A finished (closed) AUTO flight judged: :class:`SurveyFlight` with its mission metrics."""
    complete = started and not sim.autopilot.armed and not sim.crashed
    why = "" if complete else ("not started" if not started else "not landed and disarmed at its end")
    status = "landed" if complete else why
    kept = auto_trim(rows)
    f = SurveyFlight("auto", status, complete, sim.crashed, kept, sim_s=sim.t)
    f.metrics = mission_metrics(kept, pattern, pattern.alt_m, complete, why)
    return f


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.survey_flight", description=__doc__.split("\n\n")[0])
    ap.add_argument("--who", choices=("companion", "auto", "both"), default="both")
    ap.add_argument("--flavor", choices=("ardupilot", "px4"), default="ardupilot")
    ap.add_argument("--mode", choices=("position", "attitude"), default="position")
    ap.add_argument("--lines", type=int, default=6)
    ap.add_argument("--spacing", type=float, default=10.0)
    ap.add_argument("--length", type=float, default=40.0)
    ap.add_argument("--height", type=float, default=10.0, help="terrain-frame height, m (the clearance)")
    ap.add_argument("--speed", type=float, default=7.0)
    ap.add_argument("--wind", default="7@270", help="sitl --wind spec; 7@270: 7 m/s from the west, across")
    ap.add_argument("--field", default="hillside", help="sitl --field spec")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument(
        "--source",
        choices=("file", "autopilot"),
        default="file",
        help="the companion's mission: the items as a file's, or downloaded after a GCS upload",
    )
    ap.add_argument("--extra-beam", action="append", default=[], help="sitl --extra-beam MODEL@TILT_DEG")
    ap.add_argument("--sensors", default=None, help="the companion's [ingest] sensors (docs/fusion.md)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    try:
        pattern = pattern_for(a.lines, a.spacing, a.length, a.height, a.speed)
        from sitl.dynamics.wind import parse_wind
        from sitl.terrain import make_field

        parse_wind(a.wind) if a.wind else None
        make_field(a.field, a.seed) if a.field else None
        from sitl.rangefinder import parse_beam

        for beam in a.extra_beam:
            parse_beam(beam)
        if a.sensors is not None:
            from companion.ingest.decode import parse_sensors

            parse_sensors(a.sensors)
    except (ValueError, MissionFileError) as e:
        print(f"survey_flight: {e}", file=sys.stderr)
        return 2
    out = {}
    kw = dict(flavor=a.flavor, field_spec=a.field, wind=a.wind, seed=a.seed)
    if a.who in ("companion", "both"):
        out["companion"] = fly_companion(
            pattern, mode=a.mode, source=a.source, extra_beams=tuple(a.extra_beam), sensors=a.sensors, **kw
        )
    if a.who in ("auto", "both"):
        out["auto"] = fly_auto(pattern, **kw)
    res = {k: {"status": f.status, "complete": f.complete, **f.metrics} for k, f in out.items()}
    if "companion" in out and "auto" in out:
        c, b = out["companion"].metrics["total"], out["auto"].metrics["total"]
        res["clearance_rms_ratio"] = c["clearance_rms_m"] / b["clearance_rms_m"]
    if a.json:
        print(json.dumps(res, indent=2))
    else:
        for k, f in out.items():
            t = f.metrics["total"]
            print(f"{k}: {f.status}; complete {f.complete}; clearance rms {t['clearance_rms_m']:.3f} m "
                  f"(err {t['clearance_err_min_m']:+.2f}..{t['clearance_err_max_m']:+.2f} m, lowest "
                  f"{t['lowest_clearance_m']:.2f} m), contact {t['ground_contact']}, cross-track rms "
                  f"{t['cross_track_rms_m']:.3f} m max {t['cross_track_max_m']:.3f} m, "
                  f"{t['mean_speed_mps']:.2f} m/s on the lines, {t['time_s']:.1f} s, within +-0.5 m "
                  f"{100 * t['within_band']:.1f} %")  # fmt: skip
            if "companion_verdict" in f.metrics:
                print(f"  the companion's own verdict: {f.metrics['companion_verdict']}")
        if "clearance_rms_ratio" in res:
            print(f"clearance rms companion / AUTO: {res['clearance_rms_ratio']:.3f}")
    failed = any(not f.complete or f.metrics["failed"] for f in out.values())
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
