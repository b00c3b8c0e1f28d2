"""Beam geometry: full attitude rotation, and hits that do not depend on the vehicle's pitch."""

import math

import pytest

from companion.messages import Attitude, Position
from companion.terrain.geometry import beam_hit, beam_world, rotation_body_to_ned

A45 = math.radians(45)
BEAM45 = (math.sin(A45), 0.0, math.cos(A45))


def pos(x=0.0, alt=40.0):
    return Position(t=0.0, x=x, y=0.0, z=-alt, vx=10.0, vy=0.0, vz=0.0)


def att(pitch_deg=0.0, roll_deg=0.0, yaw_deg=0.0):
    return Attitude(
        t=0.0, roll=math.radians(roll_deg), pitch=math.radians(pitch_deg), yaw=math.radians(yaw_deg)
    )


def test_level_vehicle_tilt45_hits_flat_ground_40_ahead():
    s, h = beam_hit(pos(x=12.5), att(), 56.569, BEAM45)
    assert s == pytest.approx(12.5 + 40.0, abs=1e-3)
    assert h == pytest.approx(0.000, abs=1e-3)


def test_pitch_adds_to_tilt_in_the_vertical_plane():
    for p in (-20.0, -10.0, 0.0, 15.0):
        n, e, d = beam_world(att(pitch_deg=p), BEAM45)
        a = A45 + math.radians(p)
        assert (n, e, d) == pytest.approx((math.sin(a), 0.0, math.cos(a)), abs=1e-12)


def test_roll_and_yaw_rotate_like_mavlink_zyx():
    # body forward at yaw 90 deg points east; body right at roll 90 deg points down
    assert beam_world(att(yaw_deg=90), (1, 0, 0)) == pytest.approx((0, 1, 0), abs=1e-12)
    assert beam_world(att(roll_deg=90), (0, 1, 0)) == pytest.approx((0, 0, 1), abs=1e-12)
    # a rotation matrix: orthonormal, det +1
    r = rotation_body_to_ned(0.3, -0.2, 1.1)
    for i in range(3):
        for j in range(3):
            dot = sum(r[i][k] * r[j][k] for k in range(3))
            assert dot == pytest.approx(1.0 if i == j else 0.0, abs=1e-12)


def test_roll_shortens_the_vertical_component():
    # rolled 30 deg the beam's down component is cos(45) cos(30): the same terrain point needs a longer range
    n, e, d = beam_world(att(roll_deg=30), BEAM45)
    assert d == pytest.approx(math.cos(A45) * math.cos(math.radians(30)), abs=1e-12)
    assert n == pytest.approx(math.sin(A45), abs=1e-12)


@pytest.mark.parametrize("target", [(70.0, 5.0), (47.3, 0.0), (90.0, -3.0)])
def test_same_terrain_point_at_pitch_minus10_and_0(target):
    sx, sh = target
    alt = 40.0
    hits = []
    for p_deg in (0.0, -10.0):
        a = A45 + math.radians(p_deg)
        x = sx - (alt - sh) * math.tan(a)  # where the vehicle must be to see the point
        rng = (alt - sh) / math.cos(a)  # exact ray length
        hits.append(beam_hit(pos(x=x, alt=alt), att(pitch_deg=p_deg), rng, BEAM45))
    for s, h in hits:
        assert s == pytest.approx(sx, abs=1e-9)
        assert h == pytest.approx(sh, abs=1e-9)
    # ignoring the pitch (the thesis) would put the pitched hit this far off:
    a = A45 - math.radians(10)
    rng = (alt - sh) / math.cos(a)
    assert abs(rng * math.cos(A45) - (alt - sh)) > 1.0
