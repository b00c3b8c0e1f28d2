"""The envelope report's random-families section: its grid, ratios, failures and in-place rewrite."""

import math

import pytest

from tools import envelope as env


def test_family_grid_is_every_family_seed_preset_and_method_at_the_thesis_scenario():
    scns = env.family_grid(["thesis", "realistic"])
    fams = env.family_names()
    assert set(fams) == {"slope_takeoff", "hollow", "crest", "wall_takeoff", "dunes"}
    assert len(scns) == len(fams) * len(env.FAMILY_SEEDS) * 2 * 2
    assert {(s.clearance_m, s.speed_mps, s.start, s.distance_m) for s in scns} == {
        (40.0, 10.0, "hover", 110.0)
    }
    assert {(s.terrain, s.seed) for s in scns} == {(f, k) for f in fams for k in env.FAMILY_SEEDS}
    assert env.terrain_label(scns[0]) == f"{scns[0].terrain}{scns[0].seed}"


def test_the_table_on_a_tiny_run_is_rms_over_the_oracle_and_marks_failures(tmp_path):
    """One family, one seed, one preset, both methods, flown and solved for real."""
    from tools.oracle import oracle

    scns = env.family_grid(["thesis"], ["crest"], (0,))
    rows = env.run(scns, tmp_path, jobs=1, dask=None, progress=False)
    assert [r["method"] for r in rows] == ["envelope+mpc", "gaussian+pid"]
    assert {(r["family"], r["terrain_label"]) for r in rows} == {("crest", "crest0")}
    # the ratio is the flown rms over the oracle's, with the band and without it
    band = env.scenario_band(scns[0])
    ref = oracle(
        "crest", "thesis", 40.0, 10.0, env.DISTANCE_M, dt=env.ORACLE_DT, seed=0, limits=True,
        speed_free=True, w_time=env.W_TIME, betas=(0.0, 0.3, 0.6), eps=1e-5, v0_mps=0.0, band=band,
    )  # fmt: skip
    for r in rows:
        assert (
            r["oracle_rms"] == pytest.approx(ref.rms_err, rel=1e-9) and 0.0 < r["oracle_rms"] < r["rms_err"]
        )
        assert r["ratio"] == pytest.approx(r["rms_err"] / r["oracle_rms"], rel=1e-12)
        assert r["ratio_free"] == pytest.approx(r["rms_err"] / r["oracle_free_rms"], rel=1e-12)
        assert 0.0 < r["min_clear"] < 45.0
    best, thesis = rows
    # the best method flies it as asked (cruise >= 95 % of 10 m/s, no contact); the thesis method cruises
    # below 95 %: a failure, whatever its rms
    assert best["completed"] and not best["contact"] and best["cruise_speed"] >= 9.5
    assert env.flight_failure(best) == ""
    assert thesis["cruise_speed"] < 9.5 and env.flight_failure(thesis).startswith("slow")
    s = {x["method"]: x for x in env.family_summary(rows)}
    b, t = s["envelope+mpc"], s["gaussian+pid"]
    assert (b["flights"], b["failed"], b["contacts"]) == (1, 0, 0)
    assert b["ratio_median"] == b["ratio_worst"] == pytest.approx(best["ratio"])
    assert b["free_worst"] == pytest.approx(best["ratio_free"])
    assert b["meets"] == (best["ratio"] <= env.FAMILY_AIM)
    assert t["failed"] == 1 and t["ratio_worst"] == math.inf and not t["meets"] and t["failures"] == ["slow"]
    md = env.families_markdown(rows, 12.0, "python -m tools.envelope --families-only")
    assert (
        f"| crest | thesis | envelope+mpc | 1 | 1 | 1 | 0 | 0 | {best['min_clear']:.2f} | "
        f"{best['ratio']:.2f} |" in md
    )
    assert "| crest | thesis | gaussian+pid | 1 | 1 | 0 | 0 | 1 |" in md
    assert "| **fail** | **fail** | **fail** | **fail** | **no** |" in md
    assert f"| crest0 | {best['ratio']:.2f} ({best['rms_err']:.2f} / {best['oracle_rms']:.2f});" in md
    # the same flight with a ground contact: a failure in every cell, never its ratio
    touched = {**best, "contact": True, "completed": False}
    md = env.families_markdown([touched], 12.0, "x")
    assert "| crest0 | **FAIL** ground contact;" in md
    assert (
        "| crest | thesis | envelope+mpc | 1 | 0 | 0 | 1 | 1 |" in md
        and "| **fail** | **fail** | **fail** | **fail** | **no** |" in md
    )


def _frow(seed, ratio, family="hollow", **kw):
    return {
        "family": family, "preset": "thesis", "method": "envelope+mpc", "seed": seed,
        "terrain_label": f"{family}{seed}", "completed": True, "contact": False, "speed_mps": 10.0,
        "cruise_speed": 9.9, "mean_speed": 7.5, "failure": "", "ratio": ratio, "ratio_free": ratio * 1.5,
        "rms_err": ratio * 0.4, "oracle_rms": 0.4, "min_clear": 38.0 - seed, "flown_m": 110.0, **kw,
    }  # fmt: skip


def test_a_failed_flight_counts_worse_than_any_ratio():
    ok = [_frow(k, r) for k, r in enumerate((1.1, 1.2, 1.3, 1.4, 1.2))]
    (s,) = env.family_summary(ok)
    assert (s["ratio_median"], s["ratio_worst"], s["failed"], s["meets"]) == (1.2, 1.4, 0, True)
    assert s["free_worst"] == pytest.approx(2.1) and s["min_clear"] == 34.0
    bad = [
        _frow(0, 1.1),
        _frow(1, 0.5, contact=True, completed=False, min_clear=0.0),  # the lowest ratio: a contact
        _frow(2, 1.3),
        _frow(3, 1.0, cruise_speed=9.0),  # below 95 % of the asked speed
        _frow(4, 1.2, failure="below the floor: clearance 9.1 m < min 10 m"),
    ]
    assert [env.flight_failure(r).split(" (")[0] for r in bad] == [
        "", "ground contact", "", "slow", "below the floor"
    ]  # fmt: skip
    (s,) = env.family_summary(bad)
    assert s["failed"] == 3 and s["contacts"] == 1 and s["completed"] == 4 and s["at_speed"] == 3
    assert s["ratio_median"] == math.inf and s["ratio_worst"] == math.inf and not s["meets"]
    assert s["ratio_worst_passed"] == 1.3 and s["min_clear"] == 0.0
    assert s["failures"] == ["below the floor", "ground contact", "slow"]
    # every flight as asked but one over the aim
    (s,) = env.family_summary([_frow(0, 1.2), _frow(1, 1.51)])
    assert not s["meets"] and s["ratio_worst"] == 1.51 and s["ratio_median"] == pytest.approx(1.355)
    md = env.families_markdown(bad + ok[:1] + [_frow(0, 1.1, family="crest")], 1.0, "cmd")
    assert "**envelope+mpc** meets the 1.5 x aim on every preset on: crest. Not on: **hollow**" in md
    assert (
        "3/5 failed (below the floor, ground contact, slow), worst ×or of the rest 1.30" not in md
    )  # 6 rows
    assert "3/6 failed (below the floor, ground contact, slow), worst ×or of the rest 1.30" in md


def test_the_section_is_rewritten_in_place_and_kept_out_of_the_grid_tables():
    head = "# The envelope\n\n## Summary\n\nt\n\n## The thesis scenario (40 m, 10 m/s): x\n\n| a |\n\n"
    tail = "## thesis\n\n| rows |\n"
    once = env.replace_section(head + tail, "## Families\n\nfirst\n")
    assert once == head + env.FAMILIES_BEGIN + "\n## Families\n\nfirst\n" + env.FAMILIES_END + "\n\n" + tail
    twice = env.replace_section(once, "## Families\n\nsecond\n")
    assert twice == once.replace("first", "second")  # the rest of the file byte for byte
    assert (
        env.replace_section("# x\n", "s")
        == "# x\n\n" + env.FAMILIES_BEGIN + "\ns\n" + env.FAMILIES_END + "\n"
    )
    with pytest.raises(ValueError, match="without"):
        env.replace_section("a\n" + env.FAMILIES_BEGIN + "\nb\n", "s")
    # the full report: the families' rows only in their section
    grid = [
        {**_frow(0, 1.2, family=""), "terrain_label": "step", "clearance_m": 40.0, "guarantee": True},
    ]
    fam = [{**_frow(k, 2.0), "clearance_m": 40.0, "guarantee": True} for k in range(3)]
    md = env.markdown(grid + fam, 60.0, "python -m tools.envelope", {}, (30.0, "python -m tools.envelope"))
    assert md.split(env.FAMILIES_BEGIN)[0] + md.split(env.FAMILIES_END)[1].removeprefix(
        "\n\n"
    ) == env.markdown(grid, 60.0, "python -m tools.envelope", {})
    assert "| thesis | envelope+mpc | 1 | 1 | 1 |" in md and "0.5 min wall for this section (3 flights" in md


def test_bad_family_arguments_are_one_line_errors(capsys):
    assert env.main(["--families-only", "--families", "no_such_family"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("tools.envelope: error: unknown family 'no_such_family'") and err.count("\n") == 1
    assert env.main(["--families-only", "--families"]) == 2


def test_explain_splits_the_error_along_the_track_and_adds_up(tmp_path):
    scn = env.family_grid(["thesis"], ["hollow"], (0,), (env.BEST,))[0]
    r = env.explain_flight(scn, str(tmp_path))
    q = r["pieces"]
    assert [(p["from_m"], p["to_m"]) for p in q] == list(
        zip(env.SEGMENTS_M, env.SEGMENTS_M[1:], strict=False)
    )
    assert sum(p["share"] for p in q) == pytest.approx(1.0, abs=1e-9)
    assert r["rms_err"] == pytest.approx(r["metrics_rms"], rel=1e-3)  # the metrics' rms, from the truth log
    assert all(p["max"] >= p["rms"] > 0.0 and p["oracle_max"] >= p["oracle_rms"] > 0.0 for p in q)
    assert 0.0 < r["oracle_rms"] < r["rms_err"] and 0.0 < q[0]["v"] < q[-1]["v"] <= 10.5
    assert not list(tmp_path.glob("*.mcap"))  # the logs are not kept


def test_a_missing_free_oracle_is_left_out_of_xfree_and_footnoted():
    rows = [_frow(0, 1.2), _frow(1, 1.4, ratio_free=math.nan), _frow(2, 1.3)]
    (s,) = env.family_summary(rows)
    assert s["free_missing"] == ["hollow1"] and s["free_median"] == pytest.approx(1.875)
    assert s["free_worst"] == pytest.approx(1.95) and s["ratio_worst"] == 1.4 and s["meets"]
    md = env.families_markdown(rows, 1.0, "cmd")
    assert "| 1.88† | 1.95† | yes |" in md and "it did not for thesis hollow1" in md


def test_families_only_render_rewrites_just_the_section_of_the_report(tmp_path, monkeypatch, capsys):
    import json

    monkeypatch.chdir(tmp_path)
    work = tmp_path / "out" / "envelope"
    work.mkdir(parents=True)
    rows = [_frow(k, 1.2 + 0.1 * k, family="crest") for k in range(3)]
    (work / "families.json").write_text(json.dumps(rows))
    (work / "families-run.json").write_text(
        json.dumps({"wall_s": 90.0, "command": "python -m tools.envelope X"})
    )
    docs = tmp_path / "docs"
    docs.mkdir()
    before = "# The envelope\n\n## The thesis scenario (40 m, 10 m/s): t\n\n| a |\n\n## thesis\n\n| grid |\n"
    (docs / "envelope.md").write_text(before)
    assert env.main(["--families-only", "--render-only", "--out", str(docs)]) == 0
    after = (docs / "envelope.md").read_text()
    head, rest = after.split(env.FAMILIES_BEGIN)
    section, tail = rest.split(env.FAMILIES_END)
    assert head + tail.removeprefix("\n\n") == before  # the rest byte for byte
    assert "`python -m tools.envelope X`: 1.5 min wall for this section (3 flights" in section
    assert "| crest | thesis | envelope+mpc | 3 | 3 | 3 | 0 | 0 | 36.00 | 1.30 | 1.40 |" in section
    assert "**envelope+mpc** meets the 1.5 x aim on every preset on: crest." in section
    assert "crest thesis envelope+mpc" in " ".join(capsys.readouterr().out.split())
    (work / "families.json").unlink()
    assert env.main(["--families-only", "--render-only", "--out", str(docs)]) == 2
