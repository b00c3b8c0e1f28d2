"""MCAP logging shared by the companion and the SITL."""

from companion.log.mcap_log import McapLog

__all__ = ["McapLog"]
