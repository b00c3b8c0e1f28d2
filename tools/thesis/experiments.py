"""The experiment design: what every table flight shares (``Setup``) and the set of flights.

The tables' flights (terrain x beam angle x planner x {without, with} input constraints, the vertical
sensor, our methods), the controller comparison and the noise-sensitivity repeats.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

from tools import thesis_numbers as tn
from tools.fly import BEST_METHOD, THESIS_METHOD, Scenario

TERRAINS = ("step", "trapezoid", "ramp", "sine", "step_sine", "double_step")
ANGLES = (50.0, 45.0, 35.0, 25.0, 15.0, 10.0)
PLANNERS = ("linear", "cubic", "gaussian")  # plus "none" at angle 0 (the thesis's vertical sensor)
LIMITS = (False, True)
SAMPLE_DT = 0.01  # s: the thesis's simulation step, at which its root-sum-squares were taken
DU_MAX = 3.0  # N per 0.01 s step: the MPC's rate constraint (B.2 dumax_)
TERRAIN_TITLES = {
    "step": "step (Ch. 3)",
    "trapezoid": "trapezoid",
    "ramp": "ramp",
    "sine": "sinusoidal",
    "step_sine": "combined 1 (step + sine)",
    "double_step": "combined 2 (double step)",
}


@dataclasses.dataclass(frozen=True)
class Setup:
    """What every flight of the tables shares (thesis defaults)."""

    preset: str = "thesis"
    clearance_m: float = 40.0
    speed_mps: float = 10.0
    distance_m: float = 110.0
    # the thesis GUI's default FilterMode = 1 "Ideal Case" (B.1 GUIProp.FilterMode): no sensor noise
    noise: str = "none"
    noise_m: float = 0.5
    filter: str = "none"  # the thesis "low pass" is a no-op (docs/design.md §4): "none" replicates it
    seed: int = 0
    start: str = "airborne"  # the thesis flies from x = 0 already at c* and speed (B.1 Xp(6), Xp(10))
    log_messages: bool = False  # no per-message MAVLink log: the tables need /plan, /command, /truth only
    truth_rate_hz: float = 100.0  # Hz: the thesis's sampling (0.01 s), at which its tables were taken
    # the thesis's PID/LQI/MPC fly its vehicle's whole 0-100 N (no anti-windup for a narrower band): the
    # reproduction flies them so; the companion's default bounds thrust around hover ([safety])
    bounded_authority: bool = False

    def scenario(self, **kw) -> Scenario:
        base = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        return Scenario(mode="attitude", **{**base, **kw})


def flight_set(
    setup: Setup, quick: bool = False, terrains=TERRAINS, angles=ANGLES
) -> list[tuple[str, Scenario]]:
    """(role, scenario) pairs; a scenario flown for several roles appears once per role."""
    if quick:
        terrains, angles, planners = ("step",), (45.0,), ("gaussian",)
    else:
        planners = PLANNERS
    out: list[tuple[str, Scenario]] = []
    for ter in terrains:
        for lim in LIMITS:
            for ang in angles:
                for pl in planners:
                    out.append(
                        (
                            "table",
                            setup.scenario(
                                terrain=ter, planner=pl, controller="pid", tilt_deg=ang, thrust_limits=lim
                            ),
                        )
                    )
                if not quick or ang == 45.0:
                    out.append(
                        (
                            "ours",
                            setup.scenario(
                                terrain=ter, planner="qp", controller="pid", tilt_deg=ang, thrust_limits=lim
                            ),
                        )
                    )
                # MPC's input constraints are part of the method: fly it once, with them on
                if lim:
                    out.append(
                        (
                            "ours",
                            setup.scenario(
                                terrain=ter,
                                planner=BEST_METHOD[0],
                                controller=BEST_METHOD[1],
                                tilt_deg=ang,
                                thrust_limits=True,
                            ),
                        )
                    )
            out.append(
                (
                    "table",
                    setup.scenario(
                        terrain=ter, planner="none", controller="pid", tilt_deg=0.0, thrust_limits=lim
                    ),
                )
            )
        ang = tn.CONTROLLER_COMPARISON_ANGLE.get(ter, 45.0)
        if ang not in angles:
            ang = angles[0]
        for ctl, lim in (("pid", False), ("pid", True), ("lqi", True), ("mpc", True)):
            out.append(
                (
                    "controllers",
                    setup.scenario(
                        terrain=ter, planner=THESIS_METHOD[0], controller=ctl, tilt_deg=ang, thrust_limits=lim
                    ),
                )
            )
    return out


NOISE_ANGLE = 45.0  # deg: the noise-sensitivity table flies the thesis's usual angle
NOISE_M = 0.5  # m: the thesis's rangefinder noise (uniform +-0.5 m, B.1 FilterMode 2)


def noise_set(setup: Setup, terrains=TERRAINS, quick: bool = False) -> list[tuple[str, Scenario]]:
    """The noise-sensitivity flights: the 45° methods again with uniform ±NOISE_M m rangefinder noise."""
    planners = ("gaussian",) if quick else PLANNERS
    noisy = dataclasses.replace(setup, noise="uniform", noise_m=NOISE_M)
    out = []
    for ter in ("step",) if quick else terrains:
        for lim in LIMITS:
            for pl in (*planners, "none", "qp"):
                ang = 0.0 if pl == "none" else NOISE_ANGLE
                out.append(
                    ("noise", noisy.scenario(terrain=ter, planner=pl, controller="pid", tilt_deg=ang,
                                             thrust_limits=lim))
                )  # fmt: skip
            if lim:
                out.append(
                    ("noise", noisy.scenario(terrain=ter, planner=BEST_METHOD[0], controller=BEST_METHOD[1],
                                             tilt_deg=NOISE_ANGLE, thrust_limits=True))
                )  # fmt: skip
    return out


def unique_scenarios(pairs: Sequence[tuple[str, Scenario]]) -> list[Scenario]:
    seen: dict[Scenario, None] = {}
    for _, s in pairs:
        seen.setdefault(s, None)
    return list(seen)


# relative wall cost of a flight per method (measured): the sweep starts the longest first, so no worker
# is left with a long flight at the end while the other idles
_COST = {("qp", "mpc"): 3.8, ("qp", "pid"): 2.3, ("cubic", "pid"): 1.6, ("linear", "pid"): 1.5}


def longest_first(scns: Sequence[Scenario]) -> list[Scenario]:
    return sorted(scns, key=lambda s: -_COST.get((s.planner, s.controller), 1.2))


def split_noise(rows: Sequence[dict], setup: Setup) -> tuple[list[dict], list[dict]]:
    """(the tables' rows at the setup's noise, the noise-sensitivity rows)."""
    same = [r for r in rows if r.get("noise", setup.noise) == setup.noise]
    return same, [r for r in rows if r.get("noise", setup.noise) != setup.noise]
