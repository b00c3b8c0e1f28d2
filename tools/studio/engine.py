"""The studio's bench: one job at a time (a flight, a replay or a field view), run in a thread, streamed
to every open page through a ``Hub``.

A flight is built exactly as ``tools.fly`` builds its in-process flight (the same ``sitl`` and ``companion``
argument lists, the in-memory MAVLink pipe, the same lockstep order: one SITL period, then the companion),
so its metrics -- ``tools.fly.evaluate`` over the truth log, i.e. ``tools.metrics`` -- are the CLI's. The
only difference is the pacing: the studio sleeps between periods to show the flight at the chosen
animation speed, and checks its stop flag (Stop, a closed tab) with every frame it sends (25 a second).
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import queue
import shutil
import threading
import time
import uuid
from pathlib import Path

from tools.fly import (
    Scenario,
    ScenarioError,
    companion_config,
    evaluate,
    safe_name,
    sim_config,
    sim_timeout_s,
    validate,
)
from tools.metrics import failed, flight_metrics
from tools.studio.options import RequestError, animation_speed, options, scenario_from
from tools.studio.track import Track, beam_line, summary

log = logging.getLogger(__name__)

FRAME_S = 1.0 / 25.0  # s wall between frames sent to the page
METRICS_S = 0.5  # s wall between live metric updates
WATCHER_GRACE_S = 3.0  # s wall without any open page before a running job is stopped (a closed tab)
KEEP = ("/plan", "/range")
HISTORY_MAX = 20_000  # events kept for a page that opens mid-job (~13 min of frames at 25 a second)


class Hub:
    """Server-sent events to every open page; a page that connects mid-job gets the job's events so far."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._clients: list[queue.Queue] = []
        self._history: list[str] = []

    def subscribe(self) -> queue.Queue:
        q: queue.Queue = queue.Queue()
        with self._lock:
            for ev in self._history:
                q.put(ev)
            self._clients.append(q)
        return q

    def unsubscribe(self, q: queue.Queue) -> None:
        with self._lock:
            if q in self._clients:
                self._clients.remove(q)

    @property
    def watchers(self) -> int:
        with self._lock:
            return len(self._clients)

    def publish(self, event: dict, new_job: bool = False) -> None:
        text = json.dumps(event, allow_nan=False, default=_json_default)
        with self._lock:
            if new_job:
                self._history = []
            self._history.append(text)
            if len(self._history) > HISTORY_MAX:  # a long field view: keep its start and the recent part
                del self._history[1 : len(self._history) - HISTORY_MAX // 2]
            for q in self._clients:
                q.put(text)


def _json_default(v):
    if isinstance(v, Path):
        return str(v)
    raise TypeError(f"not JSON: {type(v).__name__}")


def _finite(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: _finite(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_finite(x) for x in v]
    return v


def problems_of(metrics: dict | None, stopped: str | None, status: str) -> list[str]:
    """Why the flight failed -- the project's one definition, ``tools.metrics.failed`` (not completed,
    ground contact, never engaged) -- after a stop from the page; empty: a good flight."""
    out = [stopped] if stopped else []
    why = failed(metrics) if metrics is not None else f"no metrics ({status})"
    return out + ([why] if why else [])


class LiveFlight:
    """One SITL + companion in this thread, joined by the in-memory MAVLink pipe, built as tools.fly does."""

    def __init__(self, scn: Scenario, out_dir: Path, name: str):
        from companion.app import Companion
        from companion.link.memory import pipe_pair
        from sitl.sim import Simulator

        self.scn, self.name = scn, name
        self.truth_log, self.comp_log = out_dir / f"{name}-truth.mcap", out_dir / f"{name}-companion.mcap"
        a, b = pipe_pair()
        self.sim = Simulator(sim_config(scn, "pipe", self.truth_log), [a], truth_log_path=str(self.truth_log))
        try:
            cfg = companion_config(scn, self.comp_log)
            sim = self.sim
            self.comp = Companion(cfg, b, log_path=self.comp_log, clock=lambda: sim.t, keep_topics=KEEP)
        except BaseException:
            self.sim.close()
            raise
        self.limit = sim_timeout_s(scn)
        self.track = _track(scn)
        self.track.cycle_ms = self._cycle_ms
        self.tilt = math.radians(scn.tilt_deg)
        self.max_range = self.sim.rf_cfg.max_m
        self._seen = dict.fromkeys(KEEP, 0)
        self.finished = False

    @property
    def t(self) -> float:
        return self.sim.t

    def _cycle_ms(self) -> dict:
        c = self.comp.cycle_times.summary_ms()
        return {"median": c["median"], "p99": c["p99"]}

    def step(self) -> bool:
        """One control period (SITL, then the companion: tools.fly's order); False once the flight is over."""
        comp, sim = self.comp, self.sim
        if comp.done or sim.t >= self.limit:
            return False
        sim.step_period()
        comp.spin_once()
        self._observe()
        return True

    def _observe(self) -> None:
        sim, tr = self.sim, self.track
        truth, h = sim.truth, sim.terrain_h
        tr.pose({"t": sim.t, "x": truth.x, "alt": truth.alt, "vx": truth.vx, "vz_up": truth.vz_up,
                 "pitch": truth.pitch, "thrust": truth.thrust_n, "terrain": h, "clearance": truth.alt - h,
                 "crashed": sim.crashed})  # fmt: skip
        r = sim.reading
        rng = r.true_m if r is not None and r.true_m is not None else None
        x1, a1 = beam_line(
            truth.x, truth.alt, truth.pitch, self.tilt, rng if rng is not None else self.max_range
        )
        tr.set_beam(truth.x, truth.alt, x1, a1, rng is not None)
        kept = self.comp.log.mcap._kept  # the companion keeps these topics in memory as it logs them
        for topic in KEEP:
            rows = kept[topic]
            new, self._seen[topic] = rows[self._seen[topic] :], len(rows)
            for _ns, payload in new:
                d = json.loads(payload)
                if topic == "/plan":
                    tr.plan(d.get("x"), d.get("alt_ref"), d.get("s"), d.get("alt"))
                elif d.get("accepted") and d.get("hit_s") is not None:
                    tr.hit(d["hit_s"], d["hit_h"])
        tr.engaged_t = self.comp.engaged_t
        tr.set_status(self.comp.status)

    def finish(self, stopped: str | None) -> dict:
        """Close both sides (the logs are complete) and judge the flight with the CLI's metrics."""
        if not self.finished:
            self.finished = True
            try:
                self.comp.close()
            finally:
                self.sim.close()
        out = {"label": self.scn.label(), "name": self.name, "status": self.comp.judged_status,
               "sim_s": self.sim.t, "cycle_ms": self._cycle_ms(), "metrics": None}  # fmt: skip
        eng = self.comp.engaged_t
        try:
            m = evaluate(self.scn, self.truth_log, eng)
        except ValueError as e:  # fewer than two truth rows in the window: it never got going
            out["problems"] = problems_of(None, stopped, f"{self.comp.status}; {e}")
        else:
            if eng is None:  # as tools.fly judges it
                m["completed"], m["failure"] = False, f"the companion never engaged ({self.comp.status})"
            out["metrics"], out["summary"] = m, summary(m)
            out["problems"] = problems_of(m, stopped, self.comp.status)
        out["ok"] = not out["problems"]
        return _finite(out)


def log_name(i: int, scn: Scenario) -> str:
    """A run's log name prefix: a/b (side by side), the terrain's name (an uploaded file's, not its path),
    the method -- a plain file name, so the page can download it."""
    return safe_name(f"{'ab'[i]}-{safe_name(scn.terrain)}-{scn.label()}-{scn.tilt_deg:g}deg-s{scn.seed}")


def terrain_profile(spec: str, seed: int, x_from: float, x_to: float) -> dict:
    """The terrain's polyline vertices over [x_from, x_to] (with its heights at both ends)."""
    from sitl.terrain import make_terrain

    ter = make_terrain(spec, seed=seed)
    pts = [(float(x), float(h)) for x, h in zip(ter.xs, ter.hs, strict=True) if x_from < x < x_to]
    pts = [(x_from, ter.height(x_from)), *pts, (x_to, ter.height(x_to))]  # equal x twice: a vertical face
    return {"x": [p[0] for p in pts], "h": [p[1] for p in pts]}


class Bench:
    """The studio's state: the options, uploaded terrains, runs on disk, and the one job running."""

    def __init__(self, out_dir: str | Path = "out/studio") -> None:
        self.out_dir = Path(out_dir)
        self.runs_dir = self.out_dir / "runs"
        self.uploads_dir = self.out_dir / "uploads"
        self.hub = Hub()
        self.uploads: dict[str, str] = {}  # "file:NAME.csv" -> path
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._job: dict | None = None
        self.last: dict | None = None  # the last finished job's end event

    # ---------------------------------------------------------------- requests from the page
    def options(self) -> dict:
        from tools.studio.survey import survey_options

        opts = options()
        opts["survey"] = survey_options()  # the field: a pattern over a 2-D field family
        opts["uploads"] = sorted(self.uploads)
        opts["runs"] = self.list_runs()
        return opts

    def busy(self) -> bool:
        """A job is running (one that has sent its end event is only returning: wait for it)."""
        t = self._thread
        if t is not None and t.is_alive() and self._job is not None and self._job.get("ended"):
            t.join(timeout=10)
        return t is not None and t.is_alive()

    def upload_terrain(self, filename: str, text: str) -> str:
        """Check an uploaded CSV with the SITL's own reader; returns its ``file:`` name."""
        from sitl.terrain import TerrainFileError, load_csv

        stem = "".join(c if c.isalnum() or c in "-_." else "_" for c in Path(filename or "terrain").stem)[:40]
        self.uploads_dir.mkdir(parents=True, exist_ok=True)
        path = self.uploads_dir / f"{stem or 'terrain'}-{uuid.uuid4().hex[:6]}.csv"
        path.write_text(text)
        try:
            load_csv(str(path))
        except (TerrainFileError, ValueError, UnicodeError) as e:
            path.unlink(missing_ok=True)
            why = str(e).replace(str(path), "the file")
            raise RequestError(f"uploaded terrain {filename!r}: {why}") from None
        name = f"file:{stem}.csv"
        self.uploads[name] = str(path.resolve())
        return name

    def start_flight(self, req: dict, require_watcher: bool = True) -> dict:
        """Validate and build the flight(s) now (errors go back to the page at once), then fly in a thread.

        ``req``: {"scenario": {...}, "compare": {"planner", "controller", "mode"} | null, "speed": x}."""
        if not isinstance(req, dict):
            raise RequestError("the request must be a JSON object")
        opts = options()
        scn = scenario_from(req.get("scenario", {}), opts, self.uploads)
        speed = animation_speed(req.get("speed", 0.0))
        scenarios = [scn]
        cmp = req.get("compare")
        if cmp:
            if not isinstance(cmp, dict):
                raise RequestError("compare must be an object with planner, controller and mode")
            other = {**dataclasses.asdict(scn), **cmp}
            other = {k: v for k, v in other.items() if k in ("planner", "controller", "mode")}
            second = scenario_from(other, opts, {})
            second = dataclasses.replace(scn, planner=second.planner, controller=second.controller,
                                         mode=second.mode)  # fmt: skip
            if second.label() == scn.label():
                raise RequestError(f"side by side needs two different methods; both are {scn.label()}")
            scenarios.append(second)
        for s in scenarios:
            try:
                validate(s)  # tools.fly's check: what would stop the flight before it starts
            except ScenarioError as e:
                raise RequestError(str(e)) from None
        with self._lock:
            if self.busy():
                raise RequestError("a job is already running; press Stop first")
            run_id = time.strftime("%Y%m%d-%H%M%S-") + uuid.uuid4().hex[:4]
            run_dir = self.runs_dir / run_id
            run_dir.mkdir(parents=True)
            flights = []
            try:
                for i, s in enumerate(scenarios):
                    flights.append(LiveFlight(s, run_dir, log_name(i, s)))
            except BaseException as e:
                for f in flights:
                    f.finish("not started")
                shutil.rmtree(run_dir, ignore_errors=True)
                raise RequestError(_start_error(e)) from None
            self._drop_unsaved(keep=run_id)
            meta = {"id": run_id, "kind": "flight", "speed": speed, "saved": False,
                    "scenarios": [dataclasses.asdict(s) for s in scenarios],
                    "names": [f.name for f in flights]}  # fmt: skip
            (run_dir / "run.json").write_text(json.dumps(meta, indent=2))
            start = self._start_event(meta, scenarios)
            self._launch(self._fly, (flights, speed, run_dir, meta), start, require_watcher)
        return {"id": run_id, "labels": [s.label() for s in scenarios]}

    def start_survey(self, req: dict, require_watcher: bool = True) -> dict:
        """Fly a lawnmower pattern over a 2-D field (``tools.studio.survey``): validated and built now, flown
        in a thread; the start event has the field's height map, the pattern and the ground along its lines.

        ``req``: {"survey": {...}, "speed": x}."""
        from tools.studio.survey import LiveSurvey, height_map, leg_profiles, survey_from

        if not isinstance(req, dict):
            raise RequestError("the request must be a JSON object")
        sc = survey_from(req.get("survey", {}))
        speed = animation_speed(req.get("speed", 0.0))
        with self._lock:
            if self.busy():
                raise RequestError("a job is already running; press Stop first")
            try:
                flight = LiveSurvey(sc)
            except (Exception, SystemExit) as e:  # what the SITL or the companion refused
                raise RequestError(_start_error(e)) from None
            run_id = "survey-" + time.strftime("%H%M%S-") + uuid.uuid4().hex[:4]
            pat = flight.pattern
            field = flight.sim.terrain
            start = {"type": "start", "id": run_id, "kind": "survey", "speed": speed, "labels": [sc.label()],
                     "survey": dataclasses.asdict(sc), "terrain_name": sc.field,
                     "pattern": {"lines": [[list(a), list(b)] for a, b in pat.lines], "alt_m": pat.alt_m,
                                 "spacing_m": pat.spacing_m, "speed_mps": pat.speed_mps},
                     "map": height_map(field, pat), "legs": leg_profiles(field, pat),
                     "clearance_m": sc.height_m, "tilt_deg": math.degrees(flight.tilt),
                     "max_range_m": flight.max_range, "distance_m": None, "terrain": None,
                     "x_range": None}  # fmt: skip
            self._launch(self._fly_survey, (flight, speed, run_id), start, require_watcher)
        return {"id": run_id, "labels": [sc.label()]}

    def start_replay(self, req: dict) -> dict:
        """Replay a finished flight from its MCAP logs at the animation speed: a studio run (``id``, its
        numbers at the end) or any pair of logs on disk (``truth_log``, ``companion_log``, e.g. make demo's:
        judged at the end with tools.metrics over the truth log, from the companion's engagement on)."""
        if not isinstance(req, dict):
            raise RequestError("the request must be a JSON object")
        speed = animation_speed(req.get("speed", 0.0))
        files = {k: req.get(k) or None for k in ("truth_log", "companion_log")}
        if any(files.values()):
            return self._replay_files(files, speed)
        run_id = req.get("id")
        if not isinstance(run_id, str):
            raise RequestError("replay needs the id of a finished flight, or its truth and companion logs")
        with self._lock:
            if self.busy():
                raise RequestError("a job is already running; press Stop first")
            d, meta = self.run_meta(run_id)
            if not meta.get("done"):
                raise RequestError(f"flight {run_id} did not end; nothing to replay")
            scns = [Scenario(**s) for s in meta["scenarios"]]
            logs = [(d / f"{n}-truth.mcap", d / f"{n}-companion.mcap") for n in meta["names"]]
            tracks = [_track(s) for s in scns]
            start = self._start_event({**meta, "kind": "replay", "speed": speed}, scns)
            self._launch(
                self._replay, (logs, tracks, speed, meta["id"], meta.get("results", [])), start, True
            )
        return {"id": run_id, "labels": [s.label() for s in scns]}

    def _replay_files(self, files: dict, speed: float) -> dict:
        from companion.log.reader import LogFormatError, read_json_topic

        for k, v in files.items():
            if v is not None and (not isinstance(v, str) or not Path(v).is_file()):
                raise RequestError(f"{k}: no such file {v!r}")
        label, cfg = "logs", {}
        if files["companion_log"]:
            try:
                conf = read_json_topic(files["companion_log"], "/config")
            except LogFormatError as e:
                raise RequestError(str(e)) from None
            cfg = (conf[0].get("config") if conf else None) or {}
            if cfg:
                label = f"{cfg['planner']['name']}+{cfg['controller']['name']}"
        m = cfg.get("mission", {})
        v = cfg.get("vehicle", {})
        limits = (v.get("thrust_min_n", 0.0), v.get("thrust_max_n", 100.0))
        tr = Track(label, m.get("clearance_m", 40.0), m.get("distance_m"), limits)
        tr.tilt_deg = m.get("tilt_deg")
        with self._lock:
            if self.busy():
                raise RequestError("a job is already running; press Stop first")
            run_id = "replay-" + time.strftime("%H%M%S")
            what = ", ".join(f"{k} {v}" for k, v in files.items() if v)
            start = {"type": "start", "id": run_id, "kind": "replay", "labels": [label], "sources": what,
                     "speed": speed, "clearance_m": tr.clearance_m, "distance_m": tr.distance_m,
                     "tilt_deg": m.get("tilt_deg"), "terrain": None, "terrain_name": "as flown",
                     "x_range": None}  # fmt: skip
            logs = [(files["truth_log"], files["companion_log"])]
            self._launch(self._replay, (logs, [tr], speed, run_id, None), start, True)
        return {"id": run_id, "labels": [label]}

    def start_field(self, req: dict) -> dict:
        """Attach read-only to a flight in progress: its companion log and/or truth log as they grow, and/or
        the autopilot's MAVLink heard on a UDP port (e.g. a second ``sitl --out``)."""
        from sitl.links import LinkError, open_link

        if not isinstance(req, dict):
            raise RequestError("the request must be a JSON object")
        unknown = sorted(set(req) - {"companion_log", "truth_log", "udp"})
        if unknown:
            raise RequestError(
                f"unknown field setting(s) {', '.join(unknown)}; known: companion_log, truth_log, udp"
            )
        src = {k: req.get(k) or None for k in ("companion_log", "truth_log", "udp")}
        for k, v in src.items():
            if v is not None and not isinstance(v, str):
                raise RequestError(f"{k} must be a path or connection string")
        if not any(src.values()):
            raise RequestError("field mode needs a companion log, a truth log or a UDP port to listen on")
        udp = src["udp"]
        if udp is not None and not udp.startswith("udpin:"):
            raise RequestError(f"field mode listens read-only: give udpin:HOST:PORT, not {udp!r}")
        with self._lock:
            if self.busy():
                raise RequestError("a job is already running; press Stop first")
            link = None
            if udp is not None:
                try:
                    link = open_link(udp, source_system=254, source_component=190)
                except LinkError as e:
                    raise RequestError(str(e)) from None
            run_id = "field-" + time.strftime("%H%M%S")
            what = ", ".join(f"{k} {v}" for k, v in src.items() if v)
            start = {"type": "start", "id": run_id, "kind": "field", "labels": ["field view"],
                     "sources": what, "clearance_m": None, "distance_m": None, "tilt_deg": None,
                     "terrain": None, "terrain_name": "as flown", "x_range": None}  # fmt: skip
            self._launch(self._field, (src, link, run_id), start, True)
        return {"id": run_id, "labels": start["labels"]}

    def stop(self) -> dict:
        if not self.busy():
            return {"stopped": False, "message": "nothing is running"}
        self._stop.set()
        self._thread.join(timeout=30)
        return {"stopped": True}

    def close(self) -> None:
        """Stop the running job and wait for its thread (the server's shutdown)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=30)

    # ---------------------------------------------------------------- runs on disk
    def list_runs(self) -> list[dict]:
        out = []
        for d in sorted(self.runs_dir.glob("*/run.json"), reverse=True):
            try:
                meta = json.loads(d.read_text())
            except (OSError, ValueError):
                continue
            if meta.get("kind") == "flight" and meta.get("done"):
                labels = [Scenario(**s).label() for s in meta["scenarios"]]
                terrain = meta["scenarios"][0]["terrain"]
                title = f"{meta['id']}: {' vs '.join(labels)} over {Path(terrain).name}"
                out.append({"id": meta["id"], "saved": meta.get("saved", False), "title": title})
        return out

    def run_meta(self, run_id: str) -> tuple[Path, dict]:
        d = self.runs_dir / run_id
        if not run_id or "/" in run_id or run_id.startswith(".") or not (d / "run.json").is_file():
            raise RequestError(f"no finished flight {run_id!r} in this studio")
        return d, json.loads((d / "run.json").read_text())

    def save(self, run_id: str | None = None) -> dict:
        """The CLI's files for a finished flight: its MCAP logs (written as it flew), the PNG report
        (``tools.plot.flight_figure``, as ``make demo`` draws it) and the metrics JSON; download links."""
        from sitl.dynamics import load_preset
        from tools.plot import flight_figure, load_companion, load_truth

        run_id = run_id or (self.last or {}).get("id")
        if run_id is None:
            raise RequestError("nothing to save yet: fly a flight first")
        if run_id.startswith("survey-"):
            raise RequestError("a survey over the field keeps no logs to save: its numbers are in the table")
        with self._lock:
            if self.busy() and self._job and self._job.get("id") == run_id:
                raise RequestError("the flight is still running; Save once it has ended (or Stop it)")
            d, meta = self.run_meta(run_id)
            if not meta.get("done"):
                raise RequestError(f"flight {run_id} did not end; nothing to save")
            scns = [Scenario(**s) for s in meta["scenarios"]]
            names = meta["names"]
            truths = [load_truth(d / f"{n}-truth.mcap") for n in names]
            preset = load_preset(scns[0].preset)
            comp = load_companion(d / f"{names[0]}-companion.mcap")
            labels = [s.label() for s in scns]
            title = f"{Path(scns[0].terrain).name}: {' vs '.join(labels)}"
            limits = (preset.thrust_min_n, preset.thrust_max_n)
            png = flight_figure(truths, labels, comp, scns[0].clearance_m, limits, title, d / "report.png")
            (d / "metrics.json").write_text(json.dumps(meta.get("results", []), indent=2))
            meta["saved"] = True
            (d / "run.json").write_text(json.dumps(meta, indent=2))
        files = [png.name, "metrics.json"] + [f"{n}-{k}.mcap" for n in names for k in ("truth", "companion")]
        return {
            "id": run_id,
            "dir": str(d),
            "files": [{"name": f, "url": f"/files/{run_id}/{f}"} for f in files],
        }

    def file_path(self, run_id: str, name: str) -> Path:
        d, _ = self.run_meta(run_id)
        p = d / name
        if "/" in name or name.startswith(".") or not p.is_file():
            raise RequestError(f"no file {name!r} in run {run_id}")
        return p

    def _drop_unsaved(self, keep: str) -> None:
        """A new flight replaces the last unsaved one on disk (Save keeps a flight)."""
        for d in self.runs_dir.glob("*/run.json"):
            try:
                meta = json.loads(d.read_text())
            except (OSError, ValueError):
                meta = {}
            if d.parent.name != keep and not meta.get("saved"):
                shutil.rmtree(d.parent, ignore_errors=True)

    # ---------------------------------------------------------------- the job thread
    def _start_event(self, meta: dict, scenarios: list[Scenario]) -> dict:
        s = scenarios[0]
        x0 = -15.0
        x1 = s.distance_m + 150.0  # the look-ahead panel shows up to ~100 m past the vehicle
        return {"type": "start", "id": meta["id"], "kind": meta["kind"], "speed": meta.get("speed"),
                "labels": [x.label() for x in scenarios], "clearance_m": s.clearance_m,
                "distance_m": s.distance_m, "tilt_deg": s.tilt_deg,
                "terrain_name": Path(s.terrain).name,
                "terrain": terrain_profile(s.terrain, s.seed, x0, x1), "x_range": [x0, x1]}  # fmt: skip

    def _launch(self, target, args, start_event: dict, require_watcher: bool) -> None:
        self._stop.clear()
        self._job = {"id": start_event["id"], "require_watcher": require_watcher}
        self.hub.publish(start_event, new_job=True)
        self._thread = threading.Thread(
            target=self._guard, args=(target, args), name="studio-job", daemon=True
        )
        self._thread.start()

    def _end(self, event: dict) -> None:
        self._job["ended"] = True
        self.hub.publish(event)

    def _guard(self, target, args) -> None:
        try:
            target(*args)
        except Exception as e:  # never let a job take the server down: tell the page
            log.exception("studio job failed")
            self.hub.publish({"type": "error", "message": f"the job failed: {type(e).__name__}: {e}"})

    def _should_stop(self, unwatched_since: list) -> str | None:
        if self._stop.is_set():
            return "stopped from the page"
        if self._job and self._job["require_watcher"]:
            if self.hub.watchers:
                unwatched_since[0] = None
            elif unwatched_since[0] is None:
                unwatched_since[0] = time.monotonic()
            elif time.monotonic() - unwatched_since[0] > WATCHER_GRACE_S:
                return "stopped: no page is watching (the tab was closed)"
        return None

    def _pace(self, wall0: float, sim0: float, sim_t: float, speed: float) -> None:
        if speed > 0:
            ahead = wall0 + (sim_t - sim0) / speed - time.perf_counter()
            if ahead > 0:
                self._stop.wait(min(ahead, 0.1))

    def _paced(self, step, t, frame, speed: float, t0: float) -> str | None:
        """Step (``step()``: False when every flight is over) paced to ``speed`` x real time on the flights'
        clock ``t()`` from ``t0``, a frame every ``FRAME_S`` (with the live metrics every ``METRICS_S``:
        ``frame(metrics)``). Returns why it stopped early (None: flown to its end)."""
        wall0 = time.perf_counter()
        next_frame = next_metrics = 0.0
        unwatched = [None]
        while step():
            now = time.perf_counter()
            if now >= next_frame:
                next_frame = now + FRAME_S
                frame(now >= next_metrics)
                if now >= next_metrics:
                    next_metrics = now + METRICS_S
                stopped = self._should_stop(unwatched)
                if stopped:
                    return stopped
            self._pace(wall0, t0, t(), speed)
        return None

    def _frames(self, tracks: list[Track], metrics: bool) -> None:
        runs = []
        for tr in tracks:
            d = tr.delta() or {"label": tr.label}
            if metrics:
                d["live"] = tr.live_metrics()
            runs.append(d)
        self.hub.publish(_finite({"type": "frame", "runs": runs}))

    def _fly(self, flights: list[LiveFlight], speed: float, run_dir: Path, meta: dict) -> None:
        stopped = None
        tracks = [f.track for f in flights]
        active = list(flights)

        def step() -> bool:
            active[:] = [f for f in active if f.step()]
            return bool(active)

        try:
            t0 = flights[0].t
            stopped = self._paced(step, lambda: active[0].t, lambda m: self._frames(tracks, m), speed, t0)
            self._frames(tracks, True)
        finally:
            results = [f.finish(stopped) for f in flights]
            meta.update(done=True, results=results)
            (run_dir / "run.json").write_text(json.dumps(meta, indent=2))
            end = {"type": "end", "id": meta["id"], "kind": "flight", "results": results, "stopped": stopped}
            self.last = end
            self._end(end)

    def _fly_survey(self, flight, speed: float, run_id: str) -> None:
        stopped = None
        try:
            frame = lambda m: self._survey_frame(flight, m)  # noqa: E731
            stopped = self._paced(flight.step, lambda: flight.t, frame, speed, flight.t)
            self._survey_frame(flight, False)
        finally:
            result = flight.finish(stopped)
            end = _finite({"type": "end", "id": run_id, "kind": "survey", "results": [result],
                           "stopped": stopped})  # fmt: skip
            self.last = end
            self._end(end)

    def _survey_frame(self, flight, metrics: bool) -> None:
        d = flight.track.delta() or {"label": flight.track.label}
        if metrics:
            d["live"] = flight.live()
        self.hub.publish(_finite({"type": "frame", "runs": [d]}))

    def _replay(self, logs: list, tracks: list[Track], speed: float, run_id: str, results) -> None:
        """Feed the logs' records to the tracks in time order, paced; ``results``: the run's own (a studio
        run) or None (logs from elsewhere: judged here, from what they hold)."""
        from tools.studio.sources import LogFeeder

        feeders = [LogFeeder(tr, tr.tilt_deg or 45.0) for tr in tracks]
        stopped = None
        recs = _replay_records(logs)
        wall0, sim0 = time.perf_counter(), recs[0][0] if recs else 0.0
        next_frame = 0.0
        unwatched = [None]
        for t, i, topic, payload in recs:
            feeders[i].feed(topic, t, payload)
            now = time.perf_counter()
            if now >= next_frame:
                next_frame = now + FRAME_S
                self._frames(tracks, False)
                stopped = self._should_stop(unwatched)
                if stopped:
                    break
            self._pace(wall0, sim0, t, speed)
        self._frames(tracks, True)
        if results is None:
            results = [_judge_logged(tr, f) for tr, f in zip(tracks, feeders, strict=True)]
        self._end(_finite({"type": "end", "id": run_id, "kind": "replay", "results": results,
                           "stopped": stopped}))  # fmt: skip

    def _field(self, src: dict, link, run_id: str) -> None:
        from sitl.links import drain
        from tools.studio.sources import (
            COMPANION_TOPICS,
            TRUTH_TOPICS,
            AlignedTails,
            LogFeeder,
            MavlinkFeeder,
            McapTail,
        )

        tr = Track("field view", 40.0, None)
        # poses from the best source there is: the truth log (with the terrain), else MAVLink, else the
        # companion log's own copy of the autopilot's messages
        feeder = LogFeeder(tr, poses=link is None)
        tails = []
        if src["truth_log"]:
            tails.append(McapTail(src["truth_log"], TRUTH_TOPICS))
        if src["companion_log"]:
            tails.append(McapTail(src["companion_log"], COMPANION_TOPICS))
        logs = AlignedTails(tails)
        mav = None
        if link is not None:
            mav = MavlinkFeeder(tr, poses=not src["truth_log"], hits=not src["companion_log"])
        stopped = None
        unwatched = [None]
        try:
            while True:
                for topic, t, payload in logs.poll():
                    feeder.feed(topic, t, payload)
                if mav is not None:
                    for msg in drain(link):
                        if msg.get_type() != "BAD_DATA":
                            mav.feed(msg)
                self._frames([tr], True)
                stopped = self._should_stop(unwatched)
                if stopped:
                    break
                if tails and logs.ended:
                    stopped = "the flight's logs were closed: it has ended"
                    break
                self._stop.wait(0.1)
        except Exception as e:  # a log that became unreadable: say so, end the view
            stopped = f"field view ended: {e}"
        finally:
            if link is not None:
                link.close()
        res = {
            "label": tr.label,
            "status": tr.status,
            "summary": tr.live_metrics(),
            "ok": None,
            "problems": [],
        }
        self._end(
            _finite({"type": "end", "id": run_id, "kind": "field", "results": [res], "stopped": stopped})
        )


def _start_error(e: BaseException) -> str:
    if isinstance(e, SystemExit):
        return "the SITL refused the settings (see the server log)"
    return str(e) or type(e).__name__


def _replay_records(logs: list) -> list:
    """Every record of the logs the panels use, in time order: (t, run index, topic, payload).
    ``logs``: one (truth log | None, companion log | None) per run."""
    from companion.log.reader import read_log
    from tools.studio.sources import COMPANION_TOPICS, TRUTH_TOPICS

    recs = []
    for i, (truth, comp) in enumerate(logs):
        for path, topics in ((truth, TRUTH_TOPICS), (comp, COMPANION_TOPICS)):
            if path is None:
                continue
            topics = [t for t in topics if t != "/mavlink/in" or truth is None]  # truth has the poses
            res = read_log(path, topics)
            recs.extend((t, i, topic, payload) for topic, t, payload in res.messages)
    recs.sort(key=lambda r: (r[0], r[1]))
    return recs


def _track(scn: Scenario) -> Track:
    from sitl.dynamics import load_preset

    p = load_preset(scn.preset)
    tr = Track(scn.label(), scn.clearance_m, scn.distance_m, (p.thrust_min_n, p.thrust_max_n))
    tr.tilt_deg = scn.tilt_deg
    return tr


def _judge_logged(tr: Track, feeder) -> dict:
    """A logged flight's result from its logs alone: tools.metrics over its truth rows from the
    companion's engagement, with the mission its config asked for, judged by ``tools.metrics.failed``."""
    m = (feeder.config or {}).get("mission", {})
    status = feeder.final_status or tr.status
    out = {"label": tr.label, "status": status, "metrics": None, "summary": None, "cycle_ms": None}
    if not (tr.rows and "clearance" in tr.rows[-1] and m.get("distance_m")):  # no truth, no mission
        out["ok"], out["problems"], out["summary"] = None, [], tr.live_metrics()
        return out
    try:
        metrics = flight_metrics(tr.rows, tr.clearance_m, *tr.thrust_limits, t_from=tr.engaged_t, x_from=0.0,
                                 x_to=m["distance_m"], distance_m=m["distance_m"],
                                 speed_mps=m.get("speed_mps"))  # fmt: skip
    except ValueError as e:
        out["ok"], out["problems"] = False, [str(e)]
        return out
    if tr.engaged_t is None:
        metrics["completed"], metrics["failure"] = False, f"the companion never engaged ({status})"
    out["metrics"], out["summary"] = metrics, summary(metrics)
    out["problems"] = problems_of(metrics, None, status)
    out["ok"] = not out["problems"]
    return out
