"""tools.conformance: the report is what its recorded answers render to, every difference between a flavor
and its real autopilot has its reason, the comparison's tolerances, and bad command lines."""

from __future__ import annotations

import json
import socket
from pathlib import Path

import pytest

from tools import conformance as cf

DOCS = Path(__file__).resolve().parents[2] / "docs"
REPORT, RECORDED = DOCS / "conformance.md", DOCS / "conformance.json"


def _recorded() -> dict:
    return json.loads(RECORDED.read_text())


def test_report_is_rendered_from_the_recorded_answers():
    assert REPORT.read_text() == cf.render(_recorded())


def test_all_four_targets_answered_every_section():
    res = _recorded()
    assert set(res) == set(cf.TARGETS)
    for target, answers in res.items():
        missing = [s for s in cf.SECTIONS if s not in answers]
        assert not missing, (target, missing)


def test_every_difference_from_the_real_autopilot_has_its_reason():
    unexplained = [d[:5] for d in cf.differences(_recorded()) if d[5] is None]
    assert not unexplained


def test_agreement_within_the_physics_tolerance_only_for_numbers():
    assert cf.agree("x: climb (m/s)", 2.0, 2.5) == "~"
    assert cf.agree("x: climb (m/s)", 2.0, 2.51) == "!="
    assert cf.agree("x: moved (m)", 6.2, 5.2) == "~"
    assert cf.agree("ATTITUDE measured (Hz, asked 20)", 20, 21.9) == "~"
    assert cf.agree("ATTITUDE measured (Hz, asked 20)", 20, 22.1) == "!="
    assert cf.agree("x: acks", ["ACCEPTED"], ["ACCEPTED"]) == "="
    assert cf.agree("x: acks", ["ACCEPTED"], ["ACCEPTED", "ACCEPTED"]) == "!="
    assert cf.agree("mode after", "GUIDED", "LOITER") == "!="
    assert cf.agree("x: armed after", True, 1) == "!="  # a bool is not a number here


def test_a_difference_is_listed_with_its_reason_and_a_new_one_is_not_explained():
    real = {"identity": {"mode at boot": "AUTO.LOITER", "HEARTBEAT type": "MAV_TYPE_QUADROTOR"}}
    ours = {"identity": {"mode at boot": "POSCTL", "HEARTBEAT type": "MAV_TYPE_HEXAROTOR"}}
    diffs = {d[2]: d for d in cf.differences({"px4": real, "sitl-px4": ours})}
    assert set(diffs) == {"mode at boot", "HEARTBEAT type"}
    assert diffs["HEARTBEAT type"][5] is None  # nobody explained that one
    text = cf.render({"px4": real, "sitl-px4": ours})
    assert "| HEARTBEAT type |  |  |  | MAV_TYPE_QUADROTOR | MAV_TYPE_HEXAROTOR | != [" in text
    assert "**not explained**" in text


def test_unknown_target_is_a_usage_error(capsys):
    assert cf.main(["--targets", "px5", "--render"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "unknown target 'px5'" in err


def test_render_rewrites_the_report_without_running_anything(tmp_path):
    out = tmp_path / "c.md"
    out.with_suffix(".json").write_text(RECORDED.read_text())
    assert cf.main(["--render", "--out", str(out)]) == 0
    assert out.read_text() == REPORT.read_text()


@pytest.mark.parametrize(
    ("family", "custom_mode", "name"),
    [("px4", 0x03040000, "AUTO.LOITER"), ("ardupilot", 17, "BRAKE"), ("px4", 7, "custom_mode 0x7")],
)
def test_mode_names_from_custom_mode(family, custom_mode, name):
    assert cf._mode_of(family, custom_mode) == name


def test_integer_parameters_are_decoded_as_each_autopilot_sends_them():
    import struct

    int32, real32 = 6, 9
    bytewise = struct.unpack("<f", struct.pack("<i", 5))[0]  # PX4: the int's bytes in the float
    assert cf.decode_param("px4", bytewise, int32) == 5.0
    assert cf.decode_param("ardupilot", 5.0, int32) == 5.0  # ArduPilot: the value cast to float
    assert cf.decode_param("px4", 1.5, real32) == 1.5


def test_the_refusal_text_is_the_one_that_says_why():
    logger = "[logger] ./log/2026-12-22/03_17_02.ulg"
    assert cf._refusal([logger, "Arming denied: Resolve system health failures first"]) == [
        "Arming denied: Resolve system health failures first"
    ]
    assert cf._refusal([logger]) == []
    assert cf._refusal(["Arm: LAND mode not armable", "PreArm: x"]) == ["Arm: LAND mode not armable"]


GROUND = ("identity", "before the estimate is ready", "message intervals", "parameters", "DISTANCE_SENSOR",
          "modes while disarmed", "arming")  # fmt: skip


@pytest.mark.parametrize("target", ["sitl-ardupilot", "sitl-px4"])
def test_our_flavors_still_answer_the_ground_checks_as_recorded(target):
    # the session's checks on the ground (no flight: seconds) against the flavor as it is now: what the
    # report records for it still holds (a flavor change that moves an answer must re-record the report)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    link = (f"udpout:127.0.0.1:{port}", f"udpin:127.0.0.1:{port}")
    fresh = cf.run_target(target, speed=5.0, extra=("--ekf-delay", "10"), link=link, on_ground_only=True)
    recorded = _recorded()[target]
    for sec in GROUND:
        assert fresh[sec], sec
        for key, got in fresh[sec].items():
            if key.endswith("(s after the first HEARTBEAT)"):  # the boot time is --ekf-delay's
                continue
            want = recorded[sec][key]
            assert cf.agree(key, want, got) in ("=", "~"), (sec, key, want, got)
