"""Size rotation of the MCAP log: numbering, no record lost or doubled, restarts, pruning."""

import json

from mcap.reader import make_reader

from companion.config import load_config
from companion.logrotate import RotatingCompanionLog, rotated_paths


def _topics(path):
    with open(path, "rb") as fh:
        return [
            (c.topic, json.loads(m.data)) for _s, c, m in make_reader(fh).iter_messages(log_time_order=False)
        ]


def _fill(log, n, start=0):
    for i in range(start, start + n):
        log.write("/events", i * 0.01, {"source": "test", "text": f"record {i} " + "x" * 200})
        log.flush()
        if i % 20 == 0:
            log.sync()  # a flight's pace: the writer thread keeps up (rotation follows the written size)


def test_records_continue_across_files_and_each_file_opens_with_config(tmp_path):
    cfg = load_config()
    log = RotatingCompanionLog(tmp_path / "c.mcap", True, rotate_bytes=20_000, config=cfg)
    _fill(log, 3000)
    log.close()
    files = rotated_paths(tmp_path / "c.mcap")
    assert [f.name for f in files[:2]] == ["c-00001.mcap", "c-00002.mcap"] and len(files) >= 3
    seen = []
    for f in files:
        recs = _topics(f)
        assert recs[0][0] == "/config" and recs[0][1]["config"]["mission"]["clearance_m"] == 40.0
        seen += [int(d["text"].split()[1]) for t, d in recs if t == "/events"]
    assert seen == list(range(3000))


def test_a_restart_continues_the_numbering_and_keep_files_prunes(tmp_path):
    base = tmp_path / "c.mcap"
    log = RotatingCompanionLog(base, True, rotate_bytes=20_000)
    _fill(log, 2500)  # ~650 kB: MCAP writes in 256 KiB chunks, so >= 2 files
    log.close()
    n_first = len(rotated_paths(base))
    assert n_first >= 2
    log = RotatingCompanionLog(base, True, rotate_bytes=20_000, keep_files=2)
    _fill(log, 2500, start=2500)
    log.close()
    files = rotated_paths(base)
    assert len(files) == 2  # the oldest removed
    assert int(files[-1].stem.split("-")[1]) > n_first  # never reused a number: nothing overwritten
