"""Inbound MAVLink -> stage messages: the ONLY place inbound MAVLink units are converted.

``Ingest.decode(msg)`` turns ``DISTANCE_SENSOR`` (cm, ms, quaternion/orientation enum),
``ATTITUDE`` and ``LOCAL_POSITION_NED`` into :class:`~companion.messages.RangeSample`,
:class:`~companion.messages.Attitude` and :class:`~companion.messages.Position` (m, s, rad,
beam as a unit FRD vector), and rejects what must not reach the pipeline, counting why.
"""

from companion.ingest.decode import (
    ENUM_ORIENTATIONS,
    MISMATCH_CHOICES,
    TILT_TOLERANCE_DEG,
    Ingest,
    IngestConfig,
    beam_angles,
    beam_from_quaternion,
    orientation_mismatch,
    tilt_quaternion,
)

__all__ = [
    "ENUM_ORIENTATIONS",
    "MISMATCH_CHOICES",
    "TILT_TOLERANCE_DEG",
    "Ingest",
    "IngestConfig",
    "beam_angles",
    "beam_from_quaternion",
    "orientation_mismatch",
    "tilt_quaternion",
]
