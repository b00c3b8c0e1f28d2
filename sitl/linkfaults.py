"""Link faults: a fault-injecting layer on a MAVLink link (the in-memory pipe or a UDP socket).

``inject(link, faults, clock, direction)`` wraps one end's ``recv`` (and the pipe's ``pending``): every
datagram that arrives at that end first passes through the faults, in arrival order, with one random
stream per (seed, direction), so a flight in lockstep is the same for a seed:

* ``loss``: the probability a datagram is dropped;
* ``latency_s`` + ``jitter_s``: each datagram is delivered ``latency_s + U(0, jitter_s)`` later (a jitter
  larger than the datagram spacing reorders them);
* ``reorder``: the probability a datagram is held back and delivered right after the next one;
* ``duplicate``: the probability a datagram is delivered twice;
* ``garbage``: the probability a burst of ``garbage_n`` garbage datagrams, each 1..``garbage_bytes``
  random bytes, arrives before a datagram (some start with the MAVLink 2 start byte);
* ``start_s``: the faults above act from this time of the clock on (a fault mid-flight, after the
  set-up);
* ``outages``: windows ``(start_s, duration_s)`` of the clock in which nothing arrives (both directions
  when both ends are wrapped with the same faults).

Every fault injected is counted and, with ``record(t, row)``, recorded (the runner writes them to the
truth log's ``/link_faults`` topic). A spec string (``LinkFaults.parse``) names them for the CLI and
the flight runner: ``loss=0.05,latency=0.03,jitter=0.02,reorder=0.02,dup=0.02,garbage=0.01,outage=3+2``
(``from=S`` sets ``start_s``; ``outage=START+DUR``, repeatable with ``;`` between windows:
``outage=3+2;10+0.5``).
"""

from __future__ import annotations

import contextlib
import heapq
import random
from collections import Counter
from dataclasses import dataclass, fields

TOPIC = "/link_faults"
SCHEMA = {
    "title": "sitl.LinkFault",
    "type": "object",
    "properties": {
        "t": {"type": "number", "description": "s, simulated time the fault was injected"},
        "dir": {"type": "string", "description": "uplink (to the autopilot) | downlink (to the companion)"},
        "kind": {"type": "string", "description": "loss | delay | reorder | duplicate | garbage | outage"},
        "bytes": {"type": "integer", "description": "the datagram's (or burst's) length"},
        "delay_s": {"type": "number", "description": "s, the delivery delay (delay only)"},
    },
    "required": ["t", "dir", "kind"],
}
_KEYS = {  # spec key -> field
    "loss": "loss",
    "latency": "latency_s",
    "jitter": "jitter_s",
    "reorder": "reorder",
    "dup": "duplicate",
    "duplicate": "duplicate",
    "garbage": "garbage",
    "garbage_bytes": "garbage_bytes",
    "garbage_n": "garbage_n",
    "outage": "outages",
    "seed": "seed",
    "from": "start_s",
}


class LinkFaultError(ValueError):
    """A link-fault spec that cannot be used: one line naming the key and the value."""


@dataclass(frozen=True)
class LinkFaults:
    loss: float = 0.0
    latency_s: float = 0.0
    jitter_s: float = 0.0
    reorder: float = 0.0
    duplicate: float = 0.0
    garbage: float = 0.0
    garbage_bytes: int = 64
    garbage_n: int = 1
    outages: tuple[tuple[float, float], ...] = ()
    seed: int = 0
    start_s: float = 0.0

    def __post_init__(self) -> None:
        for name in ("loss", "reorder", "duplicate", "garbage"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise LinkFaultError(f"link fault {name} must be a probability in [0, 1], not {v}")
        for name in ("latency_s", "jitter_s"):
            if not 0.0 <= getattr(self, name) < 60.0:
                raise LinkFaultError(f"link fault {name} must be in [0, 60) s, not {getattr(self, name)}")
        if self.start_s < 0.0:
            raise LinkFaultError(f"link fault from must be >= 0 s, not {self.start_s}")
        for name in ("garbage_bytes", "garbage_n"):
            if getattr(self, name) < 1:
                raise LinkFaultError(f"link fault {name} must be >= 1, not {getattr(self, name)}")
        for start, dur in self.outages:
            if start < 0.0 or dur <= 0.0:
                raise LinkFaultError(f"link outage {start}+{dur}: start must be >= 0 s and duration > 0 s")

    @classmethod
    def parse(cls, spec: str, seed: int = 0) -> LinkFaults:
        """``key=value`` pairs separated by commas (see the module docstring); ``""`` = no faults."""
        kw: dict = {"seed": seed}
        types = {f.name: f.type for f in fields(cls)}
        for item in filter(None, (s.strip() for s in spec.split(","))):
            key, sep, value = item.partition("=")
            name = _KEYS.get(key.strip())
            if not sep or name is None:
                raise LinkFaultError(
                    f"link fault {item!r}: expected KEY=VALUE with KEY one of {', '.join(_KEYS)}"
                )
            try:
                if name == "outages":
                    kw[name] = tuple(
                        (float(a), float(b)) for a, _, b in (w.partition("+") for w in value.split(";"))
                    )
                else:
                    kw[name] = (int if types[name] in (int, "int") else float)(value)
            except ValueError:
                raise LinkFaultError(f"link fault {key}: not a number: {value!r}") from None
        return cls(**kw)

    @property
    def any(self) -> bool:
        return any(
            (
                self.loss,
                self.latency_s,
                self.jitter_s,
                self.reorder,
                self.duplicate,
                self.garbage,
                self.outages,
            )
        )

    def in_outage(self, t: float) -> bool:
        return any(start <= t < start + dur for start, dur in self.outages)


class FaultyEnd:
    """The fault layer on one link end's input; ``counts`` holds what it did."""

    def __init__(self, link, faults: LinkFaults, clock, direction: str, record=None):
        self.link, self.faults, self.clock, self.direction = link, faults, clock, direction
        self._record = record
        self._recv = link.recv
        self._pending = getattr(link, "pending", None)
        self._rng = random.Random(f"{faults.seed}:{direction}")
        self._held: list[tuple[float, int, bytes]] = []  # (release time, sequence, datagram)
        self._back: bytes | None = None  # a datagram held back behind the next one (reorder)
        self._seq = 0
        self._empty = b""
        self.counts: Counter = Counter()
        link.recv = self.recv
        if self._pending is not None:
            link.pending = self.pending

    def detach(self) -> None:
        """Take the faults off: the link's input as it was (what is held back is dropped)."""
        self.link.recv = self._recv
        if self._pending is not None:
            self.link.pending = self._pending
        self._held.clear()
        self._back = None

    def _note(self, t: float, kind: str, n: int, **extra) -> None:
        self.counts[kind] += 1
        if self._record is not None:
            self._record(t, {"t": t, "dir": self.direction, "kind": kind, "bytes": n, **extra})

    def _push(self, release: float, data: bytes) -> None:
        heapq.heappush(self._held, (release, self._seq, data))
        self._seq += 1

    def _admit(self, now: float, data: bytes) -> None:
        f, rng = self.faults, self._rng
        self.counts["datagrams"] += 1
        if f.in_outage(now):
            self._note(now, "outage", len(data))
            if self._back is not None:  # what was held back is lost with the link
                self._note(now, "outage", len(self._back))
                self._back = None
            return
        if now < f.start_s:
            self._push(now, data)
            return
        if f.loss and rng.random() < f.loss:
            self._note(now, "loss", len(data))
            return
        if f.garbage and rng.random() < f.garbage:
            for _ in range(f.garbage_n):
                n = rng.randint(1, f.garbage_bytes)
                burst = rng.randbytes(n)
                if rng.random() < 0.5:
                    burst = b"\xfd" + burst[1:]
                self._note(now, "garbage", n)
                self._push(now, burst)
        delay = f.latency_s + (rng.uniform(0.0, f.jitter_s) if f.jitter_s else 0.0)
        if delay > 0.0:
            self._note(now, "delay", len(data), delay_s=delay)
        copies = 1
        if f.duplicate and rng.random() < f.duplicate:
            self._note(now, "duplicate", len(data))
            copies = 2
        if f.reorder and self._back is None and rng.random() < f.reorder:
            self._note(now, "reorder", len(data))
            self._back = data
            return
        for _ in range(copies):
            self._push(now + delay, data)
        if self._back is not None:  # the held-back datagram now follows this one
            self._push(now + delay, self._back)
            self._back = None

    def _pull(self, now: float) -> None:
        while True:
            data = self._recv(65535)
            if not data:
                self._empty = data
                return
            if not isinstance(data, (bytes, bytearray)):
                data = bytes(data, "latin-1")
            self._admit(now, bytes(data))

    def recv(self, n=None):
        now = self.clock()
        self._pull(now)
        if self._held and self._held[0][0] <= now:
            return heapq.heappop(self._held)[2]
        return self._empty

    def pending(self) -> int:
        now = self.clock()
        due = sum(1 for r, _, _ in self._held if r <= now)
        return due + (self._pending() if self._pending is not None else 0)


def inject(link, faults: LinkFaults, clock, direction: str, record=None) -> FaultyEnd:
    """Put ``faults`` on what arrives at ``link`` (``direction`` names it in the counts and records)."""
    return FaultyEnd(link, faults, clock, direction, record)


class _SocketEnd:
    """A non-blocking UDP socket read as a link end (``recv`` returns ``b""`` when nothing is there)."""

    def __init__(self, sock):
        self.sock = sock
        self.peer = None

    def recv(self, n=None) -> bytes:
        try:
            data, addr = self.sock.recvfrom(65535)
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError:  # ICMP port unreachable from a peer that is not up yet
            return b""
        self.peer = addr
        return data


class Relay:
    """A fault-injecting UDP relay between two processes: the autopilot sends to ``listen_port``; what
    it sends goes, through the faults, to ``forward_port`` (the companion's ``udpin``), and the answers
    come back through the faults the same way. The clock is the wall clock (``time.monotonic``) from
    the autopilot's first datagram; run it with ``start()`` (a daemon thread) and ``stop()``."""

    def __init__(self, listen_port: int, forward_port: int, faults: LinkFaults, host: str = "127.0.0.1"):
        import socket
        import threading
        import time

        self._time = time.monotonic
        self._t0: float | None = None  # the autopilot's first datagram: the faults' time 0
        clock = lambda: 0.0 if self._t0 is None else self._time() - self._t0  # noqa: E731
        self.a = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # the autopilot's side
        self.a.bind((host, listen_port))
        self.b = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # the companion's side
        self.b.bind((host, 0))
        for s in (self.a, self.b):
            s.setblocking(False)
        self.to_companion = (host, forward_port)
        self._a, self._b = _SocketEnd(self.a), _SocketEnd(self.b)
        self.downlink = FaultyEnd(self._a, faults, clock, "downlink")
        self.uplink = FaultyEnd(self._b, faults, clock, "uplink")
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True, name="linkfaults-relay")

    @property
    def counts(self) -> dict:
        return {"uplink": dict(self.uplink.counts), "downlink": dict(self.downlink.counts)}

    def start(self) -> Relay:
        self._thread.start()
        return self

    def _run(self) -> None:
        import select

        while not self._stop.is_set():
            select.select([self.a, self.b], [], [], 0.002)
            if self._t0 is None and self._a.peer is not None:
                self._t0 = self._time()
            while (d := self.downlink.recv()) != b"":
                self._send(self.b, d, self.to_companion)
            while (d := self.uplink.recv()) != b"":
                if self._a.peer is not None:
                    self._send(self.a, d, self._a.peer)

    @staticmethod
    def _send(sock, data: bytes, addr) -> None:
        with contextlib.suppress(OSError):  # the peer is gone or not up yet: lost, as on a real link
            sock.sendto(data, addr)

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(2.0)
        self.a.close()
        self.b.close()
