"""Command line: ``python -m tools.thesis`` (see the package docstring)."""

from __future__ import annotations

import argparse
import logging
import sys

from tools.metrics import failed as failure_of
from tools.thesis import __doc__ as DOC
from tools.thesis.experiments import ANGLES, TERRAINS, Setup
from tools.thesis.run import (
    FLIGHTS_DIR,
    FULL_DOC,
    FULL_OUT,
    QUICK_DOC,
    QUICK_OUT,
    CommittedDocsError,
    run,
)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m tools.thesis",
        description=DOC.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=DOC.split("\n\n", 1)[1],
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="a small subset (step, 45°, gaussian + vertical sensor), into out/",
    )
    p.add_argument("-j", "--jobs", type=int, default=None, help="worker processes (default: all cores)")
    p.add_argument("--out", default=None, help=f"folder for CSV, JSON and figures (default {FULL_OUT}; "
                   f"--quick: {QUICK_OUT})")  # fmt: skip
    p.add_argument("--doc", default=None, help=f"the Markdown report, '' = none (default {FULL_DOC}; "
                   f"--quick: {QUICK_DOC})")  # fmt: skip
    p.add_argument("--flights-dir", default=str(FLIGHTS_DIR), help="flight logs (MCAP)")
    p.add_argument("--terrains", nargs="+", default=list(TERRAINS), choices=TERRAINS)
    p.add_argument("--angles", nargs="+", type=float, default=list(ANGLES))
    p.add_argument("--filter", default=Setup.filter, help="companion range filter (default none = thesis)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-figures", action="store_true")
    p.add_argument("--no-progress", action="store_true", help="no progress bar (drawn only on a terminal)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar, no tables on stdout")
    p.add_argument(
        "--from-json", default=None, help="re-render tables and report from a results.json (no flights)"
    )
    a = p.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    args = argv if argv is not None else sys.argv[1:]
    cmd = None if a.from_json else " ".join(["python -m tools.thesis", *args])
    try:
        r = run(
            a.quick,
            a.jobs,
            a.out,
            a.doc,
            a.flights_dir,
            Setup(filter=a.filter, seed=a.seed),
            tuple(a.terrains),
            tuple(a.angles),
            False if a.no_progress or a.quiet else None,
            cmd,
            not a.no_figures,
            a.from_json,
        )
    except CommittedDocsError as e:
        print(f"tools.thesis: {e}", file=sys.stderr)
        return 2
    except ImportError as e:
        print(f"tools.thesis: {e}", file=sys.stderr)
        return 2
    if not a.quiet:
        print(r["console"])
    failed = [x for x in r["results"].rows if failure_of(x)]
    n = len(r["payload"]["flights"])
    for x in failed[:5]:
        print(
            f"failed: {x.get('terrain')} {x.get('planner')}+{x.get('controller')}: {failure_of(x)}",
            file=sys.stderr,
        )
    print(f"{n} flights, {len(failed)} failed, {r['wall_s']:.0f} s -> {r['out']}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
