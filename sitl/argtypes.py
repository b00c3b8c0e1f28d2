"""argparse value types shared by the ``sitl`` command-line programs (``sitl``, ``sitl json``): each turns a
string into a number or raises ``argparse.ArgumentTypeError`` with one line naming what was wrong."""

from __future__ import annotations

import argparse
import math


def positive(kind):
    def conv(s: str):
        try:
            v = kind(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {s!r}") from None
        if not math.isfinite(v) or v <= 0:
            raise argparse.ArgumentTypeError(f"must be > 0, got {s!r}")
        return v

    return conv


def nonneg(s: str) -> float:
    try:
        v = float(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {s!r}") from None
    if not math.isfinite(v) or v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {s!r}")
    return v


def prob(s: str) -> float:
    v = nonneg(s)
    if v > 1:
        raise argparse.ArgumentTypeError(f"a probability must be in [0, 1], got {s!r}")
    return v


def hover_error(s: str) -> float:
    try:
        v = float(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {s!r}") from None
    if not -0.5 <= v <= 1.0:
        raise argparse.ArgumentTypeError(f"must be within -0.5..1 (a fraction of the hover), got {s!r}")
    return v


def spec(parse, error: type[Exception] = ValueError):
    """A spec string ``parse`` must accept (``--reboot``, ``--dust``, ...): its ``error`` becomes the one-line
    usage error; the string, stripped, is kept (the simulator parses it again where it builds the thing)."""

    def conv(s: str) -> str:
        try:
            parse(s)
        except error as e:
            raise argparse.ArgumentTypeError(str(e)) from None
        return s.strip()

    return conv
