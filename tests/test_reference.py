"""docs/reference.md documents every command-line option of both programs (it must stay true)."""

from pathlib import Path

import pytest

# the reference moved from the README front page to docs/reference.md; the front page links it
REFERENCE = (Path(__file__).resolve().parents[1] / "docs" / "reference.md").read_text()


def _options(parser) -> set[str]:
    out = set()
    for action in parser._actions:
        out.update(o for o in action.option_strings if o.startswith("--") and o != "--help")
        choices = getattr(action, "choices", None)
        if isinstance(choices, dict):  # sub-commands
            for sub in choices.values():
                out |= _options(sub)
    return out


@pytest.mark.parametrize("module", ["sitl.cli", "companion.cli"])
def test_every_option_is_in_the_readme(module):
    mod = __import__(module, fromlist=["build_parser"])
    missing = sorted(o for o in _options(mod.build_parser()) if o not in REFERENCE)
    assert not missing, f"docs/reference.md does not mention {missing}"


def test_the_config_table_is_the_schema():
    from companion.config import markdown_table

    start, end = "<!-- config-table:start -->\n", "<!-- config-table:end -->"
    assert start in REFERENCE and end in REFERENCE
    table = REFERENCE[REFERENCE.index(start) + len(start) : REFERENCE.index(end)]
    assert table == markdown_table(), "stale table: python -m companion.config --table"


def test_every_airframe_is_in_the_readme():
    from companion.airframe import list_airframes

    assert all(f"`{name}`" in REFERENCE for name in list_airframes())
