"""The numbers behind the tables: rows indexed by method, the controller comparison's rows, and the
thesis-vs-ours ordering statistics (pairwise agreement, Spearman's rho)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from tools import thesis_numbers as tn
from tools.thesis.experiments import LIMITS, PLANNERS, TERRAINS


class Results:
    """Index of flight rows by (terrain, planner, controller, angle, limits)."""

    def __init__(self, rows: Sequence[dict], oracle: dict):
        self.rows = list(rows)
        self.oracle = oracle
        self._by = {
            (r["terrain"], r["planner"], r["controller"], float(r["tilt_deg"]), bool(r["thrust_limits"])): r
            for r in rows
        }

    def get(self, terrain, planner, controller, angle, limits) -> dict | None:
        if planner == "none":
            angle = 0.0
        r = self._by.get((terrain, planner, controller, float(angle), bool(limits)))
        return r if r is not None and not r.get("error") else None

    def val(self, key, *k) -> float:
        r = self.get(*k)
        v = None if r is None else r.get(key)
        return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else math.nan

    def ratio(self, terrain, planner, controller, angle, limits) -> float:
        o = self.oracle.get((terrain, bool(limits)))
        v = self.val("rms_err", terrain, planner, controller, angle, limits)
        return v / o["rms_err"] if o and o["rms_err"] > 0 else math.nan

    def terrains(self):
        return [t for t in TERRAINS if any(r["terrain"] == t for r in self.rows)]

    def angles(self, terrain):
        return sorted(
            {float(r["tilt_deg"]) for r in self.rows if r["terrain"] == terrain and r["tilt_deg"] > 0},
            reverse=True,
        )


def controller_rows(res: Results, terrain: str) -> list[dict]:
    ang = float(tn.CONTROLLER_COMPARISON_ANGLE.get(terrain, 45.0))
    if ang not in res.angles(terrain) and res.angles(terrain):
        ang = res.angles(terrain)[0]
    setups = [
        ("pid, no thrust limits", "gaussian", "pid", False),
        ("pid, thrust limits", "gaussian", "pid", True),
        ("lqi", "gaussian", "lqi", True),
        ("mpc", "gaussian", "mpc", True),
        ("qp + pid (ours)", "qp", "pid", True),
        ("qp + mpc (ours)", "qp", "mpc", True),
    ]
    out = []
    for label, p, c, lim in setups:
        r = res.get(terrain, p, c, ang, lim)
        if r is None:
            continue
        out.append(
            {
                "label": label,
                "terrain": terrain,
                "angle": ang,
                "planner": p,
                "controller": c,
                "limits": lim,
                "ratio": res.ratio(terrain, p, c, ang, lim),
                **r,
            }
        )
    return out


def _order(values: dict[str, float]) -> list[str]:
    return [k for k, v in sorted(values.items(), key=lambda kv: kv[1]) if math.isfinite(v)]


def _pairwise_agreement(a: dict[str, float], b: dict[str, float]) -> tuple[int, int]:
    keys = [k for k in a if k in b and math.isfinite(a[k]) and math.isfinite(b[k])]
    agree = total = 0
    for i, k1 in enumerate(keys):
        for k2 in keys[i + 1 :]:
            total += 1
            agree += (a[k1] - a[k2]) * (b[k1] - b[k2]) > 0
    return agree, total


def spearman(x: Sequence[float], y: Sequence[float]) -> float:
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 3:
        return math.nan
    rx, ry = np.argsort(np.argsort(x[ok])), np.argsort(np.argsort(y[ok]))
    if np.std(rx) == 0 or np.std(ry) == 0:
        return math.nan
    return float(np.corrcoef(rx, ry)[0, 1])


def compare_orderings(res: Results) -> list[dict]:
    """Per thesis table and angle: the thesis's order of planners vs ours (plan_rss)."""
    out = []
    for table in tn.TABLES.values():
        ter = table.terrain
        if ter not in res.terrains():
            continue
        for lim in [table.thrust_limits] if table.thrust_limits is not None else list(LIMITS):
            for ang in table.angles:
                if ang not in res.angles(ter):
                    continue
                th = {p: table.value(p, ang) for p in (*PLANNERS, "none")}
                th = {p: float(v) for p, v in th.items() if v is not None}
                ours = {p: res.val("plan_rss", ter, p, "pid", ang, lim) for p in th}
                agree, total = _pairwise_agreement(th, ours)
                out.append(
                    {
                        "table": table.number,
                        "terrain": ter,
                        "limits": lim,
                        "angle": ang,
                        "thesis_order": _order(th),
                        "our_order": _order(ours),
                        "same_order": _order(th) == _order(ours) and len(_order(ours)) == len(th),
                        "pairs_agree": agree,
                        "pairs": total,
                        "thesis_ratio_to_gaussian": {p: th[p] / th["gaussian"] for p in th},
                        "our_ratio_to_gaussian": {p: ours[p] / ours["gaussian"] for p in ours},
                    }
                )
    return out
