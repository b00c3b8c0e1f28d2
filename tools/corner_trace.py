"""The envelope planner's state at each replan of a survey flight, leg by leg (issue 19, the creep after a
corner): where each leg started and its corner's hold ended (the sweep, attitude output), and per replan of
one leg the vehicle's along-track position, altitude and speed, what set the speed (``last_limit``), the
wall (``last_wall_m``), the speed flown, and the ground's ceiling ``G`` the map holds from 1 m behind to 5 m
ahead (``k`` a hit cell, ``f`` bounded by free space only, ``-`` unknown), one cell in ``--every``.

    python -m tools.corner_trace [--flavor ardupilot] [--mode attitude] [--wind 7@270] [--lines 2]
        [--leg 4] [--seed 1] [--airborne] [--every 5] [--replans 40]
"""

from __future__ import annotations

import argparse
import sys


def trace(lines: int, *, flavor: str, mode: str, wind: str, seed: int, airborne: bool, leg: int, every: int):
    """(flight, events, rows): the flight (tools.survey_flight.fly_companion over 20 m lines 6 m apart, 10 m,
    7 m/s), the mission's leg events (t, what, leg, altitude) and the replans of ``leg`` (1-based)."""
    import numpy as np

    from companion import mission as mission_mod
    from companion.planner import envelope
    from tools import survey_flight

    events, rows, now = [], [], {"leg": 0}
    cls = mission_mod.Mission
    o_start, o_pos, o_plan = cls._start_leg, cls.on_position, envelope.EnvelopePlanner.plan

    def start(self, snap):
        o_start(self, snap)
        now["leg"] = self.leg_i + 1
        alt = snap.pos.alt if snap.pos is not None else float("nan")
        sweep = ", sweep first" if getattr(self, "turn_sweep", None) is not None else ""
        events.append((snap.t or 0.0, "leg starts" + sweep, now["leg"], alt))

    def on_position(self, snap, fresh=None):
        held, sweep = self.turn_alt is not None, getattr(self, "turn_sweep", None)
        out = o_pos(self, snap, mission_mod.Freshness() if fresh is None else fresh)
        if sweep is not None and getattr(self, "turn_sweep", None) is None:
            events.append((snap.pos.t, "swept", now["leg"], snap.pos.alt))
        if held and self.turn_alt is None:
            events.append((snap.pos.t, "corner released", now["leg"], snap.pos.alt))
        return out

    def plan(self, t, state, terrain):
        p = o_plan(self, t, state, terrain)
        if now["leg"] == leg and self._last is not None and self._last[0] == t:
            win = terrain.window(state.x - 1.0, state.x + 5.0)
            free = win.free if win.free is not None else np.full(win.known.size, np.inf)
            g = np.where(win.known, win.upper, free)[::every]
            kind = "".join("k" if k else ("f" if np.isfinite(f) else "-")
                           for k, f in zip(win.known[::every], free[::every], strict=True))  # fmt: skip
            rows.append((t, state.x, state.alt, state.vx, self.last_limit, self.last_wall_m, p.speed_ref,
                         self.margin_floor, kind, g))  # fmt: skip
        return p

    cls._start_leg, cls.on_position = start, on_position
    envelope.EnvelopePlanner.plan = plan
    try:
        pattern = survey_flight.pattern_for(lines, 6.0, 20.0, 10.0, 7.0)
        f = survey_flight.fly_companion(pattern, flavor=flavor, mode=mode, wind=wind, seed=seed,
                                        airborne=airborne, max_s=400.0)  # fmt: skip
    finally:
        cls._start_leg, cls.on_position = o_start, o_pos
        envelope.EnvelopePlanner.plan = o_plan
    return f, events, rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.corner_trace", description=__doc__.split("\n\n")[0])
    ap.add_argument("--flavor", choices=("ardupilot", "px4"), default="ardupilot")
    ap.add_argument("--mode", choices=("position", "attitude"), default="attitude")
    ap.add_argument("--wind", default="7@270")
    ap.add_argument("--lines", type=int, default=2)
    ap.add_argument("--leg", type=int, default=4, help="the leg whose replans are printed (1-based)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--airborne", action="store_true", help="start in the air at the height (no take-off)")
    ap.add_argument("--every", type=int, default=5, help="print one map cell in this many")
    ap.add_argument("--replans", type=int, default=40, help="print at most this many replans of the leg")
    a = ap.parse_args(argv)
    if a.lines < 1 or a.leg < 1 or a.every < 1 or a.replans < 0:
        print("corner_trace: --lines, --leg and --every must be >= 1, --replans >= 0", file=sys.stderr)
        return 2
    try:
        from sitl.dynamics.wind import parse_wind

        parse_wind(a.wind) if a.wind else None
    except ValueError as e:
        print(f"corner_trace: {e}", file=sys.stderr)
        return 2
    f, events, rows = trace(a.lines, flavor=a.flavor, mode=a.mode, wind=a.wind, seed=a.seed,
                            airborne=a.airborne, leg=a.leg, every=a.every)  # fmt: skip
    t = f.metrics["total"]
    print(f"{f.status}; {t['time_s']:.1f} s; the companion's verdict: {f.metrics['companion_verdict']}")
    for i, (te, what, k, alt) in enumerate(events):
        nxt = next((e[0] for e in events[i + 1 :] if e[1].startswith("leg starts")), None)
        dur = f" (the leg {nxt - te:.1f} s)" if what.startswith("leg starts") and nxt is not None else ""
        print(f"t={te:7.2f} leg {k}: {what} at {alt:.2f} m{dur}")
    step = max(1, len(rows) // a.replans) if a.replans else len(rows) + 1
    for r in rows[::step] if a.replans else ():
        tt, x, alt, vx, lim, wall, vref, mf, kind, g = r
        cells = " ".join(f"{v:.2f}" for v in g)
        print(f"t={tt:7.2f} x={x:6.2f} alt={alt:6.2f} vx={vx:5.2f} limit={lim:<6} wall={wall:6.2f} "
              f"speed={vref:5.2f} margin_floor={int(mf)} {kind} G={cells}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
