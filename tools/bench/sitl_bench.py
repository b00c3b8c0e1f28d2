"""SITL speed: simulated seconds per wall second (``python -m tools.bench sitl [--out PATH] [--seconds S]``).

Three numbers, written as JSON (default ``docs/bench/sitl.json``):
* ``udp_lockstep``: the SITL in lockstep over UDP loopback with a minimal scripted client in another process
  that answers every LOCAL_POSITION_NED (set to 100 Hz) with a SET_POSITION_TARGET_LOCAL_NED stamped with
  its time_boot_ms, in GUIDED flight at 40 m and 10 m/s (the client picks LOCAL_POSITION_NED out of the
  datagram by hand, CRC-checked, and packs its answer with ``sitl.autopilot.codec.Frame``: it is the SITL
  that is measured, not pymavlink's parser);
* ``pipe``: the same flight in one process over the in-memory pipe (client parsing included);
* ``physics``: the planar model's RK4 steps per second alone (and the autopilot inner loop + physics).
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import socket
import struct
import sys
import time

from tools.bench import machine_info, write_result

os.environ.setdefault("MAVLINK20", "1")

DEFAULT_OUT = "docs/bench/sitl.json"


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


_LPN = 32  # LOCAL_POSITION_NED
_LPN_ST = struct.Struct("<Iffffff")


def lpn_frames(data: bytes, crc):
    """The LOCAL_POSITION_NED payloads (time_boot_ms, x, y, z, vx, vy, vz) of one datagram of MAVLink 2
    frames, CRC-checked, without pymavlink's byte-wise parser (the minimal client's only parsing)."""
    out = []
    i, n = 0, len(data)
    while i + 12 <= n and data[i] == 0xFD:
        plen = data[i + 1]
        end = i + 12 + plen + (13 if data[i + 2] & 1 else 0)
        if data[i + 7] == _LPN and data[i + 8] == 0 and data[i + 9] == 0:
            body = data[i + 1 : i + 10 + plen]
            if crc(body + b"\xb9") == data[i + 10 + plen] | (data[i + 11 + plen] << 8):  # crc_extra 185
                out.append(_LPN_ST.unpack((data[i + 10 : i + 10 + plen] + bytes(28))[:28]))
        i = end
    return out


def _client_script(m, sim_seconds: float, now) -> None:
    """Take off to 40 m in GUIDED, then answer each LOCAL_POSITION_NED with a 10 m/s posvel setpoint."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink
    from pymavlink.generator import mavcrc

    from sitl.autopilot.codec import Frame

    m.wait_heartbeat(timeout=10)
    mav = m.mav

    def ack(cmd):
        while True:
            msg = m.recv_match(type="COMMAND_ACK", blocking=True, timeout=5)
            if msg is None or msg.command == cmd:
                return msg

    mav.command_long_send(1, 1, 511, 0, 32, 10000, 0, 0, 0, 0, 0)
    ack(511)
    while True:
        msg = m.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=5)
        if msg.time_boot_ms > 1100:
            break
    for cmd, p in ((176, (1, 4)), (400, (1, 0)), (22, (0, 0, 0, 0, 0, 0, 40))):
        mav.command_long_send(1, 1, cmd, 0, *(list(p) + [0] * (7 - len(p))))
        ack(cmd)
    # Cruise: read datagrams straight from the socket, pick out LOCAL_POSITION_NED by hand and answer each
    # with a hand-packed SET_POSITION_TARGET_LOCAL_NED (Frame: byte-for-byte pymavlink's encoding) stamped
    # with the answered time_boot_ms (the lockstep answer). Until 39 m nothing is sent: the SITL free-runs.
    crc = mavcrc.mcrf4xx if mavcrc.mcrf4xx is not None else (lambda b, c=0xFFFF: mavcrc.x25crc(b).crc)
    sp = Frame(mavlink.MAVLink_set_position_target_local_ned_message, mav.srcSystem, mav.srcComponent)
    t_start = w_start = None
    sock, addr = m.port, None
    sock.setblocking(True)
    sock.settimeout(5.0)
    seq = 0
    while True:
        data, addr = sock.recvfrom(65535)
        for ms, x, _y, z, _vx, _vy, _vz in lpn_frames(data, crc):
            t = ms / 1000.0
            if -z < 39.0 and t_start is None:
                continue
            if t_start is None:
                t_start, w_start = t, now()
            # wire order: time, x y z, vx vy vz, afx afy afz, yaw, yaw_rate, type_mask, target sys/comp, frame
            seq = (seq + 1) & 0xFF
            sock.sendto(sp.pack(seq, ms, x + 0.1, 0, -40.0, 10.0, 0, 0, 0, 0, 0, 0, 0, 0x0DC0, 1, 1, 1), addr)
            if t - t_start >= sim_seconds:
                return t - t_start, now() - w_start


def _udp_client_proc(port: int, sim_seconds: float, q) -> None:
    from pymavlink import mavutil

    m = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190)
    q.put(_client_script(m, sim_seconds, time.perf_counter))
    m.close()


def _every(n: int, check):
    """A stop() callback that runs the (costly: a syscall) check only every ``n`` periods."""
    count = [0]

    def stop() -> bool:
        count[0] += 1
        return count[0] % n == 0 and check()

    return stop


def bench_udp_lockstep(sim_seconds: float, profile: str | None = None) -> dict:
    from sitl.sim import SimConfig, open_simulator

    port = _free_port()
    q = mp.get_context("spawn").Queue()
    proc = mp.get_context("spawn").Process(target=_udp_client_proc, args=(port, sim_seconds, q), daemon=True)
    proc.start()
    time.sleep(0.5)  # the client binds first (udpin)
    sim = open_simulator(SimConfig(out=(f"udpout:127.0.0.1:{port}",), terrain="flat", lockstep=True))
    prof = None
    if profile:
        import cProfile

        prof = cProfile.Profile()
        prof.enable()
    try:
        sim.run(stop=_every(100, lambda: not proc.is_alive() or not q.empty()))
    finally:
        if prof is not None:
            prof.disable()
            prof.dump_stats(profile)
        sim.close()
    sim_s, wall_s = q.get(timeout=10)
    proc.join(timeout=5)
    return {
        "sim_s": round(sim_s, 3),
        "wall_s": round(wall_s, 3),
        "speedup": round(sim_s / wall_s, 1),
        "lockstep_timeouts": sim.stats["lockstep_timeouts"],
    }


def bench_pipe(sim_seconds: float) -> dict:
    from companion.link.memory import pipe_pair
    from sitl.sim import SimConfig, Simulator

    a, b = pipe_pair()
    sim = Simulator(SimConfig(terrain="flat"), [a])
    c = b.mav
    # Scripted like the UDP client, but the client is called between periods.
    for _ in range(110):
        sim.step_period()
        while b.recv_msg() is not None:
            pass
    for cmd, p in ((511, (32, 10000)), (176, (1, 4)), (400, (1, 0)), (22, (0, 0, 0, 0, 0, 0, 40))):
        c.command_long_send(1, 1, cmd, 0, *(list(p) + [0] * (7 - len(p))))
    while sim.truth.alt < 39.0:
        sim.step_period()
        while b.recv_msg() is not None:
            pass
    n = int(round(sim_seconds / 0.01))
    w0 = time.perf_counter()
    for _ in range(n):
        sim.step_period()
        while (m := b.recv_msg()) is not None:
            if m.get_type() == "LOCAL_POSITION_NED":
                c.set_position_target_local_ned_send(
                    m.time_boot_ms, 1, 1, 1, 0x0DC0, m.x + 0.1, 0, -40.0, 10.0, 0, 0, 0, 0, 0, 0, 0
                )
    wall = time.perf_counter() - w0
    return {
        "sim_s": sim_seconds,
        "wall_s": round(wall, 3),
        "speedup": round(sim_seconds / wall, 1),
        "vx_end": round(sim.truth.vx, 2),
    }


def bench_physics(steps: int) -> dict:
    from sitl.autopilot import ARDUPILOT, Autopilot, AutopilotConfig
    from sitl.dynamics import load_preset, make_model

    p = load_preset("thesis")
    model = make_model("planar", p, x=0.0, alt=40.0)
    dt = p.physics_dt_s
    w0 = time.perf_counter()
    for _ in range(steps):
        model.step(dt, 9.8, 0.0, 0.0, 0.0)
    phys = steps / (time.perf_counter() - w0)
    ap = Autopilot(ARDUPILOT, p, AutopilotConfig(ekf_delay_s=0.0))
    ap.armed, ap.landed = True, False
    ap._hold_alt = 40.0
    ap.mode = ARDUPILOT.mode("GUIDED")
    w0 = time.perf_counter()
    t = 0.0
    for k in range(steps):
        if k % 4 == 0:
            u, _ = ap.update(t, 4 * dt, model.truth, False)
        tr, tp, ty = ap.attitude(dt, model.truth)
        model.step(dt, u, tr, tp, ty)
        t += dt
    loop = steps / (time.perf_counter() - w0)
    return {
        "planar_steps_per_s": round(phys),
        "autopilot_plus_planar_steps_per_s": round(loop),
        "planar_realtime_x": round(phys * dt, 1),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.bench sitl", description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=DEFAULT_OUT, help="JSON output path")
    ap.add_argument("--seconds", type=float, default=60.0, help="simulated seconds of cruise per flight")
    ap.add_argument("--profile", metavar="PATH", help="write a cProfile of the SITL side of the UDP run")
    args = ap.parse_args(argv)
    result = {
        "machine": machine_info(),
        "udp_lockstep": bench_udp_lockstep(args.seconds, args.profile),
        "pipe": bench_pipe(args.seconds),
        "physics": bench_physics(40000),
        "target_udp_lockstep_speedup": 50.0,
    }
    return write_result(args.out, result)


if __name__ == "__main__":
    sys.exit(main())
