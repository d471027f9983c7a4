"""Grid geometry: cells and positions, the paper's line of sight, visibility tables, distance fields.

Positions are in metres in the frame of :mod:`evac2d.engines.base` (``x`` along
columns, ``y`` down along rows); :func:`cell_centres_m` and :func:`cells_of_points`
are the only conversions between cells and positions.

Line of sight (paper-semantics.md, "Human update"): the view between two cells
is blocked when a WALL cell inside the axis-aligned box spanned by the two
cells has its centre closer than ``sqrt(2)/2 - 0.01`` to the infinite line
through the two cell centres. Only walls block.

Which cells can block depends only on the offset between the two cells, so
the rule is evaluated through :func:`blocking_offsets` (the cells, relative
to the first one, whose wall would block the view; cached per offset).
:class:`LineOfSight` answers queries lazily with a bounded cache, so its set-up
is linear in the cell count; :func:`exit_view` tests only cells within vision
of each exit cell. The arithmetic is the one of the original dense table
(:func:`visibility_table`, kept as the reference and for small maps): integer
cross products, ``numpy.hypot`` for the distance, one division, so every
answer is bit-identical to it.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from evac2d.maps import NEIGHBOUR_OFFSETS, Cell, GridMap

LOS_CLEARANCE = math.sqrt(2) / 2 - 0.01


def cell_centres_m(cells: np.ndarray, cell_size_m: float) -> np.ndarray:
    """Centres in metres ``(x, y)`` of ``(row, col)`` cells, shape ``(n, 2)``."""
    cells = np.asarray(cells, dtype=float).reshape(-1, 2)
    return np.stack([(cells[:, 1] + 0.5) * cell_size_m, (cells[:, 0] + 0.5) * cell_size_m], axis=1)


def flat_cell_centres_m(flat: np.ndarray, cols: int, cell_size_m: float) -> np.ndarray:
    """Centres in metres ``(x, y)`` of flat cell indices ``row * cols + col``, shape ``(n, 2)``."""
    flat = np.asarray(flat, dtype=np.int64).reshape(-1)
    return np.stack([(flat % cols + 0.5) * cell_size_m, (flat // cols + 0.5) * cell_size_m], axis=1)


def cells_of_points(xy: np.ndarray, cell_size_m: float, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """``(rows, cols)`` int arrays of the cells holding points ``xy`` ``(n, 2)``, clipped to the map."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    ij = np.floor(xy * (1.0 / cell_size_m)).astype(np.int64)
    np.maximum(ij, 0, out=ij)
    np.minimum(ij, (shape[1] - 1, shape[0] - 1), out=ij)
    return ij[:, 1], ij[:, 0]


def nearest_on_lines(points: np.ndarray, lines: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest point of every line segment to every point.

    Args:
        points: ``(n, 2)``.
        lines: ``(k, 2, 2)``.

    Returns:
        ``(nearest (n, k, 2), distance (n, k))``.
    """
    a = lines[:, 0, :][None, :, :]
    ab = (lines[:, 1, :] - lines[:, 0, :])[None, :, :]
    length2 = np.maximum((ab * ab).sum(axis=2), 1e-12)
    t = np.clip(((points[:, None, :] - a) * ab).sum(axis=2) / length2, 0.0, 1.0)
    nearest = a + t[:, :, None] * ab
    diff = points[:, None, :] - nearest
    return nearest, np.sqrt((diff * diff).sum(axis=2))


@lru_cache(maxsize=65536)
def blocking_offsets(dr: int, dc: int) -> tuple[Cell, ...]:
    """Cells, relative to a cell ``a``, whose wall blocks the view from ``a`` to ``a + (dr, dc)``.

    These are the cells of the box spanned by the two cells (both included)
    whose centre is closer than :data:`LOS_CLEARANCE` to the line through the
    two centres; the two end cells are among them (a view ends on non-wall
    cells, so they never block in practice). Empty for ``(0, 0)``.
    """
    if dr == 0 and dc == 0:
        return ()
    norm = float(np.hypot(float(dr), float(dc)))
    return tuple((i, j) for i in range(min(0, dr), max(0, dr) + 1) for j in range(min(0, dc), max(0, dc) + 1)
                 if abs(dr * j - dc * i) / norm < LOS_CLEARANCE)


def line_of_sight(walls: np.ndarray, a: Cell, b: Cell) -> bool:
    """True if the view from cell ``a`` to cell ``b`` is clear (paper rule; symmetric).

    Args:
        walls: Boolean wall mask ``(rows, cols)``.
        a: First cell ``(row, col)``.
        b: Second cell ``(row, col)``.
    """
    (r0, c0), (r1, c1) = a, b
    return not any(walls[r0 + i, c0 + j] for i, j in blocking_offsets(r1 - r0, c1 - c0))


LOS_CACHE_ENTRIES = 1 << 16
"""Pairs a sparse :class:`LineOfSight` remembers before it starts over (about 7 MB)."""
DENSE_LOS_CELLS = 2048
"""Maps of at most this many cells keep one byte per cell pair (at most 4 MiB) instead of a bounded cache."""


class LineOfSight:
    """Lazy line of sight between the cells of one wall layout, on flat indices ``row * cols + col``.

    Nothing is computed up front: each pair is tested on first use (a few
    wall lookups along :func:`blocking_offsets`) and remembered. Small maps
    (at most :data:`DENSE_LOS_CELLS` cells) remember every pair in a
    ``cells x cells`` byte array; larger maps keep a dictionary of at most
    ``cache_entries`` pairs, emptied when full, so memory stays bounded
    whatever the map size or the number of queries.

    Args:
        walls: ``(rows, cols)`` True on wall cells.
        cache_entries: Bound of the sparse cache.
    """

    def __init__(self, walls: np.ndarray, cache_entries: int = LOS_CACHE_ENTRIES) -> None:
        self.rows, self.cols = walls.shape
        self.n_cells = self.rows * self.cols
        self._walls: list[bool] = np.asarray(walls, dtype=bool).ravel().tolist()
        self._cache_entries = max(1, int(cache_entries))
        self._cache: dict[int, bool] = {}
        self._known: bytearray | None = None
        if self.n_cells <= DENSE_LOS_CELLS:
            self._known = bytearray(self.n_cells * self.n_cells)
            self.sees_flat = self._sees_dense  # type: ignore[method-assign]

    def sees(self, a: Cell, b: Cell) -> bool:
        """True if cell ``a`` sees cell ``b`` (``(row, col)`` cells)."""
        return self.sees_flat(a[0] * self.cols + a[1], b[0] * self.cols + b[1])

    def sees_flat(self, p: int, q: int) -> bool:
        """True if flat cell ``p`` sees flat cell ``q``."""
        key = p * self.n_cells + q if p <= q else q * self.n_cells + p
        seen = self._cache.get(key)
        if seen is None:
            seen = self._compute(p, q)
            if len(self._cache) >= self._cache_entries:
                self._cache.clear()
            self._cache[key] = seen
        return seen

    def _sees_dense(self, p: int, q: int) -> bool:
        known = self._known
        state = known[p * self.n_cells + q]  # type: ignore[index]
        if state:
            return state == 1
        seen = self._compute(p, q)
        known[p * self.n_cells + q] = known[q * self.n_cells + p] = 1 if seen else 2  # type: ignore[index]
        return seen

    def _compute(self, p: int, q: int) -> bool:
        cols = self.cols
        r0, c0 = divmod(p, cols)
        r1, c1 = divmod(q, cols)
        walls = self._walls
        for i, j in blocking_offsets(r1 - r0, c1 - c0):
            if walls[p + i * cols + j]:
                return False
        return True

    @property
    def cached_pairs(self) -> int:
        """Pairs currently remembered (for tests and benchmarks)."""
        if self._known is not None:
            diagonal = sum(1 for p in range(self.n_cells) if self._known[p * self.n_cells + p])
            return (len(self._known) - self._known.count(0) - diagonal) // 2 + diagonal
        return len(self._cache)


MAX_TABLE_CELLS = 4096
"""Largest number of non-wall cells :func:`visibility_table` accepts (its size grows with the square)."""


@dataclass(frozen=True, eq=False)
class VisibilityTable:
    """Line of sight between every pair of non-wall cells of one wall layout.

    Quadratic in the cell count: the reference of :class:`LineOfSight`, for
    tests and small maps; the engines and the shepherd use the lazy :class:`LineOfSight`.

    Attributes:
        index: ``(rows, cols)`` int array, the cell's row in ``clear``; -1 on walls.
        cells: ``(n, 2)`` the non-wall cells, in reading order.
        clear: ``(n, n)`` bool, ``clear[i, j]`` when cell i sees cell j.
    """

    index: np.ndarray
    cells: np.ndarray
    clear: np.ndarray

    def sees(self, a: Cell, b: Cell) -> bool:
        """True if cell ``a`` sees cell ``b`` (both non-wall)."""
        return bool(self.clear[self.index[a], self.index[b]])


@lru_cache(maxsize=128)
def _visibility_cached(walls_bytes: bytes, shape: tuple[int, int]) -> VisibilityTable:
    walls = np.frombuffer(walls_bytes, dtype=bool).reshape(shape)
    cells = np.argwhere(~walls)
    index = -np.ones(shape, dtype=np.int64)
    index[cells[:, 0], cells[:, 1]] = np.arange(len(cells))
    wall_cells = np.argwhere(walls).astype(float)
    n = len(cells)
    clear = np.ones((n, n), dtype=bool)
    if len(wall_cells):
        pts = cells.astype(float)
        wr, wc = wall_cells[:, 0], wall_cells[:, 1]
        for i in range(n):
            r0, c0 = pts[i]
            dr = pts[:, 0] - r0                       # (n,)
            dc = pts[:, 1] - c0
            norm = np.hypot(dr, dc)
            norm[norm == 0] = 1.0
            cross = np.abs(dr[:, None] * (wc[None, :] - c0) - dc[:, None] * (wr[None, :] - r0))
            close = cross / norm[:, None] < LOS_CLEARANCE
            rmin = np.minimum(r0, pts[:, 0])[:, None]
            rmax = np.maximum(r0, pts[:, 0])[:, None]
            cmin = np.minimum(c0, pts[:, 1])[:, None]
            cmax = np.maximum(c0, pts[:, 1])[:, None]
            in_box = (wr[None, :] >= rmin) & (wr[None, :] <= rmax) & (wc[None, :] >= cmin) & (wc[None, :] <= cmax)
            clear[i] = ~(close & in_box).any(axis=1)
        clear[np.arange(n), np.arange(n)] = True
    for arr in (index, cells, clear):
        arr.setflags(write=False)
    return VisibilityTable(index=index, cells=cells, clear=clear)


def visibility_table(walls: np.ndarray) -> VisibilityTable:
    """The (cached) visibility table of a wall layout.

    Raises:
        ValueError: More than :data:`MAX_TABLE_CELLS` non-wall cells (use :class:`LineOfSight`).
    """
    walls = np.ascontiguousarray(walls, dtype=bool)
    free = int((~walls).sum())
    if free > MAX_TABLE_CELLS:
        raise ValueError(f"visibility_table: {free} non-wall cells, at most {MAX_TABLE_CELLS} "
                         "(the table is quadratic; use LineOfSight)")
    return _visibility_cached(walls.tobytes(), walls.shape)


@dataclass(frozen=True, eq=False)
class ExitView:
    """For every cell, the exit a human there would choose (paper rule 3).

    Attributes:
        best_exit: ``(rows, cols)`` index into ``grid_map.exit_cells`` of the
            visible exit cell with the smallest distance (first in index
            order on ties), -1 when no exit cell is visible or on walls.
        best_distance: ``(rows, cols)`` its distance in cells, ``inf`` if none.
    """

    best_exit: np.ndarray
    best_distance: np.ndarray


def exit_view(grid_map: GridMap, vision: float) -> ExitView:
    """Which exit cell each cell sees best, within ``vision`` cells."""
    return _exit_view_cached(grid_map.walls.tobytes(), grid_map.shape, grid_map.exit_cells, float(vision))


EXIT_VIEW_CHUNK = 512
"""Cells tested at once against the walls near an exit cell (bounds the memory of :func:`exit_view`)."""


@lru_cache(maxsize=256)
def _exit_view_cached(walls_bytes: bytes, shape: tuple[int, int], exit_cells: tuple[Cell, ...],
                      vision: float) -> ExitView:
    walls = np.frombuffer(walls_bytes, dtype=bool).reshape(shape)
    rows, cols = shape
    best_exit = -np.ones(shape, dtype=np.int64)
    best_distance = np.full(shape, np.inf)
    reach = int(math.floor(vision)) if math.isfinite(vision) else max(rows, cols)
    for k, (er, ec) in enumerate(exit_cells):
        r_lo, r_hi = max(0, er - reach), min(rows, er + reach + 1)
        c_lo, c_hi = max(0, ec - reach), min(cols, ec + reach + 1)
        window = walls[r_lo:r_hi, c_lo:c_hi]
        rr, cc = np.indices(window.shape)
        rr, cc = rr + r_lo, cc + c_lo
        dist = np.hypot(rr - er, cc - ec)
        candidate = ~window & (dist <= vision) & (dist < best_distance[r_lo:r_hi, c_lo:c_hi])
        cells = np.argwhere(candidate) + (r_lo, c_lo)
        seen = _sees_from(cells, (er, ec), np.argwhere(window) + (r_lo, c_lo))
        better = cells[seen]
        best_exit[better[:, 0], better[:, 1]] = k
        best_distance[better[:, 0], better[:, 1]] = dist[better[:, 0] - r_lo, better[:, 1] - c_lo]
    for arr in (best_exit, best_distance):
        arr.setflags(write=False)
    return ExitView(best_exit=best_exit, best_distance=best_distance)


def _sees_from(cells: np.ndarray, target: Cell, wall_cells: np.ndarray) -> np.ndarray:
    """``(n,)`` bool: each of ``cells`` ``(n, 2)`` sees ``target`` past ``wall_cells`` ``(w, 2)``.

    The arithmetic of :func:`visibility_table` (the view is computed from each cell to the target).
    """
    seen = np.ones(len(cells), dtype=bool)
    if len(wall_cells) == 0 or len(cells) == 0:
        return seen
    wr, wc = wall_cells[:, 0].astype(float), wall_cells[:, 1].astype(float)
    tr, tc = float(target[0]), float(target[1])
    for start in range(0, len(cells), EXIT_VIEW_CHUNK):
        part = cells[start:start + EXIT_VIEW_CHUNK].astype(float)
        r0, c0 = part[:, 0:1], part[:, 1:2]
        dr, dc = tr - r0, tc - c0
        norm = np.hypot(dr, dc)
        norm[norm == 0] = 1.0
        cross = np.abs(dr * (wc[None, :] - c0) - dc * (wr[None, :] - r0))
        close = cross / norm < LOS_CLEARANCE
        in_box = ((wr[None, :] >= np.minimum(r0, tr)) & (wr[None, :] <= np.maximum(r0, tr))
                  & (wc[None, :] >= np.minimum(c0, tc)) & (wc[None, :] <= np.maximum(c0, tc)))
        seen[start:start + EXIT_VIEW_CHUNK] = ~(close & in_box).any(axis=1)
    return seen


def nearest_exit_distance(grid_map: GridMap) -> np.ndarray:
    """Euclidean distance (cell centres, walls ignored) from each cell to the nearest exit cell."""
    rows, cols = np.indices(grid_map.shape)
    best = np.full(grid_map.shape, np.inf)
    for er, ec in grid_map.exit_cells:
        best = np.minimum(best, np.hypot(rows - er, cols - ec))
    return best


def exit_distance_field(grid_map: GridMap) -> np.ndarray:
    """Moves needed from each cell to reach an exit (8 directions, walls block).

    Returns:
        ``(rows, cols)`` int array; 0 on exit cells, -1 on walls and on cells
        from which no exit can be reached.
    """
    rows, cols = grid_map.shape
    field = -np.ones(grid_map.shape, dtype=np.int64)
    queue: deque[Cell] = deque()
    for cell in grid_map.exit_cells:
        field[cell] = 0
        queue.append(cell)
    walls = grid_map.walls
    while queue:
        r, c = queue.popleft()
        for dr, dc in NEIGHBOUR_OFFSETS:
            rr, cc = r + dr, c + dc
            if 0 <= rr < rows and 0 <= cc < cols and not walls[rr, cc] and field[rr, cc] < 0:
                field[rr, cc] = field[r, c] + 1
                queue.append((rr, cc))
    return field


def _floor_graph_cached(walls_bytes: bytes, shape: tuple[int, int]) -> csr_matrix:
    """The floor's neighbour graph: an edge of length 1 between floor cells one of the 8 moves apart."""
    walls = np.frombuffer(walls_bytes, dtype=bool).reshape(shape)
    rows, cols = shape
    floor = ~walls
    flat = np.arange(rows * cols).reshape(shape)
    heads, tails = [], []
    for dr, dc in NEIGHBOUR_OFFSETS:
        r0, r1 = max(0, -dr), rows - max(0, dr)
        c0, c1 = max(0, -dc), cols - max(0, dc)
        both = floor[r0:r1, c0:c1] & floor[r0 + dr:r1 + dr, c0 + dc:c1 + dc]
        heads.append(flat[r0:r1, c0:c1][both])
        tails.append(flat[r0 + dr:r1 + dr, c0 + dc:c1 + dc][both])
    head, tail = np.concatenate(heads), np.concatenate(tails)
    return csr_matrix((np.ones(len(head)), (head, tail)), shape=(rows * cols, rows * cols))


_floor_graph = lru_cache(maxsize=64)(_floor_graph_cached)


def move_distance_field(walls: np.ndarray, sources: np.ndarray) -> np.ndarray:
    """Moves needed from each cell to the nearest of ``sources`` (8 directions, walls block).

    The same moves as :func:`exit_distance_field`, from any set of cells, by
    SciPy's Dijkstra on the floor's neighbour graph (cached per wall layout).

    Args:
        walls: ``(rows, cols)`` bool wall mask.
        sources: Flat indices (``row * cols + col``) of the source cells; an empty array gives all ``inf``.

    Returns:
        ``(rows, cols)`` float array; 0 on the sources, ``inf`` on walls and on cells that reach no source.
    """
    shape = walls.shape
    if not len(sources):
        return np.full(shape, np.inf)
    graph = _floor_graph(np.ascontiguousarray(walls, dtype=bool).tobytes(), shape)
    field = dijkstra(graph, directed=True, indices=np.unique(sources), min_only=True)
    return np.asarray(field).reshape(shape)


def move_distance_rows(walls: np.ndarray, sources: np.ndarray) -> np.ndarray:
    """Moves from each of ``sources`` to every cell, one row per source (8 directions, walls block).

    Args:
        walls: ``(rows, cols)`` bool wall mask.
        sources: Flat indices of the source cells.

    Returns:
        ``(len(sources), rows * cols)`` float array; rows as :func:`move_distance_field` of one source, flat.
    """
    graph = _floor_graph(np.ascontiguousarray(walls, dtype=bool).tobytes(), walls.shape)
    return np.asarray(dijkstra(graph, directed=True, indices=np.asarray(sources))).reshape(len(sources), -1)
