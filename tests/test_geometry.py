"""The paper's line of sight (lazy and dense, bit-identical), exit views within vision, distance fields."""

from __future__ import annotations

import math

import numpy as np
import pytest

from evac2d.engines import grid_tables
from evac2d.engines.grid_tables import TABLES_CACHE_SIZE, MapTables
from evac2d.engines.physics.world import WorldGeometry
from evac2d.geometry import (
    DENSE_LOS_CELLS,
    LOS_CACHE_ENTRIES,
    LineOfSight,
    blocking_offsets,
    exit_distance_field,
    exit_view,
    line_of_sight,
    nearest_on_lines,
    visibility_table,
)
from evac2d.maps import load_map, parse_map
from tests.conftest import make_map


def test_open_room_sees_everything():
    base = load_map("baseline")
    assert line_of_sight(base.walls, (1, 1), (18, 18))
    assert line_of_sight(base.walls, (5, 5), (5, 5))


def test_wall_between_blocks():
    grid_map = make_map(["#EE#####", "#......#", "#..#...#", "#......#", "########"])
    assert not line_of_sight(grid_map.walls, (2, 1), (2, 5))
    assert line_of_sight(grid_map.walls, (1, 1), (1, 6))
    # the diagonal (1,2)-(3,4) runs through the wall centre (2,3)
    assert not line_of_sight(grid_map.walls, (1, 2), (3, 4))
    assert not line_of_sight(grid_map.walls, (3, 4), (1, 2))
    # (1,1)-(3,6): wall centre (2,3) is 0.36 from the line, under sqrt(2)/2 - 0.01
    assert not line_of_sight(grid_map.walls, (1, 1), (3, 6))
    # (3,1)-(3,6) passes a full cell below the wall
    assert line_of_sight(grid_map.walls, (3, 1), (3, 6))


def test_exit_beside_wall_hidden_at_shallow_angle():
    # a human at (1,8) looks along the top wall at exit (0,1): the wall cells
    # (0,3)..(0,7) lie in the box within 0.7 of the line, so the exit is hidden.
    base = load_map("baseline")
    walls = base.walls
    assert not line_of_sight(walls, (1, 8), (0, 1))   # shallow: wall cells (0,2)..(0,7) near the line
    assert line_of_sight(walls, (1, 1), (0, 1))       # straight below the exit
    assert line_of_sight(walls, (5, 2), (0, 2))
    # distance from wall (0,3) to the line (1,8)-(0,2) is small -> exit (0,2) hidden too
    assert not line_of_sight(walls, (1, 8), (0, 2))


def test_table_matches_direct_rule():
    grid_map = load_map("layout_1")
    table = visibility_table(grid_map.walls)
    rng = np.random.default_rng(0)
    cells = table.cells
    for _ in range(400):
        a, b = (tuple(int(v) for v in cells[k]) for k in rng.integers(len(cells), size=2))
        assert table.sees(a, b) == line_of_sight(grid_map.walls, a, b), (a, b)


def test_exit_view_prefers_nearest_visible_exit_within_vision():
    two = load_map("two_exits")
    view = exit_view(two, 7.0)
    assert two.exit_cells[view.best_exit[1, 1]] == (0, 1)
    assert two.exit_cells[view.best_exit[18, 18]] in ((19, 17), (19, 18))
    assert view.best_exit[10, 10] == -1 and np.isinf(view.best_distance[10, 10])


def test_distance_field_counts_moves_around_walls():
    grid_map = make_map(["#E####", "#.#..#", "#.#..#", "#....#", "######"])
    field = exit_distance_field(grid_map)
    assert field[0, 1] == 0 and field[1, 1] == 1
    # (1,3) -> (2,3) -> (3,2) -> (2,1) -> (1,1) -> (0,1): around the wall, diagonals allowed
    assert field[1, 3] == 5
    assert field[0, 0] == -1


def brute_force_exit_view(grid_map, vision):
    """The former dense computation: the full visibility table, exit cell by exit cell."""
    table = visibility_table(grid_map.walls)
    best_exit = -np.ones(grid_map.shape, dtype=np.int64)
    best = np.full(grid_map.shape, np.inf)
    rows, cols = np.indices(grid_map.shape)
    for k, (er, ec) in enumerate(grid_map.exit_cells):
        dist = np.hypot(rows - er, cols - ec)
        seen = np.zeros(grid_map.shape, dtype=bool)
        seen[table.cells[:, 0], table.cells[:, 1]] = table.clear[:, table.index[er, ec]]
        better = seen & (dist <= vision) & (dist < best)
        best_exit[better] = k
        best[better] = dist[better]
    return best_exit, best


@pytest.mark.parametrize("name", ["layout_1", "layout_3", "layout_5", "two_exits"])
@pytest.mark.parametrize("vision", [0.0, 2.5, 7.0, 7.2, 40.0, math.inf])
def test_exit_view_within_vision_equals_the_dense_computation(name, vision):
    grid_map = load_map(name)
    view = exit_view(grid_map, vision)
    best_exit, best = brute_force_exit_view(grid_map, vision)
    np.testing.assert_array_equal(view.best_exit, best_exit)
    np.testing.assert_array_equal(view.best_distance, best)


def all_free_pairs(grid_map):
    free = np.flatnonzero(~grid_map.walls.ravel())
    return [(int(p), int(q)) for p in free for q in free]


@pytest.mark.parametrize("cache_entries", [LOS_CACHE_ENTRIES, 50])
def test_lazy_line_of_sight_equals_the_table_on_every_pair(cache_entries):
    grid_map = load_map("layout_3")
    table = visibility_table(grid_map.walls)
    cols = grid_map.shape[1]
    dense = LineOfSight(grid_map.walls)
    sparse = LineOfSight(grid_map.walls, cache_entries=cache_entries)
    sparse.sees_flat = LineOfSight.sees_flat.__get__(sparse)  # force the bounded dictionary
    for p, q in all_free_pairs(grid_map):
        expected = table.sees(divmod(p, cols), divmod(q, cols))
        assert dense.sees_flat(p, q) == expected, (p, q)
        assert sparse.sees_flat(p, q) == expected, (p, q)
        assert line_of_sight(grid_map.walls, divmod(p, cols), divmod(q, cols)) == expected
    assert sparse.cached_pairs <= cache_entries
    n_free = int((~grid_map.walls).sum())
    assert dense.cached_pairs == n_free * (n_free + 1) // 2


def test_large_maps_use_a_bounded_cache_and_no_quadratic_table():
    rows, cols = 200, 200
    walls = np.zeros((rows, cols), dtype=bool)
    walls[0], walls[-1], walls[:, 0], walls[:, -1] = True, True, True, True
    walls[50:150, 100] = True
    los = LineOfSight(walls, cache_entries=1000)
    assert los.n_cells > DENSE_LOS_CELLS
    assert not los.sees((100, 90), (100, 110))      # through the wall
    assert los.sees((40, 90), (40, 110))            # above it
    rng = np.random.default_rng(0)
    for a, b in rng.integers(1, 199, size=(3000, 2, 2)).tolist():
        los.sees(tuple(a), tuple(b))
    assert 0 < los.cached_pairs <= 1000
    with pytest.raises(ValueError, match="at most 4096"):
        visibility_table(walls)


def test_blocking_offsets_are_symmetric_and_cover_the_line():
    assert blocking_offsets(0, 0) == ()
    assert blocking_offsets(0, 3) == ((0, 0), (0, 1), (0, 2), (0, 3))
    assert (1, 1) in blocking_offsets(2, 2) and (0, 1) not in blocking_offsets(2, 2)
    for dr, dc in ((3, 7), (-2, 5), (6, -1)):
        mirrored = {(dr + i, dc + j) for i, j in blocking_offsets(-dr, -dc)}
        assert set(blocking_offsets(dr, dc)) == mirrored


def test_map_tables_answer_like_the_rule_and_are_cached_by_layout():
    base = load_map("layout_1")
    tables = MapTables.build(base, 7.0)
    cols = base.shape[1]
    rng = np.random.default_rng(1)
    free = np.flatnonzero(~base.walls.ravel())
    for p, q in rng.choice(free, size=(500, 2)).tolist():
        assert tables.sees(p, q) == line_of_sight(base.walls, divmod(p, cols), divmod(q, cols))
    assert MapTables.cached(base, 7.0) is MapTables.cached(parse_map(base.to_text()), 7.0)
    other = load_map("layout_2")  # same doors, other walls
    assert MapTables.cached(other, 7.0) is not MapTables.cached(base, 7.0)
    assert MapTables.cached(base, 5.0) is not MapTables.cached(base, 7.0)
    for k in range(TABLES_CACHE_SIZE + 5):
        MapTables.cached(base, float(k))
    assert len(grid_tables._CACHE) == TABLES_CACHE_SIZE


def test_world_exit_raster_within_vision_equals_the_full_raster():
    grid_map = load_map("layout_3")
    full = WorldGeometry.build(grid_map, 0.2)
    near = WorldGeometry.build(grid_map, 0.2, vision_m=2.0)
    assert math.isinf(full.exit_los_range_m) and near.exit_los_range_m == 2.5
    cell = grid_map.cell_size_m
    rows, cols = np.indices(grid_map.shape)
    centres = np.stack([(cols.ravel() + 0.5) * cell, (rows.ravel() + 0.5) * cell], axis=1)
    _, distance = nearest_on_lines(centres, full.door_lines)
    in_range = (distance.T <= 2.5).reshape(full.exit_los.shape)
    np.testing.assert_array_equal(near.exit_los, full.exit_los & in_range)
    assert near.exit_los.sum() < full.exit_los.sum()


@pytest.mark.parametrize("name", ["baseline", "layout_1", "layout_3", "layout_5"])
def test_move_distance_field_from_the_exits_is_the_exit_distance_field(name: str) -> None:
    from evac2d.geometry import move_distance_field
    from evac2d.maps import load_map

    grid_map = load_map(name)
    cols = grid_map.shape[1]
    field = move_distance_field(grid_map.walls, np.array([r * cols + c for r, c in grid_map.exit_cells]))
    assert np.array_equal(np.where(np.isinf(field), -1, field).astype(np.int64), exit_distance_field(grid_map))


def test_move_distance_field_goes_round_walls_and_marks_unreachable_cells() -> None:
    from evac2d.geometry import move_distance_field

    walls = np.array([[0, 1, 0],
                      [0, 1, 0],
                      [0, 0, 0],
                      [1, 1, 1],
                      [0, 0, 0]], dtype=bool)
    field = move_distance_field(walls, np.array([0]))          # from the top-left cell
    assert field[0, 2] == 4                                    # (1, 0), (2, 1) under the wall, (1, 2), (0, 2)
    assert np.isinf(field[4]).all() and np.isinf(field[walls]).all()
    assert np.isinf(move_distance_field(walls, np.array([], dtype=np.int64))).all()


def test_move_distance_rows_are_the_fields_of_each_source() -> None:
    from evac2d.geometry import move_distance_field, move_distance_rows

    grid_map = load_map("layout_3")
    walls = grid_map.walls
    sources = np.flatnonzero(~walls.ravel())[[0, 7, 40, 41]]
    rows = move_distance_rows(walls, sources)
    assert rows.shape == (4, walls.size)
    for row, source in zip(rows, sources):
        assert np.array_equal(row, move_distance_field(walls, np.array([source])).ravel())
