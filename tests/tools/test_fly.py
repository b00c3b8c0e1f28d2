"""tools.fly: scenario names, the SITL/companion argv a scenario becomes, and an airborne (thesis) start."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from companion.log.reader import read_json_topic
from tools.fly import Scenario, companion_args, engage_time, fly, log_config, sim_timeout_s, sitl_args


def test_slug_is_unique_for_every_field_that_differs_from_the_defaults():
    base = Scenario()
    assert base.slug() == "step-envelope_mpc-45deg-s0"  # the defaults keep the readable name
    changes = [
        ("noise", "none"),
        ("noise_m", 0.3),
        ("thrust_limits", False),
        ("start", "airborne"),
        ("log_messages", False),
        ("flavor", "px4"),
        ("speed_mps", 5.0),
    ]
    variants = [dataclasses.replace(base, **{name: v}) for name, v in changes]
    slugs = {v.slug() for v in variants} | {base.slug()}
    assert len(slugs) == len(variants) + 1
    assert all(s.startswith("step-envelope_mpc-45deg-s0") for s in slugs)
    assert Scenario(noise="none").slug() == Scenario(noise="none").slug()  # deterministic


def test_airborne_and_unlimited_scenarios_reach_the_sitl_and_companion(tmp_path):
    scn = Scenario(start="airborne", clearance_m=30.0, speed_mps=8.0, thrust_limits=False, log_messages=False)
    a = sitl_args(scn, "pipe", tmp_path / "t.mcap", lockstep=False)
    i = a.index("--start-airborne")
    assert a[i + 1 : i + 5] == ["--start-alt", "30.0", "--start-vx", "8.0"]
    assert "--no-thrust-limits" in a
    assert "--no-thrust-limits" in companion_args(scn, "pipe", tmp_path / "c.mcap")
    assert log_config(scn) == "[log]\nevery_message = false\n" and log_config(Scenario()) is None
    assert sim_timeout_s(scn) == sim_timeout_s(Scenario(speed_mps=8.0)) - 30.0  # no take-off budget
    full = dataclasses.replace(scn, physics="full")  # rotors cannot reverse: the plant keeps its limits
    assert "--no-thrust-limits" not in sitl_args(full, "pipe", tmp_path / "t.mcap")
    assert "--start-airborne" not in sitl_args(Scenario(), "pipe", tmp_path / "t.mcap")


def test_airborne_flight_engages_at_once_at_clearance_and_speed(tmp_path):
    scn = Scenario(
        terrain="flat", planner="gaussian", controller="pid", noise="none", filter="none",
        start="airborne", distance_m=30.0, log_messages=False,
    )  # fmt: skip
    res = fly(scn, out_dir=tmp_path, companion_topics=("/plan",))
    assert res.status.startswith("done")
    assert res.engage_t is not None and res.engage_t <= 0.05  # no take-off
    assert res.engage_t == engage_time(res.companion_log)  # the in-memory time is the logged event's
    first = res.truth_rows[0]
    assert first["alt"] == 40.0 and first["vx"] == 10.0 and first["x"] < 0.05
    assert res.metrics["min_clear"] > 39.5 and res.metrics["rms_err"] < 0.2  # flat: nothing to follow
    assert res.extra["topics"]["/plan"]
    # kept in memory by the in-process runner: exactly what reading the log back gives
    assert res.extra["topics"]["/plan"] == read_json_topic(res.companion_log, "/plan")
    assert res.sim_s < 8.0  # 30 m at 10 m/s plus the hold, no take-off
    assert "truth_rows" not in res.as_dict()


def test_a_udp_flight_whose_sitl_fails_raises_and_names_its_log(tmp_path):
    scn = Scenario(terrain="file:/nonexistent/terrain.csv")  # the SITL exits 2 at start
    with pytest.raises(RuntimeError, match=r"sitl exit 2, its log: .*\.sitl\.log") as err:
        fly(scn, out_dir=tmp_path, transport="udp")
    log = str(err.value).rsplit("its log: ", 1)[1].rstrip(")")
    assert "terrain.csv" in Path(log).read_text()  # the SITL's own error message is kept


PRESET_SPEED_MPS = 10.0
PRESET_DISTANCE_M = 60.0


@pytest.mark.loopback
@pytest.mark.parametrize("flavor", ["ardupilot", "px4"])
@pytest.mark.parametrize("physics", ["planar", "full"])
@pytest.mark.parametrize("mode", ["attitude", "position"])
@pytest.mark.parametrize("preset", ["thesis", "realistic", "hexa_spray", "quad_fast"])
def test_every_preset_flies_the_commanded_speed_and_distance(tmp_path, preset, mode, physics, flavor):
    """Flat ground, 10 m clearance, airborne at the commanded speed: the mission is flown at >= 95 % of the
    commanded speed (the realistic preset flew ~1 m/s of 10 before the SITL's attitude loop kept the
    impulse its torque limit cut off and the companion flew the airframe's own model)."""
    scn = Scenario(
        terrain="flat", preset=preset, mode=mode, physics=physics, flavor=flavor, planner="qp",
        controller="mpc" if mode == "attitude" else "position", clearance_m=10.0,
        speed_mps=PRESET_SPEED_MPS, distance_m=PRESET_DISTANCE_M, noise="none", start="airborne",
        log_messages=False, truth_rate_hz=50.0,
    )  # fmt: skip
    res = fly(scn, out_dir=tmp_path, until="holding")
    m = res.metrics
    assert res.failure is None, res.failure
    assert m["completed"] and m["distance_flown_m"] >= 0.99 * PRESET_DISTANCE_M
    assert m["mean_speed_mps"] >= 0.95 * PRESET_SPEED_MPS, m
    assert m["min_speed_mps"] >= 0.85 * PRESET_SPEED_MPS, m  # no crawl anywhere on the way
    assert m["min_clear"] > 9.0 and not m["ground_contact"]
    if mode == "attitude":  # and flies it smoothly: the speed loop does not drive the pitch limit to limit
        import statistics

        from companion.airframe import load_airframe
        from companion.log.reader import read_json_topic

        pitch = [
            c["pitch"] for c in read_json_topic(res.companion_log, "/command") if c.get("pitch") is not None
        ]
        at_limit = sum(abs(x) >= load_airframe(preset).tilt_max_rad - 1e-6 for x in pitch) / len(pitch)
        # the thesis's Kp 9 on the realistic quad: 79 % at its +-0.61 rad limit, sd 0.53 rad
        assert at_limit <= 0.01 and statistics.pstdev(pitch) < 0.1, (at_limit, statistics.pstdev(pitch))


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["--terrain", "file:/no/such.csv"], "/no/such.csv"),
        (["--preset", "nope"], "unknown preset 'nope'"),
        (["--start", "sideways"], "start must be one of ground, airborne"),
        (["--clearance-m", "80"], "needs a range of"),
        (["--speed-mps", "-1"], "[mission] speed_mps must be >= 0"),
        (["--rangefinder", "tfmini-s"], "the Benewake TFmini-S reaches 12 m, but clearance 40 m"),
        (["--rangefinder", "tfmini"], "[mission] rangefinder must be ''"),
    ],
)
def test_scenario_mistakes_exit_2_with_one_line_and_no_flight(tmp_path, capsys, argv, says):
    from tools.fly import main

    assert main([*argv, "--out-dir", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and says in err and "Traceback" not in err
    assert not list(tmp_path.iterdir())


def test_low_clearance_scenarios_are_valid_and_file_terrains_make_flat_names(tmp_path):
    from tools.fly import safe_name, validate

    for c in (3.0, 5.0, 10.0, 40.0):
        validate(Scenario(clearance_m=c))
    csv = tmp_path / "hill.csv"
    csv.write_text("distance_m,elevation_m\n0,0\n200,5\n")
    scn = Scenario(terrain=f"file:{csv}")
    validate(scn)
    assert scn.slug().startswith("file-hill-envelope_mpc-45deg-s0-") and "/" not in scn.slug()
    assert safe_name("file:C:\\a\\b.csv") == "file-C_a_b"
    assert safe_name("../x y") == "_x_y" and safe_name("step") == "step"


@pytest.mark.parametrize(
    "scn",
    [
        Scenario(),
        Scenario(start="airborne", thrust_limits=False, log_messages=False, preset="realistic",
                 truth_rate_hz=50),
        Scenario(physics="full", thrust_limits=False, flavor="px4", mode="position", controller="position",
                 clearance_m=5.0, noise="none", filter="lowpass", planner="gaussian"),
        Scenario(rf_faults="dropout@8+10 spike@20+1:30"),  # faults reach the in-process SITL too
        Scenario(reboot="12+0.5"),  # and the autopilot reboot
        # the 2-D world: a family at a heading (the companion's track too) in wind
        Scenario(physics="full", field="hillside:slope_deg=12", heading_deg=30.0, wind="5@300,dryden"),
        Scenario(physics="full", heading_deg=200.0),  # a profile laid along the heading
        Scenario(rangefinder="tfmini-s", clearance_m=4.0, tilt_deg=30.0),  # a real sensor on both sides
        Scenario(extra_beams="tf03@0 sf11-c@60"),  # and more beams
        Scenario(extra_beams="tf03@0", sensors="0,1=tf03@0"),  # fused ([ingest] sensors)
    ],
)  # fmt: skip
def test_direct_in_process_configs_are_what_the_two_processes_parse(tmp_path, scn):
    """The in-process runner builds the SITL and companion configs directly; over UDP the same scenario is
    rendered as argv: both must be the same flight."""
    import dataclasses as dc

    from companion.cli import config_from_args
    from sitl import cli as sitl_cli
    from tools.fly import companion_config, sim_config

    t, c = tmp_path / "t.mcap", tmp_path / "c.mcap"
    parsed = sitl_cli.config_from_args(sitl_cli.build_parser().parse_args(sitl_args(scn, "pipe", t, False)))
    assert sim_config(scn, "pipe", t) == parsed
    conf = None
    if log_config(scn) is not None:
        conf = tmp_path / "c.toml"
        conf.write_text(log_config(scn))
    from_argv = config_from_args(companion_args(scn, "pipe", c, config=conf, lockstep=False))
    assert companion_config(scn, c).to_dict() == dc.replace(from_argv, source="").to_dict()


def test_a_flight_at_a_heading_is_measured_along_its_track(tmp_path):
    # 120 m east at 5 m/s at 10 m over flat ground: along the track at heading 90 it is the whole distance
    # (along north, x, it would be none of it: "did not complete: flew 0.0 m")
    from tools.fly import evaluate

    rows = [
        {"t": 0.1 * k, "x": 0.0, "y": 0.5 * k, "alt": 10.0, "vx": 0.0, "vy": 5.0, "clearance": 10.0,
         "thrust": 15.0, "crashed": False}
        for k in range(261)
    ]  # fmt: skip
    scn = Scenario(physics="full", preset="realistic", heading_deg=90.0, distance_m=120.0, speed_mps=5.0,
                   clearance_m=10.0)  # fmt: skip
    m = evaluate(scn, tmp_path / "unused.mcap", 0.0, rows)
    assert m["completed"] and m["failure"] is None
    assert m["distance_flown_m"] == pytest.approx(120.0, abs=0.6)
    assert m["cruise_speed_mps"] == pytest.approx(5.0) and m["rms_err"] == 0.0
