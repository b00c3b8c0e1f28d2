"""The wrong-orientation detector: the beam's vertical component against the vehicle's own vertical motion."""

import math

import numpy as np
import pytest

from companion.filter import FilterConfig
from companion.filter.estimator import TerrainEstimator
from companion.filter.health import OrientationDetector
from companion.messages import Attitude, Position, RangeSample
from companion.terrain import TerrainMap

DOWN = (0.0, 0.0, 1.0)  # PITCH_270
A45 = math.radians(45.0)
TILTED = (math.sin(A45), 0.0, math.cos(A45))


def climb_in_place(det, reported_deg: float, true_deg: float, alts, ground=lambda x: 0.0, x_of=lambda a: 0.0):
    """Samples of a beam mounted ``true_deg`` from down, reported ``reported_deg``, at 100 Hz up ``alts``."""
    d_rep, d_true = math.cos(math.radians(reported_deg)), math.cos(math.radians(true_deg))
    beam = (math.sin(math.radians(reported_deg)), 0.0, d_rep)
    rng = np.random.default_rng(0)
    for k, alt in enumerate(alts):
        x = x_of(alt)
        foot = x + alt * math.tan(math.radians(true_deg))
        r = (alt - ground(foot)) / d_true + rng.uniform(-0.5, 0.5)
        det.update(0.01 * k, x, alt, r * d_rep, beam)
    return det


@pytest.mark.parametrize(
    ("reported", "true", "ratio"),
    [(0.0, 45.0, 1.0 / math.cos(A45)), (60.0, 45.0, math.cos(math.radians(60)) / math.cos(A45))],
)
def test_a_climb_in_place_measures_the_ratio_of_a_wrong_orientation(reported, true, ratio):
    det = climb_in_place(OrientationDetector(), reported, true, np.linspace(2.0, 40.0, 1500))  # 2.5 m/s
    assert det.wrong and det.ratio == pytest.approx(ratio, abs=0.02)  # 1.41 / 0.71


def test_the_right_orientation_level_flight_and_terrain_moving_under_the_beam_give_no_wrong_verdict():
    ok = climb_in_place(OrientationDetector(), 45.0, 45.0, np.linspace(2.0, 40.0, 1500))
    assert not ok.wrong and ok.ratio == pytest.approx(1.0, abs=0.02)
    # a wrong sensor in level cruise: no vertical motion, no verdict (no single beam can tell)
    level = climb_in_place(OrientationDetector(), 0.0, 45.0, np.full(1500, 40.0), x_of=lambda a: 0.0)
    assert not level.wrong and level.ratio is None
    # climbing while flying on (10 m/s, 2.5 m/s up): the ground under the beam is not the same ground
    cruise = OrientationDetector()
    alts = np.linspace(20.0, 40.0, 800)
    climb_in_place(cruise, 0.0, 45.0, alts, x_of=lambda a: 4.0 * (a - 20.0))
    assert not cruise.wrong and cruise.ratio is None
    # steps passing under the beam during a climb in place: the line does not fit, no verdict
    steps = climb_in_place(
        OrientationDetector(), 45.0, 45.0, np.linspace(2.0, 40.0, 1500), ground=lambda s: 5.0 * (s // 6 % 2)
    )
    assert not steps.wrong


def test_a_change_of_the_reported_orientation_clears_the_verdict():
    det = climb_in_place(OrientationDetector(), 0.0, 45.0, np.linspace(2.0, 40.0, 1500))
    assert det.wrong
    det.update(20.0, 0.0, 40.0, 40.0, TILTED)  # the sensor now reports its real 45 deg
    assert not det.wrong and det.ratio is None


def test_the_estimator_treats_a_misoriented_sensor_as_lost_and_writes_none_of_its_heights():
    m = TerrainMap(behind_m=50.0)
    est = TerrainEstimator(FilterConfig(), m)
    att = Attitude(0.0, 0.0, 0.0, 0.0)
    for k in range(1500):  # take-off: 2 -> 40 m in place, the 45 deg beam reported straight down
        t, alt = 0.01 * k, 2.0 + 38.0 * k / 1499
        pos = Position(t, 0.0, 0.0, -alt, 0.0, 0.0, -2.5)
        est.on_range(RangeSample(t, alt / math.cos(A45), 0.2, 70.0, DOWN), att, pos)
    h = est.health
    assert not h.healthy and h.state == "misoriented"
    assert "changed 1.41 x the altitude" in h.reason
    events = [text for _t, text in est.pop_events()]
    assert any(e.startswith("rangefinder misoriented: wrong orientation") for e in events), events
    written = m.highest(-50.0, 50.0)
    n_wrong = est.counters["misoriented"]
    assert n_wrong > 1000  # once detected (5 m of climb), none of its heights is written
    assert written is None or written > -6.0  # only the first metres' heights made it to the map
