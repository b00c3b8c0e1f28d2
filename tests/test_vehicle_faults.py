"""Vehicle faults flown by the companion: gusts and a weak motor on the full (6-DOF, rotor-mixer) model.

The realistic airframe (linear drag: wind acts on it) on the full model, an airborne start over the step,
70 m at 10 m/s, in-process and in lockstep, seeded. Gusts: a 3 m/s headwind with Gauss-Markov gusts
(``sitl.dynamics.wind``). A weak motor: the front rotor gives a fraction of its thrust
(``FullModel.rotor_scale``); the autopilot's mixer does not know.
"""

from __future__ import annotations

import pytest

from sitl.dynamics.wind import Wind, WindConfig
from tools.fly import Scenario, fly

pytestmark = pytest.mark.loopback

STEP_M = 5.0


def vehicle_fault_flight(tmp_path, mode: str, gust_sigma: float = 0.0, front_rotor: float = 1.0, seed=0):
    scn = Scenario(preset="realistic", physics="full", mode=mode, start="airborne", log_messages=False,
                   distance_m=70.0, seed=seed)  # fmt: skip

    def setup(sim) -> None:
        if gust_sigma:
            cfg = WindConfig(mean_x_mps=-5.0, gust_sigma_mps=gust_sigma, gust_tau_s=1.0, seed=seed)
            sim.model._wind = Wind(cfg)  # the SITL has no wind option: set on its model
        sim.model.rotor_scale = (front_rotor, 1.0, 1.0, 1.0)

    return fly(scn, out_dir=tmp_path, until="holding", sim_setup=setup)


@pytest.fixture(scope="module")
def flights(tmp_path_factory):
    """Each flight once per module (the gust flights serve two tests)."""
    done = {}

    def get(mode: str, gust_sigma: float = 0.0, front_rotor: float = 1.0, seed: int = 0):
        key = (mode, gust_sigma, front_rotor, seed)
        if key not in done:
            done[key] = vehicle_fault_flight(tmp_path_factory.mktemp("flight"), *key)
        return done[key]

    return get


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("mode", ["attitude", "position"])
def test_gusts_are_flown_through(flights, mode, seed):
    r = flights(mode, gust_sigma=5.0, seed=seed)
    m = r.metrics
    print(f"{mode} gusts seed {seed}: min clearance {m['min_clear']:.2f} m, rms {m['rms_err']:.2f} m")
    assert r.failure is None, r.failure
    assert m["min_clear"] > 40.0 - STEP_M - 3.0 and m["distance_flown_m"] >= 69.0, m


# 80 %: 0.17 N m nose-down the loop does not command: the autopilot's pitch integrator takes it up
# (sitl.autopilot.control); without it the vehicle pitched away and was on the ground within 4 s
@pytest.mark.parametrize("front_rotor", [0.95, 0.8])
@pytest.mark.parametrize("mode", ["attitude", "position"])
def test_a_weak_front_motor_is_flown_with_no_ground_contact(flights, mode, front_rotor):
    r = flights(mode, front_rotor=front_rotor)
    m = r.metrics
    print(
        f"{mode} front rotor {front_rotor:.0%}: min clearance {m['min_clear']:.2f} m, rms {m['rms_err']:.2f}"
    )
    assert r.failure is None, r.failure
    assert m["min_clear"] > 25.0 and m["distance_flown_m"] >= 69.0, m


def test_the_gusts_reach_the_vehicle(flights):
    # the wind acts through the realistic airframe's drag: the along-track speed varies more in gusts
    import statistics

    calm, gusty = flights("attitude"), flights("attitude", gust_sigma=5.0)
    sd = [statistics.pstdev(r["vx"] for r in f.truth_rows if r["t"] > 1.0) for f in (calm, gusty)]
    assert sd[1] > 1.3 * sd[0], sd
