"""The autopilot clock (``companion.link.clock``): ages in autopilot seconds at any rate of its clock.

A simulated link with a fake local clock: the autopilot's clock runs at ``rate`` autopilot s per local
s, it stamps a report every 10 ms of its time, each one reaches the companion after a random transit
(0.5-5 ms of local time, seeded), and the link asks TIMESYNC every local second. Everything is exact
arithmetic on the stated times: nothing depends on this machine's speed.
"""

from __future__ import annotations

import heapq
import random

import pytest

from companion.link.clock import RATE_MARGIN, TIMESYNC_WINDOW, AutopilotClock

STALE_S = 0.1  # the companion's default stale bound ([safety] stale_s), autopilot s
RATES = [0.5, 0.94, 0.97, 1.0, 1.00005, 2.0, 5.0, 10.0]


class FakeClock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


class World:
    """The autopilot's clock ``ap(l) = 5 + rate * (l - 100)``, a link, and a companion reading it.

    ``extra(l)``: the added delay (local s) of a message sent at local time ``l``, both ways (a slow
    link); ``read(l)``: the local time the companion reads a message that arrived at ``l`` (a stall).
    """

    def __init__(self, rate: float, seed: int = 0, extra=lambda l: 0.0, read=lambda l: l):  # noqa: E741
        self.rate, self.rng, self.extra, self.read = rate, random.Random(seed), extra, read
        self.local = FakeClock()
        self.clock = AutopilotClock(self.local)

    def ap(self, local: float) -> float:
        return 5.0 + self.rate * (local - 100.0)

    def transit(self, sent: float) -> float:
        return sent + self.rng.uniform(0.0005, 0.005) + self.extra(sent)

    def run(self, seconds: float) -> list[tuple[float, float, float]]:
        """``seconds`` of local time: (local time read, the age the clock gives, the true age) of every
        report, in autopilot s."""
        events = []  # (local time read, kind, stamp or (ts1, tc1))
        n = int(self.ap(100.0 + seconds) / 0.01)
        for k in range(int(5.0 / 0.01) + 1, n):
            stamp = 0.01 * k
            sent = 100.0 + (stamp - 5.0) / self.rate
            events.append((self.read(self.transit(sent)), 0, stamp))
        for j in range(int(seconds)):
            asked = 100.0 + j + 0.5
            answered = self.transit(asked)
            events.append((self.read(self.transit(answered)), 1, (asked, self.ap(answered))))
        heapq.heapify(events)
        out = []
        while events:
            self.local.t, kind, what = heapq.heappop(events)
            if kind == 1:
                asked, tc1 = what
                self.clock.on_timesync(int(round(tc1 * 1e9)), int(round(asked * 1e9)) | 1)
                continue
            self.clock.on_time(what)
            out.append((self.local.t, self.clock.age(what), self.ap(self.local.t) - what))
        return out


@pytest.mark.parametrize("rate", RATES)
def test_an_autopilot_at_any_rate_is_never_stale_and_the_age_is_the_true_one(rate):
    # two minutes of reports. Before: at 0.97 (and 0.94) x real time the age grew by 20 ms per second
    # (its estimate of autopilot time ran at 0.99) until every report was stale; at 0.5, 2, 5 and 10 x
    # the age was not measured at all (0)
    w = World(rate)
    rows = w.run(120.0)
    assert w.clock.rate == pytest.approx(rate, rel=2e-3)
    later = [(age, true) for t, age, true in rows if t >= 102.0]  # the rate is known after 1.25 s
    assert max(age for age, _ in later) < STALE_S
    # the true age within the transit's spread (4.5 ms of local time): the arrivals give the age beyond
    # the least-delayed report's transit, TIMESYNC's half round trip the transit itself
    assert all(true - rate * 0.0045 <= age <= true + rate * 0.0045 for age, true in later)


def test_a_drifting_crystal_is_followed_through_an_hour():
    # 50 ppm fast: over an hour its clock gains 0.18 s on ours, more than the stale bound
    w = World(1.00005, seed=3)
    rows = w.run(3600.0)
    assert w.clock.rate == pytest.approx(1.00005, abs=2e-5)
    assert max(age for t, age, _ in rows if t >= 102.0) < 0.01


@pytest.mark.parametrize("rate", RATES)
def test_a_link_that_delays_every_message_by_0_3_s_is_stale_as_long_as_it_lasts(rate):
    # from 60 s on every message takes 0.3 s longer, both ways: 0.3 * rate autopilot s late. The arrivals
    # show the step at once (less the margin per second), TIMESYNC's round trip (0.6 s) once the last
    # fast answer is out of its window: at least 0.24 * rate, stale at every rate from 0.5 x up
    step = 160.0
    w = World(rate, extra=lambda sent: 0.3 if sent >= step else 0.0)
    rows = w.run(90.0)
    before = [age for t, age, _ in rows if 102.0 <= t < step]
    after = [(age, true) for t, age, true in rows if t >= step + 0.31]  # the first delayed report read
    assert max(before) < STALE_S
    assert min(age for age, _ in after) >= (0.3 - (TIMESYNC_WINDOW + 1) * RATE_MARGIN) * rate > STALE_S
    assert all(age <= 2.0 * true for age, true in after)  # both show it for a while: not more than twice


@pytest.mark.parametrize("rate", RATES)
def test_a_companion_stalled_for_0_3_s_reads_reports_that_old(rate):
    # it reads nothing from 60 s to 60.3 s, then the queue: the first report read was stamped at the
    # stall's start, 0.3 * rate autopilot s ago (less the margin and the transit's spread); the newest
    # ones are fresh again
    w = World(rate, read=lambda arrived: 160.3 if 160.0 <= arrived < 160.3 else arrived)
    rows = w.run(62.0)
    queued = [(age, true) for t, age, true in rows if t == 160.3]
    assert len(queued) >= int(30 * rate)
    first_age, first_true = queued[0]
    assert first_true >= 0.29 * rate
    assert first_true - rate * (0.3 * RATE_MARGIN + 0.0045) <= first_age <= first_true + rate * 0.0045
    assert max(age for t, age, _ in rows if t > 160.35) < STALE_S


@pytest.mark.parametrize("rate", [0.5, 1.0, 5.0])
def test_a_backlog_that_builds_is_stale_and_stays_stale(rate):
    # from 60 s on the companion reads only 4 of every 5 reports' worth of time: its queue grows by
    # 0.25 s per second. Once more than 0.1 autopilot s are queued (0.4 s after it began at rate 1) the
    # reports are stale, 0.5 s later at the latest; the rate fit later sees a slower clock (0.8 x), but
    # the time lost meanwhile is not given back
    start = 160.0
    w = World(rate, read=lambda arrived: arrived if arrived < start else start + (arrived - start) * 1.25)
    rows = w.run(80.0)
    assert max(age for t, age, _ in rows if 102.0 <= t < start) < STALE_S
    late = [age for t, age, _ in rows if t >= start + 0.1 / (0.25 * rate) + 0.5]
    assert min(late) > STALE_S


def test_before_the_rate_is_known_the_age_is_what_the_stamps_show():
    # the first second: the estimate is the newest stamp, so nothing looks stale that is not measurably
    # older than a report already read, and the clock never runs ahead of the autopilot
    local = FakeClock()
    clock = AutopilotClock(local)
    assert clock.now() is None and clock.age(5.0) == 0.0  # nothing known yet
    for k in range(31):
        local.t = 100.0 + 0.02 * k  # autopilot 3x faster than the local clock, each report 1 ms late
        clock.on_time(3.0 * (local.t - 100.001))
    assert clock.rate is None
    assert clock.age(3.0 * (0.6 - 0.001)) == 0.0
    assert clock.age(3.0 * (0.3 - 0.001)) == pytest.approx(0.9)  # read 0.3 local s before the newest
    local.t += 0.5  # nothing read for 0.5 s: the autopilot's time is not known to have moved
    assert clock.age(3.0 * (0.6 - 0.001)) == 0.0


def test_reports_read_late_in_bursts_are_old_not_a_slow_autopilot():
    # a loaded companion: twice a second it reads nothing for 50-200 ms, then every report queued meanwhile.
    # The rate stays 1 (the bursts lie below the fit) and a report queued through a pause is that old
    rng = random.Random(0)
    pauses = [(0.5 * i + rng.uniform(0.0, 0.3), rng.uniform(0.05, 0.2)) for i in range(121)]

    def read_at(arrived: float) -> float:
        p, d = pauses[int(arrived / 0.5)]
        return p + d if p <= arrived < p + d else arrived

    local = FakeClock()
    clock = AutopilotClock(local)
    rates, ages = [], []
    for k in range(6000):  # 60 s of reports 10 ms apart, each 10 ms in transit, autopilot = local - 90 s
        stamp = 0.01 * k
        local.t = 90.0 + read_at(stamp + 0.01)
        clock.on_time(stamp)
        if stamp >= 3.0:
            rates.append(clock.rate)
            ages.append(clock.age(stamp))
    assert min(rates) == pytest.approx(1.0, abs=0.01) and max(rates) == pytest.approx(1.0, abs=0.01)
    longest = max(d for p, d in pauses if p >= 3.0)
    assert (1.0 - RATE_MARGIN) * longest - 0.01 <= max(ages) <= longest


def test_timesync_offset_from_the_autopilots_answer():
    local = FakeClock()
    clock = AutopilotClock(local)
    ts1 = clock.request_stamp()
    assert ts1 % 1_000_000 != 0  # never mistaken for a lockstep tick
    local.t += 0.04  # 40 ms round trip; the autopilot (its clock 90 s behind ours) answered half-way
    clock.on_timesync(int((100.02 - 90.0) * 1e9), ts1)
    assert clock.sync_rtt == pytest.approx(0.04) and clock.sync_offset == pytest.approx(-90.0)
    assert clock.now() == pytest.approx(100.02 - 90.0)  # its stamp: the rate is not known yet


def reports(clock, local, transit_s: float, n: int = 250) -> None:
    """``n`` reports 10 ms apart, each read ``transit_s`` after it was stamped (autopilot = local - 90 s)."""
    for k in range(n):
        local.t = 100.0 + 0.01 * k
        clock.on_time(local.t - 90.0 - transit_s)


def test_a_constant_latency_shows_in_the_age_as_half_the_round_trip():
    local = FakeClock()
    clock = AutopilotClock(local)
    reports(clock, local, 0.2)  # 0.2 s on the way, every one: the arrivals cannot see it
    assert clock.rate == pytest.approx(1.0) and clock.age(local.t - 90.2) == pytest.approx(0.0)
    ts1 = clock.request_stamp()
    tc1 = local.t + 0.2 - 90.0  # the autopilot answers 0.2 s later; the answer takes 0.2 s back
    local.t += 0.4
    clock.on_timesync(int(tc1 * 1e9), ts1)
    assert clock.sync_rtt == pytest.approx(0.4) and clock.sync_offset == pytest.approx(-90.0)
    # the report read now is 0.2 s old (less the margin over the 0.2 s since the answer was sent)
    assert clock.age(local.t - 90.2) == pytest.approx(0.2 - RATE_MARGIN * 0.2)
    # all of the delay on the way down (0.4 s, none up): the same round trip; its half is the age
    late = AutopilotClock(local)
    reports(late, local, 0.4)
    ts1 = late.request_stamp()
    tc1 = local.t - 90.0
    local.t += 0.4
    late.on_timesync(int(tc1 * 1e9), ts1)
    assert late.age(local.t - 90.4) == pytest.approx(0.2 - RATE_MARGIN * 0.2)


def test_an_answer_read_late_by_a_stalled_companion_does_not_age_the_reports_after_it():
    local = FakeClock()
    clock = AutopilotClock(local)
    reports(clock, local, 0.01)  # a fast link: 10 ms each way
    ts1 = clock.request_stamp()
    local.t += 0.02
    clock.on_timesync(int((local.t - 0.01 - 90.0) * 1e9), ts1)
    assert clock.sync_rtt == pytest.approx(0.02)
    last = local.t - 90.01  # autopilot time 10 ms ago: a report stamped now would arrive with this
    ts1 = clock.request_stamp()
    tc1 = local.t + 0.01 - 90.0
    local.t += 1.0  # the companion stalled 1 s with the answer unread: a round trip of 1 s
    clock.on_timesync(int(tc1 * 1e9), ts1)
    assert clock.sync_rtt == pytest.approx(0.02)  # the shorter round trip is kept
    assert clock.age(last) == pytest.approx((1.0 - RATE_MARGIN) * (1.0 + 0.01))  # 1 s + the 10 ms transit
    local.t += 0.01
    clock.on_time(local.t - 90.01)  # the next report, 10 ms on its way: 10 ms old
    assert clock.age(local.t - 90.01) == pytest.approx(0.01, abs=1e-3)


def test_the_shortest_round_trip_of_the_last_answers_gives_the_offset():
    local = FakeClock()
    clock = AutopilotClock(local)

    def answer(up_s: float, down_s: float) -> None:  # autopilot = local - 90 s
        ts1 = clock.request_stamp()
        tc1 = local.t + up_s - 90.0
        local.t += up_s + down_s
        clock.on_timesync(int(tc1 * 1e9), ts1)
        local.t += 1.0

    answer(0.01, 0.01)
    assert clock.sync_offset == pytest.approx(-90.0)
    answer(0.3, 0.01)  # one answer late on its way up (the peer answered late): the estimate stays
    assert clock.sync_rtt == pytest.approx(0.02) and clock.sync_offset == pytest.approx(-90.0)
    for _ in range(TIMESYNC_WINDOW):  # a latency that lasts (0.4 s up, none down) is in every answer
        answer(0.4, 0.0)
    assert clock.sync_rtt == pytest.approx(0.4) and clock.sync_offset == pytest.approx(-89.8)
