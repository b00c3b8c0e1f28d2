"""Airframe parameter presets: frozen data loaded from TOML (``sitl/presets/*.toml``), one unit per line."""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, fields
from pathlib import Path

PRESET_DIR = Path(__file__).resolve().parent.parent / "presets"


class PresetError(ValueError):
    """A preset could not be found or its file is malformed (message names the key and the file)."""


@dataclass(frozen=True, slots=True)
class Preset:
    name: str
    mass_kg: float  # kg
    ixx: float  # kg m^2
    iyy: float  # kg m^2
    izz: float  # kg m^2
    g: float  # m/s^2
    thrust_min_n: float  # N, total thrust lower clamp
    thrust_max_n: float  # N, total thrust upper clamp
    torque_max_nm: float  # N m, each body torque clamped to +-torque_max_nm
    arm_length_m: float  # m, rotor centre to centre of gravity
    thrust_factor_b: float  # N s^2/rad^2, rotor thrust b Omega^2
    drag_factor_d: float  # N m s^2/rad^2, rotor reaction torque d Omega^2
    rotor_speed_max_rad_s: float  # rad/s
    motor_tau_s: float  # s, first-order motor lag time constant (0 = none)
    linear_drag_n_per_mps: float  # N/(m/s), force -k (v - wind) on each world axis
    tilt_max_rad: float  # rad, tilt limit the autopilot enforces on attitude targets
    physics_dt_s: float = 0.0025  # s, RK4 step

    @property
    def hover_thrust_n(self) -> float:
        return self.mass_kg * self.g

    @property
    def rotor_thrust_max_n(self) -> float:
        """Thrust of one rotor at its speed limit [N]."""
        return self.thrust_factor_b * self.rotor_speed_max_rad_s**2


_NUMERIC = [f.name for f in fields(Preset) if f.name != "name"]
_OPTIONAL = {"physics_dt_s"}
_POSITIVE = {
    "mass_kg",
    "ixx",
    "iyy",
    "izz",
    "g",
    "thrust_max_n",
    "arm_length_m",
    "thrust_factor_b",
    "drag_factor_d",
    "rotor_speed_max_rad_s",
    "tilt_max_rad",
    "physics_dt_s",
}


def list_presets() -> list[str]:
    """Names of the bundled presets (``sitl/presets/*.toml``)."""
    return sorted(p.stem for p in PRESET_DIR.glob("*.toml"))


def load_preset(name_or_path: str) -> Preset:
    """Load a bundled preset by name (``thesis``) or any ``.toml`` file by path."""
    path = Path(name_or_path)
    if path.suffix != ".toml":
        path = PRESET_DIR / f"{name_or_path}.toml"
        if not path.is_file():
            raise PresetError(
                f"unknown preset {name_or_path!r}; choose one of: {', '.join(list_presets())} "
                "or give a path to a .toml file"
            )
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise PresetError(f"preset file {path} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise PresetError(f"preset file {path}: invalid TOML: {exc}") from None
    return preset_from_dict(data, source=str(path), default_name=path.stem)


def preset_from_dict(data: dict, source: str = "<dict>", default_name: str = "custom") -> Preset:
    """Validate a mapping of preset keys (as in the TOML files) and build a Preset."""
    unknown = sorted(set(data) - set(_NUMERIC) - {"name"})
    if unknown:
        raise PresetError(f"{source}: unknown key {unknown[0]!r} (known: {', '.join(_NUMERIC)})")
    values: dict[str, float] = {}
    for key in _NUMERIC:
        if key not in data:
            if key in _OPTIONAL:
                continue
            raise PresetError(f"{source}: missing key {key!r}")
        v = data[key]
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise PresetError(f"{source}: key {key!r} must be a finite number, got {v!r}")
        if key in _POSITIVE and v <= 0:
            raise PresetError(f"{source}: key {key!r} must be > 0, got {v!r}")
        if v < 0:
            raise PresetError(f"{source}: key {key!r} must be >= 0, got {v!r}")
        values[key] = float(v)
    if values["thrust_min_n"] > values["thrust_max_n"]:
        raise PresetError(f"{source}: key 'thrust_min_n' exceeds 'thrust_max_n'")
    name = data.get("name", default_name)
    if not isinstance(name, str):
        raise PresetError(f"{source}: key 'name' must be a string, got {name!r}")
    return Preset(name=name, **values)
