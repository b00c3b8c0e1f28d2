"""Which telemetry message is due in which control period (SET_MESSAGE_INTERVAL semantics).

Rates are quantised to whole control periods (0.01 s -> at most 100 Hz); interval 0 restores the default,
-1 turns the stream off (MAV_CMD_SET_MESSAGE_INTERVAL).
"""

from __future__ import annotations

import math

from sitl.autopilot import protocol as P

HEARTBEAT, SYS_STATUS, ATTITUDE = P.MSG_HEARTBEAT, P.MSG_SYS_STATUS, P.MSG_ATTITUDE
LOCAL_POSITION_NED, GLOBAL_POSITION_INT = P.MSG_LOCAL_POSITION_NED, P.MSG_GLOBAL_POSITION_INT
ALTITUDE, EXTENDED_SYS_STATE, DISTANCE_SENSOR = (
    P.MSG_ALTITUDE,
    P.MSG_EXTENDED_SYS_STATE,
    P.MSG_DISTANCE_SENSOR,
)
SYSTEM_TIME, AUTOPILOT_VERSION, HOME_POSITION = (
    P.MSG_SYSTEM_TIME,
    P.MSG_AUTOPILOT_VERSION,
    P.MSG_HOME_POSITION,
)
RC_CHANNELS = P.MSG_RC_CHANNELS
# what REQUEST_MESSAGE may ask for (``sitl.autopilot.codec`` encodes each of them)
REQUESTABLE = frozenset(
    (
        HEARTBEAT,
        SYS_STATUS,
        SYSTEM_TIME,
        ATTITUDE,
        LOCAL_POSITION_NED,
        GLOBAL_POSITION_INT,
        ALTITUDE,
        EXTENDED_SYS_STATE,
        DISTANCE_SENSOR,
        AUTOPILOT_VERSION,
        HOME_POSITION,
        RC_CHANNELS,
    )
)

# REQUEST_DATA_STREAM (ArduPilot's legacy stream groups, GCS_MAVLink's all_stream_entries): MAV_DATA_STREAM
# id -> the messages of that group this emulator sends. EXTENDED_STATUS also carries POWER_STATUS, MEMINFO,
# GPS_RAW ...; EXTRA1 ATTITUDE (+ AHRS2, SIMSTATE); EXTRA3 DISTANCE_SENSOR and SYSTEM_TIME (+ AHRS, ...);
# RC_CHANNELS: RC_CHANNELS (+ SERVO_OUTPUT_RAW, RC_CHANNELS_RAW); RAW_SENSORS, RAW_CONTROLLER and EXTRA2
# (VFR_HUD) hold nothing emulated here.
# MAV_DATA_STREAM_ALL (0) sets every group (not the internal PARAMS/ADSB ones). ALTITUDE and
# EXTENDED_SYS_STATE are in no group.
DATA_STREAM_ALL = 0
DATA_STREAM_GROUPS: dict[int, tuple[int, ...]] = {
    1: (),  # RAW_SENSORS
    2: (SYS_STATUS,),  # EXTENDED_STATUS
    3: (RC_CHANNELS,),  # RC_CHANNELS
    4: (),  # RAW_CONTROLLER
    6: (GLOBAL_POSITION_INT, LOCAL_POSITION_NED),  # POSITION
    10: (ATTITUDE,),  # EXTRA1
    11: (),  # EXTRA2
    12: (DISTANCE_SENSOR, SYSTEM_TIME),  # EXTRA3
}

# ArduCopter 4.7 (GCS_MAVLink_Parameters: every SRn_/MAVn_ stream rate of a Copter build defaults to 0, on
# SERIAL0 and the telemetry ports alike): nothing but HEARTBEAT until a client asks.
UNASKED_RATES_HZ = {HEARTBEAT: 1.0}

DEFAULT_RATES_HZ = {
    HEARTBEAT: 1.0,
    ATTITUDE: 50.0,
    LOCAL_POSITION_NED: 50.0,
    GLOBAL_POSITION_INT: 10.0,
    ALTITUDE: 10.0,
    SYS_STATUS: 2.0,
    EXTENDED_SYS_STATE: 2.0,
}


class StreamSchedule:
    """Per-message interval in periods; ``due(k)`` lists the ids to send in period ``k``."""

    def __init__(
        self,
        period_s: float,
        rangefinder_rate_hz: float,
        more_defaults: dict[int, float] | None = None,
        unasked: bool = False,
    ):
        """``more_defaults``: the flavor's own default streams (message id -> Hz). ``unasked``: stream only
        HEARTBEAT until a client asks (ArduCopter's SRn_ defaults, all 0); ``more_defaults`` still apply."""
        self.period_s = period_s
        base = UNASKED_RATES_HZ if unasked else DEFAULT_RATES_HZ
        self.defaults = {**base, **(more_defaults or {})}
        self._rangefinder_hz = rangefinder_rate_hz
        if not unasked:
            self.defaults[DISTANCE_SENSOR] = rangefinder_rate_hz
        self._every: dict[int, int] = {}
        self._table: list[tuple[int, ...]] | None = None
        for mid, hz in self.defaults.items():
            if mid != DISTANCE_SENSOR:
                self._set_hz(mid, hz)
        # DISTANCE_SENSOR at its default rate goes out with every new reading rather than on a schedule.
        self.distance_per_reading = DISTANCE_SENSOR in self.defaults

    def _set_hz(self, mid: int, hz: float) -> None:
        if hz <= 0:
            self._every.pop(mid, None)
        else:
            self._every[mid] = max(1, round(1.0 / (hz * self.period_s)))
        self._table = None

    def set_default(self, mid: int, hz: float) -> None:
        """Change a message's default rate (and its current one, which was the default)."""
        self.defaults[mid] = hz
        self._set_hz(mid, hz)

    def set_interval(self, mid: int, interval_us: float) -> None:
        """MAV_CMD_SET_MESSAGE_INTERVAL: interval_us > 0 sets, 0 default, -1 off."""
        if interval_us == 0:
            self._set_hz(mid, self.defaults.get(mid, 0.0))
            if mid == DISTANCE_SENSOR:
                self.distance_per_reading = mid in self.defaults
        elif interval_us < 0:
            self._set_hz(mid, 0.0)
            if mid == DISTANCE_SENSOR:
                self.distance_per_reading = False
        else:
            self._set_hz(mid, 1e6 / interval_us)
            if mid == DISTANCE_SENSOR:
                self.distance_per_reading = False

    def set_data_stream(self, stream_id: int, hz: float) -> bool:
        """REQUEST_DATA_STREAM (ArduPilot GCS_MAVLINK::handle_request_data_stream): every message of the group
        (of every group for MAV_DATA_STREAM_ALL) at ``hz``; 0 stops them. False: an unknown stream id."""
        if stream_id == DATA_STREAM_ALL:
            mids = tuple(m for g in DATA_STREAM_GROUPS.values() for m in g)
        elif stream_id in DATA_STREAM_GROUPS:
            mids = DATA_STREAM_GROUPS[stream_id]
        else:
            return False
        for mid in mids:
            self.set_interval(mid, 1e6 / hz if hz > 0 else -1)
        return True

    def interval_us(self, mid: int) -> int:
        if mid == DISTANCE_SENSOR and self.distance_per_reading:
            return int(round(1e6 / self._rangefinder_hz))
        n = self._every.get(mid)
        return -1 if n is None else int(round(n * self.period_s * 1e6))

    def streaming(self, mid: int) -> bool:
        return mid in self._every or (mid == DISTANCE_SENSOR and self.distance_per_reading)

    def due(self, k: int) -> tuple[int, ...]:
        """Message ids due in period ``k`` (a precomputed table over the schedule's hyper-period)."""
        if self._table is None:
            self._build()
        if self._table:
            return self._table[k % len(self._table)]
        return tuple(m for m, n in self._every.items() if k % n == 0)

    def _build(self) -> None:
        span = 1
        for n in self._every.values():
            span = span * n // math.gcd(span, n)
            if span > 1000:  # odd intervals: plain modulo scan instead of a table
                self._table = []
                return
        self._table = [tuple(m for m, n in self._every.items() if k % n == 0) for k in range(span)]
