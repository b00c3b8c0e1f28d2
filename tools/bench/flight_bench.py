"""Flight benchmarks: loopback flight speed, replay throughput, memory over a 10-minute flight.

    python -m tools.bench flight [--out docs/bench/flight.json] [--long-s 600]

* ``pipe``: in-process flight of the default scenario (SITL + companion, in-memory MAVLink pipe,
  lockstep) -- simulated seconds per wall second, for the best and the thesis method; every
  flight is flown 3 times and the fastest kept (all three are in ``x_real_time_runs``).
* ``udp``: the same flight as two processes over UDP loopback (SITL ``--lockstep``), end to end
  (process start to exit) and, as ``loop``, the companion's own pace from its first message to done.
* ``cycle_ms``: the companion's cycle compute time (median, p99) in an in-process flight, for
  every planner x controller.
* ``replay``: ``companion replay`` of the pipe flight's log -- messages/s and x real time.
* ``memory``: a ``--long-s`` (default 600 s simulated) flight over UDP in two processes, the
  resident memory (VmRSS) of each process sampled every 0.25 s wall; growth after the first
  10 % of the flight is reported (the target is none).
"""

from __future__ import annotations

import argparse
import dataclasses
import subprocess
import sys
import time
from pathlib import Path

from tools.bench import machine_info, write_result
from tools.fly import BEST_METHOD, THESIS_METHOD, Scenario, companion_args, fly, free_udp_port, sitl_args


def _rss_kib(pid: int) -> int | None:
    try:
        with open(f"/proc/{pid}/status") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


def bench_flights(out_dir: Path, repeat: int = 3) -> dict:
    """Each flight ``repeat`` times, the fastest kept (the machine is shared: the others measure it)."""
    res = {}
    for name, (planner, controller) in (("best", BEST_METHOD), ("thesis", THESIS_METHOD)):
        scn = Scenario(planner=planner, controller=controller)
        for transport in ("pipe", "udp"):
            runs = [
                fly(scn, out_dir=out_dir, transport=transport, name=f"bench-{name}-{transport}")
                for _ in range(repeat)
            ]
            r = min(runs, key=lambda run: run.wall_s)
            sim_s = r.metrics["duration_s"] if transport == "udp" else r.sim_s
            if transport == "udp":  # the truth log spans the whole simulated flight
                from companion.log.reader import read_log

                msgs = read_log(r.truth_log, ["/truth"]).messages
                sim_s = msgs[-1][1] - msgs[0][1]
            res[f"{name}_{transport}"] = {
                "method": scn.label(),
                "sim_s": sim_s,
                "wall_s": r.wall_s,
                "x_real_time": sim_s / r.wall_s,
                "x_real_time_runs": [round(sim_s / run.wall_s, 2) for run in runs],
                "rms_err": r.metrics["rms_err"],
            }
            if transport == "udp":  # without the processes' start-up (imports, ~1 s): the companion's pace
                res[f"{name}_{transport}"]["loop"] = max(
                    (run.extra.get("pace", {}) for run in runs), key=lambda p: p.get("x_real_time") or 0
                )
    return res


def bench_cycles(out_dir: Path) -> dict:
    """The companion's own cycle time (state -> plan -> safety -> control -> MAVLink) in a real flight."""
    from companion.control import CONTROLLERS
    from companion.planner import PLANNERS
    from tools.demo import cycle_stats

    out = {}
    for planner in PLANNERS.names():
        for controller in CONTROLLERS.names():
            mode = "position" if controller == "position" else "attitude"
            scn = Scenario(planner=planner, controller="mpc" if mode == "position" else controller, mode=mode)
            r = fly(scn, out_dir=out_dir, name=f"bench-cycle-{planner}-{controller}")
            out[f"{planner}+{controller}"] = cycle_stats(r.companion_log)
    return out


def bench_replay(out_dir: Path) -> dict:
    from companion.replay import replay_file

    r = fly(Scenario(), out_dir=out_dir, name="bench-replay-src")
    rep = replay_file(r.companion_log)
    info = dict(rep.metrics["replay"])
    info["mismatches"], info["compared"] = rep.mismatches, rep.compared
    return info


def bench_memory(out_dir: Path, long_s: float) -> dict:
    speed = 10.0
    scn = Scenario(distance_m=speed * (long_s - 25.0), terrain="random", seed=3)
    port = free_udp_port()
    truth, clog = out_dir / "bench-long-truth.mcap", out_dir / "bench-long-companion.mcap"
    s_args = sitl_args(scn, f"udpout:127.0.0.1:{port}", truth)
    s_args[s_args.index("--duration") + 1] = str(long_s)
    comp = subprocess.Popen(
        [sys.executable, "-m", "companion", *companion_args(scn, f"udpin:127.0.0.1:{port}", clog)],
        stderr=subprocess.DEVNULL,
    )
    time.sleep(0.3)
    sitl = subprocess.Popen([sys.executable, "-m", "sitl", *s_args], stderr=subprocess.DEVNULL)
    samples = []
    t0 = time.perf_counter()
    while sitl.poll() is None:
        samples.append((time.perf_counter() - t0, _rss_kib(sitl.pid), _rss_kib(comp.pid)))
        time.sleep(0.25)
    comp.terminate()
    comp.wait(timeout=10)
    wall = time.perf_counter() - t0
    out = {"sim_s": long_s, "wall_s": wall, "x_real_time": long_s / wall, "samples": len(samples)}
    for i, who in ((1, "sitl"), (2, "companion")):
        series = [s[i] for s in samples if s[i] is not None]
        if len(series) < 10:
            continue
        after = series[len(series) // 10 :]
        out[who] = {
            "rss_first_mib": series[0] / 1024,
            "rss_at_10pct_mib": after[0] / 1024,
            "rss_peak_mib": max(series) / 1024,
            "rss_end_mib": series[-1] / 1024,
            "growth_after_10pct_mib": (max(after) - after[0]) / 1024,
        }
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tools.bench flight", description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default="docs/bench/flight.json", help="JSON output path")
    p.add_argument("--long-s", type=float, default=600.0, help="simulated length of the memory flight [s]")
    p.add_argument("--work-dir", default="out/bench", help="where the flights' logs go")
    a = p.parse_args(argv)
    work = Path(a.work_dir)
    work.mkdir(parents=True, exist_ok=True)
    result = {
        "command": "python -m tools.bench flight",
        "machine": machine_info(),
        "scenario": dataclasses.asdict(Scenario()),
        "flights": bench_flights(work),
        "cycle_ms": bench_cycles(work),
        "replay": bench_replay(work),
        "memory": bench_memory(work, a.long_s),
    }
    return write_result(a.out, result)


if __name__ == "__main__":
    sys.exit(main())
