"""Who may talk to us: MAVLink 2 message signing (pymavlink's) and the source allow-list.

Signing: a 32-byte secret key shared with the autopilot (ArduPilot ``signing setup`` in MAVProxy, PX4's
``MAV_x_SIGN_CFG``). It comes from a file (``--signing-key-file``) or an environment variable
(``--signing-key-env``, default ``MAVLINK_SIGNING_KEY``) holding either 64 hex digits (the raw key) or
any other text, a passphrase hashed with SHA-256 as MAVProxy's ``signing setup PASSPHRASE`` does. The key
is never logged, printed or put in the config dump (``SigningConfig``'s repr hides it). ``apply`` hands it
to pymavlink's ``mavfile.setup_signing``: every message sent is signed; with ``require`` (the
``--require-signing`` flag) every unsigned or wrongly signed message received is rejected by pymavlink's
parser (it comes back as BAD_DATA) and counted (``counts``); without it unsigned messages are accepted and
counted, wrongly signed ones still rejected.

Allow-list: ``allowed(src, allow)`` is a pure function of a message's (system id, component id) and the
configured ``allow`` entries (``parse_allow(["1:1", "1:*"])``); an empty list allows every source.
"""

from __future__ import annotations

import hashlib
import os
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

DEFAULT_KEY_ENV = "MAVLINK_SIGNING_KEY"
KEY_BYTES = 32
MAX_KEY_FILE_BYTES = 4096  # a key file is a line of text: anything bigger is the wrong file
_HEX = re.compile(r"^[0-9a-fA-F]{64}$")


class SigningError(ValueError):
    """A signing key or allow-list entry that cannot be used; names its source, never the key."""


@dataclass(frozen=True, slots=True)
class SigningConfig:
    key: bytes = field(repr=False)
    require: bool = False  # reject unsigned messages (``--require-signing``)
    source: str = ""  # where the key came from (a file path or "$VAR"), for messages

    def __post_init__(self):
        if len(self.key) != KEY_BYTES:
            raise SigningError(f"signing key from {self.source or 'the caller'} must be {KEY_BYTES} bytes")

    def __repr__(self) -> str:
        return f"SigningConfig(key=<{KEY_BYTES} bytes from {self.source or '?'}>, require={self.require})"

    def to_dict(self) -> dict:
        """What the log may show: where the key came from, never the key."""
        return {"source": self.source, "require": self.require}


def key_from_text(text: str, where: str) -> bytes:
    """64 hex digits -> those 32 bytes; any other non-empty text -> SHA-256 of it (a passphrase)."""
    text = text.strip()
    if not text:
        raise SigningError(f"signing key {where} is empty")
    if _HEX.match(text):
        return bytes.fromhex(text)
    return hashlib.sha256(text.encode("utf-8")).digest()


def load_key(path: str | os.PathLike | None = None, env: str | None = None, environ: Mapping | None = None):
    """(key, source) from ``path`` or from the environment variable ``env``; raises SigningError."""
    if path is not None:
        p = Path(path)
        try:
            if p.stat().st_size > MAX_KEY_FILE_BYTES:
                raise SigningError(f"signing key file {p}: larger than {MAX_KEY_FILE_BYTES} bytes, not a key")
            raw = p.read_bytes()
        except OSError as e:
            raise SigningError(f"signing key file {p}: {e.strerror or e}") from None
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError:
            if len(raw) == KEY_BYTES:  # the raw 32 bytes
                return raw, str(p)
            raise SigningError(f"signing key file {p}: neither text nor {KEY_BYTES} raw bytes") from None
        return key_from_text(text, f"file {p}"), str(p)
    environ = os.environ if environ is None else environ
    name = env or DEFAULT_KEY_ENV
    value = environ.get(name)
    if value is None:
        raise SigningError(f"signing key: environment variable {name} is not set")
    return key_from_text(value, f"${name}"), f"${name}"


def config(
    key_file=None, key_env: str | None = None, require: bool = False, environ: Mapping | None = None
) -> SigningConfig | None:
    """The signing config the flags ask for: None when neither a key file, a key variable nor
    ``require`` is given; ``require`` without a key file reads ``$MAVLINK_SIGNING_KEY``."""
    if key_file is None and key_env is None and not require:
        return None
    key, source = load_key(key_file, key_env, environ)
    return SigningConfig(key, require, source)


def apply(mavfile, cfg: SigningConfig | None, link_id: int = 0) -> None:
    """Sign everything ``mavfile`` sends and check what it receives (pymavlink ``setup_signing``)."""
    if cfg is None:
        return
    require = cfg.require
    mavfile.setup_signing(
        cfg.key,
        sign_outgoing=True,
        allow_unsigned_callback=lambda _mav, _msgid: not require,
        link_id=link_id,
    )


def counts(mavfile) -> dict[str, int]:
    """pymavlink's signing counters of ``mavfile``'s parser: messages with a good signature, with a bad
    one, unsigned ones accepted, and rejected ones (unsigned or wrongly signed, with ``require``)."""
    s = mavfile.mav.signing
    return {
        "signed_ok": s.goodsig_count,
        "bad_signature": s.badsig_count,
        "unsigned_accepted": s.unsigned_count,
        "rejected": s.reject_count,
    }


# --- the source allow-list ---------------------------------------------------------------------
Allow = tuple[tuple[int, int | None], ...]  # (system id, component id or None = any)


def parse_allow(entries: Iterable[str], where: str = "allow-list") -> Allow:
    """``["1:1", "1:*", "255"]`` -> ((1, 1), (1, None), (255, None)); raises SigningError naming the entry."""
    out = []
    for entry in entries:
        text = str(entry).strip()
        m = re.fullmatch(r"(\d{1,3})(?::(\d{1,3}|\*))?", text)
        if m is None:
            raise SigningError(f"{where}: {text!r} is not SYSID, SYSID:COMPID or SYSID:*")
        sysid = int(m.group(1))
        comp = None if m.group(2) in (None, "*") else int(m.group(2))
        if not 1 <= sysid <= 255 or (comp is not None and not 0 <= comp <= 255):
            raise SigningError(f"{where}: {text!r} out of range (system 1-255, component 0-255)")
        out.append((sysid, comp))
    return tuple(out)


def allowed(src: tuple[int, int], allow: Allow) -> bool:
    """Whether a message from ``src`` = (system id, component id) may be acted on; ``()`` allows all."""
    if not allow:
        return True
    sysid, comp = src
    return any(s == sysid and (c is None or c == comp) for s, c in allow)


def message_allowed(msg, allow: Allow) -> bool:
    """``allowed`` for a pymavlink message (BAD_DATA has no source: it passes, to be counted as bad)."""
    if not allow:
        return True
    try:
        if msg.get_type() == "BAD_DATA":
            return True
        return allowed((msg.get_srcSystem(), msg.get_srcComponent()), allow)
    except Exception:  # a message without a header: nobody we know sent it
        return False


def add_arguments(parser) -> None:
    """The signing and allow-list flags, for both programs' CLIs."""
    g = parser.add_argument_group("MAVLink signing and sources")
    g.add_argument(
        "--signing-key-file", metavar="PATH", help="MAVLink 2 signing key: 64 hex digits or a passphrase"
    )
    g.add_argument(
        "--signing-key-env",
        metavar="VAR",
        help=f"environment variable holding the signing key (--require-signing alone: {DEFAULT_KEY_ENV})",
    )
    g.add_argument(
        "--require-signing",
        action="store_true",
        help="reject (and count) unsigned and wrongly signed messages",
    )
    g.add_argument(
        "--allow-source",
        action="append",
        default=[],
        metavar="SYS[:COMP|:*]",
        help="act only on messages from these system[:component] ids (repeatable; default: any)",
    )


def from_args(args, environ: Mapping | None = None) -> tuple[SigningConfig | None, Allow]:
    """(signing config, allow-list) from ``add_arguments``'s flags; raises SigningError."""
    cfg = config(args.signing_key_file, args.signing_key_env, args.require_signing, environ)
    return cfg, parse_allow(args.allow_source, "--allow-source")


__all__ = [
    "DEFAULT_KEY_ENV",
    "SigningConfig",
    "SigningError",
    "add_arguments",
    "allowed",
    "apply",
    "config",
    "counts",
    "from_args",
    "key_from_text",
    "load_key",
    "message_allowed",
    "parse_allow",
]
