"""The random sweep's last three ground contacts (issue 21; docs/lost-samples.md).

Each took off with a rangefinder losing 5-20 % of its samples at random: the lost ones, read as no return,
were taken for free air down to the lowest ground known and bounded the rising side of a hollow or a face
metres under the truth; the ``envelope`` planner saw no wall there and flew into it. Flown here in-process
(25 m of the 110: every contact was before x = 20.1 m, at the same place and time as in the full flight),
they keep the floor: ``[filter] no_return_confirm_s`` writes a no-return's free air only once no-returns
persist.
"""

from __future__ import annotations

import pytest

from tools.fly import Scenario, fly

FLIGHTS = {  # docs/sweep-results.md rows 136, 100, 178 (the default method)
    "hollow-136": dict(
        terrain="hollow", preset="realistic", speed_mps=9, clearance_m=6, dropout=0.05, spike=0.05,
        seed=1959753484, rf_faults="bad_fields@16.7+4.9 wrong_orientation@19.1+0.4", wind="0.5@230",
    ),
    "wall_takeoff-100": dict(
        terrain="wall_takeoff", clearance_m=8.5, dropout=0.2, spike=0.05, seed=1908897295,
        rf_faults="wrong_orientation@16.2+2.2 bad_fields@20.9+1.6", wind="2.5@350,dryden",
    ),
    "wall_takeoff-178": dict(
        terrain="wall_takeoff", preset="hexa_spray", flavor="px4", speed_mps=11, clearance_m=6,
        dropout=0.2, spike=0.01, seed=730825135, rf_faults="wrong_orientation@15.7+1.6 dropout@16.3+3.9",
    ),
}  # fmt: skip


@pytest.mark.parametrize("name", sorted(FLIGHTS))
def test_the_sweeps_lost_sample_contacts_keep_the_floor(name, tmp_path):
    scn = Scenario(**FLIGHTS[name], distance_m=25.0, write_companion_log=False)
    m = fly(scn, out_dir=tmp_path, until="holding").metrics
    # before: contact at x = 11.5 / 20.1 / 14.7 m (min clearance 0); now 4.74 / 8.13 / 3.99 m
    assert not m["ground_contact"] and not m["below_floor"]
    assert m["min_clear"] > m["floor_m"] + 1.0
    assert m["distance_flown_m"] > 24.0
