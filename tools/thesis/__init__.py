"""Reproduce the thesis's Tables 3.2, 3.3, 5.1-5.5 and the controller comparison (Figs. 4.4-4.6).

    python -m tools.thesis [--quick] [--jobs N] [-q] [--out DIR] [--doc FILE]

Every flight goes through ``tools.fly.fly`` (SITL + companion over in-memory MAVLink). For each
terrain x beam angle x planner x {without, with} input constraints it records the planner's
``plan_rms``/``plan_rss`` (the planned ``alt_ref`` at the vehicle's ``x`` against ``h(x) + c*``,
from the companion's ``/plan`` topic) and the flight metrics of docs/design.md §6; then the controller
comparison (pid with/without thrust limits, lqi, mpc on the gaussian plan at the thesis's angle),
our methods (qp + pid, qp + mpc) as extra columns, and the oracle ratio ``rms_err / oracle rms``.
A full run writes ``flights.csv``, ``results.json`` and the figures (PNG) into docs/results/ and the
report docs/results.md; ``--quick`` (a small subset) writes them under out/thesis/, never into docs/.

The thesis states no unit for its table values (docs/design.md §6): tables show our root-sum-square at
the thesis's 100 Hz sampling beside the thesis's numbers; compare orderings and ratios.

The package: ``experiments`` (the flight set), ``run`` (execution on ``tools.sweep``), ``statistics``,
``findings`` (generated statements), ``report`` (the Markdown), ``figures``, ``__main__`` (the CLI).
"""

from tools.thesis.experiments import (
    ANGLES,
    LIMITS,
    NOISE_ANGLE,
    NOISE_M,
    PLANNERS,
    SAMPLE_DT,
    TERRAINS,
    Setup,
    flight_set,
    longest_first,
    noise_set,
    split_noise,
    unique_scenarios,
)
from tools.thesis.findings import findings, noise_findings, standouts
from tools.thesis.report import (
    console_tables,
    controller_table,
    flight_table,
    noise_table,
    oracle_table,
    planner_table,
    report,
)
from tools.thesis.run import (
    REPO,
    CommittedDocsError,
    at_rate,
    oracle_bounds,
    outputs,
    run,
    table_flight,
    violations,
)
from tools.thesis.statistics import Results, compare_orderings, controller_rows

__all__ = [
    "ANGLES",
    "REPO",
    "CommittedDocsError",
    "LIMITS",
    "NOISE_ANGLE",
    "NOISE_M",
    "PLANNERS",
    "SAMPLE_DT",
    "TERRAINS",
    "Results",
    "Setup",
    "at_rate",
    "compare_orderings",
    "console_tables",
    "controller_rows",
    "controller_table",
    "findings",
    "flight_set",
    "flight_table",
    "longest_first",
    "noise_findings",
    "noise_set",
    "noise_table",
    "oracle_bounds",
    "oracle_table",
    "outputs",
    "planner_table",
    "report",
    "run",
    "split_noise",
    "standouts",
    "table_flight",
    "unique_scenarios",
    "violations",
]
