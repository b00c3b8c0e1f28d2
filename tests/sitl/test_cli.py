"""The ``sitl`` command line."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from companion.log.reader import read_log
from sitl.cli import build_parser, main

REQUIRED_OPTIONS = [
    "--out",
    "--flavor",
    "--preset",
    "--terrain",
    "--tilt-deg",
    "--seed",
    "--speedup",
    "--lockstep",
    "--duration",
    "--truth-log",
    "--physics",
    "--start-x",
    "--noise",
    "--noise-m",
    "--dropout",
    "--spike",
    "--range-max",
    "--rate-hz",
    "--orientation",
    "--lockstep-timeout",
    "--sysid",
    "--ekf-delay",
    "--list-terrains",
    "--list-presets",
    "-v",
]


def test_help_lists_every_option(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    for opt in REQUIRED_OPTIONS:
        assert opt in out, opt
    # every option has a help text
    for action in build_parser()._actions:
        assert action.help, action.option_strings


def test_defaults_match_spec():
    from sitl.cli import config_from_args

    cfg = config_from_args(build_parser().parse_args([]))
    assert cfg.out == ("udpout:127.0.0.1:14550",) and cfg.flavor == "ardupilot" and cfg.tilt_deg == 45.0
    assert cfg.lockstep_timeout_s == 0.05 and cfg.ekf_delay_s == 1.0


@pytest.mark.parametrize(
    "argv",
    [
        ["--flavor", "inav"],
        ["--speedup", "-1"],
        ["--lockstep", "--speedup", "0"],  # an unpaced free run would flood a listening companion
        ["--dropout", "2"],
        ["--tilt-deg", "95"],
    ],
)
def test_bad_args_exit_2(argv, capsys):
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
    assert capsys.readouterr().err


def test_lockstep_speedup_0_is_refused_with_the_reason(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--lockstep", "--speedup", "0", "--out", "udpout:127.0.0.1:9"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "--speedup 0" in err and "--lockstep" in err and "receive buffer" in err


@pytest.mark.parametrize(
    "argv, speedup, lockstep, free_run",
    [
        ([], 1.0, False, 4.0),
        (["--speedup", "0"], 0.0, False, 4.0),
        (["--speedup", "7.5"], 7.5, False, 4.0),
        (["--lockstep"], 0.0, True, 4.0),  # the take-off free-runs at 4x by default
        (["--lockstep", "--speedup", "20"], 0.0, True, 20.0),  # N is the free-run pace
        (["--speedup", "40", "--lockstep"], 0.0, True, 40.0),
    ],
)
def test_speedup_combines_with_lockstep_as_the_free_run_pace(argv, speedup, lockstep, free_run):
    from sitl.cli import config_from_args

    cfg = config_from_args(build_parser().parse_args(argv))
    assert (cfg.speedup, cfg.lockstep, cfg.free_run_speedup) == (speedup, lockstep, free_run)


def test_cli_free_run_default_is_the_simulators():
    from sitl import cli, sim

    assert cli.FREE_RUN_SPEEDUP == sim.FREE_RUN_SPEEDUP == sim.SimConfig().free_run_speedup == 4.0


def test_bad_terrain_file_names_the_file(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("distance_m,elevation_m\n0,0\n10,abc\n")
    assert main(["--terrain", f"file:{bad}", "--duration", "1", "--out", "udpout:127.0.0.1:9"]) == 2
    err = capsys.readouterr().err
    assert "bad.csv" in err


def test_list_terrains_and_presets(capsys):
    assert main(["--list-terrains"]) == 0
    assert "step" in capsys.readouterr().out
    assert main(["--list-presets"]) == 0
    assert "thesis" in capsys.readouterr().out


def test_duration_exits_0_and_writes_truth(tmp_path):
    log = tmp_path / "t.mcap"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "sitl",
            "--duration",
            "2",
            "--speedup",
            "0",
            "--out",
            "udpout:127.0.0.1:9",
            "--truth-log",
            str(log),
            "--flavor",
            "px4",
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 0, r.stderr
    rows = [json.loads(p) for _, _, p in read_log(log).messages]
    assert len(rows) == 800 and rows[-1]["t"] == pytest.approx(2.0) and rows[-1]["mode"] == "POSCTL"


def test_sigterm_ends_a_lockstep_wait_at_once_and_closes_the_truth_log(tmp_path):
    import signal
    import socket
    import time

    log = tmp_path / "t.mcap"
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as peer:  # listens, never answers
        peer.bind(("127.0.0.1", 0))
        port = peer.getsockname()[1]
        proc = subprocess.Popen(
            [sys.executable, "-m", "sitl", "--out", f"udpout:127.0.0.1:{port}", "--lockstep",
             "--lockstep-timeout", "60", "--duration", "100", "--truth-log", str(log)],
            stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        peer.settimeout(30)
        peer.recv(4096)  # it has started: the first period's messages arrived; now it waits 60 s
        time.sleep(0.2)
        proc.send_signal(signal.SIGTERM)
        rc = proc.wait(timeout=20)  # far below the 60 s the wait would otherwise take
    assert rc == 0, proc.stderr.read()
    rows = [json.loads(p) for _, _, p in read_log(log).messages]
    assert 1 <= len(rows) <= 8 and rows[0]["t"] == pytest.approx(0.0025)  # the first period only, complete
