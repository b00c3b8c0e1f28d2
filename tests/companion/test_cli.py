"""`companion` command line: §9 options exist and are documented, listings, exit codes."""

import pytest

from companion.cli import build_parser, main

RUN_OPTIONS = [
    "--connect",
    "--config",
    "--planner",
    "--controller",
    "--mode",
    "--clearance",
    "--speed",
    "--tilt-deg",
    "--distance",
    "--auto-takeoff",
    "--log",
]
REPLAY_OPTIONS = ["--config", "--planner", "--controller", "--out"]


def _help(capsys, argv) -> str:
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 0
    return capsys.readouterr().out


def test_help_documents_every_spec_option_with_units(capsys):
    top = _help(capsys, ["--help"])
    assert "--list-planners" in top and "--list-controllers" in top and "run" in top and "replay" in top
    run = _help(capsys, ["run", "--help"])
    for opt in RUN_OPTIONS:
        assert opt in run, opt
    assert "udpin:0.0.0.0:14550" in run  # the default connection
    for unit in ("m (default 40)", "m/s (default 10)", "deg (default 45)"):
        assert unit in " ".join(run.split()), unit
    rep = _help(capsys, ["replay", "--help"])
    for opt in REPLAY_OPTIONS:
        assert opt in rep, opt


def test_every_option_has_help():
    parser = build_parser()
    subs = [a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction"][0]
    for p in [parser, *subs.choices.values()]:
        for action in p._actions:
            assert action.help, f"{p.prog}: {action.option_strings or action.dest} has no help"


def test_list_planners_and_controllers(capsys):
    assert main(["--list-planners"]) == 0
    out = capsys.readouterr().out
    names = [line.split()[0] for line in out.splitlines() if line.strip()]
    assert sorted(names) == sorted(["gaussian", "cubic", "linear", "mpc_path", "none", "qp", "envelope"])
    assert all(len(line.split()) > 1 for line in out.splitlines())  # each with a one-line doc
    assert main(["--list-controllers"]) == 0
    names = [line.split()[0] for line in capsys.readouterr().out.splitlines() if line.strip()]
    assert {"pid", "lqi", "mpc", "position"} <= set(names)


def test_config_error_exits_2_naming_the_key(tmp_path, capsys):
    p = tmp_path / "bad.toml"
    p.write_text("[mission]\nspede_mps = 3\n")
    assert main(["run", "--config", str(p), "--connect", "udpin:127.0.0.1:0"]) == 2
    err = capsys.readouterr().err
    assert "[mission]" in err and "spede_mps" in err and "speed_mps" in err


def test_bad_planner_exits_2(capsys):
    assert main(["run", "--planner", "nope", "--connect", "udpin:127.0.0.1:0"]) == 2
    assert "unknown planner" in capsys.readouterr().err


def test_start_check_fails_before_connecting(capsys):
    # 60 m clearance at 45 deg needs 85 m of range: more than 90 % of 70 m
    assert main(["run", "--clearance", "60", "--connect", "udpin:127.0.0.1:0"]) == 2
    assert "start check failed" in capsys.readouterr().err


def test_unwritable_log_fails_before_take_off(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    code = main(["run", "--log", str(blocker / "sub" / "log.mcap"), "--connect", "udpin:127.0.0.1:0"])
    assert code == 2
    assert "cannot write log" in capsys.readouterr().err


# --- CLI conventions: version, exit codes, verbosity, config precedence -----------------------------


def test_version(capsys):
    from companion.cli import version

    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    out = capsys.readouterr().out.strip()
    assert out == f"companion {version()}" and version().count(".") == 2


def test_usage_errors_exit_2(capsys):
    with pytest.raises(SystemExit) as e:
        main(["run", "--speed", "fast"])
    assert e.value.code == 2
    assert "invalid float value: 'fast'" in capsys.readouterr().err
    assert main([]) == 2  # no subcommand: the help, exit 2


def test_runtime_failure_exits_1(tmp_path, capsys):
    assert main(["replay", str(tmp_path / "missing.mcap")]) == 1
    assert "no such log" in capsys.readouterr().err


def test_config_precedence_file_env_flags(tmp_path):
    from companion.cli import config_from_args

    f = tmp_path / "c.toml"
    f.write_text('[mission]\nclearance_m = 30.0\nspeed_mps = 5.0\n[link]\nconnect = "udpin:0.0.0.0:1"\n')
    env = {"COMPANION_MISSION_CLEARANCE_M": "25", "COMPANION_LINK_CONNECT": "/dev/ttyAMA0"}
    cfg = config_from_args(["run", "--config", str(f)], env)
    assert cfg.mission.clearance_m == 25.0  # env beats the file
    assert cfg.mission.speed_mps == 5.0  # the file beats the defaults
    assert cfg.link.connect == "/dev/ttyAMA0"  # a string value that is not TOML
    cfg = config_from_args(["run", "--config", str(f), "--clearance", "20"], env)
    assert cfg.mission.clearance_m == 20.0  # flags beat env
    cfg = config_from_args(["run"], {"COMPANION_CONFIG": str(f)})
    assert cfg.mission.clearance_m == 30.0 and cfg.source == str(f)  # the file from the environment
    assert config_from_args(["run"], {}).mission.clearance_m == 40.0  # defaults


def test_bad_environment_variables_exit_2(monkeypatch, capsys):
    monkeypatch.setenv("COMPANION_LINK_BAUDD", "57600")
    assert main(["run", "--connect", "udpin:127.0.0.1:0"]) == 2
    assert "COMPANION_LINK_BAUDD: [link] has no key 'baudd'" in capsys.readouterr().err
    monkeypatch.delenv("COMPANION_LINK_BAUDD")
    monkeypatch.setenv("COMPANION_LINK_BAUD", "fast")
    assert main(["run", "--connect", "udpin:127.0.0.1:0"]) == 2
    err = capsys.readouterr().err
    assert "COMPANION_LINK_BAUD" in err and "baud must be an integer" in err


def test_a_serial_link_too_slow_for_the_control_rate_exits_2_before_opening_it(capsys):
    assert main(["run", "--connect", "/dev/ttyNOPE0", "--baud", "57600"]) == 2
    err = capsys.readouterr().err
    assert "serial link too slow: 57600 baud carries 5760 B/s" in err and "stream_hz <= 34" in err
    # the same rate that fits: past the budget, to opening the (missing) device: a runtime failure
    assert main(["run", "--connect", "/dev/ttyNOPE0", "--baud", "57600", "--stream-hz", "30"]) == 1
    assert "/dev/ttyNOPE0" in capsys.readouterr().err


def test_quiet_prints_errors_only(tmp_path, capsys):
    # a start-check error is still printed with -q; with -q nothing else is
    assert main(["run", "--clearance", "60", "--connect", "udpin:127.0.0.1:0", "-q"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "start check failed" in err[0]


def test_heading_flag_sets_the_track_and_a_bad_one_exits_2(capsys):
    from companion.cli import config_from_args

    cfg = config_from_args(["run", "--heading", "200"], {})
    assert cfg.mission.heading_deg == 200.0
    assert cfg.ingest_config(1).heading_deg == 200.0  # ingest decodes into that track
    assert config_from_args(["run"], {}).mission.heading_deg == 0.0  # north, the old behaviour
    assert main(["run", "--heading", "400", "--connect", "udpin:127.0.0.1:0"]) == 2
    err = capsys.readouterr().err
    assert "heading_deg" in err and "[-360, 360]" in err and "Traceback" not in err
