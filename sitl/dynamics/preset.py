"""Airframe parameter presets: frozen data loaded from TOML (``sitl/presets/*.toml``), one unit per line.

The same files are the companion's airframes (``companion.airframe``, ``companion run --airframe``): the
file reading is shared; the comfort limits (``LIMIT_KEYS``) are the companion's and the physics ignores them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from companion.airframe import AIRFRAME_DIR, COMPANION_KEYS, AirframeError, list_airframes, read_airframe_file

PRESET_DIR = AIRFRAME_DIR


class PresetError(AirframeError):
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
    # 1/s, the autopilot's angle stiffness (ArduCopter ATC_ANG_PIT_P: the angle error's correction rate); 0 =
    # the thesis's derivative-only attitude law, which never corrects an angle offset it did not command
    angle_p_per_s: float = 0.0

    @property
    def hover_thrust_n(self) -> float:
        return self.mass_kg * self.g

    def cruise_trim(self, vx: float) -> tuple[float, float]:
        """(pitch rad, thrust N) that hold ``vx`` level in still air against the linear drag: the forward
        component of the thrust balances ``k vx`` and the vertical one the weight (no drag: (0, m g))."""
        drag = self.linear_drag_n_per_mps * vx
        w = self.mass_kg * self.g
        return -math.atan2(drag, w), math.hypot(drag, w)

    @property
    def rotor_thrust_max_n(self) -> float:
        """Thrust of one rotor at its speed limit [N]."""
        return self.thrust_factor_b * self.rotor_speed_max_rad_s**2


_NUMERIC = [f.name for f in fields(Preset) if f.name != "name"]
_OPTIONAL = {"physics_dt_s", "angle_p_per_s"}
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
    return list_airframes()


def load_preset(name_or_path: str) -> Preset:
    """Load a bundled preset by name (``thesis``) or any ``.toml`` file by path."""
    try:
        data, source, stem = read_airframe_file(name_or_path, kind="preset")
    except AirframeError as e:
        raise PresetError(str(e)) from None
    return preset_from_dict(data, source=source, default_name=stem)


def preset_from_dict(data: dict, source: str = "<dict>", default_name: str = "custom") -> Preset:
    """Validate a mapping of preset keys (as in the TOML files) and build a Preset; the companion's comfort
    limits and speed gains (``COMPANION_KEYS``) may be present and are not the physics' business."""
    unknown = sorted(set(data) - set(_NUMERIC) - {"name", *COMPANION_KEYS})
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
