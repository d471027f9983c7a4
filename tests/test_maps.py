"""Map format: built-ins, each error naming file, line and column, door slots."""

from __future__ import annotations

import pytest

from evac2d.maps import MapError, builtin_map_names, check_capacity, load_map, parse_map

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


def test_capacity_error_names_file():
    grid_map = parse_map(text(GOOD), source="small.map")
    check_capacity(grid_map, 2, 4)
    with pytest.raises(MapError, match=r"small.map: fewer free cells \(6\) than robots plus humans \(7\)"):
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
