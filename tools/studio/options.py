"""What the page offers, read from the registries and the CLIs at run time, and the request validation.

Nothing here is a hard-coded list of names: planners and controllers come from their registries,
terrains and presets from ``sitl``'s, flavors, physics, noise models, filters and output modes from the
``sitl`` and ``companion`` argument parsers. A new preset or planner appears in the page by itself.
"""

from __future__ import annotations

import argparse
import dataclasses
import math

from tools.fly import STARTS, Scenario

# numeric controls: (min, max, step, unit, label). The bounds are what the studio flies; the SITL and the
# companion's start check refuse what they cannot fly (e.g. a clearance beyond the rangefinder's reach).
NUMBERS = {
    "tilt_deg": (0.0, 75.0, 1.0, "deg", "Angle of laser beam"),
    "speed_mps": (0.5, 20.0, 0.5, "m/s", "Quadrotor speed"),
    "clearance_m": (2.0, 60.0, 1.0, "m", "Elevation (desired clearance)"),
    "distance_m": (5.0, 2000.0, 5.0, "m", "Distance to fly"),
    "noise_m": (0.0, 5.0, 0.1, "m", "Noise"),
    "dropout": (0.0, 1.0, 0.01, "", "Dropped returns (probability)"),
    "spike": (0.0, 1.0, 0.01, "", "Outliers (probability)"),
    "seed": (0, 2**31 - 1, 1, "", "Seed"),
}
# animation speed: x real time; 0 = as fast as the CPU allows (the thesis GUI's "terrain speed")
ANIMATION_SPEEDS = (1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 0.0)


# on/off settings are every bool field of the Scenario (a new one appears by itself); nicer labels for some
SWITCH_LABELS = {
    "thrust_limits": "thrust limits",
    "log_messages": "log every MAVLink message",
    "bounded_authority": "bounded authority (the companion's thrust band around hover)",
}


def _switches() -> list[str]:
    return [f.name for f in dataclasses.fields(Scenario) if isinstance(f.default, bool)]


class RequestError(ValueError):
    """A request from the page that cannot be flown; the message names what was wrong."""


def _choices(parser: argparse.ArgumentParser, dest: str) -> list[str]:
    for action in parser._actions:  # argparse has no public accessor for an option's choices
        if action.dest == dest and action.choices:
            return list(action.choices)
    raise LookupError(f"option {dest!r} has no choices")


def _companion_run_parser() -> argparse.ArgumentParser:
    from companion.cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices["run"]


def options() -> dict:
    """Every choice the page shows, with descriptions, and the numeric ranges and defaults."""
    import companion.control  # noqa: F401 - registers the controllers
    import companion.planner  # noqa: F401 - registers the planners
    from companion.control.base import CONTROLLERS
    from companion.planner.base import PLANNERS
    from sitl import cli as sitl_cli
    from sitl.dynamics import list_presets
    from sitl.terrain import list_terrains

    sp, cp = sitl_cli.build_parser(), _companion_run_parser()
    d = Scenario()
    named = lambda pairs: [{"name": n, "doc": doc} for n, doc in pairs]  # noqa: E731
    return {
        "terrain": named((n, doc) for n, doc in list_terrains() if n != "file:PATH"),
        "planner": named(PLANNERS.describe()),
        "controller": named(CONTROLLERS.describe()),
        "mode": named((m, "") for m in _choices(cp, "mode")),
        "filter": named((f, "") for f in _choices(cp, "filter")),
        "flavor": named((f, "") for f in _choices(sp, "flavor")),
        "preset": named((p, "") for p in list_presets()),
        "physics": named((p, "") for p in _choices(sp, "physics")),
        "noise": named((n, "") for n in _choices(sp, "noise")),
        "start": named((s, "") for s in STARTS),
        "numbers": {
            k: {"min": lo, "max": hi, "step": st, "unit": u, "label": lab}
            for k, (lo, hi, st, u, lab) in NUMBERS.items()
        },  # fmt: skip
        "switches": [{"name": k, "label": SWITCH_LABELS.get(k, k.replace("_", " "))} for k in _switches()],
        "animation_speeds": list(ANIMATION_SPEEDS),
        "defaults": dataclasses.asdict(d),
    }


_CHOICE_FIELDS = ("terrain", "planner", "controller", "mode", "filter", "flavor", "preset", "physics",
                  "noise", "start")  # fmt: skip


def scenario_from(req: dict, opts: dict, uploads: dict[str, str]) -> Scenario:
    """A validated Scenario from the page's JSON (unknown keys, names and out-of-range numbers refused).

    ``uploads``: the ``file:`` terrains the page uploaded (name shown -> path on disk)."""
    if not isinstance(req, dict):
        raise RequestError("the scenario must be a JSON object")
    fields = {f.name for f in dataclasses.fields(Scenario)}
    unknown = sorted(set(req) - fields)
    if unknown:
        raise RequestError(f"unknown setting(s) {', '.join(unknown)}; known: {', '.join(sorted(fields))}")
    kw: dict = {}
    for key in _CHOICE_FIELDS:
        if key not in req:
            continue
        v = req[key]
        names = [o["name"] for o in opts[key]]
        if key == "terrain" and isinstance(v, str) and v.startswith("file:"):
            if v not in uploads:
                raise RequestError(f"terrain {v!r} was not uploaded in this studio; upload the CSV first")
            kw[key] = "file:" + uploads[v]
            continue
        if not isinstance(v, str) or v not in names:
            raise RequestError(f"unknown {key} {v!r}; choose one of: {', '.join(names)}")
        kw[key] = v
    for key, (lo, hi, _st, unit, label) in NUMBERS.items():
        if key not in req:
            continue
        v = req[key]
        is_int = key == "seed"
        ok_type = isinstance(v, int) if is_int else isinstance(v, (int, float))
        if isinstance(v, bool) or not ok_type or not math.isfinite(v):
            raise RequestError(f"{label} ({key}) must be a{'n integer' if is_int else ' number'}, got {v!r}")
        if not lo <= v <= hi:
            raise RequestError(f"{label} ({key}) must be in [{lo:g}, {hi:g}] {unit}, got {v:g}".rstrip())
        kw[key] = int(v) if is_int else float(v)
    for key in _switches():
        if key in req:
            if not isinstance(req[key], bool):
                raise RequestError(f"{key} must be true or false, got {req[key]!r}")
            kw[key] = req[key]
    if "truth_rate_hz" in req:
        raise RequestError("truth_rate_hz is not a studio setting (the truth log keeps every physics step)")
    if kw.get("controller") == "position" and "mode" not in kw:
        kw["mode"] = "position"  # the companion's config too: an omitted mode comes from the controller
    scn = dataclasses.replace(Scenario(), **kw)
    if scn.mode == "position" and scn.controller != "position":
        # the companion's config does the same (position mode = the autopilot's controller); resolved
        # here so the scenario, its label and its log names say what flies
        scn = dataclasses.replace(scn, controller="position")
    return scn


def animation_speed(v) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or float(v) not in ANIMATION_SPEEDS:
        raise RequestError(
            f"animation speed must be one of {', '.join(f'{s:g}x' if s else 'max' for s in ANIMATION_SPEEDS)}"
            f", got {v!r}"
        )
    return float(v)
