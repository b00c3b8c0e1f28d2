"""The real ArduCopter firmware over our world: `sitl json` is its physics (`--model JSON`).

Three processes: ``python -m sitl.jsonsim`` (our terrain, the 45 deg beam into rng_1, the ``realistic``
airframe's 6-DOF rotor model; it writes the ArduCopter defaults the world needs), the real ArduCopter 4.7
SITL (``tools.realsitl``, lockstep with the physics: it waits for every answer) and ``companion run
--auto-takeoff``. The flight's metrics come from the physics' truth log (``tools.metrics``, as every flight
of the project), from the companion's engagement on: the truth log's clock is the firmware's (its
LOCAL_POSITION_NED time_boot_ms matches the truth log's t: docs/json-physics.md).
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from companion.log.reader import read_json_topic
from sitl.dynamics import load_preset
from tests.integration._procs import starved_and_slow
from tools import realsitl
from tools.fly import engage_time
from tools.metrics import flight_metrics

pytestmark = pytest.mark.real_autopilot

ROOT = Path(__file__).resolve().parents[2]
PRESET, TERRAIN, TILT_DEG = "realistic", "step", 45.0
CLEARANCE_M, SPEED_MPS, DISTANCE_M, MAX_RANGE_M = 20.0, 5.0, 110.0, 50.0
SPEEDUP = 5  # asked of the firmware. The firmware and the physics alternate (lockstep) and took 0.067 and
# 0.098 CPU s per firmware second, which caps the pair near 6x; a flight is ~85 s of firmware time. Under a
# load average of 15-25 on the 2 cores it ran at 1-2x and the test took 86-173 s of wall.
WALL_LIMIT_S = 200.0  # the companion gives up after this (a hung flight, not a slow one)
# Bounds (docs/json-physics.md, "Measured"): over 9 runs of this test (load average 15-25) the rms error
# was 0.98-2.71 m and the minimum clearance 15.36-16.37 m, with 2-7 stale-data holds a run (the firmware
# waits for the physics, not for the companion: a stall of the companion's process over 0.1 s of firmware
# time is a hold). Our emulator flies the same mission at 0.77 m rms. The minimum clearance is at the
# step's 5 m face: a vehicle that had not climbed before reaching it would have 15 m there.
RMS_MAX_M = 3.0
MIN_CLEAR_M = 15.0

found, why = realsitl.find()
if found is None:
    pytest.skip(why, allow_module_level=True)


def _env() -> dict:
    e = dict(os.environ)
    e["PYTHONPATH"] = os.pathsep.join([str(ROOT), e.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return e


def _stop(p: subprocess.Popen) -> None:
    if p.poll() is None:
        p.terminate()
        try:
            p.wait(10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def _out(path: Path) -> str:
    return path.read_text()[-3000:] if path.exists() else ""


def fly_json(
    tmp_path: Path, instance: int, world: list[str], clearance_m: float, speed_mps: float, distance_m: float
) -> tuple[list[dict], float, dict, str]:
    """The three processes over ``world`` (``sitl.jsonsim``'s ground options, e.g. ``["--terrain", "step"]``):
    (the truth rows, the engagement time, the metrics from it, the companion's output)."""
    params, truth, comp_log = tmp_path / "json.parm", tmp_path / "truth.mcap", tmp_path / "companion.mcap"
    phys_out, comp_out = tmp_path / "jsonsim.out", tmp_path / "companion.out"
    physics = subprocess.Popen(
        [sys.executable, "-m", "sitl.jsonsim", "--instance", str(instance), "--preset", PRESET, *world,
         "--tilt-deg", str(TILT_DEG), "--range-max", str(MAX_RANGE_M),
         "--truth-log", str(truth), "--params-out", str(params)],
        env=_env(), stdout=open(phys_out, "w"), stderr=subprocess.STDOUT,  # noqa: SIM115
    )  # fmt: skip
    procs = [physics]
    ap = None
    rc = None
    try:
        end = time.monotonic() + 30.0
        while not params.exists():  # written once it listens
            assert physics.poll() is None, f"sitl json exited: {_out(phys_out)}"
            assert time.monotonic() < end, "sitl json did not start listening in 30 s"
            time.sleep(0.05)
        ap = realsitl.start(
            "arducopter", instance, speed=SPEEDUP, rangefinder=False, extra=("--model", "JSON"),
            defaults=(params,), workdir=tmp_path / "arducopter",
        )  # fmt: skip
        companion = subprocess.Popen(
            [sys.executable, "-m", "companion", "run", "--connect", ap.companion_url, "--auto-takeoff",
             "--mode", "position", "--airframe", PRESET, "--tilt-deg", str(TILT_DEG),
             "--clearance", str(clearance_m), "--speed", str(speed_mps), "--distance", str(distance_m),
             "--max-range", str(MAX_RANGE_M), "--max-wall", str(WALL_LIMIT_S), "--log", str(comp_log)],
            env=_env(), stdout=open(comp_out, "w"), stderr=subprocess.STDOUT,  # noqa: SIM115
        )  # fmt: skip
        procs.append(companion)
        rc = companion.wait(WALL_LIMIT_S + 30.0)
    finally:
        for p in reversed(procs[1:]):
            _stop(p)
        if ap is not None:
            ap.stop()
        _stop(physics)
    log = comp_out.read_text()
    # the firmware runs at up to 5x and waits for the physics, not for the companion: its late cycles are
    # stale holds (above), and with many of them the companion judges its mission slow and exits 1 (the idle
    # fresh-clone CI of 2026-12-22: 8 holds, 2.56 of 5 m/s); the flight itself is judged below
    starved = starved_and_slow(log)
    assert (rc == 0 or (rc == 1 and starved)) and "final: done: holding" in log, log[-3000:]
    rows = read_json_topic(truth, "/truth")
    engaged = engage_time(comp_log)
    assert engaged is not None, log[-3000:]
    preset = load_preset(PRESET)
    m = flight_metrics(
        rows, clearance_m, preset.thrust_min_n, preset.thrust_max_n, t_from=engaged, x_from=0.0,
        x_to=distance_m, distance_m=distance_m, speed_mps=speed_mps,
    )  # fmt: skip
    return rows, engaged, m, log


def test_companion_flies_real_arducopter_over_step_with_our_physics(tmp_path, instance):
    _rows, _engaged, m, log = fly_json(
        tmp_path, instance, ["--terrain", TERRAIN], CLEARANCE_M, SPEED_MPS, DISTANCE_M
    )
    holds = log.count("stale:")  # the companion held because its data went stale (a loaded machine)
    print(f"real ArduCopter + sitl json: {holds} stale holds, {m}")
    assert m["completed"] and m["distance_flown_m"] >= DISTANCE_M - 0.5, m
    assert not m["ground_contact"], m
    assert m["min_clear"] >= MIN_CLEAR_M, m
    assert m["rms_err"] <= RMS_MAX_M, m
