"""Flight pictures from logs (thesis Fig. 3.6 / 5.5 and Fig. 4.6 kinds).

    python -m tools.plot --truth out/demo-truth.mcap --companion out/demo-companion.mcap -o out/demo.png
    python -m tools.plot --truth a.mcap --truth b.mcap --label qp+mpc --label gaussian+pid -o cmp.png

The flight picture: terrain, the desired band h + c*, beam hits, the planned
altitude, the flown altitude (top) and the thrust with its limits (bottom).
Needs the optional ``plot`` extra (matplotlib).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from companion.log.reader import read_json_topic


def _mpl():
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as e:  # pragma: no cover - depends on the install
        raise SystemExit("tools.plot needs matplotlib: pip install -e '.[plot]'") from e
    return plt


def load_truth(path) -> dict[str, np.ndarray]:
    rows = read_json_topic(path, "/truth")
    if not rows:
        raise ValueError(f"{path}: no /truth messages")
    keys = ("t", "x", "alt", "terrain", "clearance", "thrust")
    return {k: np.array([np.nan if r.get(k) is None else r[k] for r in rows], dtype=float) for k in keys}


def load_companion(path) -> dict[str, np.ndarray]:
    """Beam hits and the plan, from a companion log (missing topics give empty arrays)."""
    hits = [r for r in read_json_topic(path, "/range") if r.get("accepted")]
    plans = read_json_topic(path, "/plan")
    # a few of the planner's whole look-ahead profiles, ~15 m apart along track
    profiles, next_x = [], -np.inf
    for p in plans:
        x, ps, pa = p.get("x"), p.get("s") or [], p.get("alt") or []
        if x is not None and len(ps) > 2 and x >= next_x:
            profiles.append((np.array(ps, dtype=float), np.array(pa, dtype=float)))
            next_x = x + 15.0
    out = {
        "profiles": profiles,
        "hit_s": np.array([h["hit_s"] for h in hits], dtype=float),
        "hit_h": np.array([h["hit_h"] for h in hits], dtype=float),
        "plan_x": np.array([p.get("x", np.nan) for p in plans], dtype=float),
        "plan_alt": np.array([p["alt_ref"] for p in plans], dtype=float),
    }
    return out


def flight_figure(
    truths: list[dict],
    labels: list[str],
    companion: dict | None,
    clearance_m: float,
    thrust_limits: tuple[float, float],
    title: str,
    out_path: str | Path,
) -> Path:
    plt = _mpl()
    fig, (ax, axu) = plt.subplots(
        2, 1, figsize=(11, 7.5), sharex=False, gridspec_kw={"height_ratios": [3, 2]}
    )
    base = truths[0]
    order = np.argsort(base["x"])
    tx, th = base["x"][order], base["terrain"][order]
    ax.fill_between(tx, np.minimum(th.min(), 0) - 2, th, color="#c8b89a", label="terrain h(x)")
    ax.plot(tx, th + clearance_m, "k--", lw=1, label=f"desired h + {clearance_m:g} m")
    if companion is not None and companion["hit_s"].size:
        ax.plot(
            companion["hit_s"], companion["hit_h"], ".", ms=1.5, color="tab:green", label="beam hits (map)"
        )
    for i, (ps, pa) in enumerate(companion.get("profiles", []) if companion is not None else []):
        label = "planned profile ahead (every ~15 m)" if i == 0 else None
        ax.plot(ps, pa, "-", lw=0.8, color="tab:orange", alpha=0.6, label=label)
    if companion is not None and companion["plan_alt"].size and np.isfinite(companion["plan_x"]).any():
        ax.plot(
            companion["plan_x"],
            companion["plan_alt"],
            "-",
            lw=1.2,
            color="tab:orange",
            label="planned altitude",
        )
    colors = ["tab:blue", "tab:red", "tab:purple", "tab:gray"]
    for i, (tr, lab) in enumerate(zip(truths, labels, strict=True)):
        ax.plot(tr["x"], tr["alt"], "-", lw=1.6, color=colors[i % 4], label=f"flown: {lab}")
        axu.plot(tr["t"] - tr["t"][0], tr["thrust"], "-", lw=1, color=colors[i % 4], label=f"thrust: {lab}")
    ax.set_xlabel("distance along track x [m]")
    ax.set_ylabel("altitude [m]")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    lo, hi = thrust_limits
    axu.axhline(hi, color="k", ls=":", lw=1, label=f"thrust limits {lo:g}..{hi:g} N")
    axu.axhline(lo, color="k", ls=":", lw=1)
    axu.set_xlabel("time since start of log [s]")
    axu.set_ylabel("thrust U [N]")
    axu.grid(alpha=0.3)
    axu.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_path, dpi=110)
    plt.close(fig)
    return out_path


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tools.plot", description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--truth", action="append", required=True, help="SITL truth log (.mcap); repeat to compare"
    )
    p.add_argument("--label", action="append", help="legend label per --truth")
    p.add_argument("--companion", help="companion log (.mcap) of the first flight: beam hits and plan")
    p.add_argument("--clearance", type=float, default=40.0, help="desired clearance c* [m] (default 40)")
    p.add_argument("--thrust-min", type=float, default=0.0, help="thrust lower limit [N] (default 0)")
    p.add_argument("--thrust-max", type=float, default=100.0, help="thrust upper limit [N] (default 100)")
    p.add_argument("--title", default="terrain following", help="figure title")
    p.add_argument("-o", "--out", default="out/flight.png", help="output PNG path")
    a = p.parse_args(argv)
    labels = a.label or [Path(t).stem for t in a.truth]
    if len(labels) != len(a.truth):
        p.error("give one --label per --truth")
    try:
        truths = [load_truth(t) for t in a.truth]
        comp = load_companion(a.companion) if a.companion else None
    except (OSError, ValueError) as e:
        print(f"tools.plot: {e}", file=sys.stderr)
        return 2
    out = flight_figure(truths, labels, comp, a.clearance, (a.thrust_min, a.thrust_max), a.title, a.out)
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
