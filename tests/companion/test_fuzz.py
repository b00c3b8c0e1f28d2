"""Hostile input: a fixed seeded set of random and mutated MAVLink frames into both programs (the 10^6-frame
run is ``python -m tools.fuzz``, recorded in docs/reliability.md)."""

from __future__ import annotations

import functools

import pytest

from tools.fuzz import KINDS, FrameMaker, fuzz_companion, fuzz_sitl

FRAMES = 4000


def test_the_frame_maker_is_deterministic_per_seed_and_draws_every_kind():
    a, b = FrameMaker(7), FrameMaker(7)
    got = [a.next() for _ in range(500)]
    assert got == [b.next() for _ in range(500)]
    assert {k for k, _ in got} == set(KINDS)
    assert got != [FrameMaker(8).next() for _ in range(500)]


@pytest.mark.parametrize(
    "fuzz",
    [fuzz_companion, functools.partial(fuzz_companion, engaged=True), fuzz_sitl],
    ids=["companion", "companion_engaged", "sitl"],
)
def test_hostile_frames_never_escape_are_counted_and_leave_nothing_behind(fuzz):
    res = fuzz(FRAMES, seed=0, trace=True)
    assert res.frames >= FRAMES and sum(res.kinds.values()) == res.frames
    assert res.escaped == 0, res.escaped_first
    bad = res.counted["malformed_messages"] if res.target == "sitl" else res.counted["bad_data"]
    # random bytes, mutated frames, forged signatures: most of four kinds in five fail to parse
    assert bad > 0.4 * res.frames
    # what the frames after the warm-up left allocated: the open log chunk and pymavlink's newest message
    # of each type (and instance) -- bounded by the dialect, against 380 kB of input
    assert res.traced_kb < 1500, res.traced_kb
    if res.target == "sitl":
        assert res.counted["unknown_messages"] > 0 and "crashed=False" in res.state
    if res.target == "companion_engaged":  # it flew on under the fire: control cycles ran throughout
        assert (
            res.state == "engaged" and res.counted["control_cycles"] > 0.2 * res.counted["autopilot_periods"]
        )
