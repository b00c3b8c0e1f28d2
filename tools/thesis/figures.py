"""The report's figures (PNG): per terrain the thesis method vs the vertical sensor vs ours, and the
controller comparison."""

from __future__ import annotations

import logging
from pathlib import Path

from tools.fly import BEST_METHOD, THESIS_METHOD
from tools.thesis.experiments import TERRAIN_TITLES, Setup
from tools.thesis.statistics import Results, controller_rows

log = logging.getLogger(__name__)


def figures(res: Results, fig_dir: Path, setup: Setup) -> list[tuple[str, Path]]:
    from tools.plot import flight_figure, load_companion, load_truth

    out = []
    lims = (0.0, 100.0)
    try:
        from sitl.dynamics import load_preset

        p = load_preset(setup.preset)
        lims = (p.thrust_min_n, p.thrust_max_n)
    except Exception:  # noqa: BLE001 - figures keep the thesis limits if the preset cannot be read
        pass
    for ter in res.terrains():
        picks = [
            (f"{THESIS_METHOD[0]}+{THESIS_METHOD[1]} 45°", res.get(ter, *THESIS_METHOD, 45.0, True)),
            ("vertical sensor + pid", res.get(ter, "none", "pid", 0.0, True)),
            (f"{BEST_METHOD[0]}+{BEST_METHOD[1]} 45°", res.get(ter, *BEST_METHOD, 45.0, True)),
        ]
        picks = [(lab, r) for lab, r in picks if r is not None]
        if not picks:
            continue
        try:
            truths = [load_truth(r["truth_log"]) for _, r in picks]
            comp = load_companion(picks[0][1]["companion_log"])
            path = flight_figure(
                truths,
                [lab for lab, _ in picks],
                comp,
                setup.clearance_m,
                lims,
                f"{TERRAIN_TITLES.get(ter, ter)}: thesis method vs vertical sensor vs ours "
                f"(input constraints on)",
                fig_dir / f"{ter}.png",
            )
            out.append((f"{ter}: flights", path))
        except (OSError, ValueError, KeyError) as e:
            log.warning("figure for %s failed: %s", ter, e)
    for ter in res.terrains():
        rows = controller_rows(res, ter)
        if not rows:
            continue
        try:
            truths = [load_truth(r["truth_log"]) for r in rows[:4]]
            path = flight_figure(
                truths,
                [r["label"] for r in rows[:4]],
                None,
                setup.clearance_m,
                lims,
                f"{TERRAIN_TITLES.get(ter, ter)}: controllers on the gaussian {rows[0]['angle']:g}° "
                "plan (Figs. 4.4-4.6)",
                fig_dir / f"controllers-{ter}.png",
            )
            out.append((f"{ter}: controllers", path))
        except (OSError, ValueError, KeyError) as e:
            log.warning("controller figure for %s failed: %s", ter, e)
        if ter == "step" or len(out) > 20:
            break
    return out
