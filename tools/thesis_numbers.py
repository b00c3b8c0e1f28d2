"""The thesis's own table values, as data (AlQahtani 2017, Tables 3.2, 3.3, 5.1-5.5).

Copied exactly as printed (tab-separated in the thesis text). The thesis calls them
"Root mean square deviation" of the planned trajectory against the baseline h(x) + c*
but states no unit; docs/design.md §6 explains why their size matches a root-*sum*-square over
~1100 samples rather than a mean RMS in metres. Compare orderings and ratios, not values.

Only the 50-degree row carries a "Vertical Sensor" value (the vertical sensor has no
beam angle); the thesis leaves that cell empty on the other rows.
"""

from __future__ import annotations

from dataclasses import dataclass

# thesis columns: Linear Spline, Cubic Spline, Gaussian Filter, Vertical Sensor
PLANNERS = ("linear", "cubic", "gaussian", "none")
COLUMN_TITLES = {
    "linear": "Linear Spline",
    "cubic": "Cubic Spline",
    "gaussian": "Gaussian Filter",
    "none": "Vertical Sensor",
}


@dataclass(frozen=True)
class ThesisTable:
    """One thesis table: ``values[angle_deg][planner]`` as printed (``none`` only on the first row)."""

    number: str  # "3.2"
    caption: str  # the caption exactly as printed
    terrain: str  # our terrain profile name (sitl.terrain)
    thrust_limits: bool | None  # True = input constraints on, False = off, None = the thesis does not say
    meaning: str  # what the table compares, in our words
    values: dict[float, dict[str, float]]

    @property
    def angles(self) -> tuple[float, ...]:
        return tuple(self.values)

    def value(self, planner: str, angle_deg: float | None = None) -> float | None:
        """The printed value; for ``none`` (vertical sensor) the single value of the table."""
        if planner == "none":
            first = next(iter(self.values.values()))
            return first.get("none")
        row = self.values.get(float(angle_deg)) if angle_deg is not None else None
        return None if row is None else row.get(planner)


def _rows(text: str) -> dict[float, dict[str, float]]:
    out: dict[float, dict[str, float]] = {}
    for line in text.strip().splitlines():
        cells = line.split()
        vals = [float(c) for c in cells[1:]]
        out[float(cells[0])] = dict(zip(PLANNERS, vals, strict=False))
    return out


_CH5_MEANING = (
    "planned trajectory vs the baseline h(x) + 40 m, PID controller, beam angle per row; the thesis does not "
    "say whether the input constraints were on for Chapter 5"
)

TABLES: dict[str, ThesisTable] = {
    "3.2": ThesisTable(
        "3.2",
        "Root mean square deviation of the different trajectory planning techniques without different angle "
        "constraints.",
        "step",
        False,
        "step profile, PID controller, no constraints on the controller's input (the 'ideal case', §3.6.1)",
        _rows("""
            50 29.1286 17.7300 11.7220 15.1301
            45 28.8875 17.5955 11.7181
            35 29.1414 17.7300 11.7265
            25 29.1756 17.7267 11.7172
            15 29.0862 17.6691 11.7215
            10 29.1092 17.6835 11.7016
        """),
    ),
    "3.3": ThesisTable(
        "3.3",
        "Root mean square deviation of the different trajectory planning techniques with different angle "
        "constraints.",
        "step",
        True,
        "step profile, PID controller, with the input (thrust) constraints of the motors (§3.6.1)",
        _rows("""
            50 24.2864 19.3898 22.7622 28.5927
            45 24.1113 20.5056 22.7751
            35 24.3892 19.5008 22.7477
            25 25.7166 19.3002 22.7636
            15 25.5396 19.5407 22.7636
            10 24.3385 19.5725 22.8492
        """),
    ),
    "5.1": ThesisTable(
        "5.1",
        "Root mean square deviation of the different trajectory planning techniques of trapezoidal profile.",
        "trapezoid",
        None,
        "trapezoidal profile; " + _CH5_MEANING,
        _rows("""
            50 29.0126 12.3606 6.4240 7.5845
            45 28.6628 12.1566 6.3959
            35 28.7433 12.1648 6.4201
            25 28.7185 12.1723 6.4120
            15 28.6716 12.1582 6.4169
        """),
    ),
    "5.2": ThesisTable(
        "5.2",
        "Root mean square deviation of the different trajectory planning techniques on a ramp profile.",
        "ramp",
        None,
        "ramp (triangle) profile; " + _CH5_MEANING,
        _rows("""
            50 28.8004 13.7313 6.0751 6.5424
            45 28.6591 13.6381 6.0481
            35 28.8008 13.7314 6.0887
            25 28.7998 13.7279 6.0866
            15 28.8086 13.7054 6.0445
        """),
    ),
    "5.3": ThesisTable(
        "5.3",
        "Root mean square deviation of the different trajectory planning techniques "
        "of the sinusoidal profile.",
        "sine",
        None,
        "sinusoidal profile; " + _CH5_MEANING,
        _rows("""
            50 50.0532 43.4024 20.3869 31.8090
            45 51.2742 44.1655 20.9437
            35 48.2115 33.9871 16.4083
            25 46.1970 23.5530 20.7916
            15 46.1130 23.1026 21.5569
        """),
    ),
    "5.4": ThesisTable(
        "5.4",
        "Root mean square deviation of the different trajectory planning techniques of the first combined "
        "profile.",
        "step_sine",
        None,
        "combined profile 1 (step + sine); " + _CH5_MEANING,
        _rows("""
            50 57.1759 42.3530 21.8762 36.3171
            45 57.8239 44.6021 21.7722
            35 59.7599 45.5961 21.6901
            25 58.8499 34.8899 21.2150
            15 59.2101 34.2445 22.6338
        """),
    ),
    "5.5": ThesisTable(
        "5.5",
        "Root mean square deviation of the different trajectory planning techniques "
        "of second combined profile.",
        "double_step",
        None,
        "combined profile 2 (double step); " + _CH5_MEANING,
        _rows("""
            50 42.8812 38.1700 22.1844 31.3568
            45 40.9079 29.6529 22.3745
            35 40.8563 29.9847 22.5932
            25 40.4553 29.9328 22.5791
            15 40.7066 29.8339 22.4062
        """),
    ),
}

# The beam angle each Chapter 4/5 controller comparison used (Figs. 4.5, 5.6, 5.11, 5.15, 5.21, 5.26).
CONTROLLER_COMPARISON_ANGLE = {
    "step": 45.0,
    "trapezoid": 45.0,
    "ramp": 45.0,
    "sine": 35.0,
    "step_sine": 25.0,
    "double_step": 45.0,
}

# What the thesis claims about the controllers (§4.4, §5.3), to be checked against our numbers.
CONTROLLER_CLAIMS = (
    "PID without input limits tracks better than PID with them but uses much more energy (Fig. 4.4)",
    "MPC gives the best response because it takes the constraints into account (Fig. 4.5)",
    "LQR/LQI stays within the input constraints but responds slowly with high overshoot (Fig. 4.5/4.6)",
    "PID exceeds the input constraint trying to fulfil the task (Fig. 4.6)",
)


def tables_for_terrain(terrain: str) -> list[ThesisTable]:
    return [t for t in TABLES.values() if t.terrain == terrain]
