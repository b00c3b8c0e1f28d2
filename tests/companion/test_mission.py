"""The mission state machine on its own: snapshots in, actions out, no link."""

from dataclasses import replace

import pytest

from companion.config import load_config
from companion.link.connection import LinkState
from companion.link.encode import Flavor
from companion.messages import Position
from companion.mission import (
    Announce,
    Arm,
    EnsureParamBits,
    Mission,
    Output,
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
    assert m.on_position(snap(**flying, pos=pos(x=3.0, alt=40.2))) == (Output.CYCLE, 0.0)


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
    assert m.on_position(snap())[0] is Output.IDLE  # ArduPilot: nothing streamed while waiting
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
        assert m.on_position(s) == (Output.HOLD_HERE, 20.0)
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
    assert acts == [EnsureParamBits("GUID_OPTIONS", 8, "guid")]  # attitude mode on ArduPilot
    (guid,) = started(m, acts)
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
