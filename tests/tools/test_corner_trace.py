"""tools.corner_trace: bad input is one line and exit 2 (the flight itself is docs/missions.md's trace)."""

from __future__ import annotations

import pytest

from tools.corner_trace import main


@pytest.mark.parametrize(
    "argv, match",
    [(["--lines", "0"], "--lines"), (["--leg", "0"], "--leg"), (["--wind", "fast"], "wind")],
)
def test_bad_input_is_one_line_and_exit_2(capsys, argv, match):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("corner_trace:") and match in err, err
