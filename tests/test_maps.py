"""Map format: built-ins, each error naming file, line and column, door slots."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from evac2d.maps import (
    MAX_MAP_COLS,
    MAX_MAP_ROWS,
    MapError,
    builtin_map_names,
    check_capacity,
    eight_connected_reach,
    four_connected_reach,
    load_map,
    parse_map,
)

MAPS_DIR = Path(__file__).resolve().parents[1] / "maps"
GOOD = ["#EE##", "#...#", "#...#", "#####"]


def text(rows: list[str], header: str = "name: t\n") -> str:
    return header + "\n" + "\n".join(rows) + "\n"


def test_builtin_maps_load_and_baseline_matches_paper():
    names = builtin_map_names()
    assert {"baseline", "two_exits", *(f"layout_{i}" for i in range(1, 6))} <= set(names)
    base = load_map("baseline")
    assert base.shape == (20, 20)
    assert base.exit_groups == (((0, 1), (0, 2)),)
    assert base.cell_size_m == 0.5
    two = load_map("two_exits")
    assert two.exit_groups == (((0, 1), (0, 2)), ((19, 17), (19, 18)))
    for name in names:
        grid_map = load_map(name)
        assert grid_map.description, f"{name} has no description"
        if name.startswith("layout_"):
            assert "publishes no data" in grid_map.description


def test_round_trip_through_text():
    base = load_map("layout_3")
    again = parse_map(base.to_text(), "again")
    assert (again.walls == base.walls).all() and again.exit_groups == base.exit_groups


@pytest.mark.parametrize(
    ("rows", "line", "column", "fragment"),
    [
        (["#EE##", "#.x.#", "#...#", "#####"], 4, 3, "unknown cell character 'x'"),
        (["#EE##", "#..#", "#...#", "#####"], 4, 5, "ragged row"),
        (["#####", "#...#", "#...#", "#####"], 3, None, "no exit"),
        (["#EE##", "#.E.#", "#...#", "#####"], 4, 3, "exit not on the boundary"),
        (["#EE##", "#....", "#...#", "#####"], 4, 5, "floor on the boundary"),
        (["#EE##", "#####", "#...#", "#####"], 3, 2, "exit unreachable"),
        # half of the floor is walled off from the door
        (["#EE####", "#..#..#", "#..#..#", "#######"], 4, 5,
         "floor cell cannot reach an exit (4-connected): it is walled off"),
        # a door in a corner of the outer wall
        (["E####", "E...#", "#...#", "#####"], 3, 1, "exit in a corner"),
        (["#####", "#...#", "#...E", "####E"], 6, 5, "exit in a corner"),
        # the door is reachable only by a diagonal step between two wall cells
        (["#E###", "##..#", "#...#", "#####"], 3, 2, "exit unreachable from the floor"),
        # a floor pocket joined to the rest only diagonally between two wall cells
        (["#EE###", "#..#.#", "#...##", "######"], 4, 5, "joined to the exits only by a diagonal step"),
    ],
)
def test_bad_maps_name_file_line_and_column(rows, line, column, fragment):
    # header "name: t" is line 1, the blank line 2, the first grid row line 3
    with pytest.raises(MapError) as info:
        parse_map(text(rows), source="bad.map")
    error = info.value
    assert error.source == "bad.map"
    assert error.line == line and error.column == column
    assert fragment in str(error)
    assert str(error).startswith(f"bad.map:{line}")


def test_unknown_header_key_and_bad_cell_size():
    with pytest.raises(MapError, match=r"bad.map:1:1: unknown header key 'colour'"):
        parse_map(text(GOOD, "colour: red\n"), source="bad.map")
    with pytest.raises(MapError, match=r"bad.map:2: cell_size must be a number"):
        parse_map(text(GOOD, "name: t\ncell_size: big\n"), source="bad.map")


def test_a_file_that_starts_with_a_grid_row_has_no_header(tmp_path):
    path = tmp_path / "office.map"
    path.write_text("\n".join(GOOD) + "\n")
    grid_map = load_map(str(path))
    assert grid_map.name == "office" and grid_map.cell_size_m == 0.5 and grid_map.description == ""
    assert grid_map.shape == (4, 5) and grid_map.exit_groups == (((0, 1), (0, 2)),)
    assert parse_map("\n\n" + "\n".join(GOOD)).shape == (4, 5)  # blank lines before the grid


def test_headerless_grid_errors_name_the_grid_line():
    with pytest.raises(MapError, match=r"bad.map:3:3: unknown cell character 'X'"):
        parse_map("\n" + "\n".join(["#EE##", "#.X.#", "#...#", "#####"]), source="bad.map")
    with pytest.raises(MapError, match=r"bad.map:1:4: unknown cell character 'X'"):
        parse_map("\n".join(["#EEX#", "#...#", "#...#", "#####"]), source="bad.map")
    with pytest.raises(MapError, match=r"bad.map:1:3: unknown cell character ' '"):
        parse_map("\n".join(["#E #E#", "#....#", "######"]), source="bad.map")
    with pytest.raises(MapError, match=r"bad.map:2:5: ragged row: 4 cells, the first row has 5"):
        parse_map("\n".join(["#EE##", "#..#", "#####"]), source="bad.map")


def test_grid_row_right_after_the_header_asks_for_the_blank_line():
    with pytest.raises(MapError, match=r"bad.map:2:1: a grid row right after the header: put one blank line"):
        parse_map("name: t\n" + "\n".join(GOOD), source="bad.map")
    with pytest.raises(MapError, match=r"bad.map:1:1: expected a 'key: value' header line"):
        parse_map("a room\n\n" + "\n".join(GOOD), source="bad.map")


def test_capacity_error_names_file():
    grid_map = parse_map(text(GOOD), source="small.map")
    check_capacity(grid_map, 2, 4)
    with pytest.raises(MapError, match=r"small.map: n_robots \+ n_humans = 7 does not fit: 6 free spawn cells; valid"):
        check_capacity(grid_map, 3, 4)


def test_spawn_regions():
    grid_map = parse_map(text(["#EE###", "#RR..#", "#..HH#", "######"]))
    assert grid_map.robot_spawn.sum() == 2 and grid_map.robot_spawn[1, 1]
    assert grid_map.human_spawn.sum() == 2 and grid_map.human_spawn[2, 4]
    assert grid_map.floor[1, 1]


def test_door_slots_never_corners_and_with_exits():
    base = load_map("baseline")
    top = base.door_slots("top")
    assert len(top) == 17
    for slot in base.door_slots("any"):
        assert len(slot) == 2
        for r, c in slot:
            assert (r, c) not in {(0, 0), (0, 19), (19, 0), (19, 19)}
            assert r in (0, 19) or c in (0, 19)
    moved = base.with_exits((((0, 10), (0, 11)),))
    assert moved.walls[0, 1] and moved.walls[0, 2]
    assert moved.exits[0, 10] and not moved.walls[0, 10]


def test_load_unknown_name_lists_builtins(tmp_path):
    with pytest.raises(FileNotFoundError, match="built-in maps: baseline"):
        load_map("nowhere")
    path = tmp_path / "room.map"
    path.write_text(text(GOOD))
    assert load_map(str(path)).name == "t"


def test_every_builtin_floor_cell_reaches_an_exit_4_connected():
    for name in builtin_map_names():
        grid_map = load_map(name)
        reached = four_connected_reach(grid_map.floor | grid_map.exits, grid_map.exits)
        assert reached[grid_map.floor].all(), name


def test_reach_4_and_8_connected_differ_at_a_corner_touch():
    passable = np.array([[1, 0], [0, 1]], dtype=bool)
    start = np.array([[1, 0], [0, 0]], dtype=bool)
    assert four_connected_reach(passable, start).tolist() == [[True, False], [False, False]]
    assert eight_connected_reach(passable, start).tolist() == [[True, False], [False, True]]


@pytest.mark.parametrize("value", ["inf", "-inf", "nan", "1e-6", "0", "0.1", "5.5", "-1"])
def test_cell_size_outside_its_range_is_an_error(value):
    with pytest.raises(MapError, match=r"bad.map:2: cell_size must be between 0.2 and 5 metres"):
        parse_map(text(GOOD, f"name: t\ncell_size: {value}\n"), source="bad.map")


@pytest.mark.parametrize("value", ["0.2", "5", "1.25"])
def test_cell_size_in_range_loads(value):
    assert parse_map(text(GOOD, f"name: t\ncell_size: {value}\n")).cell_size_m == float(value)


def test_duplicate_header_key_names_its_line():
    with pytest.raises(MapError, match=r"bad.map:3:1: duplicate header key 'name' \(first on line 1\)"):
        parse_map(text(GOOD, "name: a\ncell_size: 0.5\nname: b\n"), source="bad.map")


def test_non_utf8_file_names_file_line_and_column(tmp_path):
    path = tmp_path / "latin1.map"
    path.write_bytes(text(GOOD, "name: t\ndescription: caf\xe9 room\n").encode("latin-1"))
    with pytest.raises(MapError) as info:
        load_map(str(path))
    assert str(info.value).startswith(f"{path}:2:17: not UTF-8 text (byte 0xe9)")


def test_utf8_bom_is_accepted(tmp_path):
    path = tmp_path / "bom.map"
    path.write_bytes(b"\xef\xbb\xbf" + text(GOOD).encode("utf-8"))
    assert load_map(str(path)).name == "t"
    assert parse_map("\ufeff" + text(GOOD)).exit_groups == (((0, 1), (0, 2)),)


def test_largest_map_loads_and_one_more_row_or_column_is_an_error():
    def room(rows: int, cols: int) -> list[str]:
        return ["#EE" + "#" * (cols - 3)] + ["#" + "." * (cols - 2) + "#"] * (rows - 2) + ["#" * cols]

    assert parse_map(text(room(MAX_MAP_ROWS, MAX_MAP_COLS))).shape == (200, 200)
    with pytest.raises(MapError, match=r"big.map:3:201: the grid is 201 cells wide; maps have at most 200 rows"):
        parse_map(text(room(10, MAX_MAP_COLS + 1)), source="big.map")
    with pytest.raises(MapError, match=r"big.map:203: the grid has 201 rows; maps have at most 200 rows"):
        parse_map(text(room(MAX_MAP_ROWS + 1, 10)), source="big.map")


def test_builtin_maps_render_exactly_as_their_files():
    for name in builtin_map_names():
        assert load_map(name).to_text() == (MAPS_DIR / f"{name}.map").read_text(encoding="utf-8"), name


@pytest.mark.parametrize(
    "rows",
    [
        ["#EE###", "#....#", "#....#", "######"],  # no spawn marks
        ["#EE###", "#.HH.#", "#....#", "######"],  # humans marked, robots anywhere
        ["#EE###", "#R...#", "#....#", "######"],  # robots marked, humans anywhere
        ["#EE###", "#RH..#", "#.HR.#", "######"],  # both marked
        ["#EE###", "#RRRR#", "#RRRR#", "######"],  # robots marked on every floor cell
    ],
)
def test_to_text_keeps_the_spawn_marks_of_the_file(rows):
    body = text(rows, "name: t\ndescription: d\ncell_size: 0.5\n")
    grid_map = parse_map(body)
    assert grid_map.to_text() == body
    again = parse_map(grid_map.to_text())
    assert (again.robot_spawn == grid_map.robot_spawn).all() and (again.human_spawn == grid_map.human_spawn).all()
    assert grid_map.with_exits((((0, 3), (0, 4)),)).to_text().splitlines()[4:] == \
        [rows[0].replace("EE##", "##EE"), *rows[1:]]


def test_layout_key_tells_layouts_apart():
    a = load_map("baseline")
    assert a.layout_key == parse_map(a.to_text()).layout_key
    assert a.layout_key != a.with_exits((((0, 10), (0, 11)),)).layout_key
    b = load_map("layout_2")
    assert a.exit_cells == b.exit_cells and a.layout_key != b.layout_key


def test_maps_show_prints_each_file_exactly(tmp_path, capsys):
    from evac2d.cli import main

    for name in builtin_map_names():
        assert main(["maps", "show", name]) == 0
        assert capsys.readouterr().out == (MAPS_DIR / f"{name}.map").read_text(encoding="utf-8")
    humans_only = tmp_path / "humans.map"
    humans_only.write_text(text(["#EE###", "#.HH.#", "#....#", "######"], "name: h\ndescription: \ncell_size: 0.5\n"))
    assert main(["maps", "show", str(humans_only)]) == 0
    assert capsys.readouterr().out == humans_only.read_text()
