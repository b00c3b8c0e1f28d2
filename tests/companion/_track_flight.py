"""An in-process flight on a track (heading, crosswind) in the SITL's 6-DOF physics, with the truth's
along/cross-track path recorded every control period (the truth log has no east axis)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from companion.track import TrackFrame


@dataclass
class TrackFlight:
    status: str
    s: list[float]  # m along the track from the engagement point (truth), engaged periods only
    e: list[float]  # m right of the track through the engagement point (truth)
    yaw_err_deg: list[float]  # truth yaw minus the heading, engaged periods
    crashed: bool
    step: list[tuple[float, float]]  # (s since the line moved, m from the new line): the step response

    @property
    def rms(self) -> float:
        return math.sqrt(sum(v * v for v in self.e) / len(self.e))

    @property
    def max(self) -> float:
        return max(abs(v) for v in self.e)


def fly_track(tmp_path, heading_deg, *, flavor="ardupilot", mode="attitude", wind_mps=0.0, gust_mps=0.0,
              distance_m=100.0, speed_mps=5.0, clearance_m=15.0, preset="realistic", terrain="step",
              seed=1, step_m=0.0, step_at_s=20.0) -> TrackFlight:  # fmt: skip
    """Take off, engage, fly ``distance_m`` on the track at ``heading_deg``; ``wind_mps`` blows across it
    from the left (toward +e), with gusts of ``gust_mps`` (seeded). ``step_m``: once ``step_at_s`` m along,
    the mission's line moves ``step_m`` to the right (a step in the cross-track error of -step_m). Ends when
    the companion holds."""
    from companion.app import Companion
    from companion.link.memory import pipe_pair
    from sitl.dynamics import FullModel, WindConfig
    from sitl.sim import Simulator
    from tools.fly import Scenario, companion_config, sim_config, sim_timeout_s

    controller = "position" if mode == "position" else "mpc"
    scn = Scenario(terrain=terrain, preset=preset, physics="full", flavor=flavor, mode=mode,
                   controller=controller, speed_mps=speed_mps, clearance_m=clearance_m,
                   distance_m=distance_m, seed=seed, log_messages=False, write_companion_log=False,
                   truth_rate_hz=10.0)  # fmt: skip
    track = TrackFrame.from_deg(heading_deg)
    a, b = pipe_pair()
    sim = Simulator(sim_config(scn, "pipe", tmp_path / "truth.mcap"), [a], truth_log_path="")
    if wind_mps or gust_mps:
        wx, wy = track.to_ned(0.0, wind_mps)
        wind = WindConfig(mean_x_mps=wx, mean_y_mps=wy, gust_sigma_mps=gust_mps, seed=seed)
        sim.model = FullModel(sim.preset, x=sim.truth.x, alt=sim.truth.alt, wind=wind)
        sim.truth = sim.model.truth
    cfg = companion_config(scn, tmp_path / "c.mcap")
    cfg = dataclasses.replace(cfg, mission=dataclasses.replace(cfg.mission, heading_deg=float(heading_deg)))
    comp = Companion(cfg, b, log_path="", clock=lambda: sim.t)
    s, e, yaw_err, step = [], [], [], []
    origin = stepped = None
    try:
        while not comp.done and sim.t < sim_timeout_s(scn) and comp.state not in ("holding", "failsafe"):
            sim.step_period()
            comp.spin_once()
            if comp.state == "engaged":
                tr = sim.truth
                se = track.to_track(tr.x, tr.y)
                origin = origin or se
                s.append(se[0] - origin[0])
                e.append(se[1] - origin[1])
                yaw_err.append(math.degrees(math.remainder(tr.yaw - track.heading_rad, math.tau)))
                if step_m and stepped is None and s[-1] >= step_at_s:
                    stepped = sim.t
                    comp.mission.y_hold += step_m
                if stepped is not None:
                    step.append((sim.t - stepped, e[-1] - step_m))
    finally:
        comp.close()
        sim.close()
    return TrackFlight(comp.status, s, e, yaw_err, sim.crashed, step)
