"""The studio's HTTP server: the standard library's ThreadingHTTPServer, JSON requests, server-sent events.

    GET  /                      the page (static/index.html, studio.js, studio.css: no CDN, no downloads)
    GET  /api/options           every choice and range (from the registries and the CLIs)
    GET  /api/events            server-sent events: start, frame, end, error (a late page gets the job so far)
    POST /api/start             {"scenario": {...}, "compare": {...} | null, "speed": 0 | 1 | 2 ...}
    POST /api/stop              stop the running job
    POST /api/save              {"id": RUN}: write the PNG report + metrics JSON; download links
    POST /api/upload?name=F     body: a terrain CSV (distance_m,elevation_m); -> its file: name
    POST /api/replay            {"id": RUN, "speed": x}: replay a finished flight from its MCAP logs
    POST /api/field             {"companion_log": PATH, "truth_log": PATH, "udp": CONN}: read-only view
    POST /api/survey            {"survey": {...}, "speed": x}: fly a lawnmower pattern over a 2-D field
    GET  /files/RUN/NAME        a run's file (logs, report, metrics)

Every request that cannot be served gets ``{"error": "..."}`` with status 400 (the page shows it); an
unexpected exception in a handler is logged and answered 500 -- the server keeps serving.
"""

from __future__ import annotations

import contextlib
import json
import logging
import queue
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import parse_qs, unquote, urlparse

from tools.studio.engine import Bench
from tools.studio.options import RequestError

log = logging.getLogger(__name__)

STATIC = Path(__file__).resolve().parent / "static"
MAX_BODY = 8 * 1024 * 1024  # bytes; a terrain CSV or a JSON request is far smaller
KEEPALIVE_S = 10.0
_TYPES = {".html": "text/html; charset=utf-8", ".js": "text/javascript; charset=utf-8",
          ".css": "text/css; charset=utf-8", ".png": "image/png", ".json": "application/json",
          ".mcap": "application/octet-stream", ".csv": "text/csv"}  # fmt: skip


class StudioServer(ThreadingHTTPServer):
    daemon_threads = True  # an open event stream never keeps the process alive
    allow_reuse_address = True

    def __init__(self, addr, bench: Bench):
        self.bench = bench
        self.closing = False
        super().__init__(addr, Handler)

    @property
    def url(self) -> str:
        host, port = self.server_address[:2]
        return f"http://{host}:{port}/"

    def shutdown_all(self) -> None:
        """Stop the job and its thread, end the event streams, stop serving."""
        self.closing = True
        self.bench.close()
        self.shutdown()
        self.server_close()


class Handler(BaseHTTPRequestHandler):
    server: StudioServer
    protocol_version = "HTTP/1.1"

    def log_message(self, fmt, *args) -> None:  # requests go to the debug log, not stderr
        log.debug("%s %s", self.address_string(), fmt % args)

    # ---------------------------------------------------------------- plumbing
    def _send(self, status: int, body: bytes, ctype: str, extra: dict | None = None) -> None:
        self.send_response(status)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        for k, v in (extra or {}).items():
            self.send_header(k, v)
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)

    def _json(self, obj, status: int = 200) -> None:
        self._send(status, json.dumps(obj, allow_nan=False).encode(), "application/json")

    def _error(self, text: str, status: int = 400) -> None:
        self._json({"error": text}, status)

    def _body(self) -> bytes:
        try:
            n = int(self.headers.get("Content-Length") or 0)
        except ValueError:
            raise RequestError("bad Content-Length") from None
        if n < 0 or n > MAX_BODY:
            raise RequestError(f"request too large ({n} bytes; at most {MAX_BODY // 1024 // 1024} MiB)")
        return self.rfile.read(n) if n else b""

    def _json_body(self):
        raw = self._body()
        if not raw:
            return {}
        try:
            return json.loads(raw)
        except (ValueError, UnicodeDecodeError) as e:
            raise RequestError(f"the request is not valid JSON: {e}") from None

    def _dispatch(self, routes: dict) -> None:
        url = urlparse(self.path)
        path = url.path
        handler = routes.get(path)
        if handler is None:
            for prefix, h in routes.items():
                if len(prefix) > 1 and prefix.endswith("/") and path.startswith(prefix):
                    handler = h
                    break
        if handler is None:
            self._error(f"no such page {path!r}", 404)
            return
        try:
            handler(url)
        except RequestError as e:
            self._error(str(e))
        except (BrokenPipeError, ConnectionResetError):
            pass
        except Exception as e:  # a bug must not take the studio down: log it and tell the page
            log.exception("handler %s failed", path)
            with contextlib.suppress(OSError):
                self._error(f"internal error: {type(e).__name__}: {e}", 500)

    # ---------------------------------------------------------------- GET
    def do_GET(self) -> None:
        self._dispatch({"/": self._static, "/static/": self._static, "/api/options": self._options,
                        "/api/events": self._events, "/files/": self._file})  # fmt: skip

    def do_HEAD(self) -> None:  # the page and its files (an event stream has no head to give)
        self._dispatch({"/": self._static, "/static/": self._static, "/api/options": self._options})

    def _static(self, url) -> None:
        name = "index.html" if url.path == "/" else url.path[len("/static/") :]
        p = STATIC / name
        if "/" in name or name.startswith(".") or not p.is_file():
            self._error(f"no such file {name!r}", 404)
            return
        self._send(200, p.read_bytes(), _TYPES.get(p.suffix, "application/octet-stream"))

    def _options(self, url) -> None:
        self._json(self.server.bench.options())

    def _file(self, url) -> None:
        parts = unquote(url.path[len("/files/") :]).split("/")
        if len(parts) != 2:
            raise RequestError("a file is /files/RUN/NAME")
        p = self.server.bench.file_path(*parts)
        self._send(200, p.read_bytes(), _TYPES.get(p.suffix, "application/octet-stream"),
                   {"Content-Disposition": f'attachment; filename="{p.name}"'})  # fmt: skip

    def _events(self, url) -> None:
        hub = self.server.bench.hub
        self.send_response(HTTPStatus.OK)
        self.send_header("Content-Type", "text/event-stream")
        self.send_header("Cache-Control", "no-store")
        self.send_header("Connection", "close")
        self.end_headers()
        self.close_connection = True
        q = hub.subscribe()
        try:
            self.wfile.write(b": studio\n\n")
            self.wfile.flush()
            while not self.server.closing:
                try:
                    text = q.get(timeout=KEEPALIVE_S)
                except queue.Empty:
                    text = None
                # a comment line as keep-alive: a closed tab shows up as a failed write
                self.wfile.write(b": keep-alive\n\n" if text is None else f"data: {text}\n\n".encode())
                self.wfile.flush()
        except OSError:
            pass  # the page went away
        finally:
            hub.unsubscribe(q)

    # ---------------------------------------------------------------- POST
    def do_POST(self) -> None:
        origin = self.headers.get("Origin")
        if origin and urlparse(origin).netloc != self.headers.get("Host"):
            # another web site's page posting to the local studio (it could start flights or read logs)
            self._error(f"cross-site request from {origin} refused", 403)
            return
        self._dispatch({"/api/start": self._start, "/api/stop": self._stop, "/api/save": self._save,
                        "/api/upload": self._upload, "/api/replay": self._replay,
                        "/api/field": self._field, "/api/survey": self._survey})  # fmt: skip

    def _start(self, url) -> None:
        self._json(self.server.bench.start_flight(self._json_body()))

    def _stop(self, url) -> None:
        self._body()
        self._json(self.server.bench.stop())

    def _save(self, url) -> None:
        req = self._json_body()
        run_id = req.get("id") if isinstance(req, dict) else None
        if run_id is not None and not isinstance(run_id, str):
            raise RequestError("id must be a run id string")
        self._json(self.server.bench.save(run_id))

    def _upload(self, url) -> None:
        name = (parse_qs(url.query).get("name") or ["terrain.csv"])[0]
        raw = self._body()
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError:
            raise RequestError(f"uploaded terrain {name!r} is not a UTF-8 text CSV") from None
        self._json({"terrain": self.server.bench.upload_terrain(name, text)})

    def _replay(self, url) -> None:
        self._json(self.server.bench.start_replay(self._json_body()))

    def _field(self, url) -> None:
        self._json(self.server.bench.start_field(self._json_body()))

    def _survey(self, url) -> None:
        self._json(self.server.bench.start_survey(self._json_body()))


def make_server(bench: Bench, host: str = "127.0.0.1", port: int = 8765) -> StudioServer:
    return StudioServer((host, port), bench)
