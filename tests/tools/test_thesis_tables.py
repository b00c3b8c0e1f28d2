"""thesis_tables: thesis numbers match the thesis text; flight set; resampling, constraint violations,
ordering comparison and the generated report (synthetic rows); one real --quick run (loopback)."""

import math
import re
from pathlib import Path

import numpy as np
import pytest

from tools import thesis as tt
from tools import thesis_numbers as tn

THESIS_TXT = Path(__file__).resolve().parent / "data" / "thesis_tables.txt"  # the printed tables, verbatim


def test_thesis_numbers_are_exactly_as_printed():
    text = THESIS_TXT.read_text()
    for num, table in tn.TABLES.items():
        assert table.caption in text
        block = text[[m.start() for m in re.finditer(re.escape(f"Table {num}:"), text)][-1] :][:700]
        for ang, row in table.values.items():
            line = f"{ang:g}\t" + "\t".join(f"{v:.4f}" for v in row.values())
            assert line in block, (num, line)
    assert tn.TABLES["3.2"].value("none") == 15.1301  # "RMS ... without a proposed solution is 15.1"
    assert tn.TABLES["3.3"].value("gaussian", 10) == 22.8492
    assert len(tn.TABLES["5.3"].angles) == 5 and 10.0 not in tn.TABLES["5.3"].angles  # Ch. 5 stops at 15


def test_flight_set_covers_the_thesis_grid_once():
    pairs = tt.flight_set(tt.Setup())
    scns = tt.unique_scenarios(pairs)
    table = [s for s in scns if s.planner in tt.PLANNERS and s.controller == "pid"]
    assert len(table) == 6 * 6 * 3 * 2  # terrains x angles x planners x limits
    vertical = [s for s in scns if s.planner == "none"]
    assert len(vertical) == 12 and all(s.tilt_deg == 0.0 for s in vertical)
    assert {
        (s.controller, s.thrust_limits)
        for s in scns
        if s.terrain == "sine" and s.planner == "gaussian" and s.tilt_deg == 35.0
    } == {("pid", False), ("pid", True), ("lqi", True), ("mpc", True)}
    # the thesis's default "Ideal Case" (B.1 FilterMode = 1): no noise; its start: airborne at c* and speed
    assert all(s.noise == "none" and s.mode == "attitude" and s.start == "airborne" for s in scns)
    assert all(not s.log_messages for s in scns)
    noisy = tt.unique_scenarios(tt.noise_set(tt.Setup()))
    assert len(noisy) == 6 * (2 * 5 + 1)  # terrains x (limits x (3 planners, none, qp) + qp+mpc)
    assert all(s.noise == "uniform" and s.noise_m == 0.5 for s in noisy)
    assert {s.tilt_deg for s in noisy} == {45.0, 0.0}
    assert not set(noisy) & set(scns)
    assert len({s.slug() for s in scns + noisy}) == len(scns) + len(noisy)  # no two flights share a log
    quick = tt.unique_scenarios(tt.flight_set(tt.Setup(), quick=True))
    assert {s.terrain for s in quick} == {"step"} and len(quick) <= 10


def test_at_rate_resamples_400hz_to_100hz():
    rows = [{"t": 0.0025 * i} for i in range(400)]
    out = tt.at_rate(rows)
    assert len(out) == 100
    np.testing.assert_allclose([r["t"] for r in out], 0.01 * np.arange(100), atol=1e-9)


def test_violations_count_limits_and_rate():
    t = np.arange(0, 1.0, 0.0025)
    u = np.full_like(t, 9.8)
    u[100:120] = 120.0  # 0.05 s above 100 N, entered by a +110 N jump
    v = tt.violations(t, u, 0.0, 100.0)
    assert v["outside"] == 20 and v["outside_frac"] == pytest.approx(0.05)
    assert v["du_over"] == 2  # the jump up and the jump down
    ramp = 9.8 + 2.0 * (np.arange(t.size) // 4)  # +2 N per 0.01 s step: inside the MPC's |dU| <= 3
    assert tt.violations(t, np.minimum(ramp, 100.0), 0.0, 100.0)["du_over"] == 0


def _fake_rows():
    """Synthetic table rows: gaussian < cubic < linear, the vertical sensor worst; larger angle -> smaller."""
    rows = []
    base = {"linear": 29.0, "cubic": 17.6, "gaussian": 11.7, "qp": 8.0}
    for ter in ("step", "sine"):
        for lim in (False, True):
            for ang in tt.ANGLES:
                for p, v in base.items():
                    ctls = ["pid", "mpc"] if p == "qp" else ["pid"]
                    for c in ctls:
                        rows.append(_row(ter, p, c, ang, lim, v + 0.01 * ang * (-1 if ter == "step" else 1)))
            rows.append(_row(ter, "none", "pid", 0.0, lim, 35.0))
            for c in ("lqi", "mpc"):
                rows.append(_row(ter, "gaussian", c, tn.CONTROLLER_COMPARISON_ANGLE[ter], True, 10.0))
    return rows


def _row(ter, p, c, ang, lim, plan_rss):
    rms = plan_rss / math.sqrt(1100) * (1.2 if not lim else 1.5) * (0.8 if c == "mpc" else 1.0)
    return {
        "terrain": ter,
        "planner": p,
        "controller": c,
        "tilt_deg": ang,
        "thrust_limits": lim,
        "error": "",
        "plan_rss": plan_rss,
        "plan_rms": plan_rss / math.sqrt(1100),
        "rms_err": rms,
        "rss_err": rms * 33,
        "max_err": 3 * rms,
        "min_clear": 38.0,
        "energy": 108.0,
        "energy2": 1200.0 if lim else 1500.0,
        "sat_frac": 0.1 if lim else 0.0,
        "crash": False,
        "cmd_outside": 0 if lim else 12,
        "cmd_du_over": 3,
        "truth_du_over": 2,
        "truth_log": "none.mcap",
        "companion_log": "none.mcap",
    }


def test_report_from_synthetic_rows(tmp_path):
    oracle = {
        (t, lim): {"rms_err": 0.3, "rss_err": 10.0, "min_clear": 37.5}
        for t in ("step", "sine")
        for lim in (False, True)
    }
    res = tt.Results(_fake_rows(), oracle)
    orderings = tt.compare_orderings(res)
    step45 = next(o for o in orderings if o["table"] == "3.2" and o["angle"] == 45.0)
    assert step45["thesis_order"] == ["gaussian", "none", "cubic", "linear"]
    assert step45["our_order"] == ["gaussian", "cubic", "linear", "none"]
    assert step45["pairs_agree"] == 4 and step45["pairs"] == 6  # none is misplaced against cubic and linear
    assert res.ratio("step", "gaussian", "pid", 45.0, True) == pytest.approx(
        (11.7 - 0.45) / math.sqrt(1100) * 1.5 / 0.3
    )
    md = tt.report(res, tt.Setup(), "python -m tools.thesis_tables", 12.0, [], tmp_path / "results.md", 2)
    assert "python -m tools.thesis_tables" in md
    assert "| 45 | " in md and "28.8875" in md  # the thesis's number beside ours
    assert "Table 3.2 (step, ours without input constraints): our planner ranking partly reproduces" in md
    assert "Angle trend on step (without input constraints)" in md and "the claim holds" in md
    assert "Angle trend on sine" in md
    assert "PID without limits tracks better than with limits" in md
    assert "the claim 'MPC is best' holds" in md
    assert "lower bound 0.300 m" in md
    console = tt.console_tables(res)
    assert "thesis Table 3.3" in console


def test_a_flight_that_did_not_complete_is_a_failing_cell_and_counted():
    rows = _fake_rows()
    short = next(r for r in rows if (r["terrain"], r["planner"], r["tilt_deg"], r["thrust_limits"]) == (
        "step", "cubic", 45.0, True))  # fmt: skip
    short |= {"completed": False, "failure": "did not complete: flew 60.0 m of 110 m"}
    res = tt.Results(rows, {(t, lim): {"rms_err": 0.3} for t in ("step", "sine") for lim in (False, True)})
    table = tt.flight_table(res, "step", True)
    row45 = next(line for line in table.splitlines() if line.startswith("| 45 |"))
    assert row45.count("**FAILED: did not complete: flew 60.0 m of 110 m**") == 1


@pytest.mark.loopback
def test_quick_run_end_to_end(tmp_path):
    """Real flights (needs sitl + companion): --quick regenerates tables, JSON, CSV and the report."""
    r = tt.run(
        quick=True,
        jobs=2,
        out=tmp_path / "results",
        doc=tmp_path / "results.md",
        flights_dir=tmp_path / "flights",
        progress=False,
        figs=False,
    )
    rows = r["results"].rows
    assert rows and not [x for x in rows if x.get("error")], [x.get("error") for x in rows]
    assert all(x["completed"] and not x["ground_contact"] for x in rows), [x["failure"] for x in rows]
    g = r["results"].get("step", "gaussian", "pid", 45.0, True)
    assert g["plan_n"] > 500 and math.isfinite(g["plan_rss"])
    assert g["samples"] > 500 and g["rms_err"] > 0
    o = r["results"].oracle[("step", True)]
    for row in rows:  # the oracle is a lower bound for every causal method on the same terrain and limits
        assert row["rms_err"] > o["rms_err"] * 0.999 or not row["thrust_limits"]
    assert (tmp_path / "results" / "results.json").exists() and (
        tmp_path / "results" / "flights.csv"
    ).exists()
    assert "## Findings" in (tmp_path / "results.md").read_text()


def test_a_row_far_above_its_column_is_explained_from_its_flight(tmp_path):
    rows = _fake_rows()
    r50 = next(r for r in rows if (r["terrain"], r["planner"], r["tilt_deg"], r["thrust_limits"]) == (
        "step", "cubic", 50.0, True))  # fmt: skip
    r50 |= {"plan_rss": 17.6 * 20, "range_n": 1146, "range_lost_n": 600, "range_max_m": 70.0,
            "range_lost_x": 54.9, "range_lost_alt": 45.06, "failsafe": "terrain_failsafe", "plan_hold_n": 498,
            "plan_n": 1143, "distance_flown_m": 91.5}  # fmt: skip
    oracle = {
        (t, lim): {"rms_err": 0.3, "rss_err": 10.0, "min_clear": 37.5}
        for t in ("step", "sine")
        for lim in (0, 1)
    }
    res = tt.Results(rows, {(t, bool(lim)): o for (t, lim), o in oracle.items()})
    wide, s = tt.standouts(res, 40.0)
    assert wide.startswith(
        "At 50° the thesis planners' plan_rss is ×20.5 to ×20.5 (median ×20.5) the 45° row"
    )
    assert "1/1 of the 50° flights lost the rangefinder's return" in wide and "1/1 ended in" in wide
    assert s.startswith(
        "step, with input constraints, 50°: plan_rss cubic 352.0 (×20.2 its column's median, "
    )
    assert "×20.5 the 45° row)" in s
    assert "cubic 600/1146" in s and "x = cubic 54.9 m" in s
    assert "70 × cos 50° = 45.0 m below the vehicle, only 5.0 m more than c* = 40 m" in s
    assert "terrain_failsafe, the plan held for 498/1143 samples, flew 91.5 m" in s
    md = tt.report(res, tt.Setup(), "python -m tools.thesis", 12.0, [], tmp_path / "results.md", 2)
    assert "## Rows that stand out" in md and s in md


def test_quick_runs_write_to_out_never_to_docs():
    assert tt.outputs(True, None, None) == (Path("out/thesis/results"), Path("out/thesis/results.md"))
    assert tt.outputs(False, None, None) == (Path("docs/results"), Path("docs/results.md"))
    assert tt.outputs(False, None, "")[1] is None
    with pytest.raises(tt.CommittedDocsError):
        tt.outputs(True, None, tt.REPO / "docs" / "results.md")
    with pytest.raises(tt.CommittedDocsError):
        tt.outputs(True, "docs/results", "out/x.md")


def test_no_scenario_field_shadows_a_flight_rows_log_paths():
    # a row carries its scenario's fields and its flight's log paths under one key each: a Scenario bool
    # named companion_log once replaced the path with True, and open(True) read (and closed) stdout
    import dataclasses

    from tools.fly import Scenario

    assert not {f.name for f in dataclasses.fields(Scenario)} & {"truth_log", "companion_log", "status"}
