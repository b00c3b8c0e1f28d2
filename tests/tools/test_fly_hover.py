"""tools.fly's hover start (airborne at the clearance, at rest) and flights without a companion log."""

from __future__ import annotations

import pytest

from tools.fly import Scenario, fly, sim_config, sim_timeout_s, sitl_args


def test_hover_start_is_airborne_at_rest_in_both_runners(tmp_path):
    from sitl import cli as sitl_cli

    scn = Scenario(start="hover", clearance_m=7.0, speed_mps=12.0)
    t = tmp_path / "t.mcap"
    a = sitl_args(scn, "pipe", t, lockstep=False)
    i = a.index("--start-airborne")
    assert a[i + 1 : i + 5] == ["--start-alt", "7.0", "--start-vx", "0.0"]
    parsed = sitl_cli.config_from_args(sitl_cli.build_parser().parse_args(a))
    cfg = sim_config(scn, "pipe", t)
    assert cfg == parsed and cfg.start_airborne and cfg.start_vx_mps == 0.0 and cfg.start_alt_m == 7.0
    # no take-off budget, but the distance at 1 m/s more than an airborne start at speed
    air = Scenario(start="airborne", clearance_m=7.0, speed_mps=12.0)
    assert sim_timeout_s(scn) == pytest.approx(sim_timeout_s(air) + scn.distance_m / 1.0)


@pytest.mark.loopback
def test_hover_flight_speeds_up_from_rest_and_writes_no_companion_log(tmp_path):
    scn = Scenario(
        terrain="flat", planner="envelope", controller="mpc", noise="none", start="hover", distance_m=40.0,
        log_messages=False, write_companion_log=False, truth_rate_hz=50.0,
    )  # fmt: skip
    res = fly(scn, out_dir=tmp_path, until="holding")
    first = res.truth_rows[0]
    assert first["vx"] == 0.0 and first["alt"] == 40.0  # at rest at the clearance
    assert res.metrics["completed"] and res.metrics["distance_flown_m"] >= 39.0, res.metrics
    assert max(r["vx"] for r in res.truth_rows) > 9.5  # it reached the asked 10 m/s itself
    assert res.truth_log.exists() and not res.companion_log.exists()
    with pytest.raises(ValueError, match="companion's log"):
        fly(scn, out_dir=tmp_path, companion_topics=("/plan",))
