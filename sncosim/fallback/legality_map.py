"""The legality checks' map geometry, built once per episode from the RoadMap.

- ``DrivableRaster``: the drivable area buffered by the off-drivable tolerance, rasterised lazily
  in tiles of RASTER_TILE_CELLS x RASTER_CELL_M (51.2 m) so a footprint check is an array lookup.
- ``LaneCrossings``: where two lane centre lines first cross (arc lengths, m), computed on demand.
- ``LegalityMap``: both, for one RoadMap; held by the fallback's per-episode context.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import LineString

from sncosim.roadmap import RoadMap

RASTER_CELL_M = 0.2
RASTER_TILE_CELLS = 256  # 51.2 m tiles
MAX_TILES_AT_ONCE = 16  # points spread over more tiles than this are looked up tile by tile
SHARED_END_M = 0.5  # m: centre lines meeting this close to both ends merge or diverge, they do not cross


class DrivableRaster:
    """Lazily rasterised, tolerance-buffered drivable area: O(1) point lookups in numpy."""

    def __init__(self, area, tol: float, cell: float = RASTER_CELL_M, tile: int = RASTER_TILE_CELLS) -> None:
        self.area, self.tol, self.cell, self.tile = area, tol, cell, tile
        self.tiles: dict[tuple[int, int], np.ndarray] = {}

    def _tile(self, ix: int, iy: int) -> np.ndarray:
        key = (ix, iy)
        if key not in self.tiles:
            size = self.cell * self.tile
            x0, y0 = ix * size, iy * size
            local = shapely.clip_by_rect(self.area, x0 - 2 * self.tol - 1, y0 - 2 * self.tol - 1,
                                         x0 + size + 2 * self.tol + 1, y0 + size + 2 * self.tol + 1)
            if local.is_empty:
                self.tiles[key] = np.zeros((self.tile, self.tile), bool)
            else:
                local = local.buffer(self.tol)
                shapely.prepare(local)
                c = (np.arange(self.tile) + 0.5) * self.cell
                gx, gy = np.meshgrid(x0 + c, y0 + c, indexing="ij")
                self.tiles[key] = shapely.contains_xy(local, gx, gy)
        return self.tiles[key]

    def contains(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Boolean array like ``x``: the point (m) lies in the buffered area."""
        gx = np.floor(np.ravel(x) / self.cell).astype(np.int64)
        gy = np.floor(np.ravel(y) / self.cell).astype(np.int64)
        tx0, tx1 = int(gx.min()) // self.tile, int(gx.max()) // self.tile
        ty0, ty1 = int(gy.min()) // self.tile, int(gy.max()) // self.tile
        if (tx1 - tx0 + 1) * (ty1 - ty0 + 1) > MAX_TILES_AT_ONCE:  # spread far apart: tile by tile
            out = np.zeros(gx.shape, bool)
            tx, ty = gx // self.tile, gy // self.tile
            for kx, ky in set(zip(tx.tolist(), ty.tolist())):
                m = (tx == kx) & (ty == ky)
                out[m] = self._tile(kx, ky)[gx[m] - kx * self.tile, gy[m] - ky * self.tile]
            return out.reshape(np.shape(x))
        mosaic = np.block([[self._tile(kx, ky) for ky in range(ty0, ty1 + 1)] for kx in range(tx0, tx1 + 1)])
        out = mosaic[gx - tx0 * self.tile, gy - ty0 * self.tile]
        return out.reshape(np.shape(x))


class LaneCrossings:
    """First crossings of the RoadMap's lane centre lines, computed on demand and remembered."""

    def __init__(self, roadmap: RoadMap) -> None:
        self.roadmap = roadmap
        self._known: dict[tuple[str, str], tuple[float, float] | None] = {}

    def between(self, a: str, b: str) -> tuple[float, float] | None:
        """Arc lengths (m, along a and along b) of the first crossing of lanes a and b, or None."""
        key = (a, b)
        if key not in self._known:
            self._known[key] = _first_crossing(self.roadmap, a, b)
        return self._known[key]


def _first_crossing(roadmap: RoadMap, a: str, b: str) -> tuple[float, float] | None:
    la, lb = roadmap.lanes.get(a), roadmap.lanes.get(b)
    if la is None or lb is None or a == b or len(la.centerline) < 2 or len(lb.centerline) < 2:
        return None
    ga, gb = LineString(la.centerline), LineString(lb.centerline)
    inter = ga.intersection(gb)
    if inter.is_empty:
        return None
    best = None
    for p in (p for p in getattr(inter, "geoms", [inter]) if p.geom_type == "Point"):
        sa, sb = ga.project(p), gb.project(p)
        # lanes that merge (share their end) or diverge (share their start) do not cross
        merge = sa > ga.length - SHARED_END_M and sb > gb.length - SHARED_END_M
        diverge = sa < SHARED_END_M and sb < SHARED_END_M
        if not (merge or diverge) and (best is None or sa < best[0]):
            best = (float(sa), float(sb))
    return best


@dataclass(frozen=True)
class LegalityMap:
    """What the legality checks read from one RoadMap; ``drivable`` is None without a drivable area."""

    roadmap: RoadMap
    drivable: DrivableRaster | None
    crossings: LaneCrossings

    @staticmethod
    def build(roadmap: RoadMap, off_drivable_tol: float) -> LegalityMap:
        """The map for ``roadmap``, its drivable area buffered by ``off_drivable_tol`` (m)."""
        area = getattr(roadmap, "drivable_area", None)
        drivable = DrivableRaster(area, off_drivable_tol) if area is not None else None
        return LegalityMap(roadmap=roadmap, drivable=drivable, crossings=LaneCrossings(roadmap))
