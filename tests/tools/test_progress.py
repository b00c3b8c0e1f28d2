"""tools.progress: the bar's line, drawn only on a terminal, off with -q; used by sweep and thesis CLIs."""

import io

import pytest

from tools import sweep
from tools.fly import Scenario
from tools.progress import Progress, render, track


class Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_render_counts_fills_and_estimates():
    line = render(10, 40, "flights", 30.0, failed=2)
    assert line.startswith("[" + "#" * 7 + "-" * 23 + "]")  # 10/40 of 30 characters
    assert " 10/40 flights " in line and "eta   90s" in line and line.endswith("2 failed")
    assert "eta    ?s" in render(0, 40, "flights", 0.0)
    assert render(5, 0, "x", 1.0).startswith("[" + "#" * 30 + "]")  # nothing to do: full


def test_drawn_on_a_terminal_ends_the_line_once():
    out = Tty()
    bar = Progress(3, "flights", stream=out, min_interval=0.0)
    for ok in (True, False, True):
        bar.update(ok)
    bar.close()
    text = out.getvalue()
    frames = text.split("\r")[1:]
    assert frames[0].startswith("[" + "-" * 30 + "] 0/3 flights")
    assert frames[-1].startswith("[" + "#" * 30 + "] 3/3 flights") and "1 failed" in frames[-1]
    assert text.endswith("\n") and text.count("\n") == 1


def test_not_a_terminal_or_disabled_draws_nothing():
    pipe = io.StringIO()
    with Progress(2, stream=pipe) as bar:  # enabled=None: only on a TTY
        bar.update()
        bar.update()
    assert pipe.getvalue() == "" and bar.done == 2
    tty = Tty()
    with Progress(2, stream=tty, enabled=False) as bar:
        bar.update()
    assert tty.getvalue() == ""


def test_redraws_are_rate_limited_but_the_last_is_drawn():
    out = Tty()
    bar = Progress(1000, "x", stream=out, min_interval=3600.0)
    for _ in range(1000):
        bar.update()
    frames = out.getvalue().split("\r")[1:]
    assert len(frames) == 2  # the first (0/1000) and the last (1000/1000)
    assert frames[-1].startswith("[" + "#" * 30 + "] 1000/1000 x")


def test_track_yields_every_item_and_counts():
    out = Tty()
    assert list(track(range(4), "cells", stream=out)) == [0, 1, 2, 3]
    assert "4/4 cells" in out.getvalue().split("\r")[-1]


def _short_fly(scn):
    return {"rms_err": float(scn.seed), "completed": True}


@pytest.mark.parametrize("flag", ["-q", "--quiet", "--no-progress"])
def test_sweep_cli_quiet_draws_no_bar(flag, tmp_path, monkeypatch):
    tty = Tty()
    monkeypatch.setattr("sys.stderr", tty)
    rc = sweep.main(["--grid", "seed=0..2", "--jobs", "1", flag, "--out", str(tmp_path)], _short_fly)
    assert rc == 0 and "3 runs, 0 failed" in tty.getvalue()
    assert "3/3 flights" not in tty.getvalue()
    tty2 = Tty()
    monkeypatch.setattr("sys.stderr", tty2)
    assert sweep.main(["--grid", "seed=0..2", "--jobs", "1", "--out", str(tmp_path)], _short_fly) == 0
    assert "[" + "#" * 30 + "] 3/3 flights" in tty2.getvalue()


def test_sweep_draws_a_bar_on_a_terminal(monkeypatch):
    tty = Tty()
    monkeypatch.setattr("sys.stderr", tty)
    rows = sweep.run_sweep([Scenario(seed=i) for i in range(3)], _short_fly, jobs=1, label="runs")
    assert [r["rms_err"] for r in rows] == [0.0, 1.0, 2.0]
    assert "[" + "#" * 30 + "] 3/3 runs" in tty.getvalue()


def test_thesis_quick_run_never_writes_docs(capsys):
    from tools.thesis.__main__ import main

    assert main(["--quick", "--doc", "docs/results.md", "-q"]) == 2  # a quick run never writes docs/
    assert "never to the committed docs/" in capsys.readouterr().err
