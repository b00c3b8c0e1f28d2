"""Leaving the vehicle: however ``companion run`` ends, the vehicle is left in a hold that holds.

Each flight runs ``companion.cli.fly`` (what ``companion run`` runs) in-process against the emulator, the
SITL stepped once per loop, the companion's clock the simulated one (so ``--max-wall`` and the leaving's
bound are in simulated seconds here, wall seconds live). The end comes as in a real run: the mission
done, a real SIGINT / SIGTERM to this process, ``--max-wall``, an exception in the loop. Then the
companion is gone and the SITL flies on alone for 5 s; from its truth log: the final mode, and the
altitude did not go down. The emulator's RC is ArduCopter's SITL's (throttle at minimum, so its LOITER
descends at 2.5 m/s): the hold must be BRAKE. GUID_OPTIONS (bit 3 set for attitude mode) is back to 0.
"""

from __future__ import annotations

import os
import signal

import pytest

from companion.app import Companion
from companion.cli import EXIT_FAIL, EXIT_INTERRUPTED, EXIT_OK, EXIT_TERMINATED, fly
from companion.link.memory import pipe_pair
from companion.log.reader import read_json_topic
from sitl.sim import Simulator
from tools.fly import Scenario, companion_config, inject_link_faults, sim_config

pytestmark = pytest.mark.loopback

AFTER_S = 5.0  # s the SITL flies on alone after the companion exited
END_AT_S = 5.0  # s (simulated) of an interrupted flight: engaged, flying at 10 m/s


def leave_flight(tmp_path, end=None, *, flavor="ardupilot", mode="attitude", distance=300.0, rc=1000,
                 max_wall=None, during=None, reboot="", link_faults=""):  # fmt: skip
    """Fly until ``end(sim)`` does what ends the run (or the mission/``max_wall`` does); returns what
    ``fly`` returned, the truth rows after the companion exited, and the emulated autopilot."""
    scn = Scenario(terrain="flat", start="airborne", flavor=flavor, mode=mode, distance_m=distance,
                   log_messages=False, truth_rate_hz=50.0, reboot=reboot,
                   link_faults=link_faults)  # fmt: skip
    truth = tmp_path / "truth.mcap"
    a, b = pipe_pair()
    sim = Simulator(sim_config(scn, "pipe", truth), [a], truth_log_path=str(truth))
    sim.autopilot.cfg.rc_throttle_pwm = rc
    clock = lambda: sim.t  # noqa: E731
    if link_faults:
        inject_link_faults(scn, sim, a, b, clock)
    comp = Companion(companion_config(scn, tmp_path / "c.mcap"), b, clock=clock)
    fired = []

    def on_tick(c):
        sim.step_period()
        if during is not None:
            during(sim, c)
        if link_faults and c.state == "link_lost":
            c.done = True  # what `companion run --exit-on-link-loss` does
        if end is not None and not fired and sim.t >= END_AT_S:
            fired.append(sim.t)
            end()
        assert sim.t < 120.0, "flight budget"

    try:
        final, code = fly(
            comp, max_wall, on_tick, lost=lambda: bool(link_faults) and comp.engaged_t is not None
        )
        exit_t = sim.t
    finally:
        comp.close()
    while sim.t < exit_t + AFTER_S:
        sim.step_period()
    ap = sim.autopilot
    sim.close()
    rows = [r for r in read_json_topic(truth, "/truth") if r["t"] >= exit_t]
    return final, code, rows, ap, comp


def check_held(rows, hold="BRAKE"):
    assert {r["mode"] for r in rows} == {hold}, {r["mode"] for r in rows}
    alts = [r["alt"] for r in rows]
    assert rows[-1]["t"] - rows[0]["t"] >= AFTER_S - 0.1
    assert min(alts) >= alts[0] - 0.3 and max(alts) - min(alts) < 1.0, (alts[0], min(alts), max(alts))
    assert abs(rows[-1]["vz_up"]) < 0.1 and rows[-1]["armed"]
    # stopping (the thesis airframe brakes at about 1.4 m/s^2): at least 5 m/s slower, or stopped
    assert abs(rows[-1]["vx"]) < max(0.3, abs(rows[0]["vx"]) - 5.0), (rows[0]["vx"], rows[-1]["vx"])


BRAKE = "left: holding in BRAKE (RC throttle 1000 us, below mid stick: LOITER would descend at 2.5 m/s)"


def _signal(sig):
    return lambda: os.kill(os.getpid(), sig)


def _raise():
    raise RuntimeError("boom")


@pytest.mark.parametrize(
    ("end", "max_wall", "code", "says"),
    [
        (None, None, EXIT_OK, "done: holding in BRAKE"),
        (_signal(signal.SIGINT), None, EXIT_INTERRUPTED, "interrupted (SIGINT)"),
        (_signal(signal.SIGTERM), None, EXIT_TERMINATED, "terminated (SIGTERM)"),
        (None, END_AT_S, EXIT_FAIL, f"--max-wall {END_AT_S:g} s reached"),
        (_raise, None, EXIT_FAIL, "fatal error: RuntimeError: boom"),
    ],
    ids=["done", "sigint", "sigterm", "max-wall", "fatal"],
)
def test_every_end_leaves_the_vehicle_braked_and_guid_options_restored(tmp_path, end, max_wall, code, says):
    distance = 30.0 if end is None and max_wall is None else 300.0
    final, got, rows, ap, comp = leave_flight(tmp_path, end, distance=distance, max_wall=max_wall)
    print(final)
    assert got == code, final
    assert says in final and BRAKE in final and "GUID_OPTIONS restored to 0" in final, final
    assert comp.mission.changed == {"GUID_OPTIONS": (0, 8)}  # it did set bit 3 ...
    assert ap.params["GUID_OPTIONS"] == 0  # ... and put it back
    check_held(rows)


def test_px4_is_left_in_its_hold(tmp_path):
    final, code, rows, ap, _ = leave_flight(tmp_path, _signal(signal.SIGTERM), flavor="px4", mode="position")
    assert code == EXIT_TERMINATED and "left: holding in AUTO.LOITER" in final, final
    check_held(rows, "AUTO.LOITER")  # not its offboard-loss failsafe (RTL)


def test_a_pilot_at_mid_stick_gets_loiter(tmp_path):
    final, code, rows, ap, _ = leave_flight(tmp_path, _signal(signal.SIGINT), rc=1500)
    assert code == EXIT_INTERRUPTED and "holding in LOITER (RC throttle 1500 us at mid stick" in final, final
    check_held(rows, "LOITER")


def test_a_vehicle_the_pilot_took_is_left_alone_and_a_changed_parameter_kept(tmp_path):
    def pilot(sim, c):
        ap = sim.autopilot
        if 3.0 <= sim.t < 3.01:
            ap.set_mode(ap.flavor.mode("BRAKE"))  # the pilot's switch
            ap.params["GUID_OPTIONS"] = 12.0  # and someone's parameter change

    final, code, rows, ap, comp = leave_flight(tmp_path, _signal(signal.SIGINT), during=pilot)
    assert code == EXIT_INTERRUPTED, final
    assert "left alone in BRAKE: the pilot or the autopilot has it" in final, final
    assert "GUID_OPTIONS is 12, not the 8 the companion set: left as it is" in final, final
    assert ap.params["GUID_OPTIONS"] == 12 and not any("set mode" in e for e in final.split(";"))
    check_held(rows)


def test_a_hold_that_does_not_take_fails_within_the_bound(tmp_path):
    def refuse(sim, c):  # an autopilot that answers every mode change with FAILED
        ap = sim.autopilot
        if not hasattr(ap.rules, "_refusing"):
            ap.rules._refusing = True
            ap.rules.mode_refusal = lambda custom_mode, mode: ("Mode change refused", 4)

    final, code, rows, ap, comp = leave_flight(tmp_path, _signal(signal.SIGINT), during=refuse)
    assert code == EXIT_FAIL and "hold NOT confirmed: set mode BRAKE not confirmed after 5.0 s" in final, (
        final
    )
    assert comp.mission.left_ok is False
    # the parameter went back meanwhile (position targets only while leaving: bit 3 reads none of them)
    assert "GUID_OPTIONS restored to 0" in final and ap.params["GUID_OPTIONS"] == 0, final
    check_held(rows, "GUIDED")  # ArduCopter's GUIDED holds the last "hold here" position target
    # bounded: the leaving began at the signal and ended within the bound (simulated seconds here)
    assert rows[0]["t"] - END_AT_S <= comp.leave_bound_s + 0.1


def test_the_companions_own_stale_hold_is_verified_not_left_alone(tmp_path):
    def stall(sim, c):  # from 3 s the companion answers only every 0.16 s: stale, it asks for its hold
        if sim.t >= 3.0:
            for _ in range(15):
                sim.step_period()

    final, code, rows, ap, comp = leave_flight(tmp_path, _signal(signal.SIGINT), during=stall)
    assert code == EXIT_INTERRUPTED and "in stale:" in final and BRAKE in final, final
    assert "GUID_OPTIONS restored to 0" in final and ap.params["GUID_OPTIONS"] == 0, final
    check_held(rows)


def test_an_autopilot_reset_while_leaving_still_gets_its_parameter_back(tmp_path):
    # a watchdog reset 5 ms after the signal (ArduCopter comes back armed in its mode, GUID_OPTIONS 8 kept in
    # its eeprom): the leaving goes on on the new boot -- the hold verified, the parameter restored there
    final, code, rows, ap, comp = leave_flight(tmp_path, _signal(signal.SIGINT), reboot="5.005+0.3")
    assert code == EXIT_INTERRUPTED and BRAKE in final and "GUID_OPTIONS restored to 0" in final, final
    assert ap.params["GUID_OPTIONS"] == 0
    check_held(rows)


def test_sigterm_while_a_message_is_handled_is_not_swallowed(tmp_path):
    # the signal lands inside the per-message handling (whose ``except Exception`` keeps one bad message
    # from ending the run): it still ends the run and leaves the vehicle
    def arm(sim, c):
        if sim.t >= END_AT_S and not hasattr(c, "_decode"):
            c._decode = c.pipeline.decode

            def decode(msg):
                c.pipeline.decode = c._decode
                os.kill(os.getpid(), signal.SIGTERM)
                return c._decode(msg)

            c.pipeline.decode = decode

    final, code, rows, ap, comp = leave_flight(tmp_path, during=arm)
    assert code == EXIT_TERMINATED and "terminated (SIGTERM)" in final and BRAKE in final, final
    assert ap.params["GUID_OPTIONS"] == 0
    check_held(rows)


def test_a_link_loss_that_ends_the_run_still_leaves_the_vehicle_once_the_link_is_back(tmp_path):
    # both directions out from 4 s for 4 s: after 3 s without a heartbeat the link is lost and the run ends
    # (--exit-on-link-loss); the mode request goes out into the outage, is retried on the link's return and
    # the hold is confirmed within the bound
    final, code, rows, ap, comp = leave_flight(tmp_path, link_faults="outage=4+4")
    assert code == EXIT_FAIL and final.startswith("link lost, in link_lost") and BRAKE in final, final
    assert "GUID_OPTIONS restored to 0" in final and ap.params["GUID_OPTIONS"] == 0, final
    check_held(rows)
