"""The SITL's attitude fault (``sitl --attitude-fault frozen@T[+D]``, ``sitl.autopilot.attfault``)."""

from __future__ import annotations

import math

import pytest

from companion.link.memory import pipe_pair
from companion.log.reader import read_json_topic
from sitl.autopilot.attfault import AttitudeFaultError, parse_attitude_fault
from sitl.cli import main as sitl_main
from sitl.sim import SimConfig, Simulator


def test_an_attitude_fault_spec_is_kind_at_t_plus_an_optional_duration():
    f = parse_attitude_fault(" frozen@4.5+2 ")
    assert (f.kind, f.at_s, f.dur_s, f.spec()) == ("frozen", 4.5, 2.0, "frozen@4.5+2")
    assert (
        parse_attitude_fault("frozen@3").dur_s == math.inf
        and parse_attitude_fault("frozen@3").spec() == "frozen@3"
    )
    assert not f.active(4.4) and f.active(4.5) and f.active(6.4) and not f.active(6.5)
    for bad in ("", "frozen", "frozen@", "frozen@-1", "frozen@1+0", "stuck@1", "frozen@x", "frozen@nan"):
        with pytest.raises(AttitudeFaultError, match="KIND@T"):
            parse_attitude_fault(bad)


def test_a_bad_attitude_fault_option_is_one_usage_line(capsys):
    with pytest.raises(SystemExit) as e:
        sitl_main(["--attitude-fault", "frozen@1+0"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "--attitude-fault" in err and "frozen@12" in err and "Traceback" not in err


def _target(sim, pitch: float) -> None:
    q = (math.cos(pitch / 2.0), 0.0, math.sin(pitch / 2.0), 0.0)
    assert sim.autopilot.handle_attitude_target(sim.t - sim.boot_t, 0, q, 0.5)  # taken, as ever


def test_a_frozen_attitude_keeps_the_pitch_it_had_and_flies_the_thrust_until_the_fault_ends(tmp_path):
    a, _b = pipe_pair()
    path = str(tmp_path / "truth.mcap")
    conf = SimConfig(flavor="ardupilot", terrain="flat", start_airborne=True, attitude_fault="frozen@1+1")
    sim = Simulator(conf, [a], truth_log_path=path)
    seen = {}
    try:
        while sim.t < 3.0:
            # the hold's own loop first (the thesis law follows a target's changes from a start at trim),
            # +0.1 before the fault, -0.1 just after its start (a target handed in before a period is
            # handled before the period's fault switch)
            if sim.t >= 0.3 - 1e-9:
                _target(sim, 0.1 if sim.t < 1.05 else -0.1)
            sim.step_period()
            seen[round(sim.t, 2)] = (sim.truth.pitch, sim.truth.alt)
    finally:
        sim.close()
    assert seen[1.0][0] == pytest.approx(0.1, abs=0.01)
    assert seen[1.9][0] == pytest.approx(0.1, abs=0.01)  # -0.1 sent for 0.9 s: still +0.1
    assert seen[2.99][0] == pytest.approx(-0.1, abs=0.01)  # the fault over: it follows again
    assert abs(seen[1.9][1] - seen[1.0][1]) < 0.5  # thrust 0.5: the climb rate held at 0 throughout
    faults = read_json_topic(path, "/faults")
    assert [(round(r["t"], 2), r["phase"], r["kind"], r["spec"]) for r in faults] == [
        (1.0, "start", "attitude", "frozen@1+1"),
        (2.0, "end", "attitude", "frozen@1+1"),
    ]
