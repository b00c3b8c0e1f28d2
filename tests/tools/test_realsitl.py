"""tools.realsitl without the binaries: where they are looked for, and a flight's numbers from synthetic
telemetry of the autopilot (the real flights are in tests/real_autopilot)."""

import math

import pytest

from tools import realsitl


def test_without_the_folder_the_reason_is_one_line(monkeypatch, tmp_path):
    monkeypatch.setenv(realsitl.ENV, str(tmp_path / "nowhere"))
    where, why = realsitl.find()
    assert where is None and "\n" not in why and realsitl.ENV in why and "not a folder" in why
    (tmp_path / "start-arducopter").write_text("#!/bin/sh\n")
    monkeypatch.setenv(realsitl.ENV, str(tmp_path))
    where, why = realsitl.find()
    assert where is None and "start-arducopter" in why and "start-px4" in why
    with pytest.raises(ValueError, match="kind"):
        realsitl.start("inav", 0, folder=tmp_path)


def test_ports_per_instance_and_kind():
    ap = realsitl.RealAutopilot("arducopter", 3, None, None, 1.0, None)
    assert (ap.companion_url, ap.observer_url, ap.sysid) == ("tcp:127.0.0.1:5790", "tcp:127.0.0.1:5792", 1)
    px4 = realsitl.RealAutopilot("px4", 3, None, None, 1.0, None)
    assert (px4.companion_url, px4.observer_url, px4.sysid) == (
        "udpout:127.0.0.1:14583", "udpin:127.0.0.1:18553", 4
    )  # fmt: skip


def test_a_flights_numbers_from_the_autopilots_telemetry():
    """Climb to 9.5 m in LOITER-like mode 5 (not counted), then GUIDED (4): at 10 m +- 0.2 m (a square
    wave: rms 0.2, max 0.2) flying 5 m/s along heading 90 deg (east), 0.3 m left of the line, 110 m."""
    tel = realsitl.Telemetry()
    tel.mode = [(0.0, 5, True), (10.0, 4, True)]
    for k in range(100):  # before the offboard mode: ignored
        tel.pos.append((0.1 * k, 0.1 * k, 0.0, 0.0, -9.5 * k / 100, 0.0, 0.0))
    for k in range(2300):  # 0.01 s apart: 5 cm a sample
        t = 10.0 + 0.01 * k
        alt = 10.0 + (0.2 if k % 2 else -0.2)
        tel.pos.append((t, t, -0.3, 0.05 * k, -alt, 0.0, 5.0))
    m = realsitl.flight_metrics(tel, 10.0, 100.0, (4,), heading_rad=math.radians(90.0))
    assert m["flown_m"] == pytest.approx(100.0, abs=0.06)
    assert m["speed_mps"] == pytest.approx(5.0, rel=1e-3)
    assert m["rms_err_m"] == pytest.approx(0.2, rel=1e-6) and m["max_err_m"] == pytest.approx(0.2, rel=1e-6)
    assert m["cross_rms_m"] == pytest.approx(0.0, abs=1e-9)  # the line is through the first sample
    s, e = realsitl.track_frame(math.radians(90.0), 0.0, 0.0, 1.0, 2.0)  # 2 m east, 1 m north
    assert (s, e) == (pytest.approx(2.0), pytest.approx(-1.0))  # north of an eastward track is left
    assert realsitl.flight_metrics(realsitl.Telemetry(), 10.0, 100.0, (4,)) == {"flown_m": 0.0, "samples": 0}


def test_the_height_is_the_downward_rangefinders_where_it_reports():
    """LOCAL_POSITION_NED says 10.5 m (a barometer drift); the downward rangefinder, pitched 0.3 rad, reads
    10 / cos(0.3): the height is 10 m, error 0."""
    tel = realsitl.Telemetry()
    tel.mode = [(0.0, 4, True)]
    for k in range(2200):
        t = 0.01 * k
        tel.pos.append((t, t, 0.05 * k, 0.0, -10.5, 5.0, 0.0))
        tel.att.append((t, t, 0.0, -0.3, 0.0))
        tel.rng.append((t, t, 10.0 / math.cos(0.3), 25))
    m = realsitl.flight_metrics(tel, 10.0, 100.0, (4,))
    assert m["height_from"] == "rangefinder" and m["rms_err_m"] == pytest.approx(0.0, abs=1e-9)
    tel.rng = [(w, t, d, 39) for w, t, d, _ in tel.rng]  # not a downward one: the local position
    m = realsitl.flight_metrics(tel, 10.0, 100.0, (4,))
    assert m["height_from"] == "local position" and m["rms_err_m"] == pytest.approx(0.5)
