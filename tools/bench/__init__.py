"""Benchmarks: each module has ``main(argv) -> int`` and writes JSON (default under docs/bench/)."""

import json
from pathlib import Path


def write_result(path, result: dict) -> int:
    """Write a benchmark's ``result`` as JSON to ``path`` (directories made), print it; exit code 0."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(result, indent=2)
    out.write_text(text + "\n")
    print(text)
    return 0
