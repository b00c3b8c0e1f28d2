"""Sweep: grid expansion, Monte-Carlo, parsing errors that name the field, local and Dask runs
with a cheap fake flight function (no SITL)."""

import dataclasses
import math

import pytest

from tools import sweep
from tools.fly import Scenario
from tools.sweep import (
    SweepError,
    expand_grid,
    monte_carlo,
    parse_grid,
    parse_values,
    run_sweep,
    summarize,
    summary_markdown,
)


def fake_fly(scn: Scenario) -> dict:
    """Stands in for a flight: error grows with noise, deterministic per seed."""
    rms = scn.noise_m * 2.0 + 0.01 * scn.seed
    return {
        "rms_err": rms,
        "rss_err": rms * math.sqrt(1100),
        "min_clear": 40.0 - 3 * rms,
        "max_err": 3 * rms,
        "energy": 9.8 * 11.0,
        "sat_frac": 0.0,
        "crash": False,
        "distance_m": 110.0,
        "status": "done",
    }


def failing_fly(scn: Scenario) -> dict:
    if scn.seed == 1:
        raise RuntimeError("companion exited 3")
    return fake_fly(scn)


def test_parse_values_lists_and_ranges():
    assert parse_values("seed", "0..9") == list(range(10))
    assert parse_values("noise_m", "0.2,0.5") == [0.2, 0.5]
    assert parse_values("tilt_deg", "10..50:10") == [10.0, 20.0, 30.0, 40.0, 50.0]
    assert parse_values("planner", "qp,gaussian") == ["qp", "gaussian"]
    assert parse_values("thrust_limits", "true,false") == [True, False]


def test_grid_expands_to_the_cartesian_product():
    grid = parse_grid(["seed=0..9", "noise_m=0.2,0.5"])
    scns = expand_grid(Scenario(planner="qp"), grid)
    assert len(scns) == 20
    assert {(s.seed, s.noise_m) for s in scns} == {(i, n) for i in range(10) for n in (0.2, 0.5)}
    assert all(s.planner == "qp" for s in scns)  # the base is kept


@pytest.mark.parametrize(
    ("items", "message"),
    [
        (["sede=0..9"], "unknown scenario field 'sede'"),
        (["noise_m=abc"], "field 'noise_m' \\(float\\): cannot read value 'abc'"),
        (["seed"], "must be FIELD=VALUES"),
        (["seed=5..1"], "empty range"),
        (["seed=1,2", "seed=3"], "given twice"),
        (["thrust_limits=maybe"], "field 'thrust_limits'"),
    ],
)
def test_parse_errors_name_the_problem(items, message):
    with pytest.raises(SweepError, match=message):
        parse_grid(items)


def test_monte_carlo_seeds_and_draws_are_reproducible():
    a = monte_carlo(Scenario(seed=3), 5, {"noise_m": (0.2, 0.8)}, mc_seed=7)
    b = monte_carlo(Scenario(seed=3), 5, {"noise_m": (0.2, 0.8)}, mc_seed=7)
    assert [s.seed for s in a] == [3, 4, 5, 6, 7]
    assert a == b
    assert all(0.2 <= s.noise_m <= 0.8 for s in a) and len({s.noise_m for s in a}) == 5
    with pytest.raises(SweepError, match="only numeric"):
        sweep.parse_vary(["planner=a~b"])


def test_run_local_in_process_and_summary():
    scns = expand_grid(Scenario(), parse_grid(["seed=0..3", "noise_m=0.2,0.5"]))
    rows = run_sweep(scns, fake_fly, jobs=1, progress=False)
    assert [(r["seed"], r["noise_m"]) for r in rows] == [(s.seed, s.noise_m) for s in scns]
    assert rows[0]["metric_distance_m"] == 110.0  # clashes with the scenario field -> prefixed
    summ = summarize(rows, ["noise_m"])
    by = {s["noise_m"]: s for s in summ}
    assert by[0.2]["runs"] == 4
    assert by[0.2]["rms_err_mean"] == pytest.approx(0.4 + 0.015)
    assert by[0.5]["rms_err_min"] == pytest.approx(1.0) and by[0.5]["rms_err_max"] == pytest.approx(1.03)
    md = summary_markdown(summ, ["noise_m"])
    assert md.count("\n") == 4 and "rms_err mean" in md


def test_run_in_worker_processes_keeps_order_and_failures():
    scns = [dataclasses.replace(Scenario(), seed=i) for i in range(4)]
    rows = run_sweep(scns, failing_fly, jobs=2, progress=False)
    assert [r["seed"] for r in rows] == [0, 1, 2, 3]
    assert rows[1]["error"] == "RuntimeError: companion exited 3"
    assert rows[0]["error"] == "" and rows[0]["rms_err"] == pytest.approx(1.0)
    assert summarize(rows)[0]["failed"] == 1


def test_cli_writes_csv_json_and_summary(tmp_path, capsys):
    rc = sweep.main(
        [
            "--grid",
            "seed=0..2",
            "noise_m=0.2,0.5",
            "--jobs",
            "1",
            "--no-progress",
            "--out",
            str(tmp_path),
            "--planner",
            "qp",
        ],
        fly_fn=fake_fly,
    )
    assert rc == 0
    assert (tmp_path / "sweep.csv").read_text().count("\n") == 7
    assert "| noise_m |" in (tmp_path / "summary.md").read_text()
    rc = sweep.main(["--grid", "nosie_m=1", "--out", str(tmp_path)], fly_fn=fake_fly)
    assert rc == 2 and "unknown scenario field 'nosie_m'" in capsys.readouterr().err


def test_dask_missing_gives_a_clear_error(monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_dask(name, *args, **kw):
        if name.startswith(("distributed", "dask")):
            raise ImportError(f"No module named {name!r}")
        return real_import(name, *args, **kw)

    monkeypatch.setattr(builtins, "__import__", no_dask)
    with pytest.raises(SweepError, match="dask\\[distributed\\]"):
        run_sweep([Scenario()], fake_fly, dask="tcp://127.0.0.1:1", progress=False)


def test_sweep_on_a_local_dask_cluster():
    distributed = pytest.importorskip(
        "distributed", reason="dask[distributed] (optional extra) not installed"
    )
    with distributed.LocalCluster(n_workers=1, processes=False, dashboard_address=None) as cluster:
        scns = expand_grid(Scenario(), parse_grid(["seed=0..4"]))
        rows = run_sweep(scns, fake_fly, dask=cluster.scheduler_address, progress=False)
    assert [r["seed"] for r in rows] == [0, 1, 2, 3, 4]
    assert [r["rms_err"] for r in rows] == pytest.approx([1.0, 1.01, 1.02, 1.03, 1.04])


def short_fly(scn: Scenario) -> dict:
    """A flight that flew only part of its mission on seed 1 (the metrics say so, no exception)."""
    out = fake_fly(scn) | {"completed": True, "failure": None, "ground_contact": False}
    if scn.seed == 1:
        out |= {"completed": False, "failure": "did not complete: flew 55.0 m of 110 m", "rms_err": 0.01}
    return out


def test_a_mission_not_flown_is_a_failed_row_never_averaged(tmp_path, capsys):
    rows = run_sweep([dataclasses.replace(Scenario(), seed=i) for i in range(3)], short_fly, progress=False)
    s = summarize(rows)[0]
    assert s["failed"] == 1 and s["rms_err_min"] == pytest.approx(1.0)  # its 0.01 m is not in the table
    rc = sweep.main(
        ["--grid", "seed=0..2", "--jobs", "1", "--no-progress", "--out", str(tmp_path)], short_fly
    )
    assert rc == 1 and "did not complete: flew 55.0 m of 110 m" in capsys.readouterr().err


def test_a_scenario_that_cannot_fly_exits_2_in_one_line(tmp_path, capsys):
    rc = sweep.main(["--grid", "preset=thesis,nope", "--no-progress", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert rc == 2 and "unknown preset 'nope'" in err and "Traceback" not in err and err.count("\n") == 1
