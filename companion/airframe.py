"""Airframes as data: one TOML file per vehicle, read by the SITL (``sitl --preset``) and the companion
(``companion run --airframe``), so both fly the same vehicle.

A file holds the physics (mass, thrust range, tilt limit, drag, motor lag, inertia, rotor geometry; the SITL
uses all of it) and the vehicle's comfort limits (climb, descent, vertical and horizontal acceleration; the
companion's planner and safety stay inside them). Bundled files are in ``sitl/presets`` (``list_airframes``);
any ``.toml`` path works too. Each number in a bundled file carries a comment with its source or reasoning.

``Airframe`` is what the companion reads from a file; ``calibrate`` (``companion.control.calibration``) turns
it, with what a real autopilot reports, into the model the controllers use.

``auto`` (the companion's default, when no airframe is given) is a generic multicopter: the ``realistic``
file's dynamics, comfort limits and speed-loop gains, named ``auto`` so that ``calibrate`` takes the tilt and
climb limits from the autopilot itself (not the tighter of the two) -- a real vehicle is never flown on a
bundled toy's limits (the thesis airframe's 0.2 rad of tilt capped real ArduCopter at 4.9 of 10 m/s).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, fields
from pathlib import Path

AIRFRAME_DIR = Path(__file__).resolve().parent.parent / "sitl" / "presets"
AUTO = "auto"  # no airframe given: AUTO_BASE's numbers, the limits from the autopilot
AUTO_BASE = "realistic"
# rad per m: the speed loop's integral, which finds the pitch that holds the speed against drag. The
# realistic file's 0.1 (a 5 s time constant with Kp 0.5) suits its 0.3 N/(m/s); an unknown vehicle's drag
# may need far more pitch (real ArduCopter SITL: 0.48 rad at 10 m/s, 0.4 m/s short after 6 s at 0.1)
AUTO_SPEED_KI = 0.4


class AirframeError(ValueError):
    """An airframe could not be found or its file is malformed (the message names the file and key)."""


@dataclass(frozen=True, slots=True)
class Airframe:
    """The numbers the companion takes from an airframe file (SI units)."""

    name: str
    mass_kg: float  # kg
    g: float  # m/s^2
    thrust_min_n: float  # N, total thrust at zero throttle
    thrust_max_n: float  # N, total thrust at full throttle
    tilt_max_rad: float  # rad, tilt limit (the autopilot's ANGLE_MAX / MPC_TILTMAX_AIR)
    iyy: float  # kg m^2, pitch inertia
    linear_drag_n_per_mps: float  # N/(m/s), horizontal and vertical drag
    motor_tau_s: float  # s, first-order motor lag
    max_climb_mps: float  # m/s, comfort climb rate
    max_descent_mps: float  # m/s, comfort descent rate (below the vortex-ring onset)
    max_vert_accel_mps2: float  # m/s^2, comfort vertical acceleration
    max_accel_mps2: float  # m/s^2, comfort horizontal acceleration / braking
    # the companion's forward-speed loop in attitude mode (``companion.control._velocity``): optional keys
    # (all three or none), else the thesis's B.5 gains
    speed_kp: float = 9.0  # rad per m/s
    speed_ki: float = 0.0  # rad per m
    speed_kd: float = 0.5  # rad s per m

    @property
    def hover_thrust_n(self) -> float:
        return self.mass_kg * self.g

    @property
    def hover_throttle(self) -> float:
        """Throttle 0..1 at hover, thrust = throttle x thrust_max_n (the normalisation of SET_ATTITUDE_TARGET
        thrust): what the autopilot's MOT_THST_HOVER / MPC_THR_HOVER report for this vehicle."""
        return self.hover_thrust_n / self.thrust_max_n

    @property
    def thrust_to_weight(self) -> float:
        return self.thrust_max_n / self.hover_thrust_n


# Keys only the companion uses (the SITL ignores them); required in every file.
LIMIT_KEYS = ("max_climb_mps", "max_descent_mps", "max_vert_accel_mps2", "max_accel_mps2")
# Optional keys only the companion uses: the speed loop's gains (all three or none)
SPEED_KEYS = ("speed_kp", "speed_ki", "speed_kd")
COMPANION_KEYS = LIMIT_KEYS + SPEED_KEYS
_KEYS = [f.name for f in fields(Airframe) if f.name != "name" and f.name not in SPEED_KEYS]


def list_airframes() -> list[str]:
    """Names of the bundled airframes."""
    return sorted(p.stem for p in AIRFRAME_DIR.glob("*.toml"))


def airframe_path(name_or_path: str, kind: str = "airframe") -> Path:
    """The file of a bundled airframe name, or ``name_or_path`` itself when it ends in ``.toml``."""
    path = Path(name_or_path)
    if path.suffix == ".toml":
        return path
    path = AIRFRAME_DIR / f"{name_or_path}.toml"
    if not path.is_file():
        raise AirframeError(
            f"unknown {kind} {name_or_path!r}; choose one of: {', '.join(list_airframes())} "
            "or give a path to a .toml file"
        )
    return path


def read_airframe_file(name_or_path: str, kind: str = "airframe") -> tuple[dict, str, str]:
    """(the TOML data, its path for messages, the default name) of a bundled name or a ``.toml`` path;
    ``kind`` is the word the messages use (the SITL says "preset")."""
    path = airframe_path(name_or_path, kind)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise AirframeError(f"{kind} file {path} does not exist") from None
    except OSError as e:
        raise AirframeError(f"{kind} file {path}: cannot read: {e.strerror or e}") from None
    except tomllib.TOMLDecodeError as e:
        raise AirframeError(f"{kind} file {path}: invalid TOML: {e}") from None
    return data, str(path), path.stem


def number(data: dict, key: str, source: str, positive: bool = False) -> float:
    """``data[key]`` as a finite float (>= 0, or > 0 with ``positive``), or an AirframeError naming it."""
    if key not in data:
        raise AirframeError(f"{source}: missing key {key!r}")
    v = data[key]
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise AirframeError(f"{source}: key {key!r} must be a finite number, got {v!r}")
    if positive and v <= 0:
        raise AirframeError(f"{source}: key {key!r} must be > 0, got {v!r}")
    if v < 0:
        raise AirframeError(f"{source}: key {key!r} must be >= 0, got {v!r}")
    return float(v)


def airframe_from_dict(data: dict, source: str = "<dict>", default_name: str = "custom") -> Airframe:
    """Validate the companion's keys of an airframe mapping (other keys are the SITL's business)."""
    zero_ok = {"thrust_min_n", "linear_drag_n_per_mps", "motor_tau_s"}
    values = {k: number(data, k, source, positive=k not in zero_ok) for k in _KEYS}
    given = [k for k in SPEED_KEYS if k in data]
    if given and len(given) != len(SPEED_KEYS):
        missing = next(k for k in SPEED_KEYS if k not in data)
        raise AirframeError(
            f"{source}: key {missing!r} missing (speed_kp, speed_ki and speed_kd go together)"
        )
    values.update({k: number(data, k, source) for k in given})
    if values["thrust_min_n"] >= values["thrust_max_n"]:
        raise AirframeError(f"{source}: key 'thrust_min_n' must be below 'thrust_max_n'")
    if values["thrust_max_n"] <= values["mass_kg"] * values["g"]:
        raise AirframeError(
            f"{source}: thrust_max_n {values['thrust_max_n']:g} N cannot lift mass_kg "
            f"{values['mass_kg']:g} kg (weight {values['mass_kg'] * values['g']:.1f} N)"
        )
    if values["tilt_max_rad"] >= math.pi / 2:
        raise AirframeError(f"{source}: key 'tilt_max_rad' must be below pi/2, got {values['tilt_max_rad']}")
    name = data.get("name", default_name)
    if not isinstance(name, str):
        raise AirframeError(f"{source}: key 'name' must be a string, got {name!r}")
    return Airframe(name=name, **values)


def load_airframe(name_or_path: str) -> Airframe:
    """A bundled airframe by name (``thesis``, ``realistic``, ...), any airframe ``.toml`` by path, or
    ``auto`` (``AUTO_BASE``'s numbers under the name ``auto``)."""
    if name_or_path == AUTO:
        return dataclasses.replace(load_airframe(AUTO_BASE), name=AUTO, speed_ki=AUTO_SPEED_KI)
    data, source, stem = read_airframe_file(name_or_path)
    return airframe_from_dict(data, source, stem)


__all__ = [
    "AIRFRAME_DIR",
    "AUTO",
    "COMPANION_KEYS",
    "LIMIT_KEYS",
    "SPEED_KEYS",
    "Airframe",
    "AirframeError",
    "airframe_from_dict",
    "airframe_path",
    "list_airframes",
    "load_airframe",
    "read_airframe_file",
]
