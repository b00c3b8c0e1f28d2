"""The log's fast Message records (``companion.log.mcap_log._FastChunkBuilder``) give the file byte for byte
what ``mcap``'s own chunk builder gives, and the standard reader reads it back."""

from __future__ import annotations

import random

from mcap.reader import make_reader

from companion.log.mcap_log import McapLog, _FastChunkBuilder


def _write(path, fast: bool, seed: int, chunk_size: int, chunk_s: float) -> list[tuple]:
    rng = random.Random(seed)
    log = McapLog(path, chunk_size=chunk_size, chunk_s=chunk_s, fast_chunks=fast)
    assert log.fast_chunks is fast
    topics = [f"/t{k}" for k in range(rng.randint(1, 6))]
    t, wrote = 0.0, []
    for _ in range(rng.randint(200, 1500)):
        t += rng.choice((0.0, 0.0025, 0.01, rng.uniform(0, 0.3)))
        when = max(0.0, t - rng.uniform(0, 0.05)) if rng.random() < 0.1 else t  # a little out of order
        topic = rng.choice(topics)
        payload = bytes(rng.randrange(256) for _ in range(rng.choice((0, 1, 17, rng.randrange(2000)))))
        log.write_bytes(topic, when, payload)
        wrote.append((topic, int(round(when * 1e9)), payload))
    log.write("/json", t, {"x": rng.random(), "nan": float("nan"), "list": [1, 2.5, None]})
    log.close()
    return wrote


def test_fast_chunks_write_the_library_s_bytes_on_random_logs(tmp_path):
    for seed in range(6):
        size = random.Random(seed).choice((512, 4096, 256 * 1024))
        chunk_s = random.Random(seed + 100).choice((0.05, 1.0))
        a, b = tmp_path / f"lib{seed}.mcap", tmp_path / f"fast{seed}.mcap"
        want = _write(a, False, seed, size, chunk_s)
        got = _write(b, True, seed, size, chunk_s)
        assert want == got
        assert a.read_bytes() == b.read_bytes(), f"seed {seed}: the files differ"
        with open(b, "rb") as f:
            read = [(ch.topic, m.log_time, m.data) for _s, ch, m in make_reader(f).iter_messages()]
        assert sorted(read[:-1], key=lambda r: r[1]) == sorted(want, key=lambda r: r[1])
        assert len(read) == len(want) + 1


def test_the_fast_builder_is_in_use_with_this_mcap(tmp_path):
    log = McapLog(tmp_path / "x.mcap")
    assert log.fast_chunks and type(log._writer._Writer__chunk_builder) is _FastChunkBuilder
    log.close()
