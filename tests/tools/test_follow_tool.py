"""``python -m tools.follow`` (docs/attitude-follow.md's numbers): its bad input is one usage line."""

from __future__ import annotations

import pytest

from tools.follow import main


@pytest.mark.parametrize("argv", [["--presets", "thesis"], ["--presets", "thesis:flat"], ["--seeds", "0"]])
def test_bad_input_is_one_usage_line_and_exit_2(argv, capsys):
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "python -m tools.follow: error:" in err and "Traceback" not in err
