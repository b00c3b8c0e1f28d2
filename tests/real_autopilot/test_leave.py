"""Leaving a real autopilot mid-mission: ``companion run`` gets SIGTERM while it flies (engaged, 5 m/s at
10 m) and must still leave the vehicle in a hold that holds without a pilot -- ArduCopter's BRAKE (its
SITL's RC throttle sits at minimum, so LOITER would descend at 2.5 m/s), PX4's AUTO.LOITER (not its
offboard-loss RTL) -- verified, and GUID_OPTIONS back to what it was. Every number from the autopilot's own
telemetry (``tools.realsitl.Observer``): the mode after exit, the height over the next 5 s of autopilot
time, the parameter read back."""

import signal
import subprocess
import sys
import time

import pytest

from tools import realsitl

pytestmark = pytest.mark.real_autopilot

MODE = {"arducopter": "attitude", "px4": "position"}
HOLD = {"arducopter": "BRAKE", "px4": "AUTO.LOITER"}


@pytest.mark.parametrize("kind", realsitl.KINDS)
def test_sigterm_mid_mission_leaves_the_real_autopilot_holding(tmp_path, instance, kind):
    flight = realsitl.RealFlight(kind, MODE[kind], 5.0, 10.0, distance_m=1000.0, instance=instance)
    lines: list[str] = []
    with realsitl.booted(flight, tmp_path) as (ap, ob, speed):
        before = ob.params(realsitl.CHANGED_PARAMS[kind])
        cmd = [sys.executable, "-m", "companion", *flight.companion_args(ap)]
        comp = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True)
        try:
            for line in comp.stderr:  # bounded by the companion's own --max-wall
                lines.append(line.rstrip())
                if "engaged:" in line:
                    time.sleep(2.0 / speed)  # 2 s of autopilot time into the mission
                    comp.send_signal(signal.SIGTERM)
                    break
            lines += [line.rstrip() for line in comp.stderr]
            rc = comp.wait(timeout=30)
        finally:
            if comp.poll() is None:
                comp.kill()
        exit_wall = time.monotonic()
        time.sleep(flight.hold_check_s / speed)
        tel = ob.snapshot()
        after = ob.params(realsitl.CHANGED_PARAMS[kind])
    tail = "\n".join(lines[-8:])
    last = tel.mode[-1:] if tel.mode else None
    print(f"{kind}: {lines[-1] if lines else ''}; exit {rc}; mode after {last}; params {before} -> {after}")
    final = next((x for x in reversed(lines) if "final:" in x), "")
    assert rc == 143 and "terminated (SIGTERM), in engaged" in final, tail
    assert f"left: holding in {HOLD[kind]}" in final, tail
    mode = realsitl.HOLD_MODES[kind].get(tel.mode[-1][1]) if tel.mode else None
    assert mode == HOLD[kind] and tel.mode[-1][2], (tel.mode[-1:], tail)
    at_exit = [-r[4] for r in tel.pos if r[0] <= exit_wall]
    later = [-r[4] for r in tel.pos if r[0] > exit_wall]
    print(
        f"{kind}: height at exit {at_exit[-1:]} m, after: {min(later or [0]):.2f}..{max(later or [0]):.2f} m"
    )
    assert later and later[-1] - later[0] > -0.5 and at_exit[-1] - min(later) <= 0.5, (at_exit[-1:], later)
    assert tel.pos[-1][1] - next(r[1] for r in tel.pos if r[0] > exit_wall) >= flight.hold_check_s - 0.5
    assert after == before, (before, after)
