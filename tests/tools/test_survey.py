"""tools.survey: the rows of real flights (AUTO and the companion), a failed flight shown and counted, the
ratio per matched AUTO row, the page, bad input -> exit 2 with one line."""

import copy
import json
import math

import pytest

from tools import survey

FIELD = (("hillside", "hillside:lead_m=0"),)
TINY = dict(seed=1, lines=2, spacing=6.0, length=20.0)


_FLIGHTS = {}


@pytest.fixture(scope="module")
def rows():
    """ArduCopter AUTO and the companion (position output) on one short mission, flown for real."""
    from tools import survey_flight

    specs = survey.grid(
        FIELD, (10.0,), (7.0,), (0.0,), ("auto", "companion-position"), ("ardupilot",), **TINY
    )
    real = survey_flight.fly_auto

    def keep(*a, **kw):  # the real flight, kept so that a test can judge it again
        f = real(*a, **kw)
        _FLIGHTS["auto"] = f
        return f

    survey.fly_auto = keep
    try:
        return survey.run(specs, workers=1)
    finally:
        survey.fly_auto = real


def test_the_rows_are_the_flights_measured(rows):
    auto, comp = rows
    assert (auto["method"], comp["method"]) == ("auto", "companion-position")
    for r in rows:
        assert r["field"] == "hillside" and r["height"] == 10.0 and r["speed"] == 7.0 and r["wind"] == 0.0
        # flown to the end over the 10 deg hillside, near the asked 10 m, on the line in still air
        assert r["complete"] and r["failed"] == [], r["failed"]
        assert 0.0 < r["clearance_rms_m"] < 1.0
        lo, hi = r["clearance_err_min_m"], r["clearance_err_max_m"]
        assert lo < hi and r["clearance_rms_m"] <= max(-lo, hi)
        assert 0.9 < r["lowest_clearance_m"] < 10.5 and not r["ground_contact"]  # AUTO: from 1 m up
        assert 0.0 <= r["cross_track_rms_m"] <= r["cross_track_max_m"] < 0.5
        assert r["mean_speed_mps"] >= survey.SLOW_FRACTION * 7.0
        assert 0.0 < r["within_band"] <= 1.0 and r["time_s"] > r["lines_time_s"] > 0.0
        assert len(r["path"]) > 10 and all(len(p) == 3 for p in r["path"])
    # the ratio: the companion's rms over AUTO's, the same mission
    assert "ratio" not in auto
    assert comp["ratio"] == pytest.approx(comp["clearance_rms_m"] / auto["clearance_rms_m"], rel=1e-12)
    assert comp["ratio_both_complete"]
    s = {(x["method"], x["flavor"]): x for x in survey.summary(rows)}
    c = s[("companion-position", "ardupilot")]
    assert (c["flights"], c["complete"], c["failed"], c["contacts"]) == (1, 1, 0, 0)
    assert c["median_rms_m"] == comp["clearance_rms_m"] and c["median_ratio"] == comp["ratio"]
    assert c["ratio_le_half"] == (comp["ratio"] <= 0.5)


def test_a_flight_cut_short_is_failed_and_counted(rows):
    """AUTO given 20 s of simulated time: still flying its mission, not landed: failed, with the reason."""
    spec = survey.grid(FIELD, (10.0,), (7.0,), (0.0,), ("auto",), ("ardupilot",), max_s=20.0, **TINY)[0]
    cut = survey.fly_one(spec)
    assert not cut["complete"] and "not landed and disarmed at its end" in cut["failed"]
    assert cut["sim_s"] == pytest.approx(20.0, abs=1.5)
    assert survey.result_cell(cut).startswith("**FAILED**: not landed")
    # beside the complete flights: counted as failed, its rms left out of the median, not averaged in
    both = survey.add_ratios([rows[0], cut])
    s = survey.summary(both)[0]
    assert (s["flights"], s["complete"], s["failed"]) == (2, 1, 1)
    assert s["median_rms_m"] == rows[0]["clearance_rms_m"]
    # the same flight judged at a bar above any speed it flew: too slow, failed too
    slow = survey.make_row({**spec, "slow_fraction": 2.0}, _flight(rows[0]))
    assert any(f.startswith("too slow") for f in slow["failed"]) and not slow["complete"]
    assert f"{rows[0]['mean_speed_mps']:.2f} of 7 m/s" in slow["failed"][-1]


def test_a_crash_is_failed_and_counted_as_ground_contact():
    """PX4's AUTO flies its heights above home (it refuses terrain frames): 5 m up into the rising hills."""
    spec = survey.grid(survey.FIELDS[1:2], (5.0,), (7.0,), (5.0,), ("auto",), ("px4",), **TINY)[0]
    r = survey.fly_one(spec)
    assert not r["complete"] and "crashed" in r["failed"] and survey.contact(r)
    assert r["sim_s"] < 20.0 and "1 of 2 lines not flown" in r["failed"]
    s = survey.summary([r])[0]
    assert (s["flights"], s["complete"], s["failed"], s["contacts"]) == (1, 0, 1, 1)
    assert s["median_rms_m"] is None and s["median_rms_all_m"] == r["clearance_rms_m"]


def _flight(row):
    f = _FLIGHTS["auto"]
    assert f.metrics["total"]["clearance_rms_m"] == row["clearance_rms_m"]  # the fixture's AUTO flight
    return f


def test_the_ratio_is_per_matched_auto_row(rows):
    auto, comp = (copy.deepcopy(r) for r in rows)
    other = {**copy.deepcopy(auto), "wind": 5.0, "clearance_rms_m": 2 * auto["clearance_rms_m"]}
    px4 = {**copy.deepcopy(comp), "flavor": "px4"}  # no px4 AUTO row: no ratio
    comp_w = {**copy.deepcopy(comp), "wind": 5.0}
    out = survey.add_ratios([other, auto, comp, px4, comp_w])
    assert out[2]["ratio"] == pytest.approx(comp["clearance_rms_m"] / auto["clearance_rms_m"])
    assert out[4]["ratio"] == pytest.approx(comp["clearance_rms_m"] / (2 * auto["clearance_rms_m"]))
    assert out[3]["ratio"] is None and not out[3]["ratio_both_complete"]
    failed_auto = {**copy.deepcopy(auto), "complete": False, "failed": ["x"]}
    r = survey.add_ratios([failed_auto, copy.deepcopy(comp)])[1]
    assert r["ratio"] == pytest.approx(comp["ratio"]) and not r["ratio_both_complete"]


def test_the_page_shows_every_row_and_the_summary(rows, tmp_path):
    md = survey.markdown(rows, command="python -m tools.survey --x", wall_s=3.0, workers=1, grid_desc="tiny",
                         full_size=486, picture=None, picture_note="")  # fmt: skip
    assert "    python -m tools.survey --x" in md and "2 flights (tiny)" in md and "(2 of 486)" in md
    comp = rows[1]
    assert f"| {comp['clearance_rms_m']:.3f} |" in md and f"| {comp['ratio']:.3f} |" in md
    assert "| companion-position (ardupilot) | 1 | 1 | 0 | 0 | 0 |" in md
    name, note = survey.picture(rows, tmp_path / "s.png")
    assert name == "s.png" and (tmp_path / "s.png").stat().st_size > 10_000 and "hillside" in note
    # the page again from a run's JSON, no flights
    js = {"command": "python -m tools.survey --x", "wall_s": 3.0, "workers": 1, "grid": "tiny",
          "full_size": 486, "load_at_start": "1.0 1.0 1.0", "rows": rows}  # fmt: skip
    (tmp_path / "run.json").write_text(json.dumps(js))
    assert (
        survey.main(["--from-json", str(tmp_path / "run.json"), "--out", str(tmp_path / "p.md"), "--no-png"])
        == 0
    )
    again = (tmp_path / "p.md").read_text()
    assert again == survey.markdown(
        rows, command=js["command"], wall_s=3.0, workers=1, grid_desc="tiny", full_size=486, picture=None,
        picture_note="", load="1.0 1.0 1.0",
    )  # fmt: skip


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--heights", "5,x"], "--heights must be numbers"),
        (["--speeds", "0"], "--speeds must be > 0"),
        (["--winds", "-5"], "--winds must be finite numbers >= 0"),
        (["--methods", "auto,magic"], "unknown 'magic'"),
        (["--flavors", "inav"], "unknown 'inav'"),
        (["--fields", "moon"], "unknown field 'moon'"),
        (["--fields", "hills:height=3"], "unknown parameter 'height'"),
        (["--workers", "0"], "--workers must be >= 1"),
        (["--out", "docs/survey.txt"], "--out must be a .md file"),
        (["--out", "/no/such/dir/s.md"], "no directory"),
        (["--from-json", "/no/such.json"], "--from-json /no/such.json"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(capsys, argv, needle):
    assert survey.main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err and "Traceback" not in err


def test_the_grid_is_every_combination_in_order():
    specs = survey.grid(survey.FIELDS, survey.HEIGHTS_M, survey.SPEEDS_MPS, survey.WINDS_MPS, survey.METHODS,
                        survey.FLAVORS)  # fmt: skip
    assert len(specs) == 3 * 3 * 3 * 3 * 3 * 2 == 486
    assert len({tuple(sorted((k, v) for k, v in s.items())) for s in specs}) == 486
    assert survey.wind_spec(0.0) == "" and survey.wind_spec(10.0) == "10@270"
    assert all(math.isfinite(s["height"]) for s in specs)
