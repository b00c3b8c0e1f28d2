"""Glitch hold / re-base for a forward-looking beam (ArduPilot SURFTRAK_GLDST / GLSAM, per neighbourhood).

ArduPilot compares each downward range with the previous one: a jump larger than GLDST is held,
and after GLSAM consecutive jumps the new level is accepted (a bush is ignored, a roof is
followed). For a beam looking ahead that comparison in *time* is wrong: when the beam slides up a
vertical face the earth-frame height of consecutive hits rises legitimately, and when it passes a
crest the hit jumps tens of metres forward onto unseen ground. So the reference for a new hit
``(s, h)`` is the terrain already accepted *near s*: the mean heights of the known map cells
within ``radius_m``, plus the last ``recent`` accepted raw hits within ``radius_m`` (the map's
cell means lag on a vertical face, where many hits share one cell; the raw hits do not).
Cell means, not the highest sample ever seen, so accepted noise cannot ratchet the band up.

* known neighbours and ``min - glitch_m <= h <= max + glitch_m``: consistent, accepted;
* known neighbours and ``h`` outside that band: a glitch, held;
* no known neighbours (first hits, jump past a crest onto unseen ground, or a long-range spike,
  which all look the same for one sample): held as well.

Held hits are kept. When ``samples`` consecutive held hits are consistent with each other
(heights within ``glitch_m`` of the previous held one) the new level is accepted ("re-based")
and all of them are released to the map: a real roof or the ground behind a crest costs
``samples - 1`` samples of latency, never data. A consistent hit arriving while some are held
proves the old surface is still there: the held ones are dropped (an isolated spike).
"""

from __future__ import annotations

import math
from collections import deque

from companion.messages import TerrainHit
from companion.terrain.map import TerrainMap


class GlitchFilter:
    def __init__(self, glitch_m: float = 2.0, samples: int = 3, radius_m: float = 2.0, recent: int = 5):
        if glitch_m <= 0 or samples < 1 or radius_m <= 0 or recent < 0:
            raise ValueError("GlitchFilter: need glitch_m > 0, samples >= 1, radius_m > 0, recent >= 0")
        self.glitch_m = glitch_m
        self.samples = samples
        self.radius_m = radius_m
        self.recent: deque[TerrainHit] = deque(maxlen=recent)
        self.held: list[TerrainHit] = []
        self.dropped = 0  # held hits discarded as glitches
        self.rebases = 0

    def reset(self) -> None:
        self.held.clear()
        self.recent.clear()

    @property
    def holding(self) -> bool:
        return bool(self.held)

    def reference(self, s: float, terrain: TerrainMap) -> tuple[float, float] | None:
        """(lowest, highest) reference height within ``radius_m`` of ``s``; None if nothing is known there."""
        r = self.radius_m
        near = terrain.mean_range(s - r, s + r)
        hs = [x.h for x in self.recent if abs(x.s - s) <= r]
        if not hs:
            return near
        if near is not None:
            hs.extend(near)
        return min(hs), max(hs)

    def update(self, hit: TerrainHit, terrain: TerrainMap) -> tuple[list[TerrainHit], str]:
        """Classify ``hit``. Returns (hits to write now, in order; status).

        status: "accepted" | "held" | "rebased" (held hits released, ``hit`` last) |
        "dropped" (held hits discarded, ``hit`` accepted).
        """
        ref = self.reference(hit.s, terrain)
        if ref is not None and ref[0] - self.glitch_m <= hit.h <= ref[1] + self.glitch_m:
            self.recent.append(hit)
            if self.held:
                self.dropped += len(self.held)
                self.held.clear()
                return [hit], "dropped"
            return [hit], "accepted"
        if self.held and not math.isclose(hit.h, self.held[-1].h, abs_tol=self.glitch_m):
            self.dropped += len(self.held)
            self.held.clear()
        self.held.append(hit)
        if len(self.held) >= self.samples:
            out, self.held = self.held, []
            self.recent.extend(out)
            self.rebases += 1
            return out, "rebased"
        return [], "held"
