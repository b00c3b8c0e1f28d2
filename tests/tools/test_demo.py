"""tools.demo: the table marks a failed mission, and a scenario that cannot fly exits 2 in one line."""

from tools import demo


def test_table_marks_a_failed_mission_and_shows_the_mission_columns():
    good = {"distance_flown_m": 110.2, "mean_speed_mps": 9.9, "rms_err": 1.0, "failure": None}
    short = {"distance_flown_m": 55.6, "mean_speed_mps": 0.9, "rms_err": 0.08, "failure": "did not complete"}
    t = demo.table([("qp+mpc", good), ("gaussian+pid", short)])
    lines = t.splitlines()
    assert "flown [m]" in lines[0] and "mean speed [m/s]" in lines[0]
    assert lines[2].startswith("| qp+mpc | 110.2 | 9.90 |") and "FAILED" not in lines[2]
    assert lines[3].startswith("| gaussian+pid **FAILED: did not complete** | 55.6 | 0.90 |")


def test_config_mistakes_exit_2_with_one_line(capsys):
    assert demo.main(["--clearance", "10", "--terrain", "file:/no/such.csv"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "/no/such.csv" in err and "Traceback" not in err
    assert demo.main(["--preset", "nope"]) == 2
    assert "unknown preset 'nope'" in capsys.readouterr().err
