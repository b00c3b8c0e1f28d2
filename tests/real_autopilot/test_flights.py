"""The companion, unchanged, against real ArduCopter and PX4: both output modes, 5 and 10 m/s, 10 and 20 m
over the autopilots' own flat ground with their own downward rangefinders (``--tilt-deg 0``). Every number
is the autopilot's own telemetry (a second MAVLink client, ``tools.realsitl.Observer``), not the companion's.

Each flight must fly its 100 m at >= 95 % of the asked speed, hold the height within 0.5 m rms, stay on the
line, end in the autopilot's own hold -- one that does not descend without a pilot -- and leave the
parameters it changed as it found them."""

import pytest

from tools import realsitl

pytestmark = pytest.mark.real_autopilot

SPEEDS = (5.0, 10.0)
CLEARANCES = (10.0, 20.0)


@pytest.mark.parametrize("clearance", CLEARANCES)
@pytest.mark.parametrize("speed", SPEEDS)
@pytest.mark.parametrize("mode", ["position", "attitude"])
@pytest.mark.parametrize("kind", realsitl.KINDS)
def test_the_companion_flies_the_real_autopilot(tmp_path, instance, kind, mode, speed, clearance):
    flight = realsitl.RealFlight(kind, mode, speed, clearance, instance=instance)
    res = realsitl.fly(flight, tmp_path)
    m, out = res["metrics"], res["output"]
    tail = "\n".join(out.splitlines()[-12:])
    assert res["returncode"] == 0, tail
    assert m["flown_m"] >= flight.distance_m - 1.0, (m, tail)
    assert m["speed_mps"] >= 0.95 * speed, (m, tail)
    assert m["rms_err_m"] <= 0.5, (m, tail)
    assert m["cross_max_m"] <= 2.0, (m, tail)
    assert res["final_mode"] in realsitl.HOLD_MODES[kind].values() and res["final_armed"], res["final_mode"]
    assert res["hold_drop_m"] is not None and res["hold_drop_m"] <= 0.5, res["hold_drop_m"]
    assert res["params_after"] == res["params_before"], (res["params_before"], res["params_after"])
