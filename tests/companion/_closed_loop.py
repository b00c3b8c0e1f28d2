"""A vertical double integrator ``z'' = U/m - g`` (exact ZOH over dt) to close the loop in tests."""

from __future__ import annotations

import numpy as np

from companion.messages import Plan, VehicleState


def altitude_step(controller, z0=40.0, z1=45.0, seconds=10.0, dt=0.01, m=1.0, g=9.8):
    """Returns (altitude after each step, thrust of each step)."""
    z, v = z0, 0.0
    zs, us = [], []
    plan = Plan(t=0.0, alt_ref=z1)
    for k in range(int(round(seconds / dt))):
        cmd = controller.update(k * dt, VehicleState(t=k * dt, x=0.0, alt=z, vx=10.0, vz_up=v), plan)
        a = cmd.thrust_n / m - g
        z += v * dt + 0.5 * a * dt * dt
        v += a * dt
        zs.append(z)
        us.append(cmd.thrust_n)
    return np.array(zs), np.array(us)


def overshoot_and_settling(zs, target, band=0.1, dt=0.01):
    out = np.flatnonzero(np.abs(zs - target) > band)
    return float(zs.max() - target), float((out[-1] + 1) * dt) if out.size else 0.0
