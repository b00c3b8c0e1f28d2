"""sitl.jsonsim: the servo packet and state line of ArduPilot's JSON backend, the motors, the IMU, the
ground, the frame bookkeeping over UDP and the command line."""

import json
import math
import socket
import struct
import subprocess
import sys
import threading
from dataclasses import replace
from pathlib import Path

import pytest

from companion.log.reader import read_json_topic
from sitl import jsonsim as J
from sitl.dynamics import load_preset, wrench
from sitl.rangefinder import RangefinderConfig
from sitl.truthlog import FIELDS

ROOT = Path(__file__).resolve().parents[2]
REALISTIC = load_preset("realistic")
THESIS = load_preset("thesis")
MOTORS = J.Motors()
# The first packet ArduCopter 4.7 (--model JSON, -I 15) sent, disarmed: magic 18458, 1200 Hz, frame 0,
# sixteen 1000 us outputs (recorded on UDP 9152)
RECORDED = bytes.fromhex("1a48b004" + "00000000" + "e803" * 16)


def packet(pwm, rate=800, count=0, magic=J.MAGIC_16) -> bytes:
    n = J.CHANNELS[magic]
    pwm = list(pwm) + [1000] * (n - len(pwm))
    return struct.pack(f"<HHI{n}H", magic, rate, count, *pwm)


def quad(front=1000, right=1000, rear=1000, left=1000) -> tuple:
    """Servo outputs 1-4 of ArduPilot's plus quad: 1 right, 2 left, 3 front, 4 rear."""
    return (right, left, front, rear)


def sscanf_vector(line: str, key: str, n: int = 3) -> list[float]:
    """What SIM_JSON.cpp's parser does with a vector: strstr the key, skip `key":`, sscanf "[%f, %f, %f]"
    (a ',' must follow each number; no space is allowed between the colon and the '[')."""
    p = line.index(f'"{key}"') + len(key) + 3
    assert line[p] == "[", f"{key}: '[' must follow the colon directly, got {line[p - 1 : p + 5]!r}"
    end = line.index("]", p)
    return [float(v) for v in line[p + 1 : end].split(",")][:n]


# --- the servo packet --------------------------------------------------------------------------------------


def test_recorded_servo_packet_decodes_to_its_pwm():
    pkt = J.decode_servos(RECORDED)
    assert (pkt.frame_rate, pkt.frame_count, pkt.pwm) == (1200, 0, (1000,) * 16)


def test_constructed_16_and_32_channel_packets():
    pwm = [1100 + 10 * i for i in range(16)]
    pkt = J.decode_servos(packet(pwm, rate=800, count=123456))
    assert (pkt.frame_rate, pkt.frame_count, pkt.pwm) == (800, 123456, tuple(pwm))
    pwm32 = [1000 + 30 * i for i in range(32)]
    pkt = J.decode_servos(packet(pwm32, count=7, magic=J.MAGIC_32))
    assert len(RECORDED) == 40 and len(packet(pwm32, magic=J.MAGIC_32)) == 72
    assert pkt.pwm == tuple(pwm32) and pkt.frame_count == 7


@pytest.mark.parametrize(
    ("data", "why"),
    [
        (b"\x1a\x48\x20", "3 bytes is shorter than its 8-byte header"),
        (struct.pack("<HHI16H", 1234, 800, 0, *[1000] * 16), "magic 1234: expected 18458 (16 channels)"),
        (RECORDED[:-2], "magic 18458 has 38 bytes, not 40"),
        (packet([1000] * 32, magic=J.MAGIC_32)[:40], "magic 29569 has 40 bytes, not 72"),
        (packet([1000], rate=0), "frame_rate is 0 Hz"),
    ],
)
def test_malformed_packets_say_what_is_wrong(data, why):
    with pytest.raises(J.JsonSimError, match=why.replace("(", r"\(").replace(")", r"\)")):
        J.decode_servos(data)


# --- motors: PWM -> thrust, servo -> rotor ---------------------------------------------------------------


def test_thrust_curve_is_the_inverse_of_arducopters_thrust_linearisation():
    # AP_Motors' Thrust_Linearization::thrust_to_actuator (no battery scaling): the actuator (0..1 of the
    # PWM range) ArduCopter outputs for a thrust demand; our motor must give that thrust back
    e, lo, hi = MOTORS.expo, MOTORS.spin_min, MOTORS.spin_max
    for thrust in (0.05, 0.25, 0.5, 0.75, 1.0):
        ratio = ((e - 1.0) + math.sqrt((1.0 - e) ** 2 + 4.0 * e * thrust)) / (2.0 * e)
        pwm = 1000.0 + 1000.0 * (lo + (hi - lo) * ratio)
        assert MOTORS.thrust_fraction(pwm) == pytest.approx(thrust, abs=1e-12)
    assert MOTORS.thrust_fraction(1000) == MOTORS.thrust_fraction(1150) == 0.0  # armed idle: no thrust
    assert MOTORS.thrust_fraction(1550) == pytest.approx(0.35 * 0.5 + 0.65 * 0.25)  # c = 0.5
    assert MOTORS.thrust_fraction(1950) == MOTORS.thrust_fraction(2000) == 1.0


def test_each_servo_drives_its_rotor_with_arducopters_plus_geometry():
    p = THESIS  # b = 2.5e-5, L = 0.25 m, Omega_max^2 = 1e6: 25 N a rotor at full thrust
    f = MOTORS.thrust_fraction(1700)  # 0.35 * 0.6875 + 0.65 * 0.6875^2 = 0.54785
    base = MOTORS.thrust_fraction(1500)
    full = p.rotor_thrust_max_n

    def torques(**kw):
        w = J.rotor_commands(
            quad(**{"front": 1500, "right": 1500, "rear": 1500, "left": 1500, **kw}), MOTORS, p
        )
        return wrench(w, p)

    u, roll, pitch, yaw = torques()
    assert u == pytest.approx(4 * base * full) and roll == pitch == yaw == 0.0
    _, roll, pitch, _ = torques(front=1700)  # servo 3 = front: nose up
    assert pitch == pytest.approx(0.25 * (f - base) * full) and pitch > 0 and roll == 0.0
    _, roll, pitch, _ = torques(right=1700)  # servo 1 = right: rolls left (negative, FRD)
    assert roll == pytest.approx(-0.25 * (f - base) * full) and pitch == 0.0
    _, roll, _, yaw = torques(right=1700, left=1700)  # servos 1 and 2 spin CCW: yaw right
    assert roll == pytest.approx(0.0, abs=1e-12) and yaw == pytest.approx(
        2 * p.drag_factor_d * (f - base) * 1e6
    )
    _, _, _, yaw = torques(front=1700, rear=1700)  # servos 3 and 4 spin CW: yaw left
    assert yaw == pytest.approx(-2 * p.drag_factor_d * (f - base) * 1e6)


def test_params_pin_the_firmware_to_this_world():
    rf = RangefinderConfig(tilt_rad=math.radians(45.0), min_m=0.2, max_m=50.0)
    params = J.ardupilot_params(REALISTIC, rf)
    assert params == {
        "SIM_RATE_HZ": 800,
        "FRAME_CLASS": 1,
        "FRAME_TYPE": 0,
        "MOT_PWM_MIN": 1000.0,
        "MOT_PWM_MAX": 2000.0,
        "MOT_SPIN_MIN": 0.15,
        "MOT_SPIN_MAX": 0.95,
        "MOT_THST_EXPO": 0.65,
        "MOT_THST_HOVER": 0.5,  # 1.5 kg x 9.81 of 29.43 N
        "MOT_BAT_VOLT_MAX": 0,
        "ANGLE_MAX": 3500,  # 35 deg
        "RNGFND1_TYPE": 100,
        "RNGFND1_ORIENT": 39,  # PITCH_315: 45 deg forward-down
        "RNGFND1_MIN": 0.2,
        "RNGFND1_MAX": 50.0,
    }
    assert J.ardupilot_params(THESIS, rf)["MOT_THST_HOVER"] == 0.098  # 9.8 N of 100 N
    assert J.rangefinder_orient(45.0) == (39, True) and J.rangefinder_orient(0.0) == (25, True)
    assert J.rangefinder_orient(30.0) == (39, False) and J.rangefinder_orient(80.0) == (0, False)
    heavy = replace(REALISTIC, mass_kg=4.0)  # 39.2 N > 29.43 N
    with pytest.raises(J.JsonSimError, match="cannot carry its weight"):
        J.ardupilot_params(heavy, rf)


def test_params_file_is_one_name_value_a_line(tmp_path):
    path = tmp_path / "json.parm"
    J.write_params(path, {"SIM_RATE_HZ": 800, "MOT_SPIN_MIN": 0.15, "RNGFND1_MAX": 50.0})
    assert path.read_text() == "SIM_RATE_HZ 800\nMOT_SPIN_MIN 0.15\nRNGFND1_MAX 50\n"


# --- the IMU -----------------------------------------------------------------------------------------------


def test_accelerometer_reads_minus_g_at_rest_and_thrust_over_mass_in_flight():
    ph = J.JsonPhysics(J.JsonSimConfig(preset="realistic"))
    assert J.specific_force(ph.model, on_ground=True) == (0.0, 0.0, -9.81)  # FRD: "up" reads -g
    m = ph.model
    # in the air, any attitude, still air: only the thrust is felt, along body -z
    s = list(m.state)
    s[2], s[6], s[7], s[8] = 30.0, 0.3, -0.4, 1.1
    s[12:16] = [0.4 * 900.0**2] * 4  # 4 x 0.4 x 7.358 N = 11.77 N
    m.state = tuple(s)
    fx, fy, fz = J.specific_force(m, on_ground=False)
    assert (fx, fy) == (pytest.approx(0.0, abs=1e-12), pytest.approx(0.0, abs=1e-12))
    assert fz == pytest.approx(-4 * 0.4 * REALISTIC.rotor_thrust_max_n / 1.5)
    # level, 10 m/s north: the drag k v / m = 0.3 x 10 / 1.5 = 2 m/s^2 is felt backwards
    s[6] = s[7] = s[8] = 0.0
    s[3] = 10.0
    m.state = tuple(s)
    fx, fy, fz = J.specific_force(m, on_ground=False)
    assert fx == pytest.approx(-2.0) and fy == pytest.approx(0.0, abs=1e-12)


def test_body_from_ned_rotates_by_yaw_pitch_roll():
    # yaw 90 deg: north is the body's left (-y); pitched up 90 deg: down is the body's +x (forward)
    assert J.body_from_ned(0.0, 0.0, math.pi / 2, (1.0, 0.0, 0.0)) == pytest.approx(
        (0.0, -1.0, 0.0), abs=1e-12
    )
    assert J.body_from_ned(0.0, math.pi / 2, 0.0, (0.0, 0.0, 1.0)) == pytest.approx(
        (-1.0, 0.0, 0.0), abs=1e-12
    )
    assert J.body_from_ned(math.pi / 2, 0.0, 0.0, (0.0, 0.0, 1.0)) == pytest.approx(
        (0.0, 1.0, 0.0), abs=1e-12
    )


# --- the state line ----------------------------------------------------------------------------------------


def test_state_line_fields_units_and_the_firmwares_parser():
    ph = J.JsonPhysics(J.JsonSimConfig(preset="realistic", terrain="flat", start_x=10.0))
    raw = ph.step(J.decode_servos(packet(quad(1000, 1000, 1000, 1000), rate=800)))
    line = raw.decode()
    assert line.startswith("\n{") and line.endswith("}\n")  # SIM_JSON parses the last complete line
    state = json.loads(line)
    assert set(state) == {"timestamp", "imu", "position", "velocity", "attitude", "rng_1"}
    assert state["timestamp"] == 0.00125  # 1 / 800 Hz
    assert state["imu"] == {"gyro": [0.0, 0.0, 0.0], "accel_body": [0.0, 0.0, -9.81]}
    assert state["position"] == [0.0, 0.0, 0.0]  # NED from the start point, not the track's origin
    # on the ground the 45 deg beam starts at the terrain: 0 m, below the minimum (out of range low)
    assert state["rng_1"] == 0.0
    assert sscanf_vector(line, "accel_body") == [0.0, 0.0, -9.81]
    assert sscanf_vector(line, "gyro") == [0.0, 0.0, 0.0]
    assert ": " not in line and ", " not in line


def test_state_line_in_flight_ned_and_the_beam():
    cfg = J.JsonSimConfig(preset="realistic", terrain="flat", start_x=5.0, range_max_m=50.0)
    ph = J.JsonPhysics(cfg)
    m = ph.model
    s = list(m.state)
    s[0], s[1], s[2], s[3], s[4], s[5] = 17.0, -2.0, 20.0, 4.0, 1.0, 0.5  # x, y, alt, vx, vy, vz up
    s[9], s[10], s[11] = 0.1, -0.2, 0.3
    m.state = tuple(s)
    ph.on_ground = False
    reading = ph.rangefinder.sample(0.0, m.truth, ph.terrain)
    state = json.loads(ph.state_line(reading))
    assert state["position"] == [12.0, -2.0, -20.0]
    assert state["velocity"] == [4.0, 1.0, -0.5]
    assert state["imu"]["gyro"] == [0.1, -0.2, 0.3]
    assert state["attitude"] == [0.0, 0.0, 0.0]
    assert state["rng_1"] == pytest.approx(20.0 * math.sqrt(2.0), abs=5e-4)  # level, 20 m up, 45 deg
    s[2] = 45.0  # 63.6 m along the beam: nothing within 50 m
    m.state = tuple(s)
    state = json.loads(ph.state_line(ph.rangefinder.sample(0.01, m.truth, ph.terrain)))
    assert state["rng_1"] == 51.0  # max + 1: the firmware's out of range high


# --- the world: ground, flight, crash, truth log -----------------------------------------------------------


def lift_off(t: float) -> tuple[float, float]:
    """Height and climb rate of the realistic quad ``t`` s after full thrust from rotors at rest, closed
    form: U = U_max (1 - exp(-t / tau)) (the motor lag), m v' = U - m g - k v once U > m g (at t0)."""
    m, g, u_max, k, tau = 1.5, 9.81, 29.43, 0.3, 0.05
    a, big_a, big_b, lam = k / m, u_max / m - g, u_max / m, 1.0 / tau
    t0 = tau * math.log(u_max / (m * g))
    d = 1.0 - math.exp(-a * (t - t0))
    v = big_a / a * d - big_b / (a - lam) * (math.exp(-lam * t) - math.exp(-lam * t0) * (1.0 - d))
    z = big_a / a * ((t - t0) - d / a) - big_b / (a - lam) * (
        (math.exp(-lam * t0) - math.exp(-lam * t)) / lam - math.exp(-lam * t0) * d / a
    )
    return z, v  # 3.880 m, 8.203 m/s at 1 s


def test_resting_lift_off_and_crash(tmp_path):
    cfg = J.JsonSimConfig(preset="realistic", terrain="flat", truth_log=str(tmp_path / "t.mcap"))
    ph = J.JsonPhysics(cfg)
    idle = J.decode_servos(packet(quad(1100, 1100, 1100, 1100)))  # armed, spinning at MOT_SPIN_ARM
    for _ in range(800):
        ph.step(idle)
    assert ph.model.truth.alt == 0.0 and ph.on_ground and not ph.crashed and ph.armed
    full = J.decode_servos(packet(quad(2000, 2000, 2000, 2000)))
    for _ in range(800):  # 1 s at full thrust, from rotors at rest
        ph.step(full)
    t = ph.model.truth
    z, v = lift_off(1.0)
    assert t.alt == pytest.approx(z, abs=0.01) and t.vz_up == pytest.approx(v, abs=0.01)
    assert not ph.on_ground
    off = J.decode_servos(packet(quad()))
    while ph.model.truth.alt > 0.0 or not ph.on_ground:
        ph.step(off)
    assert ph.crashed and ph.crashes == 1 and not ph.armed
    for _ in range(80):  # 0.1 s on the ground after the crash
        ph.step(off)
    ph.close()
    rows = read_json_topic(tmp_path / "t.mcap", "/truth")
    assert set(FIELDS) <= set(rows[0])
    assert [r["t"] for r in rows[:3]] == pytest.approx([0.00125, 0.01125, 0.02125], abs=1e-4)  # 100 Hz
    assert rows[0]["armed"] and not rows[-1]["armed"] and rows[-1]["crashed"]
    assert max(r["alt"] for r in rows) > 4.0 and rows[-1]["clearance"] == 0.0


# --- frames over UDP ---------------------------------------------------------------------------------------


def test_serve_answers_every_frame_repeats_restarts_and_ignores_garbage():
    ph = J.JsonPhysics(J.JsonSimConfig(preset="realistic", terrain="flat"))
    server = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    server.bind(("127.0.0.1", 0))
    client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    client.settimeout(5.0)
    stop = threading.Event()
    out = {}
    th = threading.Thread(target=lambda: out.update(J.serve(ph, server, stop=stop.is_set)))
    th.start()
    addr = server.getsockname()
    try:

        def send(data):
            client.sendto(data, addr)
            return json.loads(client.recvfrom(4096)[0])

        a = send(packet(quad(), count=0))
        b = send(packet(quad(), count=1))
        assert (a["timestamp"], b["timestamp"]) == (0.00125, 0.0025)
        assert send(packet(quad(), count=1)) == b  # the firmware re-sent frame 1: the same answer
        client.sendto(b"junk", addr)
        c = send(packet(quad(), count=4))  # frames 2 and 3 never arrived
        assert c["timestamp"] == 0.00375
        ph.model.state = (3.0,) + ph.model.state[1:]  # moved
        d = send(packet(quad(), count=0))  # the firmware restarted: the vehicle is back at its start
        assert d["timestamp"] == 0.005 and d["position"] == [0.0, 0.0, 0.0]
    finally:
        stop.set()
        th.join(5.0)
        server.close()
        client.close()
    assert out == {"frames": 4, "repeats": 1, "restarts": 1, "skipped": 2, "malformed": 1}


# --- the command line --------------------------------------------------------------------------------------


def run_cli(capsys, *args) -> tuple[int, str]:
    """``sitl json ARGS`` in this process: (exit code, stderr)."""
    from sitl.cli import main

    try:
        rc = main(["json", *args])
    except SystemExit as e:  # argparse's own errors
        rc = e.code
    return rc, capsys.readouterr().err


@pytest.mark.parametrize(
    ("args", "why"),
    [
        (["--preset", "nope"], "sitl json: error: unknown preset 'nope'"),
        (["--terrain", "nope"], "sitl json: error: unknown terrain 'nope'"),
        (["--tilt-deg", "95"], "sitl json: error: tilt must be in [0, 90) deg, got 95.0"),
        (["--range-min", "60"], "sitl json: error: --range-min (60.0) must be below --range-max (50.0)"),
        (["--instance", "-1"], "sitl json: error: --instance must be 0..6000"),
        (["--noise-m", "-1"], "sitl json: error: argument --noise-m: must be >= 0, got '-1'"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(capsys, args, why):
    rc, err = run_cli(capsys, *args)
    assert rc == 2 and why in err and "Traceback" not in err, err


def test_a_taken_port_is_named(capsys):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", J.PORT_BASE + 10 * 41))
        rc, err = run_cli(capsys, "--instance", "41")
    assert (
        rc == 2
        and err
        == "sitl json: error: cannot listen on UDP 127.0.0.1:9412 (instance 41): Address already in use\n"
    )


def test_the_command_writes_its_params_once_listening_and_stops_on_sigterm(tmp_path):
    # `python -m sitl json` without a firmware: it listens, writes the defaults, and SIGTERM stops it (exit 0)
    params = tmp_path / "p.parm"
    p = subprocess.Popen(
        [sys.executable, "-m", "sitl", "json", "--instance", "42", "--params-out", str(params)],
        env={"PYTHONPATH": str(ROOT)},
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        for _ in range(300):
            if params.exists() and params.read_text():
                break
            assert p.poll() is None, p.stderr.read()
            threading.Event().wait(0.05)
        assert "RNGFND1_ORIENT 39\n" in params.read_text() and "SIM_RATE_HZ 800\n" in params.read_text()
        p.terminate()
        assert p.wait(10) == 0
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()


def test_realsitl_passes_the_params_after_the_folders_defaults(tmp_path):
    # a stand-in folder whose start-arducopter records its arguments: the firmware keeps the last
    # --defaults, so ours must come after copter.parm (and the rangefinder's file) in that one list
    from tools import realsitl

    folder = tmp_path / "realsitl"
    folder.mkdir()
    for script in realsitl.SCRIPTS.values():
        (folder / script).write_text(f'#!/bin/sh\necho "$@" > "{tmp_path}/argv"\n')
        (folder / script).chmod(0o755)
    params = tmp_path / "json.parm"
    J.write_params(params, {"SIM_RATE_HZ": 800})
    for rangefinder, files in ((False, ["copter.parm"]), (True, ["copter.parm", "rangefinder.parm"])):
        ap = realsitl.start(
            "arducopter", 15, speed=5, rangefinder=rangefinder, extra=("--model", "JSON"),
            defaults=(params,), workdir=tmp_path / "ap", folder=folder,
        )  # fmt: skip
        ap.proc.wait(10)
        argv = (tmp_path / "argv").read_text().split()
        tail = argv[argv.index("--") + 1 :]
        expected = [str(folder / "ardupilot" / "copter.parm")]
        if rangefinder:
            expected.append(str((tmp_path / "ap" / "rangefinder.parm").resolve()))
        assert tail == ["--defaults", ",".join([*expected, str(params.resolve())]), "--model", "JSON"], files
    with pytest.raises(ValueError, match="no extra firmware arguments or defaults"):
        realsitl.start("px4", 15, defaults=(params,), workdir=tmp_path / "px4", folder=folder)
