"""Along-track terrain map built from attitude-compensated beam hits."""

from companion.terrain.lookahead import GroundSeen, ground_seen, ground_seen_ctx
from companion.terrain.map import MapWindow, TerrainMap

__all__ = ["GroundSeen", "MapWindow", "TerrainMap", "ground_seen", "ground_seen_ctx"]
