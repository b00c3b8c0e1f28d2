"""MAVLink 2 signing in both programs (pymavlink's) and the source allow-list."""

from __future__ import annotations

import argparse
import hashlib
import os

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from companion.link import signing  # noqa: E402
from companion.link.signing import SigningError  # noqa: E402
from sitl.autopilot.codec import Frame  # noqa: E402
from sitl.signing import FrameSigner  # noqa: E402

KEY_HEX = "00112233445566778899aabbccddeeff00112233445566778899aabbccddeeff"
KEY = bytes.fromhex(KEY_HEX)


# --- keys ---------------------------------------------------------------------------------------
def test_keys_from_a_file_or_the_environment_never_shown(tmp_path):
    f = tmp_path / "key"
    f.write_text(KEY_HEX + "\n")
    assert signing.load_key(f) == (KEY, str(f))
    assert signing.load_key(env="K", environ={"K": "my passphrase"}) == (
        hashlib.sha256(b"my passphrase").digest(),  # MAVProxy's "signing setup my passphrase"
        "$K",
    )
    raw = tmp_path / "raw"
    raw.write_bytes(b"\xff" * 32)
    assert signing.load_key(raw)[0] == b"\xff" * 32
    cfg = signing.config(f, require=True)
    assert cfg.require and KEY_HEX not in repr(cfg) and str(KEY) not in repr(cfg)
    assert cfg.to_dict() == {"source": str(f), "require": True}
    assert signing.config() is None  # no flag: no signing


@pytest.mark.parametrize(
    ("setup", "match"),
    [
        (lambda p: None, "MAVLINK_SIGNING_KEY is not set"),
        (lambda p: p.write_text("   \n"), "is empty"),
        (lambda p: p.write_bytes(b"\xff\xfe" * 40), "neither text nor 32 raw bytes"),
        (lambda p: p.write_bytes(b"a" * 5000), "larger than 4096 bytes"),
    ],
)
def test_a_bad_key_is_one_clear_error(tmp_path, setup, match):
    p = tmp_path / "key"
    setup(p)
    with pytest.raises(SigningError, match=match):
        if p.exists():
            signing.config(p, require=True)
        else:
            signing.config(require=True, environ={})


def test_the_flags_parse_for_both_programs(tmp_path):
    p = argparse.ArgumentParser()
    signing.add_arguments(p)
    args = p.parse_args(["--require-signing", "--signing-key-env", "K", "--allow-source", "1:1"])
    cfg, allow = signing.from_args(args, environ={"K": KEY_HEX})
    assert cfg.key == KEY and cfg.require and allow == ((1, 1),)
    assert signing.from_args(p.parse_args([])) == (None, ())


# --- the allow-list -----------------------------------------------------------------------------
def test_allow_list():
    allow = signing.parse_allow(["1:1", "2:*", "3"])
    assert allow == ((1, 1), (2, None), (3, None))
    assert signing.allowed((1, 1), allow) and not signing.allowed((1, 191), allow)
    assert signing.allowed((2, 77), allow) and signing.allowed((3, 0), allow)
    assert not signing.allowed((255, 190), allow)  # a GCS nobody listed
    assert signing.allowed((255, 190), ())  # no list: everybody
    for bad in ("1:", "x", "0:1", "1:300", "1:1:1"):
        with pytest.raises(SigningError, match=repr(bad)):
            signing.parse_allow([bad], "--allow-source")
    mav = mavlink.MAVLink(None, srcSystem=42, srcComponent=1)
    msg = mavlink.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3)
    msg.pack(mav)
    assert not signing.message_allowed(msg, allow) and signing.message_allowed(msg, ((42, 1),))


# --- frames --------------------------------------------------------------------------------------
def test_the_sitl_signs_its_hand_built_frames_as_pymavlink_signs_its_own():
    ts = 123_456_789
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    mav.signing.secret_key, mav.signing.sign_outgoing, mav.signing.timestamp = KEY, True, ts
    want = bytes(mavlink.MAVLink_heartbeat_message(2, 3, 81, 0, 4, 3).pack(mav))  # seq 0
    signer = FrameSigner(KEY)
    signer.timestamp = ts
    # wire order: custom_mode, type, autopilot, base_mode, system_status, mavlink_version
    unsigned = Frame(mavlink.MAVLink_heartbeat_message, 1, 1).pack(0, 0, 2, 3, 81, 4, 3)
    assert signer.sign(unsigned) == want and signer.timestamp == ts + 1 == mav.signing.timestamp
    parser = mavlink.MAVLink(None)
    parser.signing.secret_key = KEY
    assert parser.parse_char(want).get_type() == "HEARTBEAT" and parser.signing.goodsig_count == 1
    assert signer.sign(want) == want  # already signed: left alone


# --- both programs, flying ----------------------------------------------------------------------
@pytest.mark.loopback
def test_unsigned_and_wrongly_signed_setpoints_and_commands_are_rejected_while_signed_ones_fly(tmp_path):
    """An attacker posing as the companion injects, every 50 ms, a setpoint 30 m below the origin and a
    forced disarm, unsigned and wrongly signed, and fake "you are at 500 m" positions into the companion."""
    from tools.reliability import signing_attack

    r = signing_attack(tmp_path, KEY)
    assert r["state"] == "holding", r["status"]  # flew the whole 60 m, then asked for LOITER
    assert r["flown_m"] >= 60.0 and r["min_clear"] > 35.0 and not r["crashed"]
    assert r["always_armed"]  # the disarms never got through
    s, c, n = r["sitl"], r["companion"], r["rounds"]
    assert n > 100
    assert s["bad_signature"] == 2 * n  # both wrongly signed frames, every time
    # the unsigned and the wrongly signed ones, and what the companion sent before it had the key
    assert s["rejected"] == 4 * n + r["unsigned_before_key"] and r["unsigned_before_key"] == 2
    assert s["signed_ok"] > 6.0 * 100  # the companion's own: 100 setpoints a second over the 6 s, and more
    # the fake positions, never used; the SITL's ATTITUDE, LOCAL_POSITION_NED, DISTANCE_SENSOR at 100 Hz
    assert c["rejected"] == n and c["signed_ok"] > 3 * 600
    assert r["companion_bad_data"] >= n


def test_both_programs_ignore_and_count_sources_off_the_allow_list():
    from companion.app import Companion
    from companion.config import load_config
    from companion.link.memory import pipe_pair
    from sitl.sim import SimConfig, Simulator

    # the SITL: a disarm from a GCS (255:190) nobody listed is never handled; the companion's (1:191) is
    a, b = pipe_pair()
    with Simulator(SimConfig(start_airborne=True, terrain="flat"), [a]) as sim:
        sim.allow_sources = signing.parse_allow(["1:191"])
        gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        comp = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
        disarm = mavlink.MAVLink_command_long_message(1, 1, 400, 0, 0, 21196, 0, 0, 0, 0, 0)
        b.write(bytes(disarm.pack(gcs)))
        sim.step_period()
        assert sim.armed and sim.stats["foreign_source"] == 1
        b.write(bytes(disarm.pack(comp)))
        sim.step_period()
        assert not sim.armed and sim.stats["foreign_source"] == 1
    # the companion: a second "autopilot" (sysid 7) heartbeating is ignored, counted, never adopted
    a, b = pipe_pair()
    c = Companion(load_config(None, {"link": {"sysid": 0}}), b)
    c.link.allow_sources = signing.parse_allow(["1:1"])
    other = mavlink.MAVLink(None, srcSystem=7, srcComponent=1)
    for _ in range(3):
        a.write(bytes(mavlink.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3).pack(other)))
    c.spin_once()
    assert c.link.counters["foreign_source"] == 3 and c.link.counters["heartbeats"] == 0
    assert c.link.flavor is None
    a.write(bytes(mavlink.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3).pack(mavlink.MAVLink(None, 1, 1))))
    c.spin_once()
    assert c.link.counters["heartbeats"] == 1 and c.link.target_system == 1
    c.close()


def test_a_missing_key_is_a_usage_error_in_both_programs(capsys, tmp_path):
    from companion.cli import main as companion_main
    from sitl.cli import main as sitl_main

    os.environ.pop(signing.DEFAULT_KEY_ENV, None)
    truth = tmp_path / "truth.mcap"
    assert sitl_main(["--require-signing", "--duration", "1", "--truth-log", str(truth)]) == 2
    assert "MAVLINK_SIGNING_KEY is not set" in capsys.readouterr().err and not truth.exists()
    missing = tmp_path / "nokey"
    assert companion_main(["run", "--signing-key-file", str(missing), "--connect", "udpin:127.0.0.1:0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(missing) in err[0] and "No such file" in err[0]
