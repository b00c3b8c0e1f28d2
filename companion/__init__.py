"""Terrain look-ahead companion: rangefinder -> terrain map -> planner -> controller -> MAVLink."""

__version__ = "0.1.0"
