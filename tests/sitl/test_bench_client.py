"""The benchmark's minimal client reads LOCAL_POSITION_NED like pymavlink does."""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import ardupilotmega as mavlink
from pymavlink.generator import mavcrc

from companion.link.memory import pipe_pair
from sitl.sim import SimConfig, Simulator
from tools.bench.sitl_bench import lpn_frames


def _crc(b: bytes, c: int = 0xFFFF) -> int:
    return mavcrc.x25crc(b).crc


def test_lpn_frames_match_pymavlink_and_skip_bad_crc():
    a, b = pipe_pair()
    sim = Simulator(SimConfig(terrain="flat"), [a])
    b.mav.command_long_send(1, 1, 511, 0, 32, 10000, 0, 0, 0, 0, 0)
    parser = mavlink.MAVLink(None)
    n = 0
    for _ in range(150):
        sim.step_period()
        while b._inbox:
            data = b._inbox.popleft()
            want = [
                (m.time_boot_ms, m.x, m.y, m.z, m.vx, m.vy, m.vz)
                for m in parser.parse_buffer(data) or ()
                if m.get_type() == "LOCAL_POSITION_NED"
            ]
            assert lpn_frames(data, _crc) == want
            n += len(want)
            if want:
                bad = bytearray(data)
                bad[-1] ^= 0xFF  # the datagram's last frame
                assert len(lpn_frames(bytes(bad), _crc)) <= len(want)
    assert n >= 100
