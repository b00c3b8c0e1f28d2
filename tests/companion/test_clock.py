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
from companion.safety.freshness import Freshness

STALE_S = 0.1  # the companion's default stale bound ([safety] stale_s), autopilot s
RATES = [0.5, 0.94, 0.97, 1.0, 1.00005, 2.0, 5.0, 10.0]


class FakeClock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


class World:
    """The autopilot's clock, a link, and a companion reading it.

    The clock runs at ``rate`` autopilot s per local s (``rates``: a list of rates, one per local
    second, repeated: an unevenly paced simulator), from autopilot 5 s at local 100 s. ``extra(l)``: the
    added delay (local s) of a message sent at local time ``l``, both ways (a slow link); ``read(l)``:
    the local time the companion reads a message that arrived at ``l`` (a stall, a backlog).
    """

    def __init__(self, rate=1.0, seed=0, extra=lambda l: 0.0, read=lambda l: l, rates=None):  # noqa: E741
        self.rates = rates or [rate]
        self.rng, self.extra, self.read = random.Random(seed), extra, read
        self.local = FakeClock()
        self.clock = AutopilotClock(self.local)
        self._knots = [(100.0, 5.0)]  # (local, autopilot) at each whole local second
        self._hint = 0

    def _knot(self, k: int) -> tuple[float, float]:
        while len(self._knots) <= k:
            l0, a0 = self._knots[-1]
            self._knots.append((l0 + 1.0, a0 + self.rates[(len(self._knots) - 1) % len(self.rates)]))
        return self._knots[k]

    def ap(self, local: float) -> float:
        k = int(local - 100.0)
        (l0, a0), (_, a1) = self._knot(k), self._knot(k + 1)
        return a0 + (a1 - a0) * (local - l0)

    def local_of(self, stamp: float) -> float:
        k = self._hint  # the stamps come in order: walk on from the last one
        while self._knot(k + 1)[1] <= stamp:
            k += 1
        while k > 0 and self._knot(k)[1] > stamp:
            k -= 1
        self._hint = k
        (l0, a0), (_, a1) = self._knot(k), self._knot(k + 1)
        return l0 + (stamp - a0) / (a1 - a0)

    def transit(self, sent: float) -> float:
        return sent + self.rng.uniform(0.0005, 0.005) + self.extra(sent)

    def run(self, seconds: float) -> tuple[list, list]:
        """``seconds`` of local time: (local time read, the age the clock gives, the true age) of every
        report, in autopilot s; and the verdicts of the companion's freshness check when it answers the
        newest report of each wake (all it read at one local time): (local time, why stale or None)."""
        events = []  # (local time read, kind, stamp or (ts1, tc1))
        for k in range(int(5.0 / 0.01) + 1, int(self.ap(100.0 + seconds) / 0.01)):
            stamp = 0.01 * k
            events.append((self.read(self.transit(self.local_of(stamp))), 0, stamp))
        for j in range(int(seconds)):
            asked = 100.0 + j + 0.5
            answered = self.transit(asked)
            events.append((self.read(self.transit(answered)), 1, (asked, self.ap(answered))))
        heapq.heapify(events)
        rows, verdicts, fresh, newest = [], [], Freshness(stale_s=STALE_S), None
        while events:
            self.local.t, kind, what = heapq.heappop(events)
            if kind == 1:
                asked, tc1 = what
                self.clock.on_timesync(int(round(tc1 * 1e9)), int(round(asked * 1e9)) | 1)
            else:
                self.clock.on_time(what)
                rows.append((self.local.t, self.clock.age(what), self.ap(self.local.t) - what))
                newest = what if newest is None else max(newest, what)
            if newest is not None and (not events or events[0][0] != self.local.t):  # the wake ends
                verdicts.append((self.local.t, fresh.check(newest, self.clock.age(newest))))
                newest = None
        return rows, verdicts


@pytest.mark.parametrize("rate", RATES)
def test_an_autopilot_at_any_rate_is_never_stale_and_the_age_is_the_true_one(rate):
    # two minutes of reports. Before: at 0.97 (and 0.94) x real time the age grew by 20 ms per second
    # (its estimate of autopilot time ran at 0.99) until every report was stale (2.4 s old); at 0.5, 2,
    # 5 and 10 x the age was not measured at all (0)
    w = World(rate)
    rows, verdicts = w.run(120.0)
    assert w.clock.rate == pytest.approx(rate, rel=2e-3)
    later = [(age, true) for t, age, true in rows if t >= 102.0]  # the rate is known after 1.25 s
    assert max(age for age, _ in later) < STALE_S
    assert not [why for _, why in verdicts if why]
    # the true age within the transit's spread (4.5 ms of local time): the difference to the newest
    # stamp read, and TIMESYNC's half round trip for the transit every report has
    assert all(true - rate * 0.0045 <= age <= true + rate * 0.0045 for age, true in later)


def test_an_unevenly_paced_simulator_is_never_stale():
    # ArduCopter SITL asked for --speedup 5 on a loaded machine: 1.6-2.7 x from one second to the next
    # (its TIMESYNC answers, measured). An estimate of autopilot time advanced at a fitted rate runs
    # ahead whenever the simulator slows (flown so against that ArduCopter: 'newest state 2.17 s old'
    # for good); reaching back only to the newest report, the age stays that of the transit
    rates = [2.5, 2.6, 1.9, 1.6, 2.7, 1.7, 2.2, 1.6, 2.6, 2.0]
    w = World(rates=rates, seed=1)
    rows, verdicts = w.run(120.0)
    later = [(age, true) for t, age, true in rows if t >= 102.0]
    assert max(age for age, _ in later) < 0.02 and not [why for _, why in verdicts if why]
    assert all(age <= true + 2.7 * 0.0045 for age, true in later)


def test_a_drifting_crystal_is_followed_through_an_hour():
    # 50 ppm fast: over an hour its clock gains 0.18 s on ours, more than the stale bound
    w = World(1.00005, seed=3)
    rows, verdicts = w.run(3600.0)
    assert w.clock.rate == pytest.approx(1.00005, abs=2e-5)
    assert max(age for t, age, _ in rows if t >= 102.0) < 0.01


@pytest.mark.parametrize("rate", RATES)
def test_a_link_that_delays_every_message_by_0_3_s_is_stale_as_long_as_it_lasts(rate):
    # from 60 s on every message takes 0.3 s longer, both ways: 0.3 * rate autopilot s late. TIMESYNC's
    # round trip (0.6 s) shows it once the last fast answer is out of its window (within
    # TIMESYNC_WINDOW + 1 s), then for as long as it lasts: at least 0.27 * rate, stale from 0.5 x up
    step = 160.0
    w = World(rate, extra=lambda sent: 0.3 if sent >= step else 0.0)
    rows, verdicts = w.run(90.0)
    assert max(age for t, age, _ in rows if 102.0 <= t < step) < STALE_S
    after = [(age, true) for t, age, true in rows if t >= step + TIMESYNC_WINDOW + 1.0]
    # (the rate fit takes part of the step for a slower clock for a while: up to 6 %)
    assert min(age for age, _ in after) >= 0.9 * 0.3 * rate > STALE_S
    assert all(age <= true + rate * 0.0045 for age, true in after)
    assert all(why.startswith("newest state") for t, why in verdicts if t >= step + TIMESYNC_WINDOW + 1.0)


@pytest.mark.parametrize("rate", RATES)
def test_a_companion_stalled_for_0_3_s_is_stale_by_the_gap_in_autopilot_time(rate):
    # it reads nothing from 60 s to 60.3 s, then the queue, and answers the newest report: its stamp is
    # 0.3 * rate autopilot s after the last one answered (stale at every rate from 0.5 x up), while its
    # age is that of a fresh report; the next answers are fresh again
    w = World(rate, read=lambda arrived: 160.3 if 160.0 <= arrived < 160.3 else arrived)
    rows, verdicts = w.run(62.0)
    assert len([t for t, _, _ in rows if t == 160.3]) >= int(30 * rate)  # the queue, read at once
    stale = [(t, why) for t, why in verdicts if why]
    assert len(stale) == 1 and stale[0][0] == 160.3, stale
    gap = float(stale[0][1].split(" for ")[1].split(" s ")[0])
    assert stale[0][1].startswith("no control cycle") and gap == pytest.approx(
        0.3 * rate, abs=0.005 * rate + 0.01
    )


@pytest.mark.parametrize("rate", [0.5, 1.0, 5.0])
def test_a_backlog_that_builds_is_stale_and_stays_stale(rate):
    # from 60 s on the companion reads only 4 of every 5 reports' worth of time: its queue (the TIMESYNC
    # answers in it too) grows by 0.25 s per second. The round trips grow with it; once the shortest of
    # the window shows more than 0.1 autopilot s the reports are stale, and stay so
    start = 160.0
    w = World(rate, read=lambda arrived: arrived if arrived < start else start + (arrived - start) * 1.25)
    rows, verdicts = w.run(80.0)
    assert max(age for t, age, _ in rows if 102.0 <= t < start) < STALE_S
    # (measured: stale from 8.15 s after it began at 0.5 x, 6.88 s at 1 x, 5.64 s at 5 x; the rate fit
    # drifts towards the backlog's 0.8 x meanwhile)
    bound = start + TIMESYNC_WINDOW + 1.0 + 3 * STALE_S / (0.25 * rate)
    assert min(age for t, age, _ in rows if t >= bound) > STALE_S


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


def test_reports_read_late_in_bursts_are_a_stall_not_a_slow_autopilot():
    # a loaded companion: twice a second it reads nothing for 50-200 ms, then every report queued meanwhile
    # and answers the newest. The rate stays 1 (the bursts lie below the fit, each bin keeps its newest);
    # the answer after a pause is stale by the gap exactly when the pause exceeds the stale bound
    rng = random.Random(0)
    pauses = [(0.5 * i + rng.uniform(0.0, 0.3), rng.uniform(0.05, 0.2)) for i in range(121)]

    def read_at(arrived: float) -> float:
        p, d = pauses[int(arrived / 0.5)]
        return p + d if p <= arrived < p + d else arrived

    local = FakeClock()
    clock = AutopilotClock(local)
    fresh = Freshness(stale_s=STALE_S)
    rates, verdicts = [], {}
    for k in range(6000):  # 60 s of reports 10 ms apart, each 10 ms in transit, autopilot = local - 90 s
        stamp = 0.01 * k
        local.t = 90.0 + read_at(stamp + 0.01)
        clock.on_time(stamp)
        if 90.0 + read_at(stamp + 0.02) != local.t:  # the last report of this wake: answer it
            verdicts[round(local.t - 90.0, 6)] = fresh.check(stamp, clock.age(stamp))
        if stamp >= 3.0:
            rates.append(clock.rate)
    assert min(rates) == pytest.approx(1.0, abs=0.01) and max(rates) == pytest.approx(1.0, abs=0.01)
    for p, d in pauses:
        if p >= 3.0 and p + d < 59.0 and abs(d - STALE_S) > 0.015:  # the gap: d within a period
            why = verdicts[round(p + d, 6)]
            assert (why is not None) == (d > STALE_S), (p, d, why)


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
    ts1 = clock.request_stamp()
    tc1 = local.t + 0.01 - 90.0
    local.t += 1.0  # the companion stalled 1 s with the answer unread: a round trip of 1 s
    clock.on_timesync(int(tc1 * 1e9), ts1)
    assert clock.sync_rtt == pytest.approx(0.02)  # the shorter round trip is kept
    local.t += 0.01
    clock.on_time(local.t - 90.01)  # the next report, 10 ms on its way: 10 ms old
    assert clock.age(local.t - 90.01) == pytest.approx((1.0 - RATE_MARGIN) * 0.01)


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
