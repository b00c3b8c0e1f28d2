"""A pymavlink client flies the SITL over UDP loopback (lockstep: it answers each LOCAL_POSITION_NED)."""

from __future__ import annotations

import os
import socket
import threading

os.environ.setdefault("MAVLINK20", "1")

import pytest
from pymavlink import mavutil

from sitl.sim import SimConfig, open_simulator

pytestmark = pytest.mark.loopback


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Client:
    def __init__(self, port: int):
        self.m = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{port}", source_system=255, source_component=190
        )
        self.t = 0.0
        self.lpn = None
        self.texts: list[str] = []
        self.answer = self.heartbeat

    def heartbeat(self):
        # 1 Hz, like a GCS: lockstep waits for setpoints, so a heartbeat every period would only make the
        # SITL resume waiting (and time out) after each one.
        if self.lpn.time_boot_ms % 1000 < 10:
            self.m.mav.heartbeat_send(6, 8, 0, 0, 4)

    def pump(self, until, timeout_sim=120.0):
        """Read messages, answering each LOCAL_POSITION_NED, until ``until(msg)`` is true."""
        t_end = self.t + timeout_sim
        while self.t < t_end:
            msg = self.m.recv_match(blocking=True, timeout=2.0)
            assert msg is not None, "SITL went silent"
            typ = msg.get_type()
            if hasattr(msg, "time_boot_ms"):
                self.t = msg.time_boot_ms / 1000.0
            if typ == "STATUSTEXT":
                self.texts.append(msg.text)
            if typ == "LOCAL_POSITION_NED":
                self.lpn = msg
                self.answer()
            if until(msg):
                return msg
        raise AssertionError(f"condition not met by t={self.t:.1f} s")

    def command(self, command, *p):
        p = list(p) + [0.0] * (7 - len(p))
        self.m.mav.command_long_send(1, 0, command, 0, *p)  # target_component 0, as wait_heartbeat leaves it
        return self.pump(lambda m: m.get_type() == "COMMAND_ACK" and m.command == command, 5.0)


def test_client_flies_guided_over_udp_lockstep():
    port = _free_port()
    client = Client(port)
    cfg = SimConfig(
        out=(f"udpout:127.0.0.1:{port}",),
        terrain="flat",
        noise="none",
        lockstep=True,
        lockstep_timeout_s=0.05,
    )
    sim = open_simulator(cfg)
    stop = threading.Event()
    th = threading.Thread(target=sim.run, kwargs={"stop": stop.is_set}, daemon=True)
    th.start()
    try:
        c = client
        hb = c.m.wait_heartbeat(timeout=5)
        assert hb is not None and (hb.type, hb.autopilot) == (2, 3)
        assert c.command(511, 32, 10000).result == 0  # LOCAL_POSITION_NED at 100 Hz: one answer per period
        assert c.command(22, 0, 0, 0, 0, 0, 0, 40).result == 4  # takeoff while disarmed: FAILED
        c.pump(lambda m: c.t > 1.2)
        assert c.command(176, 1, 4).result == 0
        assert c.command(400, 1).result == 0
        assert c.command(22, 0, 0, 0, 0, 0, 0, 40).result == 0
        c.pump(lambda m: m.get_type() == "LOCAL_POSITION_NED" and -m.z > 39.7, 40.0)

        def posvel():
            x = c.lpn.x + 0.05
            c.m.mav.set_position_target_local_ned_send(  # stamped with the LPN it answers (lockstep)
                c.lpn.time_boot_ms, 1, 1, 1, 0x0DC0, x, 0, -45.0, 5.0, 0, 0, 0, 0, 0, 0, 0
            )

        c.answer = posvel
        t0 = c.t
        c.pump(lambda m: c.t > t0 + 8.0)
        assert -c.lpn.z == pytest.approx(45.0, abs=1.0)
        assert c.lpn.vx == pytest.approx(5.0, abs=0.5)

        def stop_msg():
            c.m.mav.set_position_target_local_ned_send(
                c.lpn.time_boot_ms, 1, 1, 1, 0x0DF3, 0, 0, -45.0, 5.0, 0, 0, 0, 0, 0, 0, 0
            )

        c.answer = stop_msg
        t0 = c.t
        c.pump(lambda m: c.t > t0 + 6.0)
        assert abs(c.lpn.vx) < 0.3  # 0x0DF3 means "stop" on ArduPilot

        def vel():
            ms = c.lpn.time_boot_ms
            c.m.mav.set_position_target_local_ned_send(ms, 1, 1, 1, 0x0DC7, 0, 0, 0, 4.0, 0, 0, 0, 0, 0, 0, 0)

        c.answer = vel
        t0 = c.t
        c.pump(lambda m: c.t > t0 + 5.0)
        assert c.lpn.vx == pytest.approx(4.0, abs=0.4)
        c.answer = c.heartbeat  # the velocity stream stops
        t0 = c.t
        c.pump(lambda m: c.t > t0 + 2.5)
        assert c.lpn.vx == pytest.approx(4.0, abs=0.4)  # still within GUID_TIMEOUT
        c.pump(lambda m: c.t > t0 + 9.0)
        assert abs(c.lpn.vx) < 0.3
        assert any("timeout" in t for t in c.texts)
        assert sim.stats["malformed_messages"] == 0
    finally:
        stop.set()
        th.join(timeout=5)
        sim.close()
        client.m.close()
