"""Several rangefinders (issue 20 part 3, the companion's side): ``[ingest] sensors``, one estimator per
DISTANCE_SENSOR id over one variance-weighted map (companion.filter.fusion), a failed beam dropped by name."""

import math
import os

import numpy as np
import pytest

os.environ.setdefault("MAVLINK20", "1")
from companion import rangefinders  # noqa: E402
from companion.config import ConfigError, load_config  # noqa: E402
from companion.filter.estimator import FilterConfig, TerrainEstimator  # noqa: E402
from companion.filter.fusion import FusedEstimator  # noqa: E402
from companion.ingest import Ingest, IngestConfig  # noqa: E402
from companion.ingest.decode import SensorSpec, parse_sensors  # noqa: E402
from companion.messages import Attitude, Position, RangeSample  # noqa: E402
from companion.terrain.map import TerrainMap  # noqa: E402
from tests.companion.test_ingest import dist, wire  # noqa: E402

S45 = math.sqrt(0.5)


# --- the config -----------------------------------------------------------------------------------------
def test_sensors_spec_ids_models_tilts_and_all():
    assert parse_sensors("0=sf11-c@45, 1=tf03") == (
        SensorSpec(0, "sf11-c", 45.0),
        SensorSpec(1, "tf03", None),
    )
    assert parse_sensors("3@-10.5,7") == (SensorSpec(3, "", -10.5), SensorSpec(7, "", None))
    assert parse_sensors(" ALL ") is None


@pytest.mark.parametrize(
    "text, says",
    [
        ("0,,1", "expected ID[=MODEL][@TILT_DEG]"),
        ("a", "expected ID"),
        ("0=nosuch", "unknown model 'nosuch'"),
        ("0@95", "within (-90, 90)"),
        ("0,0", "id 0 is listed twice"),
        ("300", "0..255"),
    ],
)
def test_a_bad_sensors_entry_is_one_config_error_naming_it(tmp_path, text, says):
    p = tmp_path / "c.toml"
    p.write_text(f'[ingest]\nsensors = "{text}"\n')
    with pytest.raises(ConfigError) as e:
        load_config(p)
    msg = str(e.value)
    assert "[ingest]" in msg and says in msg and "\n" not in msg


def test_sensor_id_and_sensors_together_are_refused():
    with pytest.raises(ValueError, match="not both"):
        IngestConfig(sensor_id=0, sensors="0,1")


def test_the_cli_says_a_bad_sensors_entry_in_one_line_and_exits_2(tmp_path, capsys):
    from companion.cli import main

    p = tmp_path / "c.toml"
    p.write_text('[ingest]\nsensors = "0=nosuch"\n')
    assert main(["check", "--config", str(p)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown model 'nosuch'" in err[0] and "Traceback" not in err[0]


# --- decoding by id ---------------------------------------------------------------------------------------
def test_each_listed_id_is_decoded_with_its_own_orientation_limits_and_variance():
    ing = Ingest(IngestConfig(sensors="0@45, 1=tf03"))
    # id 0 reported as 25 (down, as ArduPilot Copter reports a tilted sensor): the configured 45 deg flies
    a = ing.decode(wire(dist(ms=1000, cm=5000, orient=25, cov=0, sid=0)))
    # id 1 reports 25: straight down; no covariance: the TF03's variance at its range
    b = ing.decode(wire(dist(ms=1010, cm=3000, lo=10, hi=18000, orient=25, cov=0, sid=1)))
    c = ing.decode(wire(dist(ms=1020, cm=3000, orient=25, sid=2)))  # not listed
    assert a.sensor_id == 0 and a.beam_body == pytest.approx((S45, 0.0, S45))
    assert a.variance == pytest.approx(1.0 / 12.0)  # no model named: the uniform +-0.5 m default
    assert b.sensor_id == 1 and b.beam_body == pytest.approx((0.0, 0.0, 1.0))
    assert (b.min_m, b.max_m) == (pytest.approx(0.1), pytest.approx(180.0))
    assert b.variance == pytest.approx(rangefinders.get("tf03").variance_m2(30.0))
    assert c is None and ing.rejected["wrong_sensor_id"] == 1
    # a down beam beside a 45 deg [mission] tilt is no orientation mismatch
    assert ing.orientation_mismatch is None


def test_all_takes_every_id_with_its_reported_orientation():
    ing = Ingest(IngestConfig(sensors="all"))
    got = [ing.decode(wire(dist(ms=1000 + i, orient=o, sid=i))) for i, o in ((0, 100), (4, 25), (9, 39))]
    assert [g.sensor_id for g in got] == [0, 4, 9]
    assert got[1].beam_body == pytest.approx((0.0, 0.0, 1.0)) and got[2].beam_body == pytest.approx(
        (S45, 0, S45)
    )


def test_default_ingest_is_today_s_any_id():
    ing = Ingest()
    assert not ing.fused
    assert ing.decode(wire(dist(ms=1000, sid=5))).sensor_id == 5


def test_a_silent_sensor_s_stale_resend_between_fresh_ones_is_no_reboot():
    """An autopilot sending every instance re-sends a silent sensor's last reading (its old stamp) between
    another's fresh ones: the link compares stamps per id, so that is no reboot; a real one still is."""
    from companion.link.facade import Link
    from companion.link.memory import pipe_pair
    from tests.companion.test_link import FakeClock, hb

    a, b = pipe_pair()
    link = Link(b, clock=FakeClock(), request_streams=False)
    hb(a)
    q = (1.0, 0.0, 0.0, 0.0)
    for ms in range(10_000, 20_000, 500):
        a.mav.distance_sensor_send(ms, 10, 18000, 3000, 0, 1, 25, 0, 0.0, 0.0, q)  # id 1: fresh
        a.mav.distance_sensor_send(
            9_000, 20, 7000, 5000, 0, 0, 25, 0, 0.0, 0.0, q
        )  # id 0: its last, old stamp
    link.poll()
    assert link.reboots == 0
    a.mav.distance_sensor_send(150, 10, 18000, 3000, 0, 1, 25, 0, 0.0, 0.0, q)  # id 1 from a new boot
    link.poll()
    assert link.reboots == 1


# --- the weighted map -----------------------------------------------------------------------------------
def test_an_unweighted_map_is_bit_for_bit_today_s_and_a_weighted_one_is_the_inverse_variance_mean():
    rng = np.random.default_rng(20)
    for _ in range(20):
        n = int(rng.integers(1, 12))
        hs = rng.normal(5.0, 2.0, n)
        vs = rng.uniform(0.001, 0.5, n)
        plain, weighted = TerrainMap(), TerrainMap(weighted=True)
        for h, v in zip(hs, vs, strict=True):
            plain.add_hit(3.0, float(h), float(v))
            weighted.add_hit(3.0, float(h), float(v))
        w = 1.0 / vs
        assert weighted.height_at(3.0) == pytest.approx(float(np.sum(w * hs) / np.sum(w)), rel=1e-12)
        assert plain.height_at(3.0) == pytest.approx(float(np.mean(hs)), rel=1e-12)
        win = weighted.window(3.0, 3.0)
        wvar = np.sum(w * (hs - np.sum(w * hs) / np.sum(w)) ** 2) / np.sum(w) * n / (n - 1) if n > 1 else 0.0
        assert win.var[0] == pytest.approx(wvar + np.mean(vs), rel=1e-9)
    # equal weights: the weighted map is the plain one
    a, b = TerrainMap(), TerrainMap(weighted=True)
    for h in rng.normal(0.0, 1.0, 9):
        a.add_hit(1.0, float(h), 0.04)
        b.add_hit(1.0, float(h), 0.04)
    assert b.window(1.0, 1.0).var[0] == pytest.approx(a.window(1.0, 1.0).var[0], rel=1e-12)


# --- dropping a beam ------------------------------------------------------------------------------------
def _feed(est, t, sid, r, beam, x=None, alt=30.0):
    x = 10.0 * t if x is None else x
    pos = Position(t, x, 0.0, -alt, 10.0, 0.0, 0.0)
    att = Attitude(t, 0.0, 0.0, 0.0)
    s = RangeSample(t=t, distance_m=r, min_m=0.1, max_m=70.0, beam_body=beam, sensor_id=sid, variance=0.01)
    return est.on_range(s, att, pos)


def test_a_beam_that_stops_is_dropped_by_name_and_the_other_keeps_the_health():
    terrain = TerrainMap(weighted=True)
    est = FusedEstimator(FilterConfig(), terrain, (0, 1))
    t = 0.0
    for _ in range(100):  # 1 s of both over flat ground 30 m down
        t += 0.01
        _feed(est, t, 0, 30.0 / S45, (S45, 0.0, S45))
        _feed(est, t, 1, 30.0, (0.0, 0.0, 1.0))
        est.tick(t)
    assert est.health.healthy and est.health.state == "healthy"
    events = [e for _, e in est.pop_events()]
    assert "rangefinder 0 init -> healthy: 3 good readings in a row" in events
    for _ in range(200):  # id 0 stops sending
        t += 0.01
        _feed(est, t, 1, 30.0, (0.0, 0.0, 1.0))
        est.tick(t)
    h = est.health
    assert h.healthy and h.last_good_t == pytest.approx(t)
    events = [e for _, e in est.pop_events()]
    assert any(e.startswith("rangefinder 0 dropped (unhealthy: no good reading") and e.endswith("in use: 1")
               for e in events), events  # fmt: skip
    # the map's newest hit is the one beam in use's (under the vehicle), no more the 45 deg footprint ahead
    assert terrain.newest[0] == pytest.approx(10.0 * t, abs=0.2)
    for _ in range(200):  # then id 1 too: no beam left, the health says so (the failsafes act on it)
        t += 0.01
        est.tick(t)
    h = est.health
    assert not h.healthy and h.state == "unhealthy" and "no rangefinder in use; rangefinder 1" in h.reason
    assert any("rangefinder 1 dropped" in e and "no rangefinder in use" in e for _, e in est.pop_events())
    for _ in range(5):  # id 0 is back
        t += 0.01
        _feed(est, t, 0, 30.0 / S45, (S45, 0.0, S45))
    assert est.health.healthy
    assert any(e.startswith("rangefinder 0 in use again (healthy") for _, e in est.pop_events())


def test_a_stuck_beam_writes_nothing_once_dropped_and_a_sound_one_is_untouched_by_it():
    """id 0 (down) freezes while the vehicle climbs: its stuck detector drops it; from then on it writes
    nothing, and id 1's hits are the map's. A beam's detectors are its own: the same id-1 samples fed alone
    give the same hits."""
    rng = np.random.default_rng(3)
    terrain = TerrainMap(weighted=True)
    est = FusedEstimator(FilterConfig(), terrain, (0, 1))
    alone = TerrainEstimator(FilterConfig(), TerrainMap(weighted=True))
    t, frozen = 0.0, None
    hits_while_dropped = 0
    for i in range(800):
        t += 0.01
        alt = 30.0 + max(0.0, t - 2.0) * 2.0  # climbs at 2 m/s from 2 s
        r0 = alt + rng.uniform(-0.05, 0.05)
        if t >= 2.0:
            frozen = r0 if frozen is None else frozen
            r0 = frozen
        r1 = (alt + rng.uniform(-0.3, 0.3)) / S45
        before, dropped = terrain.hits, not est.beams[0].in_use
        _feed(est, t, 0, r0, (0.0, 0.0, 1.0), alt=alt)
        if dropped:  # dropped before this sample (the one that makes it stuck is written, as with one beam)
            hits_while_dropped += terrain.hits - before
        a = _feed(est, t, 1, r1, (S45, 0.0, S45), alt=alt)
        b = _feed(alone, t, 1, r1, (S45, 0.0, S45), alt=alt)
        assert (a is None) == (b is None) and (a is None or (a.s, a.h) == (b.s, b.h)), i
        est.tick(t)
        alone.tick(t)
    events = [e for _, e in est.pop_events()]
    assert any(e.startswith("rangefinder 0 dropped (stuck") for e in events), events
    assert hits_while_dropped == 0 and not est.beams[0].in_use and est.health.healthy


def test_companion_check_reports_each_listed_rangefinder_and_one_not_heard():
    """``companion check`` with ``sensors``: one line per id heard (no mismatch against [mission] tilt_deg),
    a listed id never heard a warning, the range against the altitude as with one beam."""
    from companion.check import FAIL, OK, WARN, run_check
    from companion.link.memory import pipe_pair
    from tests.companion.test_check_rates import CappedAutopilot, WaitingEnd

    a, _ = pipe_pair()
    ap = CappedAutopilot(a, 50.0, flavor="px4", alt=20.0, t0=5.0)  # sends id 0 only
    b = WaitingEnd(ap)
    a.peer, b.peer = b, a
    cfg = load_config(None, {"link": {"sysid": 1}, "ingest": {"sensors": "0@45, 1=tf03"}})
    report = run_check(cfg, timeout_s=5.0, sample_s=2.0, clock=lambda: ap.t, conn=b)
    items = {i.name: i for i in report.items}
    assert items["rangefinder 0"].status == OK and "configured @45" in items["rangefinder 0"].text
    assert items["rangefinder 1"].status == WARN and "not heard" in items["rangefinder 1"].text
    assert "rangefinder" not in items and items["range"].status != FAIL


def test_all_makes_a_beam_of_every_id_heard_each_with_its_own_health():
    est = FusedEstimator(FilterConfig(), TerrainMap(weighted=True), None)
    t = 0.0
    for _ in range(50):
        t += 0.01
        _feed(est, t, 7, 30.0 / S45, (S45, 0.0, S45))
        _feed(est, t, 3, 30.0, (0.0, 0.0, 1.0))
        est.tick(t)
    assert sorted(est.beams) == [3, 7] and est.health.healthy
    assert est.health.reason == "rangefinders 7, 3 healthy, of 2"
    c = est.counters
    assert c["accepted"] == c["3.accepted"] + c["7.accepted"] and c["3.accepted"] > 40
