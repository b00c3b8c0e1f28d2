"""The studio's field (issue 19 part 7): a lawnmower pattern over a 2-D field family, flown in the studio by
the companion or by the autopilot's AUTO -- its numbers are tools.survey_flight's, its height map is the
SITL's field, its path lies on the pattern's lines and its footprints are where the beam meets the ground."""

from __future__ import annotations

import http.client
import json
import math
import threading

import numpy as np
import pytest

from sitl.terrain import make_field
from sitl.terrain.surfaces import SURFACES
from tools.studio.engine import Bench
from tools.studio.options import RequestError
from tools.studio.server import make_server
from tools.studio.survey import (
    SurveyScenario,
    height_map,
    leg_of,
    leg_profiles,
    surface_of,
    survey_from,
    survey_options,
)
from tools.survey_flight import TRIM_M, fly_auto, fly_companion

SMALL = {"lines": 2, "length_m": 30.0, "wind_mps": 5.0, "wind_from_deg": 270.0}  # ~20 s of flight


def fly_survey(bench: Bench, survey: dict) -> tuple:
    """Fly in the bench's thread as the page would (max speed); the end event and every event sent."""
    q = bench.hub.subscribe()
    bench.start_survey({"survey": survey, "speed": 0}, require_watcher=False)
    flight = bench._thread._args[1][0]  # the LiveSurvey the job thread flies (its track, its sim)
    bench._thread.join(timeout=120)
    assert not bench.busy()
    events = []
    while not q.empty():
        events.append(json.loads(q.get()))
    return bench.last, events, flight


def test_options_are_the_sitl_families_and_bad_requests_say_what_is_wrong():
    opts = survey_options()
    assert [f["name"] for f in opts["field"]] == list(SURFACES)
    assert opts["defaults"]["field"] == "hillside" and opts["defaults"]["lines"] == 6
    for req, says in [
        ({"field": "moon"}, "unknown field 'moon'; choose one of: hills"),
        ({"lines": 0}, "Lines (lines) must be in [1, 12], got 0"),
        ({"lines": 2.5}, "Lines (lines) must be an integer, got 2.5"),
        ({"speed_mps": "fast"}, "Speed (speed_mps) must be a number, got 'fast'"),
        ({"who": "pilot"}, "unknown who 'pilot'; choose one of: companion, auto"),
        ({"turbulence": 1}, "turbulence must be true or false, got 1"),
        ({"colour": "red"}, "unknown survey setting(s) colour"),
    ]:
        with pytest.raises(RequestError) as e:
            survey_from(req)
        assert str(e.value).startswith(says) and "\n" not in str(e.value)
    sc = survey_from({"wind_mps": 4.0, "wind_from_deg": 300.0, "turbulence": True, "lines": 3})
    assert sc.wind_spec() == "4@300,dryden" and sc.lines == 3 and isinstance(sc.lines, int)
    assert survey_from({"wind_mps": 0}).wind_spec() == ""
    # the time a survey may take: survey_flight's 400 s, or 3x the pattern's length (home to home) over its
    # speed + 120 s for a long slow one (12 lines x 400 m, 11 turns of 50 m, 10 m out, back from 550 m east)
    assert SurveyScenario().max_s() == 400.0
    back = math.hypot(10.0, 550.0)  # the 12th line runs south: it ends 10 m north, 550 m east of home
    want = 3.0 * (10.0 + 12 * 400.0 + 11 * 50.0 + back) / 1.0 + 120.0
    assert SurveyScenario(lines=12, length_m=400.0, spacing_m=50.0, speed_mps=1.0).max_s() == pytest.approx(
        want
    )


@pytest.mark.parametrize("family", ["hillside", "hills", "terraces"])
def test_the_height_map_and_the_leg_profiles_are_the_fields_heights(family):
    rng = np.random.default_rng(19)
    for seed in (1, 2):
        sc = SurveyScenario(field=family, seed=seed, heading_deg=float(rng.uniform(0, 360)),
                            lines=int(rng.integers(1, 7)), spacing_m=float(rng.uniform(5, 20)))  # fmt: skip
        pat = sc.pattern()
        f = make_field(family, seed)
        m = height_map(f, pat)
        h = np.array(m["h"])
        assert h.shape == (m["nx"], m["ny"]) and max(m["nx"], m["ny"]) <= 160
        # covers the pattern and home with its margin
        for a, b in pat.lines:
            for x, y in (a, b, (0.0, 0.0)):
                assert m["x0"] + 20 - 1e-9 <= x <= m["x0"] + m["nx"] * m["cell"] - 20 + m["cell"]
                assert m["y0"] + 20 - 1e-9 <= y <= m["y0"] + m["ny"] * m["cell"] - 20 + m["cell"]
        for i, j in zip(rng.integers(0, m["nx"], 30), rng.integers(0, m["ny"], 30), strict=True):
            x, y = m["x0"] + (i + 0.5) * m["cell"], m["y0"] + (j + 0.5) * m["cell"]
            assert h[i, j] == pytest.approx(f.height(x, y), abs=6e-4)
        for (a, b), leg in zip(pat.lines, leg_profiles(f, pat), strict=True):
            L = math.hypot(b[0] - a[0], b[1] - a[1])
            assert leg["s"][0] == -15.0 and leg["s"][-1] >= L + 15.0 - 1e-9
            for s, hh in list(zip(leg["s"], leg["h"], strict=True))[::37]:
                x, y = a[0] + s * (b[0] - a[0]) / L, a[1] + s * (b[1] - a[1]) / L
                assert hh == pytest.approx(f.height(x, y), abs=6e-4)
    if family == "hillside":  # the plane sloping across the track: 10 deg, rising to the left (west)
        ys = m["y0"] + (np.arange(m["ny"]) + 0.5) * m["cell"]
        slope = np.polyfit(ys, h.mean(axis=0), 1)[0]
        assert slope == pytest.approx(-math.tan(math.radians(10.0)), abs=0.02)


def test_surface_of_tells_the_top_from_a_vertical_face():
    from sitl.terrain import GridField

    rng = np.random.default_rng(3)
    for _ in range(20):  # a random cell grid (buildings-like): tops and the walls between them
        v = rng.uniform(0, 10, (6, 6))
        g = GridField(v, 0.0, 0.0, 2.0, 2.0, kind="cells", fill=0.0)
        i, j = rng.integers(0, 5, 2)
        x, y = 2.0 * i + rng.uniform(0.1, 1.9), 2.0 * j + rng.uniform(0.1, 1.9)
        assert surface_of(g, x, y, v[i, j]) == "top"
        assert surface_of(g, x, y, v[i, j] + 0.01) is None and surface_of(g, x, y, v[i, j] - 0.01) is None
        lo, hi = sorted((v[i, j], v[i + 1, j]))  # the wall between cell (i, j) and its north neighbour
        assert surface_of(g, 2.0 * (i + 1), y, rng.uniform(lo + 1e-3, hi - 1e-3)) == "face"
        assert surface_of(g, 2.0 * (i + 1), y, hi + 0.01) is None


def test_leg_of_finds_the_line_beside_a_point_on_seeded_patterns():
    rng = np.random.default_rng(7)
    for _ in range(40):
        sc = SurveyScenario(
            lines=int(rng.integers(1, 9)),
            spacing_m=float(rng.uniform(3, 30)),
            length_m=float(rng.uniform(20, 200)),
            heading_deg=float(rng.uniform(0, 360)),
        )
        pat = sc.pattern()
        k = int(rng.integers(0, sc.lines))
        a, b = pat.lines[k]
        s, e = rng.uniform(0, sc.length_m), rng.uniform(-0.45, 0.45) * sc.spacing_m
        ux, uy = (b[0] - a[0]) / sc.length_m, (b[1] - a[1]) / sc.length_m
        x, y = a[0] + s * ux - e * uy, a[1] + s * uy + e * ux
        got = leg_of(pat, x, y, last=-1)
        assert got[0] == k and got[1] == pytest.approx(s, abs=1e-9) and got[2] == pytest.approx(e, abs=1e-9)
        # far from every line: the last one stays
        assert leg_of(pat, x + 1e4, y, last=k)[0] == k


def _check_flight(end: dict, events: list, flight, ref, tilt_deg: float) -> None:
    start = events[0]
    assert start["type"] == "start" and start["kind"] == "survey"
    res = end["results"][0]
    assert res["ok"], res["problems"]
    # the studio's numbers are tools.survey_flight's, to the bit
    assert res["metrics"]["total"] == json.loads(json.dumps(ref.metrics["total"]))
    assert res["summary"]["lines_flown"] == len(start["pattern"]["lines"])
    pat = flight.pattern
    m = start["map"]
    x1, y1 = m["x0"] + m["nx"] * m["cell"], m["y0"] + m["ny"] * m["cell"]
    path = [p for e in events if e["type"] == "frame" for p in e["runs"][0].get("path") or []]
    feet = [p for e in events if e["type"] == "frame" for p in e["runs"][0].get("feet") or []]
    assert len(path) > 100 and len(feet) > 50
    for x, y, _alt in path:  # the flown path lies within the map of the field
        assert m["x0"] <= x <= x1 and m["y0"] <= y <= y1
    # on each line's straight part the path is on the line: within 0.5 m across
    on = 0
    for x, y, alt in path:
        k, s, e = leg_of(pat, x, y, last=-1)
        if k >= 0 and TRIM_M <= s <= 30.0 - TRIM_M:
            on += 1
            assert abs(e) < 0.5, (x, y, k, s, e)
            assert alt - flight.sim.terrain.height(x, y) == pytest.approx(pat.alt_m, abs=0.6)
    assert on > 40
    # footprints: on the ground, at the beam's range from the vehicle, along the beam: the body's
    # (sin tilt, 0, cos tilt) (forward, right, down) turned by the vehicle's roll, pitch, yaw then
    field = flight.sim.terrain
    tilt = math.radians(tilt_deg)
    straight, aside = 0, []
    for _t, ox, oy, oa, x, y, z, rng, roll, pitch, yaw in flight.track.feet:
        assert surface_of(field, x, y, z) == "top"  # (2 lines near home: no wall within the beam's reach)
        assert z == pytest.approx(field.height(x, y), abs=1e-6)
        assert math.dist((ox, oy, oa), (x, y, z)) == pytest.approx(rng, abs=1e-9)
        assert rng <= flight.max_range
        rx = np.array([[1, 0, 0], [0, math.cos(roll), -math.sin(roll)], [0, math.sin(roll), math.cos(roll)]])
        ry = np.array(
            [[math.cos(pitch), 0, math.sin(pitch)], [0, 1, 0], [-math.sin(pitch), 0, math.cos(pitch)]]
        )
        rz = np.array([[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0], [0, 0, 1]])
        ned = rz @ ry @ rx @ np.array([math.sin(tilt), 0.0, math.cos(tilt)])
        want = (ox + rng * ned[0], oy + rng * ned[1], oa - rng * ned[2])
        assert (x, y, z) == pytest.approx(want, abs=1e-6)
        k, s, e = leg_of(pat, ox, oy, last=-1)
        if k < 0 or not TRIM_M <= s <= 30.0 - TRIM_M:
            continue
        straight += 1
        (ax, ay), (bx, by) = pat.lines[k]
        bearing = math.atan2(by - ay, bx - ax)
        if tilt_deg > 10:  # the vehicle faces the leg: the beam looks ahead along it
            assert abs(math.remainder(yaw - bearing, 2 * math.pi)) < math.radians(5.0)
            cosang = ((x - ox) * (bx - ax) + (y - oy) * (by - ay)) / (math.hypot(x - ox, y - oy) * 30.0)
            aside.append(math.degrees(math.acos(min(cosang, 1.0))))
            assert (x - ox) * (bx - ax) + (y - oy) * (by - ay) > 0.0  # ahead (less so pitched to accelerate)
        else:  # looking down: the footprint under the vehicle, within its tilt (accelerating off a corner)
            assert math.hypot(x - ox, y - oy) < (oa - z) * math.tan(math.radians(25.0))
    assert straight > 20
    if aside:  # the beam looks along the line; the roll into the 5 m/s crosswind turns it aside
        # steady roll phi = atan(k w / m g) (the realistic quad's drag 0.3 N/(m/s), 1.5 kg): the beam's
        # horizontal part turns by atan(sin(phi) cos(tilt) / sin(tilt)) = 5.8 deg; measured median 6.5 deg,
        # at most 15.6 deg in the corners' transients (the yaw within its 5 deg beside)
        phi = math.atan(0.3 * 5.0 / (1.5 * 9.81))
        steady = math.degrees(math.atan(math.sin(phi) * math.cos(tilt) / math.sin(tilt)))
        aside.sort()
        assert aside[len(aside) // 2] == pytest.approx(steady, abs=2.0), (aside[len(aside) // 2], steady)
        assert aside[-1] < 20.0, aside[-1]
    sent = [f for e in events if e["type"] == "frame" for f in e["runs"][0].get("feet") or []]
    assert sent == [[round(v, 3) for v in f[4:7]] for f in flight.track.feet]


def test_the_companion_flies_the_field_in_the_studio_as_survey_flight_does(tmp_path):
    bench = Bench(tmp_path)
    end, events, flight = fly_survey(bench, SMALL)
    ref = fly_companion(SurveyScenario(**SMALL).pattern(), wind="5@270", field_spec="hillside", seed=1)
    _check_flight(end, events, flight, ref, 45.0)
    assert events[0]["tilt_deg"] == pytest.approx(45.0)


def test_autos_own_flight_of_the_field_in_the_studio_is_fly_autos(tmp_path):
    bench = Bench(tmp_path)
    end, events, flight = fly_survey(bench, {**SMALL, "who": "auto"})
    ref = fly_auto(SurveyScenario(**SMALL).pattern(), wind="5@270", field_spec="hillside", seed=1)
    _check_flight(end, events, flight, ref, 0.0)
    assert end["results"][0]["status"] == "landed"


def test_a_stopped_survey_is_failed_and_the_http_api_answers_bad_input(tmp_path):
    server = make_server(Bench(tmp_path), "127.0.0.1", 0)
    t = threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.05})
    t.start()
    try:
        host, port = server.server_address[:2]

        def post(path, body):
            c = http.client.HTTPConnection(host, port, timeout=30)
            c.request("POST", path, json.dumps(body), {"Content-Type": "application/json"})
            r = c.getresponse()
            return r.status, json.loads(r.read())

        c = http.client.HTTPConnection(host, port, timeout=30)
        c.request("GET", "/api/options")
        opts = json.loads(c.getresponse().read())
        assert [f["name"] for f in opts["survey"]["field"]] == list(SURFACES)
        assert post("/api/survey", {"survey": {"spacing_m": 500}}) == (
            400, {"error": "Line spacing (spacing_m) must be in [2, 50] m, got 500"})  # fmt: skip
        assert post("/api/survey", {"survey": {}, "speed": 3})[0] == 400
        bench = server.bench
        bench.start_survey({"survey": SMALL, "speed": 1}, require_watcher=False)  # real time
        status, body = post("/api/survey", {"survey": SMALL})
        assert status == 400 and "already running" in body["error"]
        assert post("/api/stop", {}) == (200, {"stopped": True})
        res = bench.last["results"][0]
        assert not res["ok"] and res["problems"][0] == "stopped from the page"
        assert post("/api/save", {})[0] == 400  # a survey keeps no logs
    finally:
        server.shutdown_all()
        t.join(timeout=10)


def test_the_command_refuses_bad_input_in_one_line(capsys):
    from tools.studio.survey import main

    assert main(["--lines", "0"]) == 2
    err = capsys.readouterr().err
    assert err == "studio survey: Lines (lines) must be in [1, 12], got 0\n"
    assert main(["--field", "moon"]) == 2
    assert capsys.readouterr().err.startswith("studio survey: unknown field 'moon'; choose one of: hills")
