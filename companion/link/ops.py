"""Operations awaiting the autopilot: a command and its COMMAND_ACK, a mode switch confirmed by the
heartbeat, arming, a parameter's bits set and verified. Non-blocking; driven by the link's messages and
paced by the autopilot's heartbeats (so speed-up and lockstep change nothing)."""

from __future__ import annotations

import enum
import logging
import math
import os

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from companion.link import encode  # noqa: E402
from companion.link.encode import Flavor, command_name, result_name  # noqa: E402
from companion.link.port import LinkPort  # noqa: E402

log = logging.getLogger(__name__)
mavlink = mavutil.mavlink


class OpState(enum.StrEnum):
    PENDING = "pending"
    DONE = "done"
    FAILED = "failed"


class Op:
    """An operation awaiting the autopilot (a command, a mode switch, a parameter). Non-blocking."""

    PENDING, DONE, FAILED = OpState.PENDING, OpState.DONE, OpState.FAILED

    def __init__(self, name: str, max_tries: int | None = 5, retry_heartbeats: int = 2):
        self.name = name
        self.state = Op.PENDING
        self.error = ""
        self.tries = 0
        self.max_tries = max_tries
        self.retry_heartbeats = retry_heartbeats
        self._hb_since_send = 0
        self.started = False

    @property
    def pending(self) -> bool:
        return self.state == Op.PENDING

    @property
    def ok(self) -> bool:
        return self.state == Op.DONE

    def done(self) -> None:
        self.state = Op.DONE
        log.info("%s: done", self.name)

    def fail(self, error: str) -> None:
        self.state = Op.FAILED
        self.error = error
        log.warning("%s failed: %s", self.name, error)

    # --- driven by the Link --------------------------------------------------------------------
    def start(self, link: LinkPort) -> None:
        self.started = True
        self._send(link)

    def _send(self, link: LinkPort) -> None:
        self.tries += 1
        self._hb_since_send = 0
        self.send(link)

    def on_heartbeat(self, link: LinkPort) -> None:
        """One autopilot heartbeat has passed: resend if nothing came back in ``retry_heartbeats``."""
        self._hb_since_send += 1
        if self.pending and self._hb_since_send >= self.retry_heartbeats:
            if self.max_tries is not None and self.tries >= self.max_tries:
                self.fail(self.timeout_message())
            else:
                log.info("%s: no answer, retrying (try %d)", self.name, self.tries + 1)
                self._send(link)

    def timeout_message(self) -> str:
        return f"no answer after {self.tries} tries"

    def send(self, link: LinkPort) -> None:
        raise NotImplementedError

    def on_message(self, link: LinkPort, msg) -> None:
        pass

    def key(self):
        """Ops with the same key run one at a time (COMMAND_ACK names only the command)."""
        return self.name


class CommandOp(Op):
    """COMMAND_LONG awaiting its COMMAND_ACK; ``retry_results`` retry, other non-ACCEPTED results fail."""

    def __init__(
        self,
        command: int,
        params=(0, 0, 0, 0, 0, 0, 0),
        name: str | None = None,
        max_tries: int | None = 5,
        retry_results=(),
        accept_any: bool = False,
    ):
        super().__init__(name or command_name(command), max_tries=max_tries)
        self.command = command
        self.params = tuple(float(p) for p in params) + (0.0,) * (7 - len(params))
        self.retry_results = set(retry_results)
        self.accept_any = accept_any
        self.result: int | None = None

    def key(self):
        return ("cmd", self.command)

    def send(self, link: LinkPort) -> None:
        self._st_seq = link.statustext_seq
        link.send(
            mavlink.MAVLink_command_long_message(
                link.target_system, link.target_component, self.command, self.tries - 1, *self.params
            )
        )

    def timeout_message(self) -> str:
        return f"no COMMAND_ACK for {command_name(self.command)} after {self.tries} tries"

    def on_message(self, link: LinkPort, msg) -> None:
        if msg.get_type() != "COMMAND_ACK" or msg.command != self.command:
            return
        self.result = msg.result
        self.on_ack(link, msg.result)

    def on_ack(self, link: LinkPort, result: int) -> None:
        if result == mavlink.MAV_RESULT_ACCEPTED or self.accept_any:
            if result != mavlink.MAV_RESULT_ACCEPTED:
                log.info("%s: autopilot answered %s", self.name, result_name(result))
            self.done()
        elif result == mavlink.MAV_RESULT_IN_PROGRESS:
            pass
        elif result in self.retry_results and (self.max_tries is None or self.tries < self.max_tries):
            log.info("%s: %s, will retry", self.name, result_name(result))
        else:
            said = ""
            if link.statustext_seq != getattr(self, "_st_seq", link.statustext_seq):
                said = f' (autopilot: "{link.last_statustext}")'
            self.fail(f"autopilot answered {result_name(result)} to {command_name(self.command)}{said}")


class ModeOp(CommandOp):
    """DO_SET_MODE, confirmed by the heartbeat's custom_mode.

    PX4 >= 1.17 answers with two COMMAND_ACKs (the receiver's ACCEPTED, then the commander's verdict),
    so an ACCEPTED is not the end: the mode counts as set when the heartbeat shows it; a later
    rejection fails (or is retried when temporary).
    """

    def __init__(self, flavor: Flavor, mode: str, max_tries: int | None = 30):
        super().__init__(
            mavlink.MAV_CMD_DO_SET_MODE,
            encode.mode_params(flavor, mode),
            name=f"set mode {mode}",
            max_tries=max_tries,
            # ArduPilot accepts any mode while disarmed (its checks refuse the arming instead) but refuses a
            # position mode while armed without a position estimate (FAILED, "Mode change to GUIDED failed:
            # requires position"); PX4 answers TEMPORARILY_REJECTED until it can: both retry.
            retry_results=(mavlink.MAV_RESULT_TEMPORARILY_REJECTED, mavlink.MAV_RESULT_FAILED),
        )
        self.mode = mode
        self.flavor = flavor

    def start(self, link: LinkPort) -> None:
        if link.custom_mode is not None and encode.mode_matches(self.flavor, link.custom_mode, self.mode):
            self.started = True
            self.done()
            return
        super().start(link)

    def on_ack(self, link: LinkPort, result: int) -> None:
        if result in (mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_IN_PROGRESS):
            return  # wait for the heartbeat
        super().on_ack(link, result)

    def on_message(self, link: LinkPort, msg) -> None:
        if msg.get_type() == "HEARTBEAT" and link.is_autopilot(msg):
            if encode.mode_matches(self.flavor, msg.custom_mode, self.mode):
                self.done()
            return
        super().on_message(link, msg)


class ArmOp(CommandOp):
    """ARM_DISARM, confirmed by the heartbeat's armed flag. Arming refusals before the EKF is ready retry."""

    def __init__(self, arm: bool = True, max_tries: int | None = 30):
        super().__init__(
            mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
            (1.0 if arm else 0.0,),
            name="arm" if arm else "disarm",
            max_tries=max_tries,
            retry_results=(
                mavlink.MAV_RESULT_TEMPORARILY_REJECTED,
                mavlink.MAV_RESULT_FAILED,
                mavlink.MAV_RESULT_DENIED,
            ),
        )
        self.arm = arm
        self._acked = False

    def start(self, link: LinkPort) -> None:
        if link.armed == self.arm:
            self.started = True
            self.done()
            return
        super().start(link)

    def on_ack(self, link: LinkPort, result: int) -> None:
        if result == mavlink.MAV_RESULT_ACCEPTED:
            self._acked = True
            if link.armed == self.arm:
                self.done()
            return
        super().on_ack(link, result)

    def on_message(self, link: LinkPort, msg) -> None:
        if msg.get_type() == "HEARTBEAT" and link.is_autopilot(msg):
            if link.armed == self.arm:
                self.done()
            return
        super().on_message(link, msg)


class ParamBitOp(Op):
    """Make sure bits ``mask`` of int parameter ``param`` are set: read, set if needed, verify.

    A PARAM_VALUE is not tied to the request it answers: on a link that duplicates or reorders, the
    answer to the read can arrive after the PARAM_SET. So an answer without the bits is not the verdict
    on a set: the set is sent again (as pymavlink's ``mavset`` and ground stations resend a PARAM_SET
    until its PARAM_VALUE comes), and only ``max_tries`` PARAM_SETs all answered without the bits fail.
    """

    def __init__(self, param: str, mask: int, max_tries: int | None = 5):
        super().__init__(f"set {param} |= {mask}", max_tries=max_tries)
        self.param = param
        self.mask = mask
        self.value: int | None = None
        self.before: int | None = None  # the value first read (what to restore when it was changed)
        self._set_value: int | None = None
        self._answered_without = False  # a PARAM_VALUE without the bits came after a PARAM_SET

    def key(self):
        return ("param", self.param)

    @property
    def changed(self) -> bool:
        """The bits were set by this op (the autopilot's value was ``before``, now ``value``)."""
        return self.ok and self.before is not None and self.before != self.value

    def send(self, link: LinkPort) -> None:
        pid = self.param.encode()
        if self._set_value is None:
            link.send(
                mavlink.MAVLink_param_request_read_message(link.target_system, link.target_component, pid, -1)
            )
        else:
            link.send(
                mavlink.MAVLink_param_set_message(
                    link.target_system,
                    link.target_component,
                    pid,
                    float(self._set_value),
                    mavlink.MAV_PARAM_TYPE_INT32,
                )
            )

    def timeout_message(self) -> str:
        if self._set_value is None:
            return f"no PARAM_VALUE for {self.param} after {self.tries} tries of PARAM_REQUEST_READ"
        if self._answered_without:
            return self._kept_message()
        return f"no PARAM_VALUE for {self.param} after {self.tries} tries of PARAM_SET"

    def _kept_message(self) -> str:
        return (
            f"autopilot kept {self.param} = {self.value} after {self.tries} PARAM_SETs of {self._set_value} "
            f"(bits {self.mask} not set)"
        )

    def on_message(self, link: LinkPort, msg) -> None:
        if not _is_param(msg, self.param):
            return
        if not math.isfinite(msg.param_value):
            self.fail(f"autopilot reported {self.param} = {msg.param_value}")
            return
        self.value = int(round(msg.param_value))
        if self.before is None:
            self.before = self.value
        if self.value & self.mask == self.mask:
            self.done()
        elif self._set_value is None:
            self._set_value = self.value | self.mask
            self.tries = 0  # the sets have tries of their own
            self._send(link)
        elif self.max_tries is not None and self.tries >= self.max_tries:
            self._answered_without = True
            self.fail(self._kept_message())
        else:  # an old answer (to the read, or to an earlier set) or a refusal: set again
            self._answered_without = True
            log.info("%s: PARAM_VALUE %d without the bits, set again", self.name, self.value)
            self._send(link)


def _is_param(msg, param: str) -> bool:
    """Whether ``msg`` is the PARAM_VALUE of ``param`` (its id is NUL-padded; bytes in some versions)."""
    if msg.get_type() != "PARAM_VALUE":
        return False
    pid = msg.param_id
    if isinstance(pid, bytes):
        pid = pid.decode("ascii", "replace")
    return pid.rstrip("\x00") == param


class ParamReadOp(Op):
    """Read parameter ``param``: PARAM_REQUEST_READ until its PARAM_VALUE; ``value`` is a float."""

    def __init__(self, param: str, max_tries: int | None = 5):
        super().__init__(f"read {param}", max_tries=max_tries)
        self.param = param
        self.value: float | None = None

    def key(self):
        return ("param", self.param)

    def send(self, link: LinkPort) -> None:
        link.send(
            mavlink.MAVLink_param_request_read_message(
                link.target_system, link.target_component, self.param.encode(), -1
            )
        )

    def timeout_message(self) -> str:
        return f"no PARAM_VALUE for {self.param} after {self.tries} tries"

    def on_message(self, link: LinkPort, msg) -> None:
        if not _is_param(msg, self.param):
            return
        if not math.isfinite(msg.param_value):
            self.fail(f"autopilot reported {self.param} = {msg.param_value}")
            return
        self.value = float(msg.param_value)
        self.done()


class ParamRestoreOp(Op):
    """Put int parameter ``param`` back to ``value``, but only while it is still ``expect`` (what the
    companion set): read it; ``expect`` -> PARAM_SET ``value``, verified by the PARAM_VALUE that answers
    it (the autopilot's stored value). Already ``value``: done. Anything else (someone changed it since):
    done without a write, ``note`` says so."""

    def __init__(self, param: str, expect: int, value: int, max_tries: int | None = 10):
        super().__init__(f"restore {param} = {value}", max_tries=max_tries)
        self.param, self.expect, self.value = param, expect, value
        self.now: int | None = None  # the value last reported
        self.note = ""
        self._setting = False

    def key(self):
        return ("param", self.param)

    def send(self, link: LinkPort) -> None:
        pid = self.param.encode()
        ts, tc = link.target_system, link.target_component
        if self._setting:
            msg = mavlink.MAVLink_param_set_message(
                ts, tc, pid, float(self.value), mavlink.MAV_PARAM_TYPE_INT32
            )
        else:
            msg = mavlink.MAVLink_param_request_read_message(ts, tc, pid, -1)
        link.send(msg)

    def timeout_message(self) -> str:
        what = "PARAM_SET" if self._setting else "PARAM_REQUEST_READ"
        return f"no PARAM_VALUE for {self.param} after {self.tries} tries of {what}"

    def on_message(self, link: LinkPort, msg) -> None:
        if not _is_param(msg, self.param) or not math.isfinite(msg.param_value):
            return
        self.now = int(round(msg.param_value))
        if self.now == self.value:
            self.done()
        elif self._setting:  # an answer to the read, or a refusal: set again (tries bound it)
            if self.max_tries is not None and self.tries >= self.max_tries:
                self.fail(
                    f"autopilot kept {self.param} = {self.now} after {self.tries} PARAM_SETs of {self.value}"
                )
            else:
                self._send(link)
        elif self.now == self.expect:
            self._setting, self.tries = True, 0
            self._send(link)
        else:
            self.note = f"{self.param} is {self.now}, not the {self.expect} the companion set: left as it is"
            self.done()


def describe_result(op: Op) -> str:
    return f"{op.name}: {op.state}" + (f" ({op.error})" if op.error else "")


__all__ = [
    "ArmOp",
    "CommandOp",
    "ModeOp",
    "Op",
    "OpState",
    "ParamBitOp",
    "ParamReadOp",
    "ParamRestoreOp",
    "describe_result",
    "result_name",
]
