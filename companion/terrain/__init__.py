"""Along-track terrain map built from attitude-compensated beam hits."""

from companion.terrain.map import MapWindow, TerrainMap

__all__ = ["MapWindow", "TerrainMap"]
