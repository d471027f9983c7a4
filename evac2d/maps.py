"""Map format, loader, validation and built-in lookup.

A map is a plain-text file: a header of ``key: value`` lines, one blank line,
then the grid, one character per cell, row 0 at the top (the header may be
left out: a file that starts with a grid row is all grid)::

    name: baseline
    description: The paper's 20 x 20 room with one door in the top wall.
    cell_size: 0.5

    #EE#################
    #..................#
    ...
    ####################

Cell characters:

* ``#`` wall
* ``.`` floor
* ``E`` exit (a door cell; adjacent exit cells form one door)
* ``R`` floor where robots may spawn
* ``H`` floor where humans may spawn

When a map has no ``R`` (``H``) cell, robots (humans) spawn on any floor
cell. Header keys: ``name`` (defaults to the file stem), ``description``,
``cell_size`` (metres per cell, default 0.5, valid 0.2 to 5); each key at most once.

Rules every map obeys (checked at load):

* the outer ring is wall or exit; exits are on the outer ring, never in one of
  its four corners;
* every door (group of adjacent exit cells) has a floor cell directly inside
  one of its cells, and every floor cell reaches an exit moving only up, down,
  left and right (4-connected). Bodies of the physics mode cannot squeeze
  diagonally between two wall cells that touch at a corner, so a floor cell
  joined to the exits only by such a diagonal step is an error, as is floor
  walled off from every exit;
* the grid is at least 3 x 3 and at most :data:`MAX_MAP_ROWS` x
  :data:`MAX_MAP_COLS` (200 x 200) cells.

Files are UTF-8; a UTF-8 byte order mark at the start is accepted and ignored.
Every error names the file, line and column at fault (:class:`MapError`).
"""

from __future__ import annotations

import hashlib
import math
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from evac2d.errors import InputError

Cell = tuple[int, int]
"""A grid cell as ``(row, col)``, row 0 at the top."""

WALL_CHAR = "#"
FLOOR_CHAR = "."
EXIT_CHAR = "E"
ROBOT_SPAWN_CHAR = "R"
HUMAN_SPAWN_CHAR = "H"
MAP_CHARS = {WALL_CHAR, FLOOR_CHAR, EXIT_CHAR, ROBOT_SPAWN_CHAR, HUMAN_SPAWN_CHAR}
CELL_CHARS_TEXT = "'#' wall, '.' floor, 'E' exit, 'R' robot spawn, 'H' human spawn"
"""The cell characters and their meaning, for error messages."""
HEADER_KEYS = ("name", "description", "cell_size")
DEFAULT_CELL_SIZE_M = 0.5
CELL_SIZE_RANGE_M = (0.2, 5.0)
"""Valid ``cell_size`` in metres, bounds included (a body of the physics mode is 0.4 m wide)."""
MAX_MAP_ROWS = 200
MAX_MAP_COLS = 200
"""Largest grid a map may have, in cells (per-map tables grow linearly with the cell count)."""
MAP_SUFFIX = ".map"
UTF8_BOM = "\ufeff"

EMPTY, WALL, HUMAN, ROBOT, EXIT = 0, 1, 2, 3, 4
"""Cell codes of the paper (also the ``paper`` observation encoding)."""

NEIGHBOUR_OFFSETS: tuple[Cell, ...] = (
    (-1, 0), (-1, 1), (0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1),
)


class MapError(InputError):
    """A map file is malformed; the message names file, line and column."""

    def __init__(self, source: str, line: int | None, column: int | None, what: str) -> None:
        where = source
        if line is not None:
            where += f":{line}"
            if column is not None:
                where += f":{column}"
        super().__init__(f"{where}: {what}")
        self.source = source
        self.line = line
        self.column = column
        self.what = what


@dataclass(frozen=True, eq=False)
class GridMap:
    """A validated map: walls, doors (groups of exit cells) and spawn regions.

    Attributes:
        name: Short name of the map.
        description: Human-readable description.
        cell_size_m: Side of one cell in metres.
        walls: Boolean array ``(rows, cols)``, True on wall cells.
        exit_groups: Doors, each a tuple of adjacent exit cells on the boundary,
            in reading order.
        robot_spawn: Boolean array of cells where robots may spawn.
        human_spawn: Boolean array of cells where humans may spawn.
        source: File the map came from (for error messages); for a generated
            map, the recipe that reproduces it (see :mod:`evac2d.mapgen`).
        grid_line: File line number of the first grid row (for error messages).
        robot_spawn_marked: True when the robots' region is marked with ``R``
            cells, False when robots spawn on any floor cell; None: infer
            (marked when the region is not the whole floor).
        human_spawn_marked: Likewise for ``H`` and the humans.
    """

    name: str
    description: str
    cell_size_m: float
    walls: np.ndarray
    exit_groups: tuple[tuple[Cell, ...], ...]
    robot_spawn: np.ndarray
    human_spawn: np.ndarray
    source: str = "<memory>"
    grid_line: int = 1
    robot_spawn_marked: bool | None = None
    human_spawn_marked: bool | None = None
    _exit_mask: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        mask = np.zeros(self.walls.shape, dtype=bool)
        for group in self.exit_groups:
            for r, c in group:
                mask[r, c] = True
        object.__setattr__(self, "_exit_mask", mask)
        for arr in (self.walls, self.robot_spawn, self.human_spawn, mask):
            arr.setflags(write=False)

    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, cols)`` of the grid."""
        return self.walls.shape  # type: ignore[return-value]

    @property
    def exits(self) -> np.ndarray:
        """Boolean array, True on exit cells."""
        return self._exit_mask

    @property
    def floor(self) -> np.ndarray:
        """Boolean array, True on walkable non-exit cells."""
        return ~self.walls & ~self._exit_mask

    @property
    def exit_cells(self) -> tuple[Cell, ...]:
        """All exit cells, door by door, in reading order within a door."""
        return tuple(cell for group in self.exit_groups for cell in group)

    @property
    def layout_key(self) -> tuple[tuple[int, int], tuple[Cell, ...], str]:
        """A hashable key of walls and doors: equal for maps with the same layout.

        Per-layout caches (tables, physics geometry) should key on this, not on
        the exit cells alone: two generated buildings may share their doors.
        """
        digest = hashlib.blake2b(np.packbits(self.walls).tobytes(), digest_size=16).hexdigest()
        return self.shape, self.exit_cells, digest

    @property
    def size_m(self) -> tuple[float, float]:
        """``(width, height)`` of the map in metres."""
        rows, cols = self.shape
        return cols * self.cell_size_m, rows * self.cell_size_m

    def with_exits(self, exit_groups: tuple[tuple[Cell, ...], ...]) -> GridMap:
        """Return a copy whose doors are ``exit_groups``; old doors become wall."""
        walls = self.walls | self._exit_mask
        walls = walls.copy()
        for group in exit_groups:
            for r, c in group:
                walls[r, c] = False
        return GridMap(
            name=self.name, description=self.description, cell_size_m=self.cell_size_m,
            walls=walls, exit_groups=exit_groups,
            robot_spawn=self.robot_spawn.copy(), human_spawn=self.human_spawn.copy(),
            source=self.source, grid_line=self.grid_line,
            robot_spawn_marked=self.robot_spawn_marked, human_spawn_marked=self.human_spawn_marked,
        )

    def to_text(self) -> str:
        """Render the map in its file format; :func:`parse_map` gives the same map back.

        A spawn region is written with ``R`` (``H``) cells only when it is
        marked (see ``robot_spawn_marked``); an unmarked region (any floor
        cell) leaves the floor as ``.``. A map parsed from a file comes back
        character for character, apart from the header's spelling (keys in
        the order name, description, cell_size; ``cell_size`` as ``%g``). A
        cell in both marked regions (possible only for maps built in memory)
        is written ``R``.
        """
        floor = self.floor
        chars = np.full(self.shape, FLOOR_CHAR)
        chars[self.walls] = WALL_CHAR
        chars[self._exit_mask] = EXIT_CHAR
        robot_marked, human_marked = self.spawn_marked
        if human_marked:
            chars[floor & self.human_spawn] = HUMAN_SPAWN_CHAR
        if robot_marked:
            chars[floor & self.robot_spawn] = ROBOT_SPAWN_CHAR
        lines = [f"name: {self.name}", f"description: {self.description}",
                 f"cell_size: {self.cell_size_m:g}", ""]
        lines.extend("".join(row) for row in chars.tolist())
        return "\n".join(lines) + "\n"

    @property
    def spawn_marked(self) -> tuple[bool, bool]:
        """``(robots, humans)``: True where the spawn region is marked, not the whole floor."""
        floor = self.floor

        def marked(flag: bool | None, region: np.ndarray) -> bool:
            if flag is not None:
                return flag
            return not np.array_equal(region & floor, floor)

        return marked(self.robot_spawn_marked, self.robot_spawn), marked(self.human_spawn_marked, self.human_spawn)

    def door_slots(self, side: str = "any", width: int = 2) -> list[tuple[Cell, ...]]:
        """Places on the outer wall where a door of ``width`` cells fits.

        A slot is ``width`` adjacent boundary cells, none of them a corner, each
        with a floor cell directly inside it.

        Args:
            side: ``"top"``, ``"bottom"``, ``"left"``, ``"right"`` or ``"any"``.
            width: Door width in cells.

        Returns:
            Slots in a fixed order (top, bottom, left, right; along each wall).
        """
        rows, cols = self.shape
        floor = ~self.walls  # current doors count as free so slots stay stable
        floor = floor & ~self._exit_mask
        sides = ("top", "bottom", "left", "right") if side == "any" else (side,)
        slots: list[tuple[Cell, ...]] = []
        for s in sides:
            if s in ("top", "bottom"):
                r, inner = (0, 1) if s == "top" else (rows - 1, rows - 2)
                for c in range(1, cols - width):
                    cells = tuple((r, c + k) for k in range(width))
                    if all(floor[inner, cc] for _, cc in cells):
                        slots.append(cells)
            elif s in ("left", "right"):
                c, inner = (0, 1) if s == "left" else (cols - 1, cols - 2)
                for r in range(1, rows - width):
                    cells = tuple((r + k, c) for k in range(width))
                    if all(floor[rr, inner] for rr, _ in cells):
                        slots.append(cells)
            else:
                raise ValueError(f"door side must be top, bottom, left, right or any, not {s!r}")
        return slots


def parse_map(text: str, source: str = "<memory>") -> GridMap:
    """Parse and validate map text.

    Args:
        text: The file's contents (a leading byte order mark is ignored).
        source: Name used in error messages (usually the file path).

    Returns:
        The validated map.

    Raises:
        MapError: The text is malformed; the message names line and column.
    """
    lines = text.removeprefix(UTF8_BOM).splitlines()
    header, header_lines, index = _parse_header(lines, source)
    cell_size = _cell_size(header, header_lines, source)
    while index < len(lines) and not lines[index].strip():
        index += 1
    grid_line = index + 1
    rows_text = [ln.rstrip("\r\n") for ln in lines[index:]]
    while rows_text and not rows_text[-1].strip():
        rows_text.pop()
    if not rows_text:
        raise MapError(source, grid_line, None, "the map has no grid rows")

    width = len(rows_text[0])
    if width > MAX_MAP_COLS:
        raise MapError(source, grid_line, MAX_MAP_COLS + 1,
                       f"the grid is {width} cells wide; maps have at most {MAX_MAP_ROWS} rows x "
                       f"{MAX_MAP_COLS} columns")
    if len(rows_text) > MAX_MAP_ROWS:
        raise MapError(source, grid_line + MAX_MAP_ROWS, None,
                       f"the grid has {len(rows_text)} rows; maps have at most {MAX_MAP_ROWS} rows x {MAX_MAP_COLS} "
                       "columns")
    for r, row in enumerate(rows_text):
        if len(row) != width:
            raise MapError(source, grid_line + r, min(len(row), width) + 1,
                           f"ragged row: {len(row)} cells, the first row has {width}")
        for c, ch in enumerate(row):
            if ch not in MAP_CHARS:
                raise MapError(source, grid_line + r, c + 1, f"unknown cell character {ch!r}; valid: {CELL_CHARS_TEXT}")
    height = len(rows_text)
    if height < 3 or width < 3:
        raise MapError(source, grid_line, None, f"the grid is {height} x {width}; it needs at least 3 x 3")

    chars = np.array([list(row) for row in rows_text])
    walls = chars == WALL_CHAR
    exit_mask = chars == EXIT_CHAR
    robot_marks = chars == ROBOT_SPAWN_CHAR
    human_marks = chars == HUMAN_SPAWN_CHAR
    floor = ~walls & ~exit_mask
    groups = _check_layout(walls, exit_mask, source, grid_line)

    return GridMap(
        name=header.get("name") or Path(source).stem,
        description=header.get("description", ""),
        cell_size_m=cell_size,
        walls=walls,
        exit_groups=groups,
        robot_spawn=robot_marks if robot_marks.any() else floor.copy(),
        human_spawn=human_marks if human_marks.any() else floor.copy(),
        source=source,
        grid_line=grid_line,
        robot_spawn_marked=bool(robot_marks.any()),
        human_spawn_marked=bool(human_marks.any()),
    )


def _parse_header(lines: list[str], source: str) -> tuple[dict[str, str], dict[str, int], int]:
    """The header's values, the line of each key, and the index of the first line after it.

    A file whose first non-blank line is made of cell characters only has no
    header (every key takes its default). A grid row met inside a header (no
    blank line after it) is an error naming that line.
    """
    header: dict[str, str] = {}
    header_lines: dict[str, int] = {}
    first = next((line.strip() for line in lines if line.strip()), "")
    if first and set(first) <= MAP_CHARS:
        return header, header_lines, 0  # no header: the grid comes first
    index = 0
    while index < len(lines) and lines[index].strip():
        line = lines[index]
        key, sep, value = line.partition(":")
        key = key.strip()
        if set(line.strip()) <= MAP_CHARS:
            raise MapError(source, index + 1, 1, "a grid row right after the header: put one blank line "
                                                 "between the header and the grid")
        if not sep:
            bad = [(c, ch) for c, ch in enumerate(line.rstrip()) if ch not in MAP_CHARS]
            if index == 0 and 0 < len(bad) <= len(line.strip()) // 2:  # a grid row with a stray character
                c, ch = bad[0]
                raise MapError(source, index + 1, c + 1,
                               f"unknown cell character {ch!r}; valid: {CELL_CHARS_TEXT}")
            raise MapError(source, index + 1, 1,
                           "expected a 'key: value' header line, then a blank line, then the grid")
        if key not in HEADER_KEYS:
            raise MapError(source, index + 1, 1,
                           f"unknown header key {key!r}; valid keys: {', '.join(HEADER_KEYS)}")
        if key in header:
            raise MapError(source, index + 1, 1,
                           f"duplicate header key {key!r} (first on line {header_lines[key]}); "
                           "each key may appear once")
        header[key] = value.strip()
        header_lines[key] = index + 1
        index += 1
    return header, header_lines, index


def _cell_size(header: dict[str, str], header_lines: dict[str, int], source: str) -> float:
    if "cell_size" not in header:
        return DEFAULT_CELL_SIZE_M
    line = header_lines["cell_size"]
    lo, hi = CELL_SIZE_RANGE_M
    try:
        cell_size = float(header["cell_size"])
    except ValueError:
        raise MapError(source, line, None,
                       f"cell_size must be a number of metres, not {header['cell_size']!r}") from None
    if not (math.isfinite(cell_size) and lo <= cell_size <= hi):
        raise MapError(source, line, None, f"cell_size must be between {lo:g} and {hi:g} metres, not {cell_size:g}")
    return cell_size


def _check_layout(walls: np.ndarray, exit_mask: np.ndarray, source: str,
                  grid_line: int) -> tuple[tuple[Cell, ...], ...]:
    """Check the outer ring, the exits and 4-connected reachability; return the doors."""
    height, width = walls.shape
    floor = ~walls & ~exit_mask

    def at(r: int, c: int) -> tuple[int, int]:
        return grid_line + r, c + 1

    for r, c in _boundary_cells(height, width):
        if floor[r, c]:
            raise MapError(source, *at(r, c), "floor on the boundary: the outer ring must be wall or exit")
    corners = {(0, 0), (0, width - 1), (height - 1, 0), (height - 1, width - 1)}
    for r, c in zip(*np.nonzero(exit_mask)):
        r, c = int(r), int(c)
        if 0 < r < height - 1 and 0 < c < width - 1:
            raise MapError(source, *at(r, c), "exit not on the boundary: exits are doors in the outer wall")
        if (r, c) in corners:
            raise MapError(source, *at(r, c), "exit in a corner of the outer wall: no floor cell lies directly "
                                              "inside a corner, so no body can use it; move the door along the wall")
    if not exit_mask.any():
        raise MapError(source, grid_line, None, "the map has no exit ('E' cell)")

    groups = _exit_groups(exit_mask)
    entered = _entered_doors(floor, exit_mask)
    for group in groups:
        if not any(entered[r, c] for r, c in group):
            r, c = group[0]
            raise MapError(source, *at(r, c),
                           "exit unreachable from the floor: no floor cell lies directly inside this door "
                           "(4-connected; a diagonal step between two wall cells does not count)")
    reached = four_connected_reach(floor, _inside_of(exit_mask, floor))
    stranded = floor & ~reached
    if stranded.any():
        r, c = (int(v) for v in np.argwhere(stranded)[0])
        diagonal = eight_connected_reach(floor | exit_mask, exit_mask)[r, c]
        why = ("it is joined to the exits only by a diagonal step between two wall cells that touch at a corner, "
               "which bodies cannot squeeze through" if diagonal else "it is walled off from every exit")
        raise MapError(source, *at(r, c), f"floor cell cannot reach an exit (4-connected): {why}")
    return groups


def four_connected_reach(passable: np.ndarray, start: np.ndarray) -> np.ndarray:
    """Cells of ``passable`` reached from ``start`` moving up, down, left and right.

    Args:
        passable: ``(rows, cols)`` bool, the cells one may walk on.
        start: ``(rows, cols)`` bool, where the walk starts (only passable start cells count).

    Returns:
        ``(rows, cols)`` bool, True on every passable cell reached.
    """
    return _reach(passable, start, ((-1, 0), (1, 0), (0, -1), (0, 1)))


def eight_connected_reach(passable: np.ndarray, start: np.ndarray) -> np.ndarray:
    """Like :func:`four_connected_reach`, also moving diagonally (as grid-mode bodies may)."""
    return _reach(passable, start, NEIGHBOUR_OFFSETS)


def _reach(passable: np.ndarray, start: np.ndarray, offsets: tuple[Cell, ...]) -> np.ndarray:
    """Breadth-first walk on the flat cells of ``passable`` framed by a ring of blocked cells."""
    rows, cols = passable.shape
    width = cols + 2
    padded = np.zeros((rows + 2, width), dtype=bool)
    padded[1:-1, 1:-1] = passable
    free = bytearray(padded.ravel().tobytes())
    steps = tuple(dr * width + dc for dr, dc in offsets)
    queue = deque(int((r + 1) * width + c + 1) for r, c in np.argwhere(start & passable))
    for p in queue:
        free[p] = 0
    reached = bytearray(len(free))
    for p in queue:
        reached[p] = 1
    while queue:
        p = queue.popleft()
        for step in steps:
            q = p + step
            if free[q]:
                free[q] = 0
                reached[q] = 1
                queue.append(q)
    return np.frombuffer(bytes(reached), dtype=bool).reshape(rows + 2, width)[1:-1, 1:-1].copy()


def _inside_of(exit_mask: np.ndarray, floor: np.ndarray) -> np.ndarray:
    """Floor cells directly beside (4-connected) an exit cell."""
    near = np.zeros_like(exit_mask)
    near[1:] |= exit_mask[:-1]
    near[:-1] |= exit_mask[1:]
    near[:, 1:] |= exit_mask[:, :-1]
    near[:, :-1] |= exit_mask[:, 1:]
    return near & floor


def check_capacity(grid_map: GridMap, n_robots: int, n_humans: int) -> None:
    """Raise :class:`MapError` if the map cannot hold the requested bodies.

    Args:
        grid_map: The map.
        n_robots: Number of robots to spawn.
        n_humans: Number of humans to spawn.
    """
    robots_free = int((grid_map.robot_spawn & grid_map.floor).sum())
    humans_free = int((grid_map.human_spawn & grid_map.floor).sum())
    total_free = int(((grid_map.robot_spawn | grid_map.human_spawn) & grid_map.floor).sum())
    if robots_free < n_robots:
        raise MapError(grid_map.source, None, None,
                       f"n_robots = {n_robots} does not fit: {robots_free} robot spawn cells; "
                       f"valid: n_robots <= {robots_free}")
    if humans_free < n_humans:
        raise MapError(grid_map.source, None, None,
                       f"n_humans = {n_humans} does not fit: {humans_free} human spawn cells; "
                       f"valid: n_humans <= {humans_free}")
    if total_free < n_robots + n_humans:
        raise MapError(grid_map.source, None, None,
                       f"n_robots + n_humans = {n_robots + n_humans} does not fit: {total_free} free spawn cells; "
                       f"valid: n_robots + n_humans <= {total_free}")


def static_codes(grid_map: GridMap) -> np.ndarray:
    """The map's cell codes without bodies: ``(rows, cols)`` uint8, WALL and EXIT on EMPTY."""
    codes = np.full(grid_map.shape, EMPTY, dtype=np.uint8)
    codes[grid_map.walls] = WALL
    codes[grid_map.exits] = EXIT
    return codes


def builtin_map_names() -> list[str]:
    """Names of the maps shipped with evac2d."""
    return sorted(p.name[: -len(MAP_SUFFIX)] for p in _builtin_dir().iterdir()
                  if p.name.endswith(MAP_SUFFIX))


def load_map(name_or_path: str | Path) -> GridMap:
    """Load a map by built-in name (``"baseline"``) or by file path.

    Raises:
        MapError: The file is malformed.
        FileNotFoundError: No built-in map or file of that name.
    """
    text_name = str(name_or_path)
    if isinstance(name_or_path, str) and "/" not in text_name and not text_name.endswith(MAP_SUFFIX):
        entry = _builtin_dir() / f"{text_name}{MAP_SUFFIX}"
        if not entry.is_file():
            raise FileNotFoundError(
                f"no built-in map {text_name!r}; built-in maps: {', '.join(builtin_map_names())} "
                "(or give a path to a .map file)")
        source = f"maps/{text_name}{MAP_SUFFIX}"
        return parse_map(decode_map_bytes(entry.read_bytes(), source), source=source)
    path = Path(name_or_path)
    if not path.is_file():
        raise FileNotFoundError(f"map file not found: {path}")
    return parse_map(decode_map_bytes(path.read_bytes(), str(path)), source=str(path))


def decode_map_bytes(data: bytes, source: str) -> str:
    """The text of a map file: UTF-8, a leading byte order mark dropped.

    Raises:
        MapError: The bytes are not UTF-8; names the line and column (in bytes) of the first bad byte.
    """
    data = data.removeprefix(UTF8_BOM.encode("utf-8"))
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as error:
        line = data.count(b"\n", 0, error.start) + 1
        column = error.start - (data.rfind(b"\n", 0, error.start) + 1) + 1
        raise MapError(source, line, column,
                       f"not UTF-8 text (byte 0x{data[error.start]:02x}); map files are UTF-8") from None


def _builtin_dir():  # type: ignore[no-untyped-def]
    """The folder of built-in maps: ``evac2d/_maps`` in a wheel, ``maps/`` in a checkout."""
    packaged = resources.files("evac2d") / "_maps"
    if packaged.is_dir():
        return packaged
    return Path(__file__).resolve().parent.parent / "maps"


def _boundary_cells(height: int, width: int) -> Iterator[Cell]:
    for c in range(width):
        yield 0, c
        yield height - 1, c
    for r in range(1, height - 1):
        yield r, 0
        yield r, width - 1


def _exit_groups(exit_mask: np.ndarray) -> tuple[tuple[Cell, ...], ...]:
    """Group exit cells into doors (4-connected), in reading order."""
    seen = np.zeros_like(exit_mask)
    groups: list[tuple[Cell, ...]] = []
    height, width = exit_mask.shape
    for r0, c0 in zip(*np.nonzero(exit_mask)):
        if seen[r0, c0]:
            continue
        stack = [(int(r0), int(c0))]
        seen[r0, c0] = True
        cells: list[Cell] = []
        while stack:
            r, c = stack.pop()
            cells.append((r, c))
            for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):
                rr, cc = r + dr, c + dc
                if 0 <= rr < height and 0 <= cc < width and exit_mask[rr, cc] and not seen[rr, cc]:
                    seen[rr, cc] = True
                    stack.append((rr, cc))
        groups.append(tuple(sorted(cells)))
    return tuple(groups)


def _entered_doors(floor: np.ndarray, exit_mask: np.ndarray) -> np.ndarray:
    """Exit cells with a floor cell directly beside them (4-connected)."""
    near = np.zeros_like(floor)
    near[1:] |= floor[:-1]
    near[:-1] |= floor[1:]
    near[:, 1:] |= floor[:, :-1]
    near[:, :-1] |= floor[:, 1:]
    return near & exit_mask
