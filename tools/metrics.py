"""Flight metrics (SPEC §6), computed from the SITL truth log. One definition for every tool and test.

``rms_err``   RMS of clearance - c* over the evaluated window (m)
``rss_err``   root-sum-square of the same at the thesis's 100 Hz (m; the size of its table values):
              sqrt(sum(e^2 dt) / 0.01), so it does not depend on the truth log's own rate
``min_clear`` minimum clearance (m); ``crash`` when it reaches 0 or the SITL flagged a crash
``max_err``   max |clearance - c*| (m)
``energy``    integral of thrust dt (N s); ``energy2`` integral of thrust^2 dt (N^2 s)
``sat_frac``  fraction of the window with thrust at a limit
``plan_rms`` / ``plan_rss``: planned altitude vs h(x) + c* at the planner's own samples.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

THESIS_DT_S = 0.01  # s, the thesis sample period (B.1 PathData.dt); its RSS values count these


def flight_metrics(
    rows: Sequence[dict],
    clearance_m: float,
    thrust_min_n: float,
    thrust_max_n: float,
    t_from: float | None = None,
    x_from: float = 0.0,
    x_to: float | None = None,
    sat_tol_n: float = 1e-6,
) -> dict:
    """Metrics over the rows with ``t >= t_from`` and ``x_from <= x <= x_to`` (rows are /truth messages)."""
    t = np.array([r["t"] for r in rows], dtype=float)
    x = np.array([r["x"] for r in rows], dtype=float)
    c = np.array([r["clearance"] for r in rows], dtype=float)
    u = np.array([r["thrust"] for r in rows], dtype=float)
    sel = x >= x_from
    if x_to is not None:
        sel &= x <= x_to
    if t_from is not None:
        sel &= t >= t_from
    if sel.sum() < 2:
        raise ValueError(f"flight_metrics: fewer than 2 truth rows in the window (x in [{x_from}, {x_to}])")
    t, x, c, u = t[sel], x[sel], c[sel], u[sel]
    dt = np.diff(t, append=t[-1] + (t[-1] - t[-2]))
    e = c - clearance_m
    at_limit = (u <= thrust_min_n + sat_tol_n) | (u >= thrust_max_n - sat_tol_n)
    crashed = bool(np.min(c) <= 0.0) or any(r.get("crashed") for r in rows)
    return {
        "rms_err": float(np.sqrt(np.mean(e**2))),
        "rss_err": float(np.sqrt(np.sum(e**2 * dt) / THESIS_DT_S)),
        "min_clear": float(np.min(c)),
        "max_err": float(np.max(np.abs(e))),
        "energy": float(np.sum(u * dt)),
        "energy2": float(np.sum(u**2 * dt)),
        "sat_frac": float(np.sum(dt[at_limit]) / np.sum(dt)),
        "crash": crashed,
        "duration_s": float(t[-1] - t[0]),
        "distance_m": float(x[-1] - x[0]),
        "samples": int(sel.sum()),
    }


def plan_metrics(plan_x: Sequence[float], plan_alt: Sequence[float], terrain_h, clearance_m: float) -> dict:
    """``plan_rms``/``plan_rss`` of planned altitudes against ``terrain_h(x) + c*`` (terrain_h vectorised)."""
    px = np.asarray(plan_x, dtype=float)
    pa = np.asarray(plan_alt, dtype=float)
    if px.size == 0:
        return {"plan_rms": math.nan, "plan_rss": math.nan}
    e = pa - (np.asarray(terrain_h(px), dtype=float) + clearance_m)
    return {"plan_rms": float(np.sqrt(np.mean(e**2))), "plan_rss": float(np.sqrt(np.sum(e**2)))}


def percentiles_ms(samples_s: Sequence[float]) -> dict:
    """Median and p99 of compute times given in seconds, reported in ms."""
    a = np.asarray(samples_s, dtype=float) * 1e3
    if a.size == 0:
        return {"median_ms": math.nan, "p99_ms": math.nan}
    return {"median_ms": float(np.median(a)), "p99_ms": float(np.percentile(a, 99)), "n": int(a.size)}
