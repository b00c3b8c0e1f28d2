"""Calibration in flight: the vehicle model the stages fly, from the autopilot and from the vehicle.

The mission's :class:`~companion.mission.Calibrate` (what the autopilot's parameters said) becomes a model
(:func:`companion.control.calibration.calibrate`) that rebuilds the stages; without a hover parameter,
attitude mode measures the hover throttle in the first seconds of steady flight
(:class:`~companion.control.calibration.HoverEstimator`) and rebuilds the controller with it. Each is a
/calibration record (every number and its source, ``n_from``: from which inbound message it applies) and
STATUSTEXT lines (``say``); replay applies the recorded rows where the recording applied them.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

from companion.config import AUTHORITY_MARGIN, CompanionConfig
from companion.control.base import VehicleParams
from companion.control.calibration import Calibration, HoverEstimator, calibrate
from companion.messages import Command, CommandMode
from companion.mission import Calibrate
from companion.pipeline import Pipeline, VehicleState
from companion.telemetry import Telemetry


class Calibrator:
    def __init__(
        self,
        cfg: CompanionConfig,
        pipeline: Pipeline,
        telemetry: Telemetry,
        say: Callable[[str], None],
        now: Callable[[], float],
        n_in: Callable[[], int],
    ):
        """``say(text)``: an event and STATUSTEXT from source "calibration"; ``now()``: autopilot s;
        ``n_in()``: inbound messages handled so far."""
        self.cfg, self.pipeline, self.telemetry = cfg, pipeline, telemetry
        self._say, self._now, self._n_in = say, now, n_in
        self.calibration: Calibration | None = None  # the newest (None: the airframe file's model)
        self._read: Calibrate | None = None  # what the autopilot reported, for a measured hover
        self._hover: HoverEstimator | None = None  # measuring hover (no hover parameter was read)

    @property
    def attitude(self) -> bool:
        return self.cfg.controller.mode == CommandMode.ATTITUDE

    def apply(self, read: Calibrate, measured_hover: float | None = None) -> None:
        """The model from ``read`` (and a hover measured in flight): the stages rebuilt with it, every number
        and its source in /calibration, what came from where said. Without a hover parameter (attitude
        mode) the hover is measured in steady flight."""
        cal = calibrate(
            self.cfg.vehicle, read.params, read.flavor, measured_hover, climb_limits=not self.attitude
        )
        measured = measured_hover is not None
        if not measured:
            self._hover = None  # a new autopilot (reboot): measured again only if it has no hover either
        n_from = self._n_in() + (1 if measured else 0)  # measured: after this cycle
        v = cal.vehicle
        if read.band_note:  # a band narrowed to the hold time: the plan keeps the feedback its margin
            v = dataclasses.replace(
                v, max_vert_accel_mps2=min(v.max_vert_accel_mps2, min(read.band) / AUTHORITY_MARGIN)
            )
            cal = dataclasses.replace(cal, vehicle=v)
        self.calibration, self._read = cal, read
        self.pipeline.set_vehicle(v, band=read.band, controller_only=measured)
        self.telemetry.calibration(
            self._now(),
            {
                "n_from": n_from,
                "kind": "measured" if measured else "parameters",
                "flavor": read.flavor,
                "vehicle": dataclasses.asdict(v),
                "sources": dict(cal.sources),
                "params": dict(read.params),
                "unread": dict(read.unread),
                "measured_hover": measured_hover,
                "band_mps2": list(read.band),
                "notes": list(cal.notes) + ([read.band_note] if read.band_note else []),
            },
        )
        for name, why in () if measured else read.unread.items():
            self._say(f"calibration: {name} not read ({why}): from the airframe file")
        for note in cal.notes if measured else (*cal.notes, read.band_note):
            if note:
                self._say(f"calibration: {note}")
        hover_from_file = dict(cal.sources).get("thrust_max_n", "").startswith("airframe")
        if self.attitude and not measured and hover_from_file:
            self._hover = HoverEstimator()
            self._say(
                "calibration: no hover parameter: measuring hover in the first seconds of steady flight"
            )

    def apply_recorded(self, row: dict) -> None:
        """Replay: the recorded calibration, where the recording applied it."""
        band = tuple(row["band_mps2"]) if row.get("band_mps2") else None
        vehicle = VehicleParams(**row["vehicle"])
        self.pipeline.set_vehicle(vehicle, band=band, controller_only=row.get("kind") == "measured")
        self.telemetry.calibration(self._now(), dict(row))

    def after_cycle(self, t: float, cmd: Command, vs: VehicleState) -> None:
        """While measuring hover: one flown attitude cycle; once measured, the controller is rebuilt."""
        if self._hover is None or cmd.mode != CommandMode.ATTITUDE:
            return
        throttle = float(cmd.thrust_n) / self.pipeline.vehicle.thrust_max_n
        hover = self._hover.update(t, throttle, vs.pitch, vs.vz_up)
        if hover is not None:  # from the next cycle on, with the measured thrust model
            self._hover = None
            self.apply(self._read, measured_hover=hover)


__all__ = ["Calibrator"]
