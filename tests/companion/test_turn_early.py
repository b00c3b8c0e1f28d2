"""A route's corner, position output (companion.pipeline.Pipeline._turn_early, margin_floor): the vehicle
faces the next leg from where the slow-down to the corner begins, and only once the ground from it to the
corner and the planner's stop beyond is bounded; never on a single line, never with attitude output. Seeded
headings."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from companion.config import load_config
from companion.messages import VehicleState
from companion.pipeline import CORNER_ACCEL_FRACTION, CORNER_SPEED_MPS, Pipeline
from companion.track import TrackFrame

MISSION = {"mission": {"plan": "survey.plan"}}
LEG_M = 40.0


def _leg(pipe: Pipeline, rng: random.Random, gap: tuple[float, float] | None = None):
    heading = rng.uniform(-math.pi, math.pi)
    nxt = heading + rng.choice((-1.0, 1.0)) * math.pi / 2
    pipe.set_track(TrackFrame(heading, rng.uniform(-50, 50), rng.uniform(-50, 50)), LEG_M, nxt)
    ground = rng.uniform(-3.0, 3.0)
    for s in np.arange(-2.0, LEG_M + 10.0, 0.05):  # the beam's hits along the whole leg and past the corner
        if gap is None or not gap[0] <= s <= gap[1]:
            pipe.terrain.add_hit(float(s), ground + 0.3 * math.sin(s))
    pipe.seen = None  # the beam sees ahead (what Pipeline.step decides before it asks)
    return nxt, ground


def _state(x: float, ground: float, speed: float) -> VehicleState:
    return VehicleState(t=0.0, x=x, alt=ground + 10.0, vx=speed, vz_up=0.0)


def _slow_down_m(pipe: Pipeline) -> float:
    """Where the corner's slow-down begins, m before the corner: corner_speed(d) = the asked speed."""
    a = CORNER_ACCEL_FRACTION * pipe.vehicle.max_accel_mps2
    return (pipe.ctx.speed_mps**2 - CORNER_SPEED_MPS**2) / (2 * a)


@pytest.mark.parametrize("seed", range(4))
def test_the_turn_comes_early_from_the_corners_slow_down_over_bounded_ground(seed):
    rng = random.Random(seed)
    pipe = Pipeline(load_config(None, MISSION))
    nxt, ground = _leg(pipe, rng)
    assert pipe.planner.margin_floor  # a route's leg, position output
    d = _slow_down_m(pipe)  # 16.3 m at 10 m/s and 0.75 x 4 m/s^2
    assert d == pytest.approx(16.29, abs=0.01)
    v = pipe.ctx.speed_mps
    assert pipe._turn_early(_state(LEG_M - d - 0.5, ground, v)) is None  # before the slow-down: the leg's own
    assert pipe._turn_early(_state(LEG_M - d + 0.5, ground, v)) == nxt
    assert pipe._turn_early(_state(LEG_M - 1.0, ground, 2.0)) == nxt
    pipe.seen = object()  # the beam does not see ahead: no early turn
    assert pipe._turn_early(_state(LEG_M - 1.0, ground, 2.0)) is None


@pytest.mark.parametrize("seed", range(4))
def test_no_early_turn_over_ground_not_seen_before_the_corner_or_the_stop_past_it(seed):
    rng = random.Random(seed)
    pipe = Pipeline(load_config(None, MISSION))
    p = pipe.planner
    beyond = CORNER_SPEED_MPS * p.t_r + CORNER_SPEED_MPS**2 / (2 * p.a_brk) + p.stop_margin  # 3.0 m
    gap_at = rng.uniform(LEG_M - 5.0, LEG_M + beyond - 0.5)
    nxt, ground = _leg(pipe, rng, (gap_at, gap_at + 0.3))
    assert pipe._turn_early(_state(LEG_M - 6.0, ground, 4.0)) is None
    # past the gap it may turn (the ground ahead is bounded again), if the gap was behind the vehicle
    if gap_at + 0.5 < LEG_M - 0.5:
        assert pipe._turn_early(_state(gap_at + 0.5, ground, 2.0)) == nxt
    # ground bounded to just beyond the stop: it turns
    pipe2 = Pipeline(load_config(None, MISSION))
    nxt2, g2 = _leg(pipe2, random.Random(seed), (LEG_M + beyond + 0.3, LEG_M + beyond + 0.6))
    assert pipe2._turn_early(_state(LEG_M - 6.0, g2, 4.0)) == nxt2


def test_never_on_a_single_line_nor_with_attitude_output():
    rng = random.Random(7)
    single = Pipeline(load_config(None, MISSION))
    single.set_track(TrackFrame(rng.uniform(-math.pi, math.pi)))  # no length: not a route's leg
    single.seen = None
    assert not single.planner.margin_floor and single.next_heading_rad is None
    assert single._turn_early(_state(39.0, 0.0, 2.0)) is None
    att = Pipeline(load_config(None, {**MISSION, "controller": {"name": "mpc", "mode": "attitude"}}))
    _leg(att, rng)
    assert not att.planner.margin_floor
    assert att._turn_early(_state(LEG_M - 1.0, 0.0, 2.0)) is None
    line = Pipeline(load_config(None, {}))  # no mission at all: today's single line
    assert not line.planner.margin_floor and line.yaw_rad is None
