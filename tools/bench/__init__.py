"""Benchmarks: each module has ``main(argv) -> int`` and writes JSON (default under docs/bench/)."""
