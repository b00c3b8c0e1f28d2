"""SPEC §6 metrics on hand-made truth rows."""

import math

import pytest

from tools.metrics import flight_metrics


def rows(rate_hz: float, seconds: float = 2.0, thrust=lambda t: 9.8):
    """A vehicle at 40 m over a 1 m bump on 0.5..1.5 s (clearance error -1 m there), 10 m/s."""
    n = int(round(seconds * rate_hz))
    out = []
    for k in range(n):
        t = k / rate_hz
        h = 1.0 if 0.5 <= t < 1.5 else 0.0
        out.append({"t": t, "x": 10.0 * t, "clearance": 40.0 - h, "thrust": thrust(t)})
    return out


@pytest.mark.parametrize("rate", [100.0, 400.0])
def test_rms_and_rss_do_not_depend_on_the_log_rate(rate):
    m = flight_metrics(rows(rate), 40.0, 0.0, 100.0)
    # half the 2 s window is 1 m off: rms = sqrt(1/2); at 100 Hz that is 100 samples of 1 m: rss = 10
    assert m["rms_err"] == pytest.approx(math.sqrt(0.5), rel=1e-9)
    assert m["rss_err"] == pytest.approx(10.0, rel=1e-9)
    assert m["max_err"] == pytest.approx(1.0)
    assert m["min_clear"] == pytest.approx(39.0)
    assert m["energy"] == pytest.approx(9.8 * 2.0, rel=1e-9)
    assert m["sat_frac"] == 0.0
    assert m["crash"] is False


def test_saturation_fraction_and_energy():
    m = flight_metrics(rows(100.0, thrust=lambda t: 100.0 if t < 0.5 else 9.8), 40.0, 0.0, 100.0)
    assert m["sat_frac"] == pytest.approx(0.25)
    assert m["energy"] == pytest.approx(100.0 * 0.5 + 9.8 * 1.5, rel=1e-9)
    assert m["energy2"] == pytest.approx(100.0**2 * 0.5 + 9.8**2 * 1.5, rel=1e-9)


def test_window_and_crash():
    r = rows(100.0)
    r[50]["clearance"] = 0.0
    m = flight_metrics(r, 40.0, 0.0, 100.0, x_from=4.0, x_to=16.0)
    assert m["crash"] is True and m["min_clear"] == 0.0
    with pytest.raises(ValueError, match="fewer than 2"):
        flight_metrics(r, 40.0, 0.0, 100.0, x_from=100.0)
