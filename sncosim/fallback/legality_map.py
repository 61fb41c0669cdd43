"""The legality checks' map geometry, built once per RoadMap and process (fallback.context.shared).

- ``DrivableRaster``: the road surface of the collision metric's kerb rule (``roadmap.road_surface``:
  lanes, junctions and the swept turning envelopes) shrunk by the paper's 5 cm, or without one the
  bare drivable area buffered by the off-drivable tolerance, rasterised lazily in tiles of
  RASTER_TILE_CELLS x RASTER_CELL_M (51.2 m) so a footprint check is an array lookup.
- ``LaneDirectionRaster``: the travel direction (rad) of the normal (non-internal) car lanes, in
  the same lazy tiles, over each lane's interior more than the tolerance inside its sides
  (NaN off lanes, inside junctions and where lanes of different directions overlap): what the
  wrong-way check reads.
- ``LaneCrossings``: where two lane centre lines (or chains of junction-internal lanes) first
  cross (arc lengths, m), computed on demand.
- ``LegalityMap``: all three, for one RoadMap; held by the fallback's context (one per network and process).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import shapely
from scipy.spatial import cKDTree
from shapely.geometry import LineString

from sncosim.paper import COLLISION_DISTANCE_M
from sncosim.roadmap import RoadMap

RASTER_CELL_M = 0.2
RASTER_TILE_CELLS = 256  # 51.2 m tiles
SHARED_END_M = 0.5  # m: centre lines meeting this close to both ends merge or diverge, they do not cross
# m beyond the kerb margin that the *proposal* must stay clear of (candidates may use it): a proposal
# 6 cm from the kerb in a tight turn passed, the next one went over it, and from 6 cm with the heading
# towards the kerb no candidate could get clear any more (ml+fallback at arterial J1, s18)
PROPOSAL_KERB_BUFFER_M = 0.10
# s: m of buffer per m/s of the ego's speed on top, rounded down to KERB_BUFFER_STEP_M, at most
# MAX_PROPOSAL_KERB_BUFFER_M (s24): at 14 m/s through intersection's W->E lane shift the ML
# proposal promised 0.2-0.45 m from the exit's kerb corner 1-1.7 s ahead and re-planned a tighter
# line every step; when it came within 10 cm no candidate could get clear any more (an emergency
# stop, then a kerb graze: all 5 of ml+fallback's kerb collisions in session 23's held-out run)
KERB_BUFFER_PER_MPS_S = 0.015
KERB_BUFFER_STEP_M = 0.05
MAX_PROPOSAL_KERB_BUFFER_M = 0.35
MAX_CHAIN_LANES = 4  # junction-internal lanes followed after a via lane (SUMO splits left turns at internal junctions)


class DrivableRaster:
    """Lazily rasterised drivable area buffered by ``tol`` (m; < 0 shrinks it): point lookups in numpy.

    Each cell is *inside* (its whole square is in the buffered area: the centre lies half a cell
    diagonal inside), *outside* (the centre lies half a diagonal outside) or *boundary*; only points
    in boundary cells are tested exactly against the tile's prepared geometry, so the verdict is
    exact (up to shapely's arithmetic) and costs an array lookup almost everywhere."""

    def __init__(self, area, tol: float, cell: float = RASTER_CELL_M, tile: int = RASTER_TILE_CELLS) -> None:
        self.area, self.tol, self.cell, self.tile = area, tol, cell, tile
        self.cache = TileCache(self._tile, tile, np.int8)
        self._geometry: dict[tuple[int, int], tuple] = {}  # (ix, iy) -> _tile_geometry
        # m from each cell to the nearest reflex boundary vertex at least (inf: none in the 3 x 3 tiles
        # around), float32 rounded down: which boxes can hold a vertex at all (boxes_inside)
        self.vertex_distance = TileCache(self._vertex_distance_tile, tile, np.float32)

    def _tile_geometry(self, ix: int, iy: int) -> tuple:
        """(the tile's buffered geometry, prepared, or None where it is empty; its (K, 2) reflex vertices;
        the area clipped around the tile), computed once."""
        key = (ix, iy)
        if key not in self._geometry:
            size = self.cell * self.tile
            x0, y0 = ix * size, iy * size
            half = self.cell * np.sqrt(0.5)
            pad = 2 * (abs(self.tol) + half) + 1
            local = shapely.clip_by_rect(self.area, x0 - pad, y0 - pad, x0 + size + pad, y0 + size + pad)
            if local.is_empty:
                self._geometry[key] = (None, np.zeros((0, 2)), local)
            else:
                exact = local.buffer(self.tol)
                shapely.prepare(exact)
                self._geometry[key] = (exact, _reflex_vertices(exact, x0, y0, size), local)
        return self._geometry[key]

    def _tile(self, ix: int, iy: int) -> np.ndarray:
        exact, _, local = self._tile_geometry(ix, iy)
        if exact is None:
            return np.zeros((self.tile, self.tile), np.int8)
        size = self.cell * self.tile
        x0, y0 = ix * size, iy * size
        half = self.cell * np.sqrt(0.5)
        sure, maybe = local.buffer(self.tol - half), local.buffer(self.tol + half)
        shapely.prepare(sure)
        shapely.prepare(maybe)
        c = (np.arange(self.tile) + 0.5) * self.cell
        gx, gy = np.meshgrid(x0 + c, y0 + c, indexing="ij")
        out = np.where(shapely.contains_xy(maybe, gx, gy), BOUNDARY, OUTSIDE).astype(np.int8)
        out[(out == BOUNDARY) & shapely.contains_xy(sure, gx, gy)] = INSIDE
        return out

    def _vertex_distance_tile(self, ix: int, iy: int) -> np.ndarray:
        """(tile, tile) float32 lower bound (m, rounded down) on the distance from any point of each cell to
        the nearest reflex vertex of this tile and its eight neighbours (inf where there is none): the
        distance from the centre of its block of VERTEX_DISTANCE_BLOCK x VERTEX_DISTANCE_BLOCK cells less
        the block's half diagonal (a k-d tree query per block, not per cell)."""
        verts = np.concatenate([self._tile_geometry(ix + i, iy + j)[1] for i in (-1, 0, 1) for j in (-1, 0, 1)])
        if not len(verts):
            return np.full((self.tile, self.tile), np.inf, np.float32)
        block = VERTEX_DISTANCE_BLOCK if self.tile % VERTEX_DISTANCE_BLOCK == 0 else 1
        n = self.tile // block
        size, side = self.cell * self.tile, self.cell * block
        c = (np.arange(n) + 0.5) * side
        gx, gy = np.meshgrid(ix * size + c, iy * size + c, indexing="ij")
        dist, _ = cKDTree(verts).query(np.stack([gx.ravel(), gy.ravel()], -1))
        dist = dist - side * np.sqrt(0.5)
        out = dist.astype(np.float32)
        out = np.where(out.astype(float) > dist, np.nextafter(out, np.float32(-np.inf)), out)  # round down
        return np.repeat(np.repeat(out.reshape(n, n), block, axis=0), block, axis=1)

    def contains(self, x: np.ndarray, y: np.ndarray, where: CellIndex | None = None) -> np.ndarray:
        """Boolean array like ``x``: the point (m) lies in the buffered area. ``where``: the points'
        :func:`locate` when the caller has it."""
        where = locate(self.cell, self.tile, x, y) if where is None else where
        code, slot = self.cache.read(where, with_slots=True)
        out = code == INSIDE
        edge = np.flatnonzero(code.ravel() == BOUNDARY)
        if len(edge):
            flat, xs, ys, slots = out.reshape(-1), np.ravel(x)[edge], np.ravel(y)[edge], slot.ravel()[edge]
            for k in np.unique(slots):  # each tile's exact geometry, found by its key (not by build order)
                m = slots == k
                flat[edge[m]] = shapely.contains_xy(self._tile_geometry(*self.cache.keys[k])[0], xs[m], ys[m])
        return out

    def boxes_inside(self, corners: np.ndarray, where: CellIndex | None = None) -> np.ndarray:
        """Boolean (...,) for convex boxes ``corners`` (..., 4, 2) in order (m): the whole box lies in
        the buffered area. Exact: every corner is inside and no reflex vertex of the area's boundary
        (where the outside pokes in, e.g. a kerb corner) lies inside the box; a straight boundary
        segment cannot cross a convex box without leaving one of its corners outside. The vertex test
        runs only on boxes that :meth:`near_vertex` cannot rule out. ``where``: the corners' :func:`locate`."""
        shape = corners.shape[:-2]
        flat = corners.reshape(-1, 4, 2)
        out = self.contains(flat[..., 0], flat[..., 1], where).reshape(-1, 4).all(-1)
        if out.any():
            todo = np.flatnonzero(out & self.near_vertex(flat))
            if len(todo):
                out[todo] = ~self._vertex_inside(flat[todo])
        return out.reshape(shape)

    def near_vertex(self, boxes: np.ndarray) -> np.ndarray:
        """(N,) False where no reflex boundary vertex can lie inside box (N, 4, 2) (m): the nearest one
        to the cell of the box's first-to-third corner midpoint is further than the boxes' reach from
        that point (a convex box lies within its farthest corner's distance of any point)."""
        if not len(boxes):
            return np.zeros(0, bool)
        mid = 0.5 * (boxes[:, 0] + boxes[:, 2])
        dx, dy = boxes[..., 0] - mid[:, :1], boxes[..., 1] - mid[:, 1:]
        reach = float(np.sqrt((dx * dx + dy * dy).max()))  # the farthest corner of any box
        if reach > 0.5 * self.cell * self.tile:
            return np.ones(len(boxes), bool)  # a vertex inside could lie beyond the 3 x 3 tiles of a distance tile
        bound = self.vertex_distance.lookup(self.cell, mid[:, 0], mid[:, 1])
        return bound <= reach + NEAR_VERTEX_SLACK_M

    def _vertex_inside(self, boxes: np.ndarray) -> np.ndarray:
        """(N,) some reflex boundary vertex lies strictly inside box (N, 4, 2). Each (box, vertex) pair
        that can be one (every pair when there are few, else those within the boxes' reach, from a
        k-d tree) gets the same exact test, so the answer does not depend on how pairs are found."""
        size = self.cell * self.tile
        xs, ys = boxes[..., 0], boxes[..., 1]
        tx0, tx1 = int(np.floor(xs.min() / size)), int(np.floor(xs.max() / size))
        ty0, ty1 = int(np.floor(ys.min() / size)), int(np.floor(ys.max() / size))
        verts = [self._tile_geometry(ix, iy)[1] for ix in range(tx0, tx1 + 1) for iy in range(ty0, ty1 + 1)]
        verts = np.concatenate(verts) if verts else np.zeros((0, 2))
        hit = np.zeros(len(boxes), bool)
        if not len(verts):
            return hit
        if len(boxes) * len(verts) <= ALL_PAIRS_MAX:
            box_of = np.repeat(np.arange(len(boxes)), len(verts))
            pts = np.broadcast_to(verts, (len(boxes), *verts.shape)).reshape(-1, 2)
        else:
            centre = boxes.mean(axis=1)
            radius = float(np.hypot(*(boxes - centre[:, None]).transpose(2, 0, 1)).max())
            pairs = cKDTree(centre).sparse_distance_matrix(cKDTree(verts), radius + 1e-9, output_type="ndarray")
            if not len(pairs):
                return hit
            box_of, pts = pairs["i"].astype(np.int64), verts[pairs["j"]]
        b = boxes[box_of]
        inside = np.ones(len(box_of), bool)
        sign = _orientation(boxes)[box_of]
        for k in range(4):  # left of every edge of a counter-clockwise box, right of every edge of a clockwise one
            a, c = b[:, k], b[:, (k + 1) % 4]
            cross = (c[:, 0] - a[:, 0]) * (pts[:, 1] - a[:, 1]) - (c[:, 1] - a[:, 1]) * (pts[:, 0] - a[:, 0])
            inside &= cross * sign > 1e-9
        np.logical_or.at(hit, box_of, inside)
        return hit


def _orientation(boxes: np.ndarray) -> np.ndarray:
    """+1 for counter-clockwise boxes (N, 4, 2), -1 for clockwise ones."""
    e1, e2 = boxes[:, 1] - boxes[:, 0], boxes[:, 2] - boxes[:, 1]
    return np.sign(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])


def _reflex_vertices(area, x0: float, y0: float, size: float) -> np.ndarray:
    """(K, 2) vertices of ``area``'s rings where the boundary turns away from the area (the outside
    pokes in), within the square [x0, x0 + size) x [y0, y0 + size)."""
    oriented = shapely.orient_polygons(area, exterior_cw=False)  # area on the left of every ring
    out = []
    for ring in shapely.get_rings(shapely.get_parts(oriented)):
        xy = shapely.get_coordinates(ring)[:-1]
        if len(xy) < 3:
            continue
        prev, nxt = np.roll(xy, 1, axis=0), np.roll(xy, -1, axis=0)
        turn = (xy[:, 0] - prev[:, 0]) * (nxt[:, 1] - xy[:, 1]) - (xy[:, 1] - prev[:, 1]) * (nxt[:, 0] - xy[:, 0])
        out.append(xy[turn < 0])
    v = np.concatenate(out) if out else np.zeros((0, 2))
    own = (v[:, 0] >= x0) & (v[:, 0] < x0 + size) & (v[:, 1] >= y0) & (v[:, 1] < y0 + size)
    return v[own]


INSIDE, BOUNDARY, OUTSIDE = 1, 2, 0  # DrivableRaster cell codes
ALL_PAIRS_MAX = 4096  # box-vertex pairs up to which DrivableRaster._vertex_inside tests every pair
NEAR_VERTEX_SLACK_M = 0.01  # m added to near_vertex's reach (float32 distances, a point on a cell's edge)
VERTEX_DISTANCE_BLOCK = 4  # cells per side of the blocks of DrivableRaster's vertex-distance tiles


DENSE_TILE_TABLE = 16  # points within this many tiles' bounding box: slot table over the box


class TileCache:
    """Lazily built (tile, tile) arrays in one growing (K, tile, tile) block, so a lookup of points
    spread over several tiles is one fancy-index (no mosaic copies). ``build(ix, iy)`` makes a tile."""

    def __init__(self, build, tile: int, dtype) -> None:
        self.build, self.tile = build, tile
        self.block = np.zeros((0, tile, tile), dtype)
        self.slots: dict[tuple[int, int], int] = {}
        self.keys: list[tuple[int, int]] = []  # slot -> (ix, iy), written with the slot once its tile is in

    def slot(self, ix: int, iy: int) -> int:
        key = (ix, iy)
        if key not in self.slots:
            tile = self.build(ix, iy)
            if len(self.slots) == len(self.block):  # grow by doubling
                grown = np.zeros((max(4, 2 * len(self.block)), self.tile, self.tile), self.block.dtype)
                grown[: len(self.block)] = self.block
                self.block = grown
            self.block[len(self.slots)] = tile
            self.keys.append(key)
            self.slots[key] = len(self.slots)
        return self.slots[key]

    def lookup(self, cell: float, x: np.ndarray, y: np.ndarray, with_slots: bool = False):
        """The cells' values at points (m), shaped like ``x`` (and their tile slots, with ``with_slots``)."""
        return self.read(locate(cell, self.tile, x, y), with_slots)

    def read(self, where: CellIndex, with_slots: bool = False):
        """:meth:`lookup` at the cells ``where`` (from :func:`locate` with this cache's tile size)."""
        tx0, tx1, ty0, ty1 = where.tiles
        if tx0 == tx1 and ty0 == ty1:  # one tile (most plans): its cells alone
            slot = self.slot(tx0, ty0)
            values = self.block[slot].reshape(-1)[where.cell].reshape(where.shape)
            return (values, np.full(where.shape, slot)) if with_slots else values
        if (tx1 - tx0 + 1) * (ty1 - ty0 + 1) <= DENSE_TILE_TABLE:  # a few neighbouring tiles: a dense table
            table = np.array([self.slot(kx, ky) for kx in range(tx0, tx1 + 1) for ky in range(ty0, ty1 + 1)])
            slots = table[(where.tx - tx0) * (ty1 - ty0 + 1) + (where.ty - ty0)]
        else:
            code = (where.tx - tx0) * (ty1 - ty0 + 1) + (where.ty - ty0)
            _, first, inverse = np.unique(code, return_index=True, return_inverse=True)
            table = np.array([self.slot(int(where.tx[f]), int(where.ty[f])) for f in first])
            slots = table[inverse]
        values = self.block.reshape(-1)[slots * (self.tile * self.tile) + where.cell].reshape(where.shape)
        return (values, slots.reshape(where.shape)) if with_slots else values


@dataclass(frozen=True)
class CellIndex:
    """Where points fall in a tiled raster: tile (tx, ty) and flat cell-in-tile index of each point,
    the tile range (tx0, tx1, ty0, ty1) and the points' shape; the same for every raster of one cell
    and tile size (DrivableRaster and LaneDirectionRaster share it for the same corners)."""

    tx: np.ndarray
    ty: np.ndarray
    cell: np.ndarray
    tiles: tuple[int, int, int, int]
    shape: tuple[int, ...]


def locate(cell: float, tile: int, x: np.ndarray, y: np.ndarray) -> CellIndex:
    """The CellIndex of points (m) in a raster of ``cell`` m cells and ``tile`` x ``tile`` cell tiles."""
    gx = np.floor(np.ravel(x) / cell).astype(np.int64)
    gy = np.floor(np.ravel(y) / cell).astype(np.int64)
    shift = tile.bit_length() - 1
    if tile == 1 << shift:  # a power of two: tile = floor division, cell in tile = remainder
        tx, ty, lx, ly = gx >> shift, gy >> shift, gx & (tile - 1), gy & (tile - 1)
    else:
        tx, ty = gx // tile, gy // tile
        lx, ly = gx - tx * tile, gy - ty * tile
    return CellIndex(tx, ty, lx * tile + ly, (int(tx.min()), int(tx.max()), int(ty.min()), int(ty.max())),
                     np.shape(x))


class LaneDirectionRaster:
    """Lazily rasterised travel direction (rad, NaN where none or ambiguous) of the normal car lanes'
    interiors: each lane's centre line buffered by half its width less ``tol`` (m), flat caps."""

    def __init__(self, roadmap: RoadMap, tol: float, cell: float = RASTER_CELL_M, tile: int = RASTER_TILE_CELLS):
        self.cell, self.tile = cell, tile
        self.lanes = [ln for ln in roadmap.lanes.values()
                      if not ln.is_internal and ln.allows_car and len(ln.centerline) >= 2 and ln.width / 2 > tol]
        self.lines = [LineString(ln.centerline) for ln in self.lanes]
        self.polys = [line.buffer(ln.width / 2 - tol, cap_style="flat") for line, ln in zip(self.lines, self.lanes)]
        self.tree = shapely.STRtree(self.polys) if self.polys else None
        self.cache = TileCache(self._tile, tile, np.float32)

    def _tile(self, ix: int, iy: int) -> np.ndarray:
        size = self.cell * self.tile
        x0, y0 = ix * size, iy * size
        out = np.full((self.tile, self.tile), np.nan)
        ambiguous = np.zeros((self.tile, self.tile), bool)
        if self.tree is not None:
            c = (np.arange(self.tile) + 0.5) * self.cell
            for k in self.tree.query(shapely.box(x0, y0, x0 + size, y0 + size)):
                bx0, by0, bx1, by1 = self.polys[k].bounds  # only the cells under the lane's bounding box
                i0, i1 = np.searchsorted(x0 + c, [bx0, bx1])
                j0, j1 = np.searchsorted(y0 + c, [by0, by1])
                if i1 <= i0 or j1 <= j0:
                    continue
                gx, gy = np.meshgrid(x0 + c[i0:i1], y0 + c[j0:j1], indexing="ij")
                inside = shapely.contains_xy(self.polys[k], gx, gy)
                if not inside.any():
                    continue
                pts = self.lanes[k].centerline
                seg = np.hypot(*np.diff(pts, axis=0).T)
                ends = np.concatenate([[0.0], np.cumsum(seg)])
                s = shapely.line_locate_point(self.lines[k], shapely.points(gx[inside], gy[inside]))
                i = np.clip(np.searchsorted(ends, s, side="right") - 1, 0, len(seg) - 1)
                d = pts[i + 1] - pts[i]
                heading = np.arctan2(d[:, 1], d[:, 0])
                sub_out, sub_amb = out[i0:i1, j0:j1], ambiguous[i0:i1, j0:j1]  # views
                old = sub_out[inside]
                sub_amb[inside] |= np.isfinite(old) & (np.cos(old - heading) < 0.5)  # lanes of different directions
                sub_out[inside] = np.where(np.isfinite(old), old, heading)
        out[ambiguous] = np.nan
        return out

    def heading(self, x: np.ndarray, y: np.ndarray, where: CellIndex | None = None) -> np.ndarray:
        """Lane direction (rad) at points (m), NaN off the normal lanes' interiors. ``where``: the points'
        :func:`locate` when the caller has it."""
        return self.cache.read(locate(self.cell, self.tile, x, y) if where is None else where)


def via_chain(roadmap: RoadMap, via: str) -> tuple[str, ...]:
    """``via`` and the junction-internal lanes that follow it (a SUMO left turn is split in two at an
    internal junction: the crossing of the oncoming lanes lies on the second part)."""
    chain = [via]
    while len(chain) < MAX_CHAIN_LANES:
        nxt = [n for n in roadmap.successors.get(chain[-1], ()) if n in roadmap.lanes and roadmap.lanes[n].is_internal]
        if not nxt:
            break
        chain.append(nxt[0])
    return tuple(chain)


class LaneCrossings:
    """First crossings of the RoadMap's lane centre lines, computed on demand and remembered."""

    def __init__(self, roadmap: RoadMap) -> None:
        self.roadmap = roadmap
        self._known: dict[tuple[str, str], tuple[float, float] | None] = {}
        self._chains: dict[tuple[tuple[str, ...], tuple[str, ...]], tuple[float, float] | None] = {}

    def between(self, a: str, b: str) -> tuple[float, float] | None:
        """Arc lengths (m, along a and along b) of the first crossing of lanes a and b, or None."""
        key = (a, b)
        if key not in self._known:
            self._known[key] = _first_crossing(self.roadmap, a, b)
        return self._known[key]

    def between_chains(self, a: tuple[str, ...], b: tuple[str, ...]) -> tuple[float, float] | None:
        """First crossing of two chains of consecutive lanes, as arc lengths (m) along each chain."""
        key = (a, b)
        if key not in self._chains:
            best = None
            off_a = 0.0
            for la in a:
                off_b = 0.0
                for lb in b:
                    cr = self.between(la, lb)
                    if cr is not None and (best is None or off_a + cr[0] < best[0]):
                        best = (off_a + cr[0], off_b + cr[1])
                    off_b += _lane_length(self.roadmap, lb)
                if best is not None:
                    break
                off_a += _lane_length(self.roadmap, la)
            self._chains[key] = best
        return self._chains[key]


def _lane_length(roadmap: RoadMap, lane_id: str) -> float:
    lane = roadmap.lanes.get(lane_id)
    if lane is None or len(lane.centerline) < 2:
        return 0.0
    return float(np.hypot(*np.diff(np.asarray(lane.centerline), axis=0).T).sum())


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
    directions: LaneDirectionRaster | None = None
    # the road surface shrunk by PROPOSAL_KERB_BUFFER_M more: what a proposal must keep clear of at rest
    kerb_buffer: DrivableRaster | None = None
    kerb_margin: float = COLLISION_DISTANCE_M  # m: the surface shrink of ``drivable``
    # the wider buffers of faster egos (proposal_kerb_buffer_m -> raster), built on first use
    wider_kerb_buffers: dict = field(default_factory=dict, repr=False, compare=False)

    def kerb_buffer_at(self, speed: float) -> DrivableRaster | None:
        """The kerb buffer a proposal must keep clear of with the ego at ``speed`` (m/s), or None."""
        if self.kerb_buffer is None:
            return None
        width = proposal_kerb_buffer_m(speed)
        if width <= PROPOSAL_KERB_BUFFER_M:
            return self.kerb_buffer
        if width not in self.wider_kerb_buffers:
            self.wider_kerb_buffers[width] = DrivableRaster(self.kerb_buffer.area, -self.kerb_margin - width)
        return self.wider_kerb_buffers[width]

    @staticmethod
    def build(roadmap: RoadMap, off_drivable_tol: float, kerb_margin: float = COLLISION_DISTANCE_M) -> LegalityMap:
        """The map for ``roadmap``: its ``road_surface`` (the collision metric's kerb) shrunk by
        ``kerb_margin`` (m), or without one its bare drivable area buffered by ``off_drivable_tol`` (m)."""
        surface = getattr(roadmap, "road_surface", None)
        area = getattr(roadmap, "drivable_area", None)
        buffer = None
        if surface is not None:
            drivable = DrivableRaster(surface, -kerb_margin)
            buffer = DrivableRaster(surface, -kerb_margin - PROPOSAL_KERB_BUFFER_M)
        else:
            drivable = DrivableRaster(area, off_drivable_tol) if area is not None else None
        return LegalityMap(roadmap=roadmap, drivable=drivable, crossings=LaneCrossings(roadmap),
                           directions=LaneDirectionRaster(roadmap, off_drivable_tol), kerb_buffer=buffer,
                           kerb_margin=kerb_margin)


def proposal_kerb_buffer_m(speed: float) -> float:
    """The kerb buffer (m beyond the 5 cm kerb margin) a proposal must keep clear of with the ego at
    ``speed`` (m/s): PROPOSAL_KERB_BUFFER_M plus KERB_BUFFER_PER_MPS_S per m/s, rounded
    down to KERB_BUFFER_STEP_M (a few rasters per map), at most MAX_PROPOSAL_KERB_BUFFER_M: 10 cm
    below 3.3 m/s, 30 cm at 13.3-16.7 m/s."""
    extra = KERB_BUFFER_PER_MPS_S * max(float(speed), 0.0)
    steps = math.floor(round(extra / KERB_BUFFER_STEP_M, 9))
    return round(min(PROPOSAL_KERB_BUFFER_M + steps * KERB_BUFFER_STEP_M, MAX_PROPOSAL_KERB_BUFFER_M), 3)
