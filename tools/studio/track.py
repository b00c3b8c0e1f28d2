"""One flight as the page draws it: poses, the beam, the plan, the map hits, the state -- sent as deltas.

Every source (a live flight, a replayed log, a growing log, MAVLink on a UDP port) feeds a ``Track``; the
runner sends ``Track.delta()`` to the page at its frame rate, so the page draws every source the same way.
"""

from __future__ import annotations

import math

from companion.messages import Attitude
from companion.terrain.geometry import beam_world
from tools.metrics import flight_metrics

PATH_DT_S = 0.05  # s of flight between flown-path points sent to the page (20 Hz is smooth at any zoom)
HIT_DX_M = 0.25  # m along track between the map hits sent to the page


def beam_line(x: float, alt: float, pitch: float, tilt_rad: float, range_m: float) -> tuple[float, float]:
    """End of a beam of ``range_m`` from (x, alt) at ``pitch``, tilted ``tilt_rad`` toward the nose
    (the companion's own attitude-compensated geometry)."""
    n, _e, d = beam_world(Attitude(0.0, 0.0, pitch, 0.0), (math.sin(tilt_rad), 0.0, math.cos(tilt_rad)))
    return x + range_m * n, alt - range_m * d


class Track:
    """What one run has shown so far, and what is new since the last ``delta()``."""

    def __init__(self, label: str, clearance_m: float, distance_m: float | None, thrust_limits=(0.0, 100.0)):
        self.label = label
        self.clearance_m = clearance_m
        self.distance_m = distance_m
        self.thrust_limits = thrust_limits
        self.rows: list[dict] = []  # pose rows, as /truth rows (the live metrics' input)
        self.engaged_t: float | None = None
        self.status = ""
        self.now: dict = {}
        self.beam: list | None = None  # [x0, alt0, x1, alt1, hit]
        self.ahead: dict | None = None  # the planner's profile ahead {s, alt}
        self.cycle_ms = (
            None  # () -> {"median", "p99"} ms: the companion's compute per cycle so far (live only)
        )
        self.tilt_deg: float | None = None  # beam tilt, when the source says (a companion log's /config)
        self._path: list = []
        self._plan: list = []
        self._hits: list = []
        self._last_path_t = -math.inf
        self._last_hit_s = -math.inf
        self._changed = False

    def pose(self, row: dict) -> None:
        """A truth-like row: t, x, alt, vx, vz_up, pitch, thrust, and (when known) terrain, clearance."""
        self.rows.append(row)
        self.now = row
        if row["t"] - self._last_path_t >= PATH_DT_S:
            self._last_path_t = row["t"]
            self._path.append([round(row["x"], 3), round(row["alt"], 3)])
        self._changed = True

    def set_beam(self, x0: float, a0: float, x1: float, a1: float, hit: bool) -> None:
        self.beam = [round(x0, 3), round(a0, 3), round(x1, 3), round(a1, 3), bool(hit)]

    def plan(self, x: float, alt_ref: float, s=None, alt=None) -> None:
        if x is not None and alt_ref is not None:
            self._plan.append([round(x, 3), round(alt_ref, 3)])
        if s:
            self.ahead = {"s": [round(v, 3) for v in s], "alt": [round(v, 3) for v in alt]}
        self._changed = True

    def hit(self, s: float, h: float) -> None:
        if abs(s - self._last_hit_s) >= HIT_DX_M:
            self._last_hit_s = s
            self._hits.append([round(s, 3), round(h, 3)])

    def set_status(self, text: str) -> None:
        if text != self.status:
            self.status = text
            self._changed = True

    def live_metrics(self) -> dict | None:
        """The metrics of the flight so far (tools.metrics over the rows seen; the final ones come from the
        truth log). None before the companion engaged (the take-off is outside the metrics' window), without
        a known clearance, or before two rows are in the window."""
        if self.engaged_t is None or not self.rows or "clearance" not in self.rows[-1]:
            return None
        try:
            m = flight_metrics(self.rows, self.clearance_m, *self.thrust_limits, t_from=self.engaged_t,
                               x_from=0.0, x_to=self.distance_m)  # fmt: skip
        except ValueError:
            return None
        out = summary(m)
        if self.cycle_ms is not None:
            out["cycle_ms"] = self.cycle_ms()
        return out

    def delta(self) -> dict | None:
        """What changed since the last call (None: nothing)."""
        if not (self._changed or self._path or self._plan or self._hits):
            return None
        now = self.now
        out = {
            "label": self.label,
            "status": self.status,
            "path": self._path,
            "plan": self._plan,
            "hits": self._hits,
            "beam": self.beam,
            "ahead": self.ahead,
            "clearance_m": self.clearance_m,  # a log's /config may say it late (field view)
        }
        if now:
            out["now"] = {
                k: now.get(k) for k in ("t", "x", "alt", "vx", "vz_up", "pitch", "thrust", "clearance")
            }
            out["now"]["tilt_deg"] = self.tilt_deg
        self._path, self._plan, self._hits, self._changed = [], [], [], False
        return out


def summary(m: dict) -> dict:
    """The metrics strip's numbers from a tools.metrics result (mean speed = distance / duration)."""
    dur = m.get("duration_s") or 0.0
    return {
        "rms_err": m["rms_err"],
        "min_clear": m["min_clear"],
        "max_err": m["max_err"],
        "distance_m": m["distance_m"],
        # the mission's (tools.metrics) once judged; live, the window's distance over its duration
        "mean_speed": m.get("mean_speed_mps", m["distance_m"] / dur if dur > 0 else None),
        "energy": m["energy"],
        "sat_frac": m["sat_frac"],
        "crash": m["crash"],
    }
