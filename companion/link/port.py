"""What the link's parts (ops, operations, setpoints) see of the link: a protocol, so they depend on this
and not on the facade that builds them. :class:`~companion.link.facade.Link` satisfies it; the facade imports
the parts, never the reverse (``tests/test_import_layers.py`` walks the imports and fails on a cycle)."""

from __future__ import annotations

from typing import Protocol

from companion.link.encode import Flavor


class LinkPort(Protocol):
    """The autopilot as the link knows it, and the one way to send to it."""

    @property
    def flavor(self) -> Flavor | None: ...

    @property
    def target_system(self) -> int: ...

    @property
    def target_component(self) -> int: ...

    @property
    def custom_mode(self) -> int | None: ...

    @property
    def armed(self) -> bool: ...

    @property
    def statustext_seq(self) -> int: ...

    @property
    def last_statustext(self) -> str: ...

    def send(self, msg) -> None: ...

    def is_autopilot(self, msg) -> bool: ...

    def poll(self, max_messages: int = 100000) -> list: ...


__all__ = ["LinkPort"]
