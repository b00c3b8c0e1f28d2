"""The SITL reads a datagram link (UDP, the in-memory pipe) a datagram at a time, as the companion does:
garbage sent to the autopilot cannot swallow the companion's setpoints (sitl.links.drain)."""

from companion.link.memory import pipe_pair
from sitl.linkfaults import LinkFaults, inject
from sitl.links import drain


def test_twenty_garbage_datagrams_per_10_ms_leave_the_setpoints_readable():
    companion, sitl = pipe_pair()
    now = [0.0]
    faults = inject(sitl, LinkFaults.parse("garbage=1,garbage_n=20"), lambda: now[0], "uplink")
    sent, got, bad = 500, [], 0
    for i in range(sent):  # one SET_ATTITUDE_TARGET per 10 ms, each behind a burst of 20 garbage datagrams
        companion.mav.set_attitude_target_send(10 * i, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, 0.5)
        for m in drain(sitl):
            if m.get_type() == "SET_ATTITUDE_TARGET":
                got.append(m.time_boot_ms)
            bad += m.get_type() == "BAD_DATA"
        now[0] += 0.01
    assert faults.counts["garbage"] == 20 * sent
    assert len(got) / sent >= 0.95 and got == sorted(got), len(got)
    assert bad >= faults.counts["garbage"] // 2  # the garbage is seen, as BAD_DATA
