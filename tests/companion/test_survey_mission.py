"""The issue's survey, short: a 6-line lawnmower (20 m lines, 6 m apart, 10 m above the ground, 7 m/s) over
a hillside sloping across the lines (10 deg, rough), planned as a GCS plans it (take-off, speed, terrain-frame
waypoints, RTL), flown by the companion leg by leg in position mode (tools.survey_flight, in-process,
ArduPilot flavor, realistic quad, full physics) and by the emulated ArduCopter's own AUTO with its downward
rangefinder (the baseline) on the same mission; in a 7 m/s crosswind from the west, and in still air.
Measured from the SITL's truth (tools.survey_flight.mission_metrics)."""

from __future__ import annotations

import functools
import math

import pytest

from tools.survey_flight import fly_auto, fly_companion, main, mission_metrics, pattern_for

pytestmark = pytest.mark.loopback

LINES, SPACING_M, LENGTH_M, HEIGHT_M, SPEED_MPS = 6, 6.0, 20.0, 10.0, 7.0
CROSSWIND = "7@270"  # 7 m/s from the west: across the north-south lines


def pattern():
    return pattern_for(LINES, SPACING_M, LENGTH_M, HEIGHT_M, SPEED_MPS)


@functools.cache
def flight(who: str, wind: str, source: str = "file"):
    if who == "companion":
        return fly_companion(pattern(), mode="position", wind=wind, max_s=200.0, source=source)
    return fly_auto(pattern(), wind=wind, max_s=200.0)


def _flown(f) -> dict:
    m = f.metrics
    assert f.complete and m["complete"] and not m["failed"], (f.status, m["failed"])
    assert not f.crashed
    assert all(line["samples"] > 50 for line in m["lines"]), m["lines"]
    return m["total"]


def test_the_companion_flies_the_lawnmower_in_a_crosswind_without_contact_on_the_line():
    f = flight("companion", CROSSWIND)
    t = _flown(f)
    assert f.metrics["legs"] == 2 * LINES  # the leg to the first waypoint, then waypoint to waypoint
    assert not t["ground_contact"] and t["lowest_clearance_m"] > 0.8 * HEIGHT_M
    # the bar in wind: cross-track rms <= 0.5 m; measured 0.069 m (max 0.148 m; 0.078 / 0.155 m
    # before the corner fix of docs/missions.md)
    assert t["cross_track_rms_m"] <= 0.5 and t["cross_track_max_m"] < 0.5, t
    # every line within 1 m of the asked height; measured clearance error -0.39..+0.20 m,
    # rms 0.150 m (-0.59..+0.06 m, 0.294 m before the corner fix)
    for line in f.metrics["lines"]:
        assert line["clearance_err_min_m"] > -1.0 and line["clearance_err_max_m"] < 1.0, line
    assert t["clearance_rms_m"] < 0.5 and t["within_band"] > 0.8, t
    # the lines are flown at (about) the asked speed: the slow-downs are at the corners
    assert 0.8 * SPEED_MPS < t["mean_speed_mps"] < 1.15 * SPEED_MPS, t
    # the companion's own verdict judges the route by its legs (companion.verdict): measured 61.9 s against
    # its 12 legs' ideal 70.1 s / 90 %, every 20 m line at 6.38-7.88 m/s up to its corner's slow-down (the
    # single-line rules said "slow: cruised 2.51 m/s of the asked 7 m/s")
    assert f.metrics["companion_verdict"] == "flown as asked", f.metrics["companion_verdict"]


def test_the_companion_downloads_the_uploaded_mission_and_holds_the_line_to_autos_level_in_still_air():
    # --mission autopilot: a GCS uploaded the lawnmower on its own link, the companion downloads it
    f = flight("companion", "", "autopilot")
    assert f.metrics["downloaded"] and f.metrics["legs"] == 2 * LINES
    t = _flown(f)
    assert not t["ground_contact"]
    # ArduCopter AUTO's own level (0.01-0.08 m on the real one); measured 0.071 m (max 0.155 m) before the
    # corner fix
    assert t["cross_track_rms_m"] <= 0.1, t


def test_the_companion_against_autos_terrain_following_on_the_same_mission():
    c = _flown(flight("companion", CROSSWIND))
    a = _flown(flight("auto", CROSSWIND))
    assert not a["ground_contact"]  # AUTO's own take-off and landing are not counted
    ratio = c["clearance_rms_m"] / a["clearance_rms_m"]
    cr, ar = c["clearance_rms_m"], a["clearance_rms_m"]
    print(f"clearance rms companion / AUTO: {ratio:.3f} ({cr:.3f} / {ar:.3f} m)")
    # the number the docs report (docs/missions.md): both follow the hillside along its contour, where a
    # downward rangefinder is at its best -- measured 0.930 (0.294 / 0.317 m) before the corner fix, 0.47
    # (0.150 / 0.317 m) since
    assert 0.3 < ratio < 1.3, ratio
    # the companion's line is held tighter than AUTO's in the crosswind (measured 0.069 m vs 0.160 m)
    assert c["cross_track_rms_m"] < a["cross_track_rms_m"]


def test_mission_metrics_on_a_known_track():
    """Metrics on a made-up track: 1 m right of every line at 2 m/s, 0.3 m low on the first line, 0.6 m
    high on the others; a dip to the ground between lines."""
    p = pattern()
    rows, t = [], 0.0
    for k, (a, b) in enumerate(p.lines):
        ux, uy = (b[0] - a[0]) / LENGTH_M, (b[1] - a[1]) / LENGTH_M
        rx, ry = -uy, ux
        for i in range(int(LENGTH_M / 0.02) + 1):
            s = 0.02 * i
            c = HEIGHT_M - 0.3 if k == 0 else HEIGHT_M + 0.6
            rows.append((t, a[0] + s * ux + rx, a[1] + s * uy + ry, c))
            t += 0.01
        rows.append((t, b[0], b[1], 0.0))  # a touch-down at the corner
        t += 0.01
    m = mission_metrics(rows, p, HEIGHT_M)
    first, other = m["lines"][0], m["lines"][1]
    assert first["cross_track_rms_m"] == pytest.approx(1.0) and first["cross_track_max_m"] == pytest.approx(
        1.0
    )
    assert first["clearance_rms_m"] == pytest.approx(0.3) and first["within_band"] == 1.0
    assert other["clearance_err_min_m"] == pytest.approx(0.6) and other["within_band"] == 0.0
    assert first["mean_speed_mps"] == pytest.approx(2.0, rel=1e-3)
    assert first["time_s"] == pytest.approx((LENGTH_M - 10.0) / 2.0, abs=0.02)
    tot = m["total"]
    assert tot["ground_contact"] and tot["lowest_clearance_m"] == 0.0
    assert tot["within_band"] == pytest.approx(1.0 / 6.0, abs=0.01)
    assert tot["clearance_rms_m"] == pytest.approx(math.sqrt((0.09 + 5 * 0.36) / 6), rel=0.01)
    assert m["complete"]
    assert not mission_metrics(rows, p, HEIGHT_M, complete=False, why="stopped")["complete"]
    # a line never flown is a failure
    short = mission_metrics(rows[: len(rows) // 2], p, HEIGHT_M)
    assert not short["complete"] and "not flown" in short["failed"][0]


@pytest.mark.parametrize(
    "argv,match",
    [(["--wind", "fast"], "wind"), (["--field", "nope"], "nope"), (["--lines", "0"], "lines"),
     (["--speed", "-1"], "speed")],
)  # fmt: skip
def test_bad_input_is_one_line_and_exit_2(capsys, argv, match):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert match in err and len(err.splitlines()) == 1 and err.startswith("survey_flight:")
