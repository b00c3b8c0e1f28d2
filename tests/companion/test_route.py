"""A mission's route (companion.route): items -> LOCAL_NED waypoints about the origin -> legs; the mission's
terrain-frame height and speed; `companion run --mission` with bad input (one line, exit 2); the config the
mission asks for."""

import math
import random

import pytest

from companion.cli import main, mission_items
from companion.config import load_config
from companion.missionfile import (
    DO_CHANGE_SPEED,
    FRAME_GLOBAL_RELATIVE_ALT_INT,
    FRAME_GLOBAL_TERRAIN_ALT_INT,
    NAV_WAYPOINT,
    PlanItem,
)
from companion.route import RouteError, latlon_to_local, origin_of, route_from_items
from tools.mission import lawnmower, lawnmower_pattern

HOME = (47.397742, 8.545594)
NAV_LOITER_UNLIM = 17  # MAV_CMD


@pytest.mark.parametrize("seed", range(5))
def test_the_origin_from_a_point_inverts_the_local_conversion(seed):
    rng = random.Random(seed)
    lat0, lon0 = rng.uniform(-60, 60), rng.uniform(-170, 170)
    n, e = rng.uniform(-2000, 2000), rng.uniform(-2000, 2000)
    # the point (n, e) from the origin, by the SITL's own conversion
    from sitl.autopilot.geo import offset_latlon

    lat, lon = offset_latlon(lat0, lon0, n, e)
    o = origin_of(lat, lon, n, e)
    assert o[0] == pytest.approx(lat0, abs=1e-9) and o[1] == pytest.approx(lon0, abs=1e-9)
    back = latlon_to_local(o, lat, lon)
    assert back[0] == pytest.approx(n, abs=1e-3) and back[1] == pytest.approx(e, abs=1e-3)


@pytest.mark.parametrize("seed", range(4))
def test_a_lawnmower_becomes_its_corners_and_legs(seed):
    rng = random.Random(seed)
    heading = rng.uniform(-180, 180)
    lines, spacing, length = rng.randint(2, 7), rng.uniform(5, 20), rng.uniform(20, 120)
    height, speed = rng.uniform(3, 20), rng.uniform(2, 12)
    start = (rng.uniform(-30, 30), rng.uniform(-30, 30))
    pat = lawnmower_pattern(lines, heading, spacing, length, height, speed, terrain=True, start=start)
    items = lawnmower(*HOME, pat)
    r = route_from_items(items, HOME)
    corners = [p for line in pat.lines for p in line]
    assert len(r.points) == 2 * lines
    for got, want in zip(r.points, corners, strict=True):
        assert math.dist(got, want) < 1e-3
    assert r.seqs == tuple(range(2, 2 + 2 * lines))  # after the take-off and the speed change
    assert r.clearance_m == pytest.approx(height) and r.speed_mps == pytest.approx(speed)
    assert r.total == len(items) and r.skipped == 0
    legs = r.legs((0.0, 0.0))
    assert len(legs) == 2 * lines  # the leg to the first corner, then corner to corner
    for (track, leg_len, _k), a, b in zip(legs[1:], corners[:-1], corners[1:], strict=True):
        assert leg_len == pytest.approx(math.dist(a, b))
        s, e = track.point_to_track(*b)  # each leg ends at its waypoint: s = length on e = 0
        assert s == pytest.approx(leg_len, abs=1e-9) and e == pytest.approx(0.0, abs=1e-9)
    # a line's leg heads along the pattern (or back along it)
    d = math.degrees(legs[1][0].heading_rad) - heading
    assert math.remainder(d, 360.0) == pytest.approx(0.0, abs=1e-6)
    # re-engaging flies on to the waypoint it was flying to, from where the vehicle is
    on = r.legs((5.0, 5.0), first=3)
    assert len(on) == 2 * lines - 3 and on[0][2] == 3
    # a start on the first waypoint drops the empty leg
    assert len(r.legs(corners[0])) == 2 * lines - 1


def test_relative_altitudes_ask_no_clearance_and_the_route_ends_at_rtl():
    pat = lawnmower_pattern(2, 0.0, 10.0, 50.0, 12.0, 5.0, terrain=False)
    items = lawnmower(*HOME, pat)
    items.insert(
        3, PlanItem(NAV_LOITER_UNLIM, FRAME_GLOBAL_RELATIVE_ALT_INT, lat=HOME[0], lon=HOME[1], alt=5)
    )  # loiter
    items.append(PlanItem(NAV_WAYPOINT, FRAME_GLOBAL_RELATIVE_ALT_INT, lat=HOME[0], lon=HOME[1], alt=5))
    r = route_from_items(items, HOME)
    assert r.clearance_m is None and r.speed_mps == 5.0
    assert len(r.points) == 4 and r.skipped == 1  # the loiter is not flown; nothing after the RTL


@pytest.mark.parametrize(
    "items,match",
    [
        ([], "no waypoint"),
        ([PlanItem(NAV_WAYPOINT, 3, lat=math.nan, lon=math.nan, alt=10)], "has no position"),
        ([PlanItem(NAV_WAYPOINT, FRAME_GLOBAL_TERRAIN_ALT_INT, lat=HOME[0], lon=HOME[1], alt=-3)], "> 0"),
    ],
)
def test_a_route_that_cannot_be_flown_is_one_line(items, match):
    with pytest.raises(RouteError, match=match) as e:
        route_from_items(items, HOME, "m.plan")
    assert "\n" not in str(e.value) and str(e.value).startswith("m.plan:")


def _wpl(path, items):
    rows = ["QGC WPL 110", f"0\t1\t0\t16\t0\t0\t0\t0\t{HOME[0]}\t{HOME[1]}\t0\t1"]
    for k, it in enumerate(items, start=1):
        p = [0.0 if math.isnan(v) else v for v in (it.param1, it.param2, it.param3, it.param4)]
        rows.append("\t".join(str(v) for v in (k, 0, it.frame, it.command, *p, it.lat, it.lon, it.alt, 1)))
    path.write_text("\n".join(rows) + "\n")
    return path


def test_the_mission_file_sets_the_clearance_and_speed_unless_the_command_line_does(tmp_path):
    pat = lawnmower_pattern(3, 30.0, 10.0, 60.0, 8.0, 6.0, terrain=True)
    f = _wpl(tmp_path / "survey.waypoints", lawnmower(*HOME, pat))
    cfg = load_config(None, {"mission": {"plan": str(f)}})
    items, asked = mission_items(cfg)
    assert len(items) == 9 and asked == {"clearance_m": 8.0, "speed_mps": 6.0, "not_as_asked": []}
    assert mission_items(load_config(None, {}))[0] is None  # no plan: one line, as before


@pytest.mark.parametrize(
    "content,match",
    [
        (None, "cannot read"),
        ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47\t8\t0\n", "expected 12 fields"),
        ("QGC WPL 110\n", "no waypoint"),
    ],
)
def test_run_with_a_bad_mission_exits_2_with_one_line(tmp_path, capsys, content, match):
    p = tmp_path / "m.waypoints"
    if content is not None:
        p.write_text(content)
    assert main(["run", "--mission", str(p), "--connect", "udpin:127.0.0.1:0"]) == 2
    err = capsys.readouterr().err.strip()
    assert match in err and len(err.splitlines()) == 1 and "Traceback" not in err


def test_mission_autopilot_reads_no_file():
    assert mission_items(load_config(None, {"mission": {"plan": "autopilot"}})) == (None, {})


FRAME_MISSION = 2  # MAV_FRAME


def _changing(speed_at: int, new_speed: float, heights: tuple[float, float] | None = None):
    """A 3-line lawnmower at 6 m/s, 8 m, with a DO_CHANGE_SPEED to ``new_speed`` inserted before item
    ``speed_at`` (after a waypoint), and the second half's waypoints at ``heights[1]`` when given."""
    pat = lawnmower_pattern(3, 30.0, 10.0, 60.0, 8.0, 6.0, terrain=True)
    items = lawnmower(*HOME, pat)
    if heights is not None:
        for k, it in enumerate(items):
            if it.command == NAV_WAYPOINT and k >= len(items) // 2:
                items[k] = PlanItem(it.command, it.frame, lat=it.lat, lon=it.lon, alt=heights[1])
    items.insert(
        speed_at, PlanItem(DO_CHANGE_SPEED, FRAME_MISSION, param1=1.0, param2=new_speed, param3=-1.0)
    )
    return items


def test_what_the_companion_does_not_fly_as_asked_is_named_with_its_option():
    items = _changing(4, 9.0)  # the speed changes after the second waypoint
    r = route_from_items(items, HOME)
    assert r.speed_mps == 6.0 and r.speed_changes == ((4, 9.0),) and r.clearance_m == 8.0
    ((opt, what),) = r.not_as_asked()
    assert opt == "--speed" and "item 4 (DO_CHANGE_SPEED) asks 9 m/s" in what and "first: 6 m/s" in what
    assert route_from_items(_changing(4, 6.0), HOME).not_as_asked() == []  # the same speed again: flown
    r = route_from_items(_changing(4, 6.0, heights=(8.0, 5.0)), HOME)
    assert r.clearance_m is None and r.heights == (8.0, 5.0)
    assert [o for o, _ in r.not_as_asked()] == ["--clearance"]
    assert "different heights (5..8 m)" in r.not_as_asked()[0][1]


def test_run_refuses_a_mission_it_would_not_fly_as_asked_unless_told_what_to_fly(tmp_path, capsys):
    f = _wpl(tmp_path / "survey.waypoints", _changing(4, 9.0))
    assert main(["run", "--mission", str(f), "--connect", "udpin:127.0.0.1:0"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert "asks 9 m/s after the first waypoint" in err and "(give it with --speed)" in err, err
    cfg = load_config(None, {"mission": {"plan": str(f)}})
    _items, asked = mission_items(cfg)
    assert asked["speed_mps"] == 6.0 and [o for o, _ in asked["not_as_asked"]] == ["--speed"]
