"""`companion` command line: §9 options exist and are documented, listings, exit codes."""

import pytest

from companion.cli import build_parser, main

SPEC9_RUN = [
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
SPEC9_REPLAY = ["--config", "--planner", "--controller", "--out"]


def _help(capsys, argv) -> str:
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 0
    return capsys.readouterr().out


def test_help_documents_every_spec_option_with_units(capsys):
    top = _help(capsys, ["--help"])
    assert "--list-planners" in top and "--list-controllers" in top and "run" in top and "replay" in top
    run = _help(capsys, ["run", "--help"])
    for opt in SPEC9_RUN:
        assert opt in run, opt
    assert "udpin:0.0.0.0:14550" in run  # the default connection
    for unit in ("m (default 40)", "m/s (default 10)", "deg (default 45)"):
        assert unit in " ".join(run.split()), unit
    rep = _help(capsys, ["replay", "--help"])
    for opt in SPEC9_REPLAY:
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
    assert sorted(names) == sorted(["gaussian", "cubic", "linear", "mpc_path", "none", "qp"])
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
