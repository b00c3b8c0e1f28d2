"""Stream requests: REQUEST_DATA_STREAM's groups (ArduPilot; PX4 ignores it) and ArduCopter's quiet start."""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl.autopilot import streams as S
from sitl.sim import SimConfig, Simulator

OURS = (
    S.SYS_STATUS, S.GLOBAL_POSITION_INT, S.LOCAL_POSITION_NED, S.ATTITUDE, S.DISTANCE_SENSOR, S.SYSTEM_TIME,
)  # fmt: skip


def _sim(flavor: str = "ardupilot", **kw) -> Simulator:
    return Simulator(SimConfig(flavor=flavor, terrain="flat", **kw), [])


def _request(sim: Simulator, stream_id: int, hz: int, start_stop: int = 1) -> None:
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    msg = mav.request_data_stream_encode(1, 1, stream_id, hz, start_stop)
    assert sim.codec.handle(msg, 1.0)


def _rates(sim: Simulator) -> dict[int, float]:
    """Hz of each message, counted over one simulated second of the schedule (100 periods)."""
    sched = sim.autopilot.streams
    n = round(1.0 / sched.period_s)
    return {mid: sum(mid in sched.due(k) for k in range(n)) for mid in OURS}


def test_data_stream_all_sets_every_group_at_mavproxys_4hz():
    sim = _sim()
    _request(sim, mavlink.MAV_DATA_STREAM_ALL, 4)  # what MAVProxy's --streamrate 4 sends
    rates = _rates(sim)
    for mid in OURS:
        assert sim.autopilot.streams.interval_us(mid) == 250_000, mid
        assert rates[mid] == 4, mid
    # ALTITUDE and EXTENDED_SYS_STATE belong to no group: left at their own rates
    assert sim.autopilot.streams.interval_us(S.ALTITUDE) == 100_000


def test_data_stream_groups_are_ardupilots():
    sim = _sim()
    _request(sim, mavlink.MAV_DATA_STREAM_POSITION, 5)
    s = sim.autopilot.streams
    assert s.interval_us(S.GLOBAL_POSITION_INT) == s.interval_us(S.LOCAL_POSITION_NED) == 200_000
    assert s.interval_us(S.ATTITUDE) == 20_000  # untouched (EXTRA1)
    _request(sim, mavlink.MAV_DATA_STREAM_EXTRA1, 25)
    assert s.interval_us(S.ATTITUDE) == 40_000
    _request(sim, mavlink.MAV_DATA_STREAM_EXTENDED_STATUS, 1)
    assert s.interval_us(S.SYS_STATUS) == 1_000_000
    _request(sim, mavlink.MAV_DATA_STREAM_EXTRA3, 2)
    assert s.interval_us(S.DISTANCE_SENSOR) == s.interval_us(S.SYSTEM_TIME) == 500_000
    assert not s.distance_per_reading


def test_data_stream_stop_and_rate_zero_turn_the_group_off():
    sim = _sim()
    s = sim.autopilot.streams
    _request(sim, mavlink.MAV_DATA_STREAM_POSITION, 10, start_stop=0)
    assert not s.streaming(S.LOCAL_POSITION_NED) and not s.streaming(S.GLOBAL_POSITION_INT)
    _request(sim, mavlink.MAV_DATA_STREAM_EXTRA1, 0)
    assert not s.streaming(S.ATTITUDE)
    assert _rates(sim)[S.ATTITUDE] == 0
    _request(sim, mavlink.MAV_DATA_STREAM_EXTRA1, 10, start_stop=2)  # neither start nor stop: ignored
    assert not s.streaming(S.ATTITUDE)


def test_px4_ignores_request_data_stream():
    sim = _sim("px4")
    s = sim.autopilot.streams
    before = {mid: s.interval_us(mid) for mid in OURS}
    _request(sim, mavlink.MAV_DATA_STREAM_ALL, 1)
    _request(sim, mavlink.MAV_DATA_STREAM_POSITION, 0, start_stop=0)
    assert {mid: s.interval_us(mid) for mid in OURS} == before
    assert s.streaming(S.LOCAL_POSITION_NED)


def test_quiet_start_streams_only_heartbeat_until_asked():
    sim = _sim(streams_until_asked=True)
    s = sim.autopilot.streams
    sent = {m for k in range(200) for m in s.due(k)}
    assert sent == {S.HEARTBEAT}
    assert not s.streaming(S.DISTANCE_SENSOR)
    # a companion's SET_MESSAGE_INTERVAL starts one message; interval 0 restores the default: off
    s.set_interval(S.ATTITUDE, 10_000)
    assert _rates(sim)[S.ATTITUDE] == 100
    s.set_interval(S.ATTITUDE, 0)
    assert not s.streaming(S.ATTITUDE)
    s.set_interval(S.DISTANCE_SENSOR, 0)
    assert not s.streaming(S.DISTANCE_SENSOR)
    _request(sim, mavlink.MAV_DATA_STREAM_ALL, 4)
    assert _rates(sim)[S.SYS_STATUS] == 4 and _rates(sim)[S.LOCAL_POSITION_NED] == 4


def test_quiet_start_is_ardupilots_only():
    px4 = _sim("px4", streams_until_asked=True).autopilot.streams
    assert px4.streaming(S.ATTITUDE) and px4.streaming(S.DISTANCE_SENSOR)  # PX4 streams on its own


def _bytes_per_s(sim: Simulator) -> int:
    """Bytes the ArduPilot flavor sends unasked in one simulated second (a reading every period)."""
    from sitl.dynamics.truth import VehicleTruth
    from sitl.rangefinder import Reading

    tr = VehicleTruth(x=1, y=0, alt=40, vx=10, vy=0, vz_up=0, roll=0, pitch=0.1, yaw=0, roll_rate=0,
                      pitch_rate=0, yaw_rate=0, thrust_n=20)  # fmt: skip
    s, total = sim.autopilot.streams, 0
    for k in range(round(1.0 / s.period_s)):
        t = k * s.period_s
        rd = Reading(t=t, distance_m=40.0, true_m=40.0, dropout=False, spike=False)
        mids = [*s.due(k), *((S.DISTANCE_SENSOR,) if s.distance_per_reading else ())]
        total += sum(len(sim.codec.encode(mid, t, tr, rd)) for mid in mids)
    return total


def test_the_quiet_start_fits_a_57600_baud_link_the_emulators_defaults_do_not():
    capacity = 57600 // 10  # B/s: 8N1 framing, 10 bits a byte
    assert _bytes_per_s(_sim()) > 1.5 * capacity  # 8815 B/s before any request arrives
    assert _bytes_per_s(_sim(streams_until_asked=True)) < 0.01 * capacity  # one HEARTBEAT a second


def test_the_cli_option_reaches_the_simulator():
    from sitl.cli import build_parser, config_from_args

    assert config_from_args(build_parser().parse_args(["--streams-until-asked"])).streams_until_asked
    assert not config_from_args(build_parser().parse_args([])).streams_until_asked


@pytest.mark.loopback
def test_the_companion_flies_a_quiet_ardupilot_by_requesting_its_own_streams(tmp_path):
    """Against an ArduCopter-like start (nothing but HEARTBEAT until asked) the companion's own
    SET_MESSAGE_INTERVAL requests are what it flies on."""
    from companion.log.reader import read_json_topic
    from sitl.autopilot.streams import StreamSchedule
    from tools.fly import Scenario, fly

    def quiet(sim):
        ap = sim.autopilot
        ap.streams = StreamSchedule(ap.cfg.period_s, ap.cfg.rangefinder_rate_hz, unasked=True)

    scn = Scenario(mode="position", distance_m=30.0, log_messages=True)
    res = fly(scn, out_dir=tmp_path, sim_setup=quiet)
    assert res.status.startswith("done: holding"), res.status
    assert res.metrics["distance_m"] >= 0.95 * scn.distance_m and not res.metrics["crash"], res.metrics
    seen = [r["type"] for r in read_json_topic(res.companion_log, "/mavlink/in")]
    first = min(seen.index(t) for t in ("ATTITUDE", "LOCAL_POSITION_NED", "DISTANCE_SENSOR"))
    assert set(seen[:first]) <= {"HEARTBEAT", "COMMAND_ACK", "STATUSTEXT", "PARAM_VALUE", "TIMESYNC"}, set(
        seen[:first]
    )
    assert "SYS_STATUS" not in seen and "GLOBAL_POSITION_INT" not in seen  # never asked for
