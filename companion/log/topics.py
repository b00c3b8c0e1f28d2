"""The companion's log topics: names, JSON schemas and one writer method per topic.

Topics (``t`` = autopilot time in seconds, also the MCAP log time):

* ``/mavlink/in``, ``/mavlink/out`` -- every MAVLink message: ``msgid``, ``type``, ``sysid``, ``compid``,
  ``raw`` (the packet bytes, base64) and ``fields`` (``msg.to_dict()``). Replay reads ``raw``.
* ``/range`` -- one filtered range sample and its earth-frame hit (m).
* ``/terrain/hit`` -- accepted terrain hits ``s``, ``h`` (m), ``variance`` (m^2).
* ``/plan`` -- ``alt_ref`` (m), ``climb_ref`` (m/s), ``speed_ref`` (m/s), vehicle ``x`` (m), and the
  planned profile ``s``/``alt`` (m), decimated.
* ``/command`` -- the controller output after safety (N, rad, m, m/s).
* ``/safety`` -- the safety decision: state, action, speed_scale.
* ``/health`` -- rangefinder health (healthy, stuck, glitching, state, reason).
* ``/state`` -- app state transitions with their reason and the inbound message index ``n_in``.
* ``/cycle`` -- compute time of each control cycle, ``compute_ms`` (ms, wall clock).
* ``/config`` -- the full config once.
* ``/events`` -- every event/transition text (``t``, ``source``, ``text``).
"""

from __future__ import annotations

import base64
import math

import numpy as np

from companion.log.mcap_log import McapLog, jsonable

_NUM = {"type": ["number", "null"]}
_INT = {"type": "integer"}
_STR = {"type": "string"}
_BOOL = {"type": "boolean"}


def _schema(title: str, props: dict, required: list[str] | None = None) -> dict:
    return {
        "title": title,
        "type": "object",
        "properties": {"t": {"type": "number", "description": "autopilot time, s"}, **props},
        "required": ["t", *(required or [])],
    }


_MAV = {
    "msgid": _INT,
    "type": _STR,
    "sysid": _INT,
    "compid": _INT,
    "raw": {"type": "string", "contentEncoding": "base64", "description": "MAVLink packet bytes"},
    "fields": {"type": "object", "description": "pymavlink msg.to_dict()"},
    "n_in": {"type": ["integer", "null"], "description": "inbound messages handled when sent/received"},
}
SCHEMAS: dict[str, dict] = {
    "/mavlink/in": _schema("companion.mavlink_in", _MAV, ["msgid", "raw"]),
    "/mavlink/out": _schema("companion.mavlink_out", _MAV, ["msgid", "raw"]),
    "/range": _schema(
        "companion.range",
        {
            "distance_m": _NUM,
            "min_m": _NUM,
            "max_m": _NUM,
            "quality": _INT,
            "hit_s": _NUM,
            "hit_h": _NUM,
            "accepted": _BOOL,
        },
    ),
    "/terrain/hit": _schema("companion.terrain_hit", {"s": _NUM, "h": _NUM, "variance": _NUM}, ["s", "h"]),
    "/plan": _schema(
        "companion.plan",
        {
            "alt_ref": _NUM,
            "climb_ref": _NUM,
            "speed_ref": _NUM,
            "x": _NUM,
            "planner": _STR,
            "s": {"type": "array", "items": _NUM},
            "alt": {"type": "array", "items": _NUM},
        },
        ["alt_ref"],
    ),
    "/command": _schema(
        "companion.command",
        {
            "mode": _STR,
            "thrust_n": _NUM,
            "pitch": _NUM,
            "alt": _NUM,
            "climb": _NUM,
            "vx": _NUM,
            "x": _NUM,
            "controller": _STR,
            "speed_scale": _NUM,
        },
    ),
    "/safety": _schema(
        "companion.safety", {"state": _STR, "action": {"type": ["string", "null"]}, "speed_scale": _NUM}
    ),
    "/health": _schema(
        "companion.health",
        {
            "healthy": _BOOL,
            "stuck": _BOOL,
            "glitching": _BOOL,
            "state": _STR,
            "reason": _STR,
            "last_good_t": _NUM,
        },
    ),
    "/state": _schema(
        "companion.state", {"state": _STR, "previous": _STR, "reason": _STR, "n_in": _INT}, ["state"]
    ),
    "/cycle": _schema("companion.cycle", {"compute_ms": _NUM, "n": _INT}, ["compute_ms"]),
    "/config": _schema("companion.config", {"config": {"type": "object"}}),
    "/events": _schema("companion.events", {"source": _STR, "text": _STR}, ["text"]),
}


def decimate(s: np.ndarray, alt: np.ndarray, max_points: int = 60) -> tuple[list, list]:
    """At most ``max_points`` evenly spaced samples of the planned profile (always keeps the last)."""
    n = len(s)
    if n <= max_points:
        return list(map(float, s)), list(map(float, alt))
    idx = np.unique(np.linspace(0, n - 1, max_points).round().astype(int))
    return s[idx].astype(float).tolist(), alt[idx].astype(float).tolist()


class CompanionLog:
    """The companion's MCAP log. ``every_message=False`` skips the /mavlink topics."""

    def __init__(self, path, every_message: bool = True):
        self.mcap = McapLog(path)
        self.path = self.mcap.path
        self.every_message = every_message
        for topic, schema in SCHEMAS.items():
            self.mcap.channel(topic, schema)

    def mavlink(self, direction: str, t: float, msg, n_in: int | None = None) -> None:
        if not self.every_message:
            return
        try:
            raw = bytes(msg.get_msgbuf())
        except Exception:  # an unpacked message has no buffer: still log its fields
            raw = b""
        try:
            fields = msg.to_dict()
        except Exception:
            fields = {}
        self.mcap.write(
            f"/mavlink/{direction}",
            t,
            {
                "t": t,
                "msgid": msg.get_msgId(),
                "type": msg.get_type(),
                "sysid": msg.get_srcSystem(),
                "compid": msg.get_srcComponent(),
                "raw": base64.b64encode(raw).decode("ascii"),
                "fields": fields,
                "n_in": n_in,
            },
        )

    def write(self, topic: str, t: float, data: dict) -> None:
        self.mcap.write(topic, t, {"t": t, **data})  # McapLog makes it JSON in one pass

    def config(self, t: float, cfg) -> None:
        self.write("/config", t, {"config": cfg.to_dict() if hasattr(cfg, "to_dict") else cfg})

    def event(self, t: float, source: str, text: str) -> None:
        self.write("/events", t, {"source": source, "text": text})

    def plan(self, t: float, plan, x: float) -> None:
        s, alt = decimate(np.asarray(plan.s, dtype=float), np.asarray(plan.alt, dtype=float))
        self.write(
            "/plan",
            t,
            {
                "alt_ref": plan.alt_ref,
                "climb_ref": plan.climb_ref,
                "speed_ref": plan.speed_ref,
                "x": x,
                "planner": plan.planner,
                "s": s,
                "alt": alt,
            },
        )

    def command(self, t: float, cmd, speed_scale: float) -> None:
        d = jsonable(cmd)
        d.pop("t", None)
        self.write("/command", t, {**d, "speed_scale": speed_scale})

    def cycle(self, t: float, compute_s: float, n: int) -> None:
        self.write("/cycle", t, {"compute_ms": compute_s * 1e3, "n": n})

    def close(self) -> None:
        self.mcap.close()


def finite_or_none(v) -> float | None:
    return float(v) if v is not None and math.isfinite(v) else None
