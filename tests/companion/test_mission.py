"""The mission state machine on its own: snapshots in, actions out, no link."""

from dataclasses import replace

import pytest

from companion.config import load_config
from companion.link.connection import LinkState
from companion.link.encode import Flavor
from companion.messages import Position
from companion.mission import (
    CAL_TRIES,
    Announce,
    Answer,
    Arm,
    Calibrate,
    EnsureParamBits,
    Freshness,
    Mission,
    Output,
    ReadParam,
    ResetStages,
    SetMode,
    Snapshot,
    State,
    TakeOff,
)
from companion.policy import ReplayPolicy


class FakeOp:
    def __init__(self, name="op"):
        self.name, self.pending, self.ok, self.error = name, True, False, ""

    def finish(self, ok=True, error=""):
        self.pending, self.ok, self.error = False, ok, error


def pos(t=1.0, x=0.0, alt=0.0, vz_up=0.0):
    return Position(t=t, x=x, y=0.5, z=-alt, vx=0.0, vy=0.0, vz=-vz_up)


def snap(**kw):
    base = dict(t=1.0, flavor=Flavor.ARDUPILOT, mode="STABILIZE", link=LinkState.CONNECTED,
                pos=pos(), have_attitude=True)  # fmt: skip
    base.update(kw)
    return Snapshot(**base)


def mission(policy=None, **sections):
    """A mission on the thesis airframe (its numbers are what these tests check)."""
    sections.setdefault("vehicle", {"airframe": "thesis"})
    return Mission(load_config(None, sections), policy)


def started(m, actions):
    ops = []
    for a in actions:
        if not isinstance(a, (Announce, ResetStages)):
            op = FakeOp(type(a).__name__)
            m.started(a, op)
            ops.append(op)
    return ops


def states(actions):
    return [a.state for a in actions if isinstance(a, Announce)]


def test_auto_takeoff_on_ardupilot_mode_arm_takeoff_then_engage():
    m = mission(mission={"auto_takeoff": True, "takeoff_alt_m": 40.0})
    assert states(m.connected("pipe")) == [State.WAITING_AUTOPILOT]
    acts = m.transition(snap())
    assert states(acts) == [State.TAKEOFF] and SetMode("GUIDED", "step") in acts
    (op,) = started(m, acts)
    assert m.transition(snap()) == []  # the mode switch is pending
    op.finish()
    acts = m.transition(snap(mode="GUIDED", offboard=True))
    assert acts == [Arm("step")]
    started(m, acts)[0].finish()
    acts = m.transition(snap(mode="GUIDED", offboard=True, armed=True))
    assert acts == [TakeOff(40.0, "step")]
    started(m, acts)[0].finish()
    flying = dict(mode="GUIDED", offboard=True, armed=True)
    # still climbing through the target: not done
    assert m.transition(snap(**flying, pos=pos(alt=40.2, vz_up=1.0))) == []
    acts = m.transition(snap(**flying, pos=pos(x=3.0, alt=40.2)))
    assert isinstance(acts[0], ResetStages) and states(acts) == [State.ENGAGED]
    assert m.x0 == 3.0 and m.y_hold == 0.5 and m.engaged_t == 1.0
    assert m.on_position(snap(**flying, pos=pos(x=3.0, alt=40.2)))[0].output is Output.CYCLE


def test_refused_takeoff_step_is_an_error_that_ends_the_mission():
    m = mission(mission={"auto_takeoff": True})
    m.connected("pipe")
    (op,) = started(m, m.transition(snap()))
    op.finish(ok=False, error="DENIED")
    acts = m.transition(snap())
    assert states(acts) == [State.ERROR] and m.done and "DENIED" in m.status


def test_without_auto_takeoff_it_waits_for_the_pilot_and_hands_back():
    m = mission()
    m.connected("pipe")
    assert states(m.transition(snap())) == [State.WAITING_FOR_PILOT]
    assert m.on_position(snap())[0].output is Output.IDLE  # ArduPilot: nothing streamed while waiting
    ready = dict(mode="GUIDED", offboard=True, armed=True, pos=pos(alt=30.0))
    assert states(m.transition(snap(**ready))) == [State.ENGAGED]
    acts = m.transition(snap(**{**ready, "mode": "LOITER", "offboard": False}))
    assert states(acts) == [State.WAITING_FOR_PILOT] and "pilot switched to LOITER" in m.status


def test_px4_prestreams_hold_setpoints_before_asking_for_offboard():
    m = mission(mission={"auto_takeoff": True, "takeoff_alt_m": 20.0})
    m.connected("pipe")
    px4 = dict(flavor=Flavor.PX4, mode="POSCTL")
    assert states(m.transition(snap(**px4))) == [State.TAKEOFF]  # no mode request yet
    acts = []
    for i in range(60):  # 10 ms apart: 0.59 s of stream
        s = snap(**px4, t=1.0 + 0.01 * i, pos=pos(t=1.0 + 0.01 * i))
        assert m.on_position(s)[0] == Answer(Output.HOLD_HERE, 20.0, 0.0)
        acts = m.transition(s)
        if acts:
            break
    assert acts == [SetMode("OFFBOARD", "step")] and i >= 50


def test_distance_flown_asks_for_the_hold_then_done_when_confirmed():
    m = mission(mission={"distance_m": 50.0})
    m.connected("pipe")
    m.transition(snap())
    ready = dict(mode="GUIDED", offboard=True, armed=True, pos=pos(alt=30.0))
    m.transition(snap(**ready))
    assert m.after_cycle(snap(**{**ready, "pos": pos(x=49.0, alt=30.0)}), None, "nominal") == []
    acts = m.after_cycle(snap(**{**ready, "pos": pos(x=50.0, alt=30.0)}), None, "nominal")
    assert SetMode("LOITER", "hold") in acts and states(acts) == [State.HOLDING] and m.holding
    (op,) = started(m, acts)
    op.finish()
    assert states(m.transition(snap(**{**ready, "mode": "LOITER"}))) == [State.DONE] and m.done


def test_safety_action_is_a_failsafe_and_a_refused_hold_says_so():
    m = mission()
    m.connected("pipe")
    m.transition(snap())
    ready = dict(mode="GUIDED", offboard=True, armed=True, pos=pos(alt=30.0))
    m.transition(snap(**ready))
    acts = m.after_cycle(snap(**ready), "land", "terrain_failsafe")
    assert SetMode("LAND", "hold") in acts and states(acts) == [State.FAILSAFE]
    started(m, acts)[0].finish(ok=False, error="FAILED")
    m.transition(snap(**ready))
    assert m.state == State.DONE and "refused (FAILED)" in m.status


def test_link_loss_and_reboot():
    m = mission(controller={"name": "pid"})
    m.connected("pipe")
    acts = m.reinit(snap())
    # the calibration's parameters, then attitude mode on ArduPilot: GUID_OPTIONS set, GUID_TIMEOUT read
    cal = ("MOT_THST_HOVER", "ANGLE_MAX", "PILOT_SPEED_UP", "PILOT_SPEED_DN", "ATC_ANGLE_BOOST")
    assert acts == [ReadParam(n, "cal:" + n, CAL_TRIES) for n in cal] + [
        EnsureParamBits("GUID_OPTIONS", 8, "guid"),
        ReadParam("GUID_TIMEOUT", "param:GUID_TIMEOUT"),
    ]
    guid = started(m, acts)[len(cal)]
    assert m.transition(snap()) == []  # waits for GUID_OPTIONS
    assert states(m.on_link(snap(link=LinkState.LINK_LOST))) == [State.LINK_LOST]
    assert states(m.on_link(snap(link=LinkState.CONNECTED))) == [State.WAITING_AUTOPILOT]
    m.transition(snap())
    guid.finish(ok=False, error="kept 0")
    assert states(m.transition(snap())) == [State.ERROR] and "GUID_OPTIONS" in m.status


def test_replay_engages_where_the_recording_did_and_not_by_the_pilot():
    m = mission(ReplayPolicy(engage_at=[5]), controller={"name": "pid"})
    m.connected("sink")
    assert m.reinit(snap()) == []  # replay checks no parameter
    ready = dict(mode="GUIDED", offboard=True, armed=True, pos=pos(alt=30.0))
    assert states(m.transition(snap(**ready, n_in=3))) == [State.WAITING_FOR_PILOT]
    assert m.transition(snap(**ready, n_in=4)) == []
    assert states(m.transition(snap(**ready, n_in=5))) == [State.ENGAGED]
    m2 = mission(ReplayPolicy(engage_at=[]))
    m2.connected("sink")
    m2.transition(snap(**ready))
    assert m2.transition(snap(**ready)) == [] and m2.state == State.WAITING_FOR_PILOT


@pytest.mark.parametrize(
    "landed,alt,air", [(2, 0.0, True), (1, 30.0, False), (None, 1.5, True), (None, 0.5, False)]
)
def test_in_air_from_landed_state_or_altitude(landed, alt, air):
    assert replace(snap(), landed_state=landed, pos=pos(alt=alt)).in_air is air


def engaged(m, **kw):
    m.connected("pipe")
    m.transition(snap(**kw))
    ready = dict(kw, mode="GUIDED", offboard=True, armed=True, pos=pos(alt=30.0))
    m.transition(snap(**ready))
    assert m.state == State.ENGAGED
    return ready


def test_stale_data_in_attitude_mode_asks_for_the_hold_then_reengages_only_on_fresh_data():
    m = mission(controller={"name": "pid"})
    ready = engaged(m)
    why = "no control cycle for 1.00 s (> 0.1 s)"
    answer, acts = m.on_position(snap(**ready), Freshness(stale=why))
    assert answer.output is Output.IDLE  # no attitude target any more
    assert SetMode("LOITER", "stale_hold") in acts and states(acts) == [State.STALE]
    assert why in m.status and "stopped commanding attitude" in m.status
    (hold,) = started(m, acts)
    hold.finish()
    loiter = dict(ready, mode="LOITER", offboard=False)
    # fresh, but not for long enough: stays in the hold
    assert m.on_position(snap(**loiter), Freshness(fresh_for_s=0.3))[1] == []
    answer, acts = m.on_position(snap(**loiter), Freshness(fresh_for_s=0.5))
    assert acts == [SetMode("GUIDED", "step")] and m.state == State.STALE
    started(m, acts)[0].finish()
    answer, acts = m.on_position(snap(**{**ready, "pos": pos(x=12.0, alt=30.0)}), Freshness(fresh_for_s=0.6))
    assert states(acts) == [State.ENGAGED] and ResetStages() in acts and answer.output is Output.CYCLE
    assert "re-engaged" in m.status and "flown 12.0 m" in m.status and m.x0 == 0.0  # the same mission


def test_stale_in_position_mode_holds_the_position_where_it_was_detected():
    m = mission()
    ready = engaged(m)
    here = dict(ready, pos=pos(x=7.0, alt=31.0))
    answer, acts = m.on_position(snap(**here), Freshness(stale="newest state 0.30 s old (> 0.1 s)"))
    assert answer == Answer(Output.HOLD_HERE, 31.0, 7.0) and states(acts) == [State.STALE]
    assert not [a for a in acts if isinstance(a, SetMode)]  # no mode change: a hold target
    later = dict(ready, pos=pos(x=9.0, alt=32.0))
    assert m.on_position(snap(**later), Freshness(fresh_for_s=0.1))[0] == Answer(Output.HOLD_HERE, 31.0, 7.0)
    answer, acts = m.on_position(snap(**later), Freshness(fresh_for_s=0.5))
    assert states(acts) == [State.ENGAGED] and answer.output is Output.CYCLE


def test_a_pilot_who_takes_over_during_a_stale_hold_is_handed_back():
    m = mission(controller={"name": "pid"})
    ready = engaged(m)
    (hold,) = started(m, m.on_position(snap(**ready), Freshness(stale="stale"))[1])
    hold.finish()
    alt_hold = dict(ready, mode="ALT_HOLD", offboard=False)
    answer, acts = m.on_position(snap(**alt_hold), Freshness(fresh_for_s=1.0))
    assert states(acts) == [State.WAITING_FOR_PILOT] and "autopilot in ALT_HOLD" in m.status


@pytest.mark.parametrize(
    "flavor,values,refused",
    [
        (Flavor.ARDUPILOT, {"GUID_TIMEOUT": 3.0}, None),
        # 6 m/s^2 for 5 s builds 30 m/s > 20 m/s: at most 20 / 6 = 3.3 s
        (Flavor.ARDUPILOT, {"GUID_TIMEOUT": 5.0}, "set GUID_TIMEOUT to at most 3.3 s"),
        (Flavor.ARDUPILOT, {"GUID_TIMEOUT": 0.0}, "forever"),
        (Flavor.PX4, {"COM_OF_LOSS_T": 1.0, "COM_OBL_RC_ACT": 5.0}, None),
        (Flavor.PX4, {"COM_OF_LOSS_T": 4.0, "COM_OBL_RC_ACT": 5.0}, "set COM_OF_LOSS_T to at most 3.3 s"),
        (Flavor.PX4, {"COM_OF_LOSS_T": 1.0, "COM_OBL_RC_ACT": 2.0}, "set COM_OBL_RC_ACT to 5 (hold)"),
    ],
)
def test_attitude_mode_refuses_an_autopilot_that_would_hold_a_target_too_long(flavor, values, refused):
    # the band set in the config: it is never narrowed, the companion refuses
    m = mission(controller={"name": "pid"}, safety={"max_accel_up_mps2": 6.0, "max_accel_down_mps2": 6.0})
    acts = start_with_hold_params(m, flavor, values)
    if refused is None:
        assert states(acts) == [State.WAITING_FOR_PILOT]
    else:
        assert states(acts) == [State.ERROR] and refused in m.status and "attitude mode refused" in m.status


def start_with_hold_params(m, flavor, values):
    """reinit, the calibration reads unanswered, the hold-time reads answered with ``values``."""
    m.connected("pipe")
    acts = m.reinit(snap(flavor=flavor))
    ops = dict(zip(acts, started(m, acts), strict=True))
    reads = {a.param: op for a, op in ops.items() if isinstance(a, ReadParam) and a.slot.startswith("param:")}
    assert set(reads) == set(values)
    for a, op in ops.items():
        if isinstance(a, EnsureParamBits):
            op.finish()
    assert m.transition(snap(flavor=flavor)) == []  # waits for the parameters
    for a, op in ops.items():
        if isinstance(a, ReadParam) and a.slot.startswith("cal:"):
            op.finish(ok=False, error=f"no PARAM_VALUE for {a.param} after 3 tries")
    for name, op in reads.items():
        op.value = values[name]
        op.finish()
    return m.transition(snap(flavor=flavor))


def test_a_band_from_the_airframe_is_narrowed_to_the_autopilots_hold_time():
    # thesis airframe: 1.2 x 5 m/s^2 = 6 m/s^2; GUID_TIMEOUT 5 s would build 30 m/s > 20 m/s: 4 m/s^2
    m = mission(controller={"name": "pid"})
    assert m.band == (6.0, 6.0)
    acts = start_with_hold_params(m, Flavor.ARDUPILOT, {"GUID_TIMEOUT": 5.0})
    cal = [a for a in acts if isinstance(a, Calibrate)]
    assert len(cal) == 1 and cal[0].band == pytest.approx((4.0, 4.0), rel=1e-8) and max(cal[0].band) < 4.0
    assert "not the airframe's +6/-6" in cal[0].band_note and "GUID_TIMEOUT 5 s" in cal[0].band_note
    assert cal[0].params == {} and set(cal[0].unread) == {"MOT_THST_HOVER", "ANGLE_MAX", "PILOT_SPEED_UP",
                                                          "PILOT_SPEED_DN", "ATC_ANGLE_BOOST"}  # fmt: skip
    assert states(acts) == [State.WAITING_FOR_PILOT]  # engaged within the narrowed band, not refused


def test_repeated_stale_episodes_wait_longer_before_re_engaging():
    m = mission()
    ready = engaged(m)
    waits = []
    for k in range(6):
        t = 1.0 + 2.0 * k
        at = dict(ready, pos=pos(t=t, alt=30.0))
        m.on_position(snap(**at, t=t), Freshness(stale="stale"))
        waits.append(m.reengage_after_s)
        m.on_position(snap(**at, t=t), Freshness(fresh_for_s=100.0))  # position mode: straight back
        assert m.state == State.ENGAGED
    assert waits == [0.5, 1.0, 2.0, 4.0, 8.0, 8.0]
    later = dict(ready, pos=pos(t=100.0, alt=30.0))  # 30 s later the history is forgotten
    m.on_position(snap(**later, t=100.0), Freshness(stale="stale"))
    assert m.reengage_after_s == 0.5


def test_nothing_is_taken_off_before_the_calibration_reads_are_answered_or_timed_out():
    m = mission(mission={"auto_takeoff": True})  # position mode: no hold-time reads
    m.connected("pipe")
    acts = m.reinit(snap())
    ops = dict(zip(acts, started(m, acts), strict=True))
    assert [a.param for a in acts] == [
        "MOT_THST_HOVER", "ANGLE_MAX", "PILOT_SPEED_UP", "PILOT_SPEED_DN", "ATC_ANGLE_BOOST"
    ]  # fmt: skip
    assert m.transition(snap()) == []  # every read pending: waits
    values = {"MOT_THST_HOVER": 0.36, "ANGLE_MAX": 3000.0, "PILOT_SPEED_UP": 250.0, "ATC_ANGLE_BOOST": 1.0}
    for a, op in ops.items():
        if a.param in values:
            op.value = values[a.param]
            op.finish()
    assert m.transition(snap()) == []  # PILOT_SPEED_DN still pending
    ops[acts[3]].finish(ok=False, error="no PARAM_VALUE for PILOT_SPEED_DN after 2 tries")
    out = m.transition(snap())
    cal = out[0]
    assert isinstance(cal, Calibrate) and cal.flavor == "ardupilot" and cal.params == values
    assert cal.unread == {"PILOT_SPEED_DN": "no PARAM_VALUE for PILOT_SPEED_DN after 2 tries"}
    assert cal.band == (6.0, 6.0) and cal.band_note == ""  # position mode: never narrowed
    assert State.TAKEOFF in states(out)
    assert not any(isinstance(a, Calibrate) for a in m.transition(snap()))  # calibrated once


def _px4_armed_in_offboard(m, alt_m=20.0):
    """A PX4 auto take-off brought to "armed in OFFBOARD, streaming the take-off setpoint" at t = 2 s."""
    m.connected("pipe")
    px4 = dict(flavor=Flavor.PX4, mode="POSCTL")
    m.transition(snap(**px4))
    for i in range(60):
        s = snap(**px4, t=1.0 + 0.01 * i, pos=pos(t=1.0 + 0.01 * i))
        m.on_position(s)
        acts = m.transition(s)
        if acts:
            break
    started(m, acts)[0].finish()
    acts = m.transition(snap(flavor=Flavor.PX4, mode="OFFBOARD", offboard=True, t=1.7))
    assert acts == [Arm("step")]
    started(m, acts)[0].finish()
    return dict(flavor=Flavor.PX4, mode="OFFBOARD", offboard=True, armed=True)


def test_a_takeoff_that_does_not_climb_is_handed_back_with_an_error():
    m = mission(mission={"auto_takeoff": True, "takeoff_alt_m": 20.0, "takeoff_check_s": 8.0})
    armed = _px4_armed_in_offboard(m)
    assert m.transition(snap(**armed, t=2.0, pos=pos(t=2.0, alt=0.0))) == []  # the clock starts
    # 0.3 m of climb (a hop, a bounce) in 7.9 s: still waiting
    assert m.transition(snap(**armed, t=9.9, pos=pos(t=9.9, alt=0.3))) == []
    assert m.on_position(snap(**armed, t=9.9, pos=pos(t=9.9)))[0].output is Output.HOLD_HERE
    acts = m.transition(snap(**armed, t=10.0, pos=pos(t=10.0, alt=0.3)))
    assert SetMode("AUTO.LAND", "hold") in acts and states(acts) == [State.TAKEOFF]
    (land,) = started(m, acts)
    assert m.on_position(snap(**armed, t=10.01, pos=pos(t=10.01)))[0].output is Output.IDLE  # stopped
    assert m.transition(snap(**armed, t=10.1)) == []  # waiting for the land request's verdict
    land.finish()
    acts = m.transition(snap(flavor=Flavor.PX4, mode="AUTO.LAND", armed=True, t=10.5))
    assert states(acts) == [State.ERROR] and m.done
    assert "take-off not flown: armed in OFFBOARD for 8.0 s, climbed 0.30 m of 20 m" in m.status
    assert "handed back to the autopilot (AUTO.LAND)" in m.status


def test_a_takeoff_that_climbs_is_not_cut_short():
    m = mission(mission={"auto_takeoff": True, "takeoff_alt_m": 20.0, "takeoff_check_s": 8.0})
    armed = _px4_armed_in_offboard(m)
    m.transition(snap(**armed, t=2.0, pos=pos(t=2.0, alt=0.0)))
    assert m.transition(snap(**armed, t=2.5, pos=pos(t=2.5, alt=0.6, vz_up=2.0))) == []
    for t in (12.0, 30.0):  # slow, but it climbed: no verdict, however long the take-off takes
        assert m.transition(snap(**armed, t=t, pos=pos(t=t, alt=5.0, vz_up=0.5))) == []
    acts = m.transition(snap(**armed, t=31.0, pos=pos(t=31.0, alt=20.0)))
    assert states(acts) == [State.ENGAGED]


def test_takeoff_check_on_ardupilot_starts_once_nav_takeoff_is_accepted():
    m = mission(mission={"auto_takeoff": True, "takeoff_alt_m": 40.0, "takeoff_check_s": 5.0})
    m.connected("pipe")
    started(m, m.transition(snap()))[0].finish()
    started(m, m.transition(snap(mode="GUIDED", offboard=True)))[0].finish()
    guided = dict(mode="GUIDED", offboard=True, armed=True)
    (takeoff,) = started(m, m.transition(snap(**guided, t=2.0)))
    assert m.transition(snap(**guided, t=20.0)) == []  # NAV_TAKEOFF unanswered: not timed yet
    takeoff.finish()
    assert m.transition(snap(**guided, t=20.0)) == []
    acts = m.transition(snap(**guided, t=25.0))
    assert SetMode("LAND", "hold") in acts


def _engaged_after_auto_takeoff(**kw):
    """Auto take-off mission engaged in GUIDED at 40 m (the take-off steps answered)."""
    m = mission(mission={"auto_takeoff": True, "takeoff_alt_m": 40.0}, **kw)
    m.connected("pipe")
    flying = dict(mode="GUIDED", offboard=True, armed=True)
    for s in (snap(), snap(mode="GUIDED", offboard=True), snap(**flying)):
        for op in started(m, m.transition(s)):
            op.finish()
    assert states(m.transition(snap(**flying, pos=pos(alt=40.0)))) == [State.ENGAGED]
    return m, flying


@pytest.mark.parametrize("hold", [("LOITER", True), ("BRAKE", True), ("LAND", True), ("STABILIZE", False)])
def test_after_a_link_loss_the_autopilots_hold_or_a_pilot_keeps_the_vehicle(hold):
    m, flying = _engaged_after_auto_takeoff()
    mode, armed = hold
    assert states(m.on_link(snap(**flying, link=LinkState.LINK_LOST))) == [State.LINK_LOST]
    back = snap(mode=mode, armed=armed, pos=pos(t=9.0, alt=38.0), t=9.0)
    assert states(m.on_link(back)) == [State.WAITING_AUTOPILOT]
    acts = m.transition(back)
    # no mode request, no arming, no take-off: the autopilot's failsafe (or the pilot) has the vehicle
    assert states(acts) == [State.WAITING_FOR_PILOT] and "never re-taken" in m.status
    assert not [a for a in acts if isinstance(a, (SetMode, Arm, TakeOff))]
    assert m.on_position(back)[0].output is Output.IDLE and m.transition(back) == []
    # the pilot gives it back: engaged again
    assert states(m.transition(snap(**flying, pos=pos(t=12.0, alt=38.0), t=12.0))) == [State.ENGAGED]


def test_a_link_loss_still_in_guided_re_engages():
    m, flying = _engaged_after_auto_takeoff()
    m.on_link(snap(**flying, link=LinkState.LINK_LOST))
    back = snap(**flying, pos=pos(t=9.0, alt=40.0), t=9.0)
    m.on_link(back)
    acts = m.transition(back)
    assert states(acts) == [State.ENGAGED] and "already flying in GUIDED" in m.status


def test_after_a_reboot_nothing_is_decided_before_the_new_boots_heartbeat():
    m, flying = _engaged_after_auto_takeoff()
    unknown = snap(mode="UNKNOWN", armed=False, pos=pos(t=0.3, alt=39.0), t=0.3)  # mode/armed forgotten
    assert states(m.reinit(unknown)) == [State.WAITING_AUTOPILOT]
    assert m.transition(unknown) == [] and m.state == State.WAITING_AUTOPILOT
    assert m.on_position(unknown)[0].output is Output.IDLE
    # back disarmed in its boot mode (what PX4 does): left to the autopilot, never armed by the companion
    acts = m.transition(snap(mode="STABILIZE", pos=pos(t=1.0, alt=37.0)))
    assert states(acts) == [State.WAITING_FOR_PILOT] and not [a for a in acts if isinstance(a, Arm)]
