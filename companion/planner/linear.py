"""``linear``: the thesis linear-spline planner (Appendix B.1 ``PathMode`` case 3).

B.1: knots at the vehicle ``(x, alt)`` and at the cell ``i + 50`` (5 m ahead) with D = h + c*
there; ``interp1(..., 'linear')`` on a 1 m grid, command ``yspline(3)`` = the value 2 m ahead:
``alt + (D5 - alt) * 2 / 5``.

Deviations: the Matlab grid ``Xp(4,i):1:xa(horizon2)`` indexes the lowercase scalar ``xa``
(the current hit's offset) with ``horizon2`` -- an index error in Matlab for any ``i >= 1``; we
use ``Xa(horizon2)`` as the cubic case does, clearly what was meant. Unknown knot cell: the
nearest known cell behind it (else ahead); none known: hold the current altitude.
"""

from __future__ import annotations

import numpy as np

from companion.planner.base import PLANNERS
from companion.planner.cubic import _SplinePlanner


@PLANNERS.register("linear", "thesis linear spline to 5 m ahead, command 2 m ahead (B.1 case 3)")
class LinearPlanner(_SplinePlanner):
    """Thesis linear spline (B.1 case 3)."""

    name = "linear"
    knot_cells = (50,)

    def interpolate(self, xk: np.ndarray, yk: np.ndarray, xs: np.ndarray) -> np.ndarray:
        return np.interp(xs, xk, yk)
