"""Deployment: the wheel, an offline install into a clean venv by deploy/install.sh, the systemd unit and
the example companion-computer config -- each as a user would run it."""

from __future__ import annotations

import dataclasses
import os
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from companion.cli import build_parser, resolve_config
from companion.config import load_config
from companion.linkbudget import budget
from tests.integration._procs import ROOT, Procs, env, free_port

pytestmark = pytest.mark.integration
DEPLOY = ROOT / "deploy"
UNIT = DEPLOY / "terrain-companion.service"
PI_CONFIG = DEPLOY / "companion-pi.toml"


def _unit_commands() -> dict[str, list[str]]:
    out = {}
    for line in UNIT.read_text().splitlines():
        key, _, value = line.partition("=")
        if key in ("ExecStart", "ExecStartPre"):
            out[key] = shlex.split(value)
    return out


def test_the_example_config_is_valid_and_flyable():
    cfg = load_config(PI_CONFIG)
    assert cfg.link.connect == "/dev/serial0" and cfg.link.baud == 921600
    assert budget(cfg.link.baud, cfg.link.stream_hz, cfg.controller.mode).fits
    assert cfg.log.rotate_mb == 64.0 and cfg.log.keep_files == 30 and cfg.log.path.startswith("/var/log/")
    assert not cfg.mission.auto_takeoff  # a service never arms by itself
    # the start check of `companion run` (the clearance fits the range at this tilt)
    from companion.app import Companion
    from companion.link.memory import pipe_pair

    a, _b = pipe_pair()
    Companion(dataclasses.replace(cfg, log=dataclasses.replace(cfg.log, path=None)), a).close()


def test_the_unit_runs_check_then_run_with_the_installed_config():
    cmds = _unit_commands()
    for key, sub in (("ExecStartPre", "check"), ("ExecStart", "run")):
        argv = cmds[key]
        assert argv[0] == "/opt/terrain-companion/bin/companion" and argv[1] == sub
        args = build_parser().parse_args(argv[1:])  # every flag exists
        assert args.config == "/etc/terrain-companion/companion.toml"
        args.config = str(PI_CONFIG)
        assert resolve_config(args, {}).link.connect == "/dev/serial0"


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="systemd-analyze not installed")
def test_systemd_accepts_the_unit(tmp_path):
    exe = Path(sys.executable).with_name("companion")
    unit = tmp_path / UNIT.name
    unit.write_text(UNIT.read_text().replace("/opt/terrain-companion/bin/companion", str(exe)))
    p = subprocess.run(["systemd-analyze", "verify", str(unit)], capture_output=True, text=True)
    assert p.returncode == 0, p.stdout + p.stderr


@pytest.mark.slow
def test_wheel_installs_offline_into_a_clean_venv_and_checks_a_vehicle(tmp_path):
    """`pip wheel .` (the wheel and its dependencies' wheels), then deploy/install.sh installs it with
    --no-index into a new venv in a scratch prefix; the installed `sitl` and `companion check` run."""
    house = tmp_path / "wheels"
    p = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", str(ROOT), "-w", str(house)],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert p.returncode == 0, p.stderr[-3000:]
    wheel = next(house.glob("terrain_lookahead-*.whl"))
    prefix, etc = tmp_path / "opt", tmp_path / "etc"
    e = {k: v for k, v in env().items() if k != "PYTHONPATH"}  # nothing from the source tree
    e.update(PREFIX=str(prefix), ETC=str(etc), UNIT_DIR=str(tmp_path), DEFAULTS=str(tmp_path / "defaults"),
             PYTHON=sys.executable, START="0", CREATE_USER="0", PIP_NO_INDEX="1")  # fmt: skip
    p = subprocess.run(
        ["bash", str(DEPLOY / "install.sh"), str(wheel), str(house)], env=e, capture_output=True, text=True,
        timeout=600, cwd=tmp_path,
    )  # fmt: skip
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-3000:]
    assert p.stdout.strip().splitlines()[-1].startswith("companion 0.")
    assert (etc / "companion.toml").read_text() == PI_CONFIG.read_text()
    assert (tmp_path / UNIT.name).read_text() == UNIT.read_text()
    # the clean venv has only what the wheel declared: no dev tools, imports from site-packages
    code = "import companion, sitl, pymavlink, osqp; print(companion.__file__)"
    probe = subprocess.run(
        [str(prefix / "bin" / "python"), "-c", code], env=e, capture_output=True, text=True, cwd=tmp_path
    )
    assert probe.returncode == 0 and "site-packages" in probe.stdout, probe.stderr
    assert not (prefix / "bin" / "pytest").exists()
    # the installed programs against each other: the config file, with the environment overriding it
    port = free_port()
    with Procs(tmp_path) as procs:
        procs.start("sitl", [str(prefix / "bin" / "sitl"), "--out", f"udpout:127.0.0.1:{port}",
                             "--start-airborne", "--duration", "120"], env_=e)  # fmt: skip
        e2 = dict(e, COMPANION_LINK_CONNECT=f"udpin:127.0.0.1:{port}",
                  COMPANION_LOG_PATH=str(tmp_path / "logs" / "companion.mcap"))  # fmt: skip
        time.sleep(0.5)
        c = subprocess.run(
            [str(prefix / "bin" / "companion"), "check", "--config", str(etc / "companion.toml"),
             "--sample-s", "1.5"],
            env=e2, capture_output=True, text=True, timeout=60, cwd=tmp_path,
        )  # fmt: skip
    assert c.returncode == 0, c.stdout + c.stderr
    assert "check: ready to fly" in c.stdout and str(tmp_path / "logs") in c.stdout
    assert os.access(tmp_path / "logs", os.W_OK)
