"""What the companion knows about the autopilot, fed message by message: pure (no I/O, no clock).

Identity (which autopilot: the one of ``sysid``, or the only one on the link, :meth:`AutopilotState.waiting`
says why none yet; then its flavor, system/component ids), mode, armed, landed state, autopilot time
(the newest ``time_boot_ms``), reboots (``time_boot_ms`` going back on one message type), and the
autopilot's STATUSTEXT (multi-chunk texts joined).
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from companion.link import encode  # noqa: E402
from companion.link.encode import Flavor  # noqa: E402

mavlink = mavutil.mavlink

# Heartbeats from these vehicle types are never the autopilot.
_NOT_AUTOPILOT_TYPES = {
    mavlink.MAV_TYPE_GCS,
    mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
    mavlink.MAV_TYPE_GIMBAL,
    mavlink.MAV_TYPE_ADSB,
    mavlink.MAV_TYPE_CAMERA,
    mavlink.MAV_TYPE_ANTENNA_TRACKER,
}
_TIMED_TYPES = ("ATTITUDE", "LOCAL_POSITION_NED", "DISTANCE_SENSOR", "SYSTEM_TIME", "GLOBAL_POSITION_INT")
HEARD_SHOWN = 5  # autopilots named in a waiting message (a hostile link may forge many)
REBOOT_BACKSTEP_S = 0.05  # time_boot_ms going back more than this on one message type = reboot


@dataclass(frozen=True, slots=True)
class Fed:
    """What one message changed: ``heartbeat`` (an autopilot heartbeat), ``first`` (its first one),
    ``reboot`` (the autopilot restarted), ``stamp`` (its time_boot_ms, s)."""

    heartbeat: bool = False
    first: bool = False
    reboot: bool = False
    stamp: float | None = None


_NOTHING = Fed()


def describe_source(src: tuple[int, int], kind: tuple[int, int]) -> str:
    """``13/1 (PX4, QUADROTOR)``: system/component id, MAV_AUTOPILOT, MAV_TYPE of a heartbeat's sender."""
    mav_type, autopilot = kind

    def name(enum: str, value: int) -> str:
        e = mavlink.enums[enum].get(value)
        return e.name.removeprefix(enum + "_") if e is not None else str(value)

    return f"{src[0]}/{src[1]} ({name('MAV_AUTOPILOT', autopilot)}, {name('MAV_TYPE', mav_type)})"


class AutopilotState:
    def __init__(self, sysid_wanted: int | None = 0, event=None):
        """``sysid_wanted``: the vehicle's system id; None = auto: the only autopilot on the link, taken at
        its second heartbeat when no other was heard meanwhile (every autopilot heartbeats at >= 1 Hz),
        never one of several; 0 = the first autopilot heard. ``event(text, level)``: where state changes
        are reported."""
        self.sysid_wanted = sysid_wanted
        self.heard: dict[tuple[int, int], tuple[int, int]] = {}  # every autopilot: (sys, comp) -> (type, ap)
        self._waiting_said: str | None = None
        self._event = event or (lambda text, level=logging.INFO: None)
        self.flavor: Flavor | None = None
        self.target_system = sysid_wanted or 1  # until one is taken
        self.target_component = 1
        self.autopilot_type: int | None = None
        self.custom_mode: int | None = None
        self.base_mode = 0
        self.system_status = 0
        self.landed_state: int | None = None
        self.t: float | None = None  # latest autopilot time (s)
        self.reboots = 0
        self.last_statustext = ""
        self.statustext_seq = 0
        self._st_chunks: dict[int, list[str]] = {}
        self._last_type_t: dict[str, float] = {}

    # --- queries ---------------------------------------------------------------------------------
    @property
    def armed(self) -> bool:
        return bool(self.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def mode(self) -> str:
        if self.custom_mode is None or self.flavor is None:
            return "UNKNOWN"
        return encode.mode_name(self.flavor, self.custom_mode)

    def in_mode(self, name: str) -> bool:
        return (
            self.flavor is not None
            and self.custom_mode is not None
            and encode.mode_matches(self.flavor, self.custom_mode, name)
        )

    def intent_mode(self, intent: str) -> str:
        """The flavor's mode for ``"offboard"``, ``"hold"`` or ``"land"``."""
        return encode.INTENT_MODES[self.flavor or Flavor.GENERIC][intent]

    def is_autopilot(self, msg) -> bool:
        """Whether ``msg`` comes from the autopilot we talk to (after the first heartbeat)."""
        return (
            self.flavor is not None
            and msg.get_srcSystem() == self.target_system
            and msg.get_srcComponent() == self.target_component
        )

    def waiting(self) -> str | None:
        """Why no autopilot is taken yet, naming what is heard and the setting that decides (None: taken)."""
        if self.flavor is not None:
            return None
        if not self.heard:
            return "no autopilot heartbeat heard"
        items = sorted(self.heard.items())
        heard = ", ".join(describe_source(src, kind) for src, kind in items[:HEARD_SHOWN])
        heard += f" and {len(items) - HEARD_SHOWN} more" if len(items) > HEARD_SHOWN else ""
        ids = ", ".join(str(i) for i in sorted({src[0] for src, _ in items[:HEARD_SHOWN]}))
        if self.sysid_wanted:
            return (
                f"no autopilot with system id {self.sysid_wanted} (--sysid / [link] sysid), but heard "
                f"{heard}: set --sysid {ids} if that is the vehicle"
            )
        if len(self.heard) > 1:
            return (
                f"{len(self.heard)} autopilots on the link: {heard}; not choosing one: set --sysid "
                f"([link] sysid) to one of {ids}"
            )
        return f"heard {heard}: taken at its next heartbeat if it is the only autopilot on the link"

    def _chosen(self, src: tuple[int, int], new: bool) -> bool:
        if self.sysid_wanted is None:
            return not new and len(self.heard) == 1
        return not self.sysid_wanted or src[0] == self.sysid_wanted

    def _is_autopilot_heartbeat(self, msg) -> bool:
        if msg.autopilot == mavlink.MAV_AUTOPILOT_INVALID or msg.type in _NOT_AUTOPILOT_TYPES:
            return False
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        new = src not in self.heard
        self.heard[src] = (msg.type, msg.autopilot)
        if self.flavor is not None:
            if new:
                self._event(
                    f"another autopilot on the link: {describe_source(src, self.heard[src])}; talking to "
                    f"{self.target_system}/{self.target_component} only",
                    logging.WARNING,
                )
            return self.is_autopilot(msg)
        if self._chosen(src, new):
            return True
        why = self.waiting()
        if why != self._waiting_said and (self.sysid_wanted or len(self.heard) > 1):
            self._event(why)
        self._waiting_said = why
        return False

    # --- feeding ---------------------------------------------------------------------------------
    def feed(self, msg) -> Fed:
        mtype = msg.get_type()
        if mtype == "HEARTBEAT":
            return self._on_heartbeat(msg)
        if self.flavor is not None and self.is_autopilot(msg):
            if mtype in _TIMED_TYPES and hasattr(msg, "time_boot_ms"):
                # each rangefinder is its own stream: an autopilot re-sending a silent sensor's last reading
                # (its old stamp) between another sensor's fresh ones has not rebooted
                key = (mtype, getattr(msg, "id", 0)) if mtype == "DISTANCE_SENSOR" else mtype
                return self._on_time(mtype, msg.time_boot_ms / 1000.0, key)
            if mtype == "EXTENDED_SYS_STATE":
                self.landed_state = msg.landed_state
            elif mtype == "STATUSTEXT":
                self._on_statustext(msg)
        return _NOTHING

    def _on_heartbeat(self, msg) -> Fed:
        if not self._is_autopilot_heartbeat(msg):
            return _NOTHING
        first = self.flavor is None
        if first:
            self.flavor = encode.flavor_of(msg.autopilot)
            self.target_system = msg.get_srcSystem()
            self.target_component = msg.get_srcComponent()
            self.autopilot_type = msg.type
        self._old = (self.custom_mode, self.armed)
        self.custom_mode, self.base_mode, self.system_status = (
            msg.custom_mode,
            msg.base_mode,
            msg.system_status,
        )
        if first:
            self._event(
                f"autopilot {self.target_system}/{self.target_component}: {self.flavor.value}, "
                f"mode {self.mode}, {'armed' if self.armed else 'disarmed'}"
            )
        return Fed(heartbeat=True, first=first)

    def restarted(self) -> None:
        """The autopilot restarted unseen (its streams stopped): no stamp is compared with the old boot's."""
        self._last_type_t.clear()
        self.landed_state = None
        self.t = None  # the new boot's time comes with its first stamp

    def report_changes(self) -> None:
        """Events for the mode/armed change of the last heartbeat (after the link's own events)."""
        old_mode, old_armed = self._old
        if old_mode != self.custom_mode:
            self._event(f"autopilot mode {self.mode}")
        if old_armed != self.armed:
            self._event("autopilot armed" if self.armed else "autopilot disarmed")

    def _on_statustext(self, msg) -> None:
        text = msg.text if isinstance(msg.text, str) else msg.text.decode("ascii", "replace")
        text = text.rstrip("\x00")
        if msg.id:  # a multi-chunk text: a chunk shorter than 50 ends it
            parts = self._st_chunks.setdefault(msg.id, [])
            parts.append(text)
            if len(text) >= 50:
                return
            text = "".join(self._st_chunks.pop(msg.id))
        self.last_statustext = text
        self.statustext_seq += 1
        self._event(f"autopilot says: {text}")

    def _on_time(self, mtype: str, t: float, key=None) -> Fed:
        """``key``: the stream the stamp is compared within (default ``mtype``; DISTANCE_SENSOR: per id)."""
        key = mtype if key is None else key
        prev = self._last_type_t.get(key)
        reboot = prev is not None and t < prev - REBOOT_BACKSTEP_S
        if reboot:
            self.reboots += 1
            self._event(
                f"autopilot reboot: {mtype} time_boot_ms went back {prev:.3f} s -> {t:.3f} s", logging.WARNING
            )
            self._last_type_t.clear()
            self.t = t
            self.landed_state = None
            # the old boot's mode and armed state are not this boot's: unknown until its first heartbeat
            self.custom_mode, self.base_mode, self.system_status = None, 0, 0
        self._last_type_t[key] = t
        if self.t is None or t > self.t:
            self.t = t
        return Fed(reboot=reboot, stamp=t)


__all__ = ["AutopilotState", "Fed", "REBOOT_BACKSTEP_S", "describe_source"]
