"""TCP links: the companion as a client of a SITL serving ``tcpin:`` (as ArduPilot SITL serves on 5760),
as a server for a SITL connecting with ``tcp:``, and reconnecting after the server restarted."""

from __future__ import annotations

import socket
import sys
import time

import pytest

from tests.integration._procs import (
    SHORT,
    Procs,
    assert_mission_flown,
    companion_cmd,
    finish,
    free_port,
    sitl_cmd,
    wait_for,
)

pytestmark = [pytest.mark.integration, pytest.mark.loopback]


def _listening(port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(0.2)
        return s.connect_ex(("127.0.0.1", port)) == 0


def test_companion_connects_to_a_tcpin_sitl(tmp_path):
    port = free_port(socket.SOCK_STREAM)
    truth, log = tmp_path / "truth.mcap", tmp_path / "companion.mcap"
    with Procs(tmp_path) as procs:
        procs.start("sitl", sitl_cmd(SHORT, f"tcpin:127.0.0.1:{port}", truth))
        wait_for(lambda: _listening(port), 20, "the SITL's TCP server")
        comp = procs.start("companion", companion_cmd(SHORT, f"tcp:127.0.0.1:{port}", log))
        flown = finish(procs, comp, SHORT, truth, log)
    assert_mission_flown(flown, SHORT)


def test_sitl_connects_to_a_tcpin_companion(tmp_path):
    port = free_port(socket.SOCK_STREAM)
    truth, log = tmp_path / "truth.mcap", tmp_path / "companion.mcap"
    with Procs(tmp_path) as procs:
        comp = procs.start("companion", companion_cmd(SHORT, f"tcpin:127.0.0.1:{port}", log))
        wait_for(lambda: _listening(port) or comp.poll() is not None, 20, "the companion's TCP server")
        procs.start("sitl", sitl_cmd(SHORT, f"tcp:127.0.0.1:{port}", truth))
        flown = finish(procs, comp, SHORT, truth, log)
    assert_mission_flown(flown, SHORT)


def test_companion_reconnects_after_the_tcp_server_restarts(tmp_path):
    """SITL 1 (on the ground, real time) is killed while the companion is taking off; SITL 2 starts on the
    same port in the air: the companion reconnects, sees a rebooted autopilot, re-initialises and flies."""
    port = free_port(socket.SOCK_STREAM)
    truth, log = tmp_path / "truth2.mcap", tmp_path / "companion.mcap"
    with Procs(tmp_path) as procs:
        first = [sys.executable, "-m", "sitl", "--out", f"tcpin:127.0.0.1:{port}", "--duration", "120"]
        procs.start("sitl1", first)
        wait_for(lambda: _listening(port), 20, "SITL 1's TCP server")
        comp = procs.start("companion", companion_cmd(SHORT, f"tcp:127.0.0.1:{port}", log, lockstep=False))
        wait_for(lambda: "takeoff:" in procs.output("companion"), 30, "the companion to start its take-off")
        assert procs.stop("sitl1") is not None
        wait_for(lambda: "link_lost" in procs.output("companion"), 20, "the companion to see the link lost")
        time.sleep(1.0)
        procs.start("sitl2", sitl_cmd(SHORT, f"tcpin:127.0.0.1:{port}", truth, lockstep=False))
        flown = finish(procs, comp, SHORT, truth, log)
    out = flown.output
    # lost, reconnected (pymavlink's autoreconnect), the new autopilot's clock seen as a reboot, engaged
    assert out.index("link_lost") < out.index("autopilot reboot") < out.rindex("engaged"), out[-3000:]
    assert_mission_flown(flown, SHORT)
