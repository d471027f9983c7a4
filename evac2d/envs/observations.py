"""Observation builders: what a robot sees, for each observation kind.

* ``paper``: the whole map as the paper's ``(rows, cols)`` uint8 grid of cell
  codes (EMPTY 0, WALL 1, HUMAN 2, ROBOT 3, EXIT 4); no channel tells a robot
  which one it is. Both engines offer it (the physics engine rasterises its
  continuous positions), so a grid-trained policy runs in physics unchanged.
  The paper's reference policies are evaluated on it: it stays byte-identical
  to :meth:`code_grid` of the engine.
* ``paper_ego``: the same grid, with the observing robot's own cell given the
  code :data:`EGO` (5) instead of ROBOT 3, so one shared policy can tell the
  robots apart; ``Box(0, 5, (rows, cols), uint8)``. The own cell is the
  engine's :meth:`robot_cell` (physics: ``floor(position / cell_size)``, the
  same rasterisation as ``paper``); it is marked only while the robot is
  inside. In the physics mode another robot whose centre lies in the same cell
  is hidden under the mark.
* ``local`` (any map size, both modes): an egocentric window of ``window`` x
  ``window`` cells (``ScenarioConfig.window``, odd) centred on the observer's
  cell, plus a few global numbers, flattened into one float32 vector of
  :func:`local_size` entries (layout below; :func:`split_local` undoes it).
* ``continuous`` (physics mode): a fixed-size float32 vector in [-1, 1]:

  - own position ``(x / width, y / height)`` and velocity ``v / v_max`` (4);
  - the :data:`N_EXITS` nearest doors: offset to the door's centre over the
    map's diagonal, and a presence flag (3 each);
  - the :data:`N_ROBOTS` nearest other robots inside within vision: offset
    over the vision radius, and a flag (3 each);
  - the :data:`N_HUMANS` nearest humans inside within vision, likewise (3 each).

  Missing entries are zero with flag 0 (padding), nearest first.

``local`` layout. The first ``7 * window * window`` entries (one more plane each with ``exit_view`` and
``claim``) are the planes
of :data:`LOCAL_CHANNELS`, each ``window`` x ``window`` in row-major order
(row 0 at the top, the observer's cell at the centre ``(window // 2,
window // 2)``), planes in this order:

  0. ``wall``: 1 on wall cells. Cells outside the map count as wall (1).
  1. ``exit``: 1 on exit cells (0 outside the map).
  2. ``human``: 1 where the centre of at least one human still inside lies.
  3. ``robot``: likewise for the *other* robots still inside (the observer is
     always at the centre and is not drawn).
  4. ``exit_distance``: moves to the nearest exit (8 directions, walls block,
     :func:`evac2d.geometry.exit_distance_field`) over the largest such
     distance on the map, so 0 on exits and 1 at the farthest floor cell;
     1 on walls, on cells that cannot reach an exit and outside the map.
  5. ``needy_distance``: moves (8 directions, walls block) to the nearest
     *needy* human, one inside whose cell sees no exit within vision
     (:func:`evac2d.geometry.exit_view`: the humans a guide must fetch), over
     twice the scale of ``exit_distance`` (two floor cells are at most that
     far apart through one exit), clipped to 1; 1 everywhere when nobody is
     needy, on walls, on cells that reach no needy human and outside the map.
     The field covers the whole building, so its slope in the window points
     the way to needy humans far outside it, around walls.
  6. ``follower``: 1 where a human following the observer lies (the robot
     each human chose at the engine's last human update,
     :attr:`~evac2d.engines.base.Engine.human_follows`).

With ``exit_view = true`` (a scenario field) an eighth plane follows them:

  7. ``exit_view``: 1 on the cells from which an exit is in sight within
     vision (:func:`evac2d.geometry.exit_view`, the rule that makes a human
     needy or not), 0 elsewhere and outside the map. A human led onto such a
     cell sees the door; near a door in a wall the cells along the wall do
     not (the line of sight crosses the wall row), which the walls and exits
     planes show only indirectly.

With ``claim = true`` (a scenario field) a plane follows them (the eighth, or
the ninth with the exit view):

  ``claim_distance``: moves (8 directions, walls block) to the nearest of the
  humans the observer *claims*, over the scale of ``needy_distance``, clipped
  to 1; 1 where it claims nobody, on walls and outside the map. The
  unattended humans (needy, following no robot) are dealt to the *free*
  robots (inside, nobody following them): each to the free robot nearest to
  it by walking distance, the lowest index among equally near ones.
  Robots that lead a group claim nobody. So of several idle robots exactly
  one sees the way to each unattended human, the rule of the scripted
  shepherd's claims in its simplest form (the shepherd also weighs depth and
  keeps claims from round to round), which the needy-distance plane, the
  same for every robot, does not tell. With ``claim_memory = true`` a robot
  that humans now follow keeps the humans it claimed at the last deal of the
  episode while they are unattended (the others are dealt as before), as the
  shepherd's fetching robot goes on to the human it was fetching when others
  join it on the way; the observation then depends on the episode so far, not
  only on the current state. With ``shepherd_claims = true`` instead the
  plane shows the one human the scripted shepherd's planner
  (:meth:`evac2d.guides.scripted.ShepherdGuide.plan`, run by the observer on the
  episode as it goes, whatever the robots do) sends the observer to: one
  claim per robot and one robot per human, nearest pairs first with the deep
  humans first, kept from round to round, a robot with followers claiming
  only humans on its way. The deal above gives a robot every unattended human
  it is nearest to and the others none, while the shepherd sends the others
  to fetch them; the planner is the only part of this observation that is not
  a plain reading of the state.

With ``relative_distances = true`` (a scenario field) the distance planes
(``exit_distance``, ``needy_distance`` and ``claim_distance``) are read from
the observer's cell: ``0.5 + (d - d0) / (2 RELATIVE_SPAN)`` clipped to
[0, 1], with ``d`` a cell's walking distance in moves and ``d0`` the
observer's, so one move changes a plane by ``1 / (2 RELATIVE_SPAN)`` (1/14)
instead of the map's ``1 / scale``; 1 on walls, outside the map and where a
plane was 1 already (nobody needy, nobody claimed, out of reach). The slopes
around the robot are what its next move chooses from; the absolute distances
are gone (the globals still say how many are needy, claimed and following).

Then the :data:`LOCAL_GLOBALS`: the fraction of humans still inside, the
share of the episode's budget used (:attr:`EpisodeClock.fraction_used
<evac2d.engines.base.EpisodeClock.fraction_used>`: turns of ``max_cycles`` or
time of ``time_limit_s``, whichever is further, in [0, 1]), the needy humans
and the observer's followers as fractions of all humans, the
observer's position over the map's width and height (its centre, in [0, 1]),
and its heading (the unit direction ``(x, y)`` of its last move, zero after
standing still). The heading and the compass below are in [-1, 1], all
other entries in [0, 1]. With ``claim = true`` the :data:`CLAIM_GLOBALS` come
last: the humans the observer claims, over all humans, in [0, 1].

With ``compass = true`` (a scenario field) the :data:`COMPASS_GLOBALS` follow:
the unit direction ``(x, y)`` of the move (of 8, from the observer's cell)
to the neighbour where ``needy_distance`` is lowest, then the same for
``exit_distance``, each zero where no neighbour is lower (nobody needy, or
the observer on the nearest cell already). They read the slopes of the two
distance planes at the centre, where one move changes a plane by only
``1 / (2 * scale)`` or ``1 / scale``, as a direction, in [-1, 1].

In the physics mode the planes are a raster of the continuous state: a body
is in cell ``floor(position / cell_size)`` and the window is centred on the
cell holding the observer's centre (cell-aligned, no bilinear weights), the
same cell rule as ``paper``. So a grid position and a physics position in the
same cell give the same planes and one policy runs in both modes.

Why one flat ``Box`` and not ``Dict({"grid", "globals"})``: the project's
:class:`~evac2d.training.vec_env.ParallelVecEnv` allocates its observation
array from ``space.shape`` and :class:`~evac2d.training.buffers.LiveSlotReplayBuffer`
extends SB3's (non-Dict) ``ReplayBuffer``; neither handles a ``Dict`` space.
A flat float32 ``Box`` with entries in [0, 1] (heading [-1, 1]) works there
unchanged and with SB3's ``MlpPolicy`` as it is; a CNN features extractor
recovers the planes with :func:`split_local` (works on numpy arrays and torch
tensors with any leading batch dimensions). It is float32 because the
distance planes and the globals are fractions: 6.3 kB per observation at
``window = 15`` (about 1.3 GB for a DQN replay buffer of 1e5 transitions,
observation and next observation), against 400 B for ``paper``.
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import Any, NamedTuple

import numpy as np
from gymnasium import spaces

from evac2d.actions import ACTION_OFFSETS, STAY
from evac2d.engines.base import EXIT, HUMAN, ROBOT, WALL, Engine
from evac2d.geometry import cells_of_points, exit_distance_field, exit_view, move_distance_field, move_distance_rows
from evac2d.maps import GridMap

N_EXITS = 4
N_ROBOTS = 4
N_HUMANS = 10
CONTINUOUS_SIZE = 4 + 3 * (N_EXITS + N_ROBOTS + N_HUMANS)

EGO = 5
"""Code of the observer's own cell in the ``paper_ego`` observation."""

LOCAL_CHANNELS = ("wall", "exit", "human", "robot", "exit_distance", "needy_distance", "follower")
"""The planes of the ``local`` observation, in order."""
EXIT_VIEW_CHANNEL = "exit_view"
"""The plane appended with ``exit_view = true``."""
LOCAL_GLOBALS = ("humans_inside", "time_used", "needy", "followers", "x", "y", "heading_x", "heading_y")
"""The global numbers after the planes of the ``local`` observation, in order."""
COMPASS_GLOBALS = ("needy_x", "needy_y", "exit_x", "exit_y")
"""The global numbers appended with ``compass = true``, in order."""
CLAIM_CHANNEL = "claim_distance"
"""The plane appended with ``claim = true`` (after the exit view's)."""
CLAIM_GLOBALS = ("claimed",)
"""The global numbers appended with ``claim = true`` (after the compass), in order. One number: with two, the
vector of window 15 with the exit view and the claim would be as long as that of window 17 with the compass."""
_PLANE_CODES = np.array([WALL, EXIT, HUMAN, ROBOT], dtype=np.uint8).reshape(4, 1, 1)
"""The cell code behind each of the first four planes (grid mode: the planes are the code grid)."""

KINDS = ("paper", "paper_ego", "local", "continuous")
"""Every observation kind; ``continuous`` needs the physics mode."""


def paper_space(shape: tuple[int, int]) -> spaces.Box:
    """The ``paper`` observation space for a map of ``shape``."""
    return spaces.Box(low=0, high=EXIT, shape=shape, dtype=np.uint8)


def paper_ego_space(shape: tuple[int, int]) -> spaces.Box:
    """The ``paper_ego`` observation space for a map of ``shape``."""
    return spaces.Box(low=0, high=EGO, shape=shape, dtype=np.uint8)


class LocalLayout(NamedTuple):
    """The settings behind a ``local`` observation vector (see :func:`local_layout`)."""

    window: int
    compass: bool
    exit_view: bool
    claim: bool = False


def local_channels(exit_view: bool = False, claim: bool = False) -> tuple[str, ...]:
    """The planes of the ``local`` observation, in order (with the ``exit_view`` and ``claim`` planes or not)."""
    return LOCAL_CHANNELS + ((EXIT_VIEW_CHANNEL,) if exit_view else ()) + ((CLAIM_CHANNEL,) if claim else ())


def local_planes_size(window: int, exit_view: bool = False, claim: bool = False) -> int:
    """Entries of the ``local`` planes (before the globals) for a ``window`` x ``window`` window."""
    return len(local_channels(exit_view, claim)) * window * window


def local_globals(compass: bool = False, claim: bool = False) -> tuple[str, ...]:
    """The global numbers of the ``local`` observation, in order (with the compass and the claim or not)."""
    return LOCAL_GLOBALS + (COMPASS_GLOBALS if compass else ()) + (CLAIM_GLOBALS if claim else ())


def local_size(window: int, compass: bool = False, exit_view: bool = False, claim: bool = False) -> int:
    """Length of the ``local`` observation vector for a ``window`` x ``window`` window (compass, exit view, claim)."""
    return local_planes_size(window, exit_view, claim) + len(local_globals(compass, claim))


def local_layout(size: int) -> LocalLayout | None:
    """The window, compass, exit view and claim of a ``local`` observation vector of ``size`` entries, or None.

    No two of the eight combinations share a length for the odd windows of 5
    to 63 cells that a scenario allows (a test checks it).
    """
    for claim in (False, True):
        for view in (False, True):
            for compass in (False, True):
                n_planes = size - local_size(0, compass, view, claim)
                n_channels = len(local_channels(view, claim))
                window = math.isqrt(max(n_planes // n_channels, 0))
                if n_planes > 0 and window % 2 == 1 and local_planes_size(window, view, claim) == n_planes:
                    return LocalLayout(window, compass, view, claim)
    return None


def local_space(window: int, compass: bool = False, exit_view: bool = False, claim: bool = False) -> spaces.Box:
    """The ``local`` observation space: float32, [0, 1] except the heading's and the compass's [-1, 1]."""
    low = np.zeros(local_size(window, compass, exit_view, claim), dtype=np.float32)
    first_signed = local_planes_size(window, exit_view, claim) + LOCAL_GLOBALS.index("heading_x")
    low[first_signed:first_signed + 2 + (len(COMPASS_GLOBALS) if compass else 0)] = -1.0
    return spaces.Box(low=low, high=np.ones_like(low), dtype=np.float32)


def split_local(obs: Any, window: int) -> tuple[Any, Any]:
    """Split ``local`` observations into planes and globals.

    Args:
        obs: ``(..., local_size(window, compass, exit_view, claim))`` numpy array or torch tensor, with or
            without the compass, the exit view and the claim.
        window: The window side the observations were built with.

    Returns:
        ``(planes (..., n_planes, window, window), globals (..., n))``, views where possible; ``n_planes``
        is ``len(local_channels(exit_view, claim))``, ``n`` is ``len(local_globals(compass, claim))``.

    Raises:
        ValueError: The last dimension is no ``local_size(window, compass, exit_view, claim)``.
    """
    layout = local_layout(int(obs.shape[-1]))
    if layout is None or layout.window != window:
        raise ValueError(f"obs must end in a dimension of local_size(window={window}) = {local_size(window)} "
                         f"(with the compass {local_size(window, True)}, with the exit view "
                         f"{local_size(window, False, True)}, with both {local_size(window, True, True)}; "
                         f"the claim adds {local_size(window, claim=True) - local_size(window)}), "
                         f"got shape {tuple(obs.shape)}")
    n_planes = local_planes_size(window, layout.exit_view, layout.claim)
    lead = tuple(obs.shape[:-1])
    n_channels = len(local_channels(layout.exit_view, layout.claim))
    return obs[..., :n_planes].reshape(*lead, n_channels, window, window), obs[..., n_planes:]


def continuous_space() -> spaces.Box:
    """The ``continuous`` observation space."""
    return spaces.Box(low=-1.0, high=1.0, shape=(CONTINUOUS_SIZE,), dtype=np.float32)


def observation_space(kind: str, engine: Engine) -> spaces.Space:
    """The observation space of ``kind`` for robots of ``engine``.

    Raises:
        ValueError: Unknown kind, the engine's mode does not offer it, or a
            whole-map kind on buildings of several sizes (``map = "generated"``).
    """
    generator = engine.config.generator
    if (kind in ("paper", "paper_ego") and engine.buildings.generated
            and generator.min_size != generator.max_size):
        raise ValueError(f"observation {kind!r} is the whole map, so it needs one map size, but map = 'generated' "
                         f"draws buildings of several sizes (up to {engine.buildings.max_shape}); "
                         "valid: observation = 'local' (any size), or generator.min_size = generator.max_size")
    if kind == "paper":
        return paper_space(engine.grid_map.shape)
    if kind == "paper_ego":
        return paper_ego_space(engine.grid_map.shape)
    if kind == "local":
        return local_space(engine.config.window, engine.config.compass, engine.config.exit_view,
                           engine.config.claim)
    if kind == "continuous" and engine.mode == "physics":
        return continuous_space()
    if kind not in KINDS:
        raise ValueError(f"observation kind must be one of {', '.join(KINDS)}, not {kind!r}")
    raise ValueError(f"observation kind {kind!r} is not available in the {engine.mode} mode "
                     "(continuous needs the physics mode)")


def make_observer(kind: str, engine: Engine):  # type: ignore[no-untyped-def]
    """A callable ``robot -> observation`` of ``kind`` for ``engine`` (fresh arrays).

    The ``local`` observer keeps the map's padded planes between calls (rebuilt
    when the engine's map changes), so build one per env, not per step.

    Raises:
        ValueError: As :func:`observation_space`.
    """
    observation_space(kind, engine)  # validates kind and mode
    if kind == "paper":
        return lambda robot: engine.code_grid()
    if kind == "paper_ego":
        return lambda robot: paper_ego_observation(engine, robot)
    if kind == "local":
        return LocalObserver(engine)
    return lambda robot: continuous_observation(engine, robot)


def observe(kind: str, engine: Engine, robot: int) -> np.ndarray:
    """Robot ``robot``'s observation of kind ``kind`` (a fresh array; see :func:`make_observer`)."""
    return make_observer(kind, engine)(robot)


def paper_ego_observation(engine, robot: int) -> np.ndarray:  # type: ignore[no-untyped-def]
    """The ``paper`` grid with ``robot``'s own cell set to :data:`EGO` while it is inside."""
    grid = engine.code_grid()
    if engine.robot_inside[robot]:
        if not grid.flags.writeable:  # the grid engine's code grid is a read-only buffer view
            grid = grid.copy()
        grid[engine.robot_cell(robot)] = EGO
    return grid


# ------------------------------------------------------------------ local
_LAYER_CACHE: dict[tuple[bytes, tuple[int, int], tuple, int], np.ndarray] = {}
_LAYER_CACHE_SIZE = 64
_FIELD_CACHE_SIZE = 2048
"""Walking-distance fields from single cells one observer keeps (the claim plane's), at most."""
_CLAIM_PLANE_CACHE_SIZE = 256
"""Most ``shepherd_claims`` planes one observer keeps (one per claimed human's cell)."""
_ALL_PAIRS_MAX = 1200
"""Floor cells up to which the claim plane's distances come from one all-pairs table (1200 of 40 x 30: 6 MB)."""


@lru_cache(maxsize=8)
def _all_pairs_cached(walls_bytes: bytes, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    walls = np.frombuffer(walls_bytes, dtype=bool).reshape(shape)
    floor = np.flatnonzero(~walls.ravel())
    row_of = np.full(walls.size, -1, dtype=np.int64)
    row_of[floor] = np.arange(len(floor))
    table = move_distance_rows(walls, floor).astype(np.float32) if len(floor) else np.zeros((0, walls.size))
    table.setflags(write=False)
    return row_of, table


def all_pairs_moves(walls: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Moves between every floor cell and every cell (8 directions, walls block), cached per wall layout.

    Returns:
        ``(row_of, table)``: ``row_of[cell]`` is the row of the flat ``cell`` in
        the read-only float32 ``(floor cells, cells)`` ``table`` (-1 on walls).
    """
    return _all_pairs_cached(np.ascontiguousarray(walls, dtype=bool).tobytes(), walls.shape)


RELATIVE_SPAN = 7.0
"""Moves from the observer's cell at which a ``relative_distances`` plane reaches 0 or 1 (half the default window)."""


def relative_plane(plane: np.ndarray, centre: int, moves_per_unit: float, far: np.ndarray | None = None) -> None:
    """Rewrite a distance plane in place as read from ``plane[centre, centre]`` (``relative_distances``).

    Args:
        plane: A window of a distance plane.
        centre: Index of the observer's row and column in the window.
        moves_per_unit: Moves that make 1 in ``plane`` (the plane's scale).
        far: Where the plane stays 1 (walls, outside the map, out of reach); default: where it is 1.
    """
    far = plane >= 1.0 if far is None else far
    if far[centre, centre]:
        return  # nothing to walk to from here: the plane stays as it is
    here = float(plane[centre, centre])
    np.multiply(plane - here, moves_per_unit / (2.0 * RELATIVE_SPAN), out=plane)
    plane += 0.5
    np.clip(plane, 0.0, 1.0, out=plane)
    plane[far] = 1.0


def distance_scale(exit_field: np.ndarray) -> float:
    """The moves that map to 1 in the distance planes: the largest exit distance on the map (at least 1)."""
    return max(float(exit_field.max()), 1.0)


def local_static_layers(grid_map: GridMap, half: int) -> np.ndarray:
    """``(3, rows + 2 half, cols + 2 half)`` float32 wall, exit and exit-distance planes, padded.

    The padding (``half`` cells on every side) is outside the map: wall 1,
    exit 0, distance 1. Cached per wall layout, doors and padding (read-only).
    """
    key = (grid_map.walls.tobytes(), grid_map.shape, grid_map.exit_cells, half)
    layers = _LAYER_CACHE.get(key)
    if layers is None:
        rows, cols = grid_map.shape
        layers = np.zeros((3, rows + 2 * half, cols + 2 * half), dtype=np.float32)
        layers[0] = 1.0
        layers[2] = 1.0
        inner = (slice(half, half + rows), slice(half, half + cols))
        layers[0][inner] = grid_map.walls
        layers[1][inner] = grid_map.exits
        field = exit_distance_field(grid_map).astype(np.float32)
        scale = distance_scale(field)
        layers[2][inner] = np.where(field >= 0, field / scale, 1.0)
        layers.setflags(write=False)
        if len(_LAYER_CACHE) >= _LAYER_CACHE_SIZE:
            _LAYER_CACHE.pop(next(iter(_LAYER_CACHE)))
        _LAYER_CACHE[key] = layers
    return layers


class LocalObserver:
    """Builds ``local`` observations of the robots of one engine (see the module docstring).

    In the grid mode (one body per cell) the wall, exit, human and robot planes
    are cut from the code grid padded with WALL; otherwise the wall and exit
    planes come from the map and the bodies are rasterised from their centres.
    Both give the same planes for the same cells.

    Args:
        engine: A grid or physics engine; its ``config.window`` is the window side.
    """

    def __init__(self, engine: Engine) -> None:
        self.engine = engine
        self.window = int(engine.config.window)
        self.half = self.window // 2
        self.compass = bool(engine.config.compass)
        self.exit_view = bool(engine.config.exit_view)
        self.claim = bool(engine.config.claim)
        self.claim_memory = bool(engine.config.claim_memory)
        self.relative = bool(engine.config.relative_distances)
        self._planner: Any = None
        if engine.config.shepherd_claims:
            from evac2d.guides.scripted import ShepherdGuide  # the scripted planner, not the envs' own rule

            self._planner = ShepherdGuide()
        self.size = local_size(self.window, self.compass, self.exit_view, self.claim)
        self._n_planes = local_planes_size(self.window, self.exit_view, self.claim)
        self._n_channels = len(local_channels(self.exit_view, self.claim))
        self._map: GridMap | None = None
        self._layers = np.zeros((0, 0, 0), dtype=np.float32)
        self._padded_codes = np.zeros((0, 0), dtype=np.uint8)
        self._best_exit = np.zeros((0, 0), dtype=np.int64)
        self._scale = 1.0
        self._no_exit_path = np.ones((0, 0), dtype=bool)
        self._needy_key: bytes | None = None
        self._needy_plane = np.ones((0, 0), dtype=np.float32)
        self._view_plane = np.zeros((0, 0), dtype=np.float32)
        self._claims_key: bytes | None = None
        self._claims: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._kept: dict[int, int] = {}
        self._cell_claim_planes: dict[int, np.ndarray] = {}
        self._claims_episode = -1
        self._fields: dict[int, np.ndarray] = {}
        self._all_pairs: tuple[np.ndarray, np.ndarray] | None = None
        self._no_claim = np.ones((0, 0), dtype=np.float32)

    def _refresh(self, grid_map: GridMap) -> None:
        """Planes of a new map (an episode with other doors, or another map)."""
        h = self.half
        self._layers = local_static_layers(grid_map, h)
        rows, cols = grid_map.shape
        self._padded_codes = np.full((rows + 2 * h, cols + 2 * h), WALL, dtype=np.uint8)
        self._best_exit = exit_view(grid_map, self.engine.config.vision).best_exit
        self._view_plane = np.zeros((rows + 2 * h, cols + 2 * h), dtype=np.float32)
        self._view_plane[h:h + rows, h:h + cols] = self._best_exit >= 0
        exit_field = exit_distance_field(grid_map)
        self._scale = distance_scale(exit_field)
        self._no_exit_path = np.ones((rows + 2 * h, cols + 2 * h), dtype=bool)  # walls, outside, out of reach
        self._no_exit_path[h:h + rows, h:h + cols] = exit_field < 0
        self._needy_key = None
        self._needy_plane = np.ones((rows + 2 * h, cols + 2 * h), dtype=np.float32)
        self._claims_key = None
        self._kept = {}
        self._cell_claim_planes = {}
        self._fields = {}
        self._all_pairs = None
        self._no_claim = np.ones((rows + 2 * h, cols + 2 * h), dtype=np.float32)
        self._no_claim.setflags(write=False)
        self._map = grid_map

    def _humans(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Cells ``(rows, cols)`` of the humans inside, and the robot each of them follows (-1: none)."""
        engine = self.engine
        inside = np.asarray(engine.human_inside, dtype=bool)
        rows, cols = cells_of_points(engine.human_xy[inside], engine.grid_map.cell_size_m, engine.grid_map.shape)
        return rows, cols, engine.human_follows[inside]

    def _needy_distance(self, needy_flat: np.ndarray) -> np.ndarray:
        """The padded ``needy_distance`` plane for needy humans on the flat cells ``needy_flat`` (cached)."""
        key = needy_flat.tobytes()
        if key != self._needy_key:
            grid_map, h = self._map, self.half
            rows, cols = grid_map.shape
            field = move_distance_field(grid_map.walls, needy_flat) / (2.0 * self._scale)
            self._needy_plane[h:h + rows, h:h + cols] = np.minimum(field, 1.0)
            self._needy_key = key
        return self._needy_plane

    def _moves_from(self, cell: int) -> np.ndarray:
        """Flat float32 moves from the flat ``cell`` to every cell of the map (cached per map).

        Maps of at most :data:`_ALL_PAIRS_MAX` floor cells get every floor cell's
        field at once (one SciPy call, cached per wall layout); larger ones one
        field per cell asked for.
        """
        walls = self._map.walls
        if walls.flat[cell]:  # a physics body pressed into a wall cell: it reaches nothing
            return np.full(walls.size, np.inf, dtype=np.float32)
        if self._all_pairs is None and int((~walls).sum()) <= _ALL_PAIRS_MAX:
            self._all_pairs = all_pairs_moves(walls)
        if self._all_pairs is not None:
            row_of, table = self._all_pairs
            return table[row_of[cell]]
        field = self._fields.get(cell)
        if field is None:
            if len(self._fields) >= _FIELD_CACHE_SIZE:
                self._fields.clear()
            field = self._fields[cell] = move_distance_field(walls, np.array([cell])).astype(np.float32).ravel()
        return field

    def _claims_of(self, robot: int, unattended_flat: np.ndarray, follows: np.ndarray,
                   unattended_ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The flat cells of the unattended humans ``robot`` claims, and its padded ``claim_distance`` plane.

        Cached per scene (free robots, robot cells, unattended cells, kept
        claims), so the robots of one turn share the deal and each claimant's
        plane is built once. See ``claim_distance`` in the module docstring.

        Args:
            robot: The observer.
            unattended_flat: Flat cells of the unattended humans, one entry per human.
            follows: The robot each human inside follows (-1: none).
            unattended_ids: The unattended humans' indices, in the order of ``unattended_flat``.
        """
        engine = self.engine
        grid_map = self._map
        free_mask = np.array(engine.robot_inside, dtype=bool)
        free_mask[follows[follows >= 0]] = False
        keeper = np.full(len(unattended_flat), -1, dtype=np.int64)  # claim_memory: the robot keeping each human
        if self.claim_memory:
            if engine.clock.episode != self._claims_episode:  # a new episode (also one that played no round yet)
                self._kept = {}
            self._claims_episode = engine.clock.episode
            for j, human in enumerate(unattended_ids.tolist()):
                k = self._kept.get(human, -1)
                if k >= 0 and engine.robot_inside[k] and not free_mask[k]:
                    keeper[j] = k
        free = np.flatnonzero(free_mask)
        robot_rows, robot_cols = cells_of_points(engine.robot_xy[free], grid_map.cell_size_m, grid_map.shape)
        robot_flat = robot_rows * grid_map.shape[1] + robot_cols
        key = np.concatenate([[len(free)], free, robot_flat, unattended_flat, keeper]).astype(np.int64).tobytes()
        if key != self._claims_key:
            self._claims_key, self._claims = key, {}
            owner = keeper.copy()
            pool = keeper < 0
            if len(free) and pool.any():
                fields = np.stack([self._moves_from(int(c)) for c in unattended_flat[pool]])  # (humans, cells)
                to_robots = fields[:, robot_flat]                                      # (humans, free robots)
                nearest = np.argmin(to_robots, axis=1)  # the first of equals: the lowest index
                reachable = np.isfinite(to_robots[np.arange(len(nearest)), nearest])
                owner[np.flatnonzero(pool)] = np.where(reachable, free[nearest], -1)
            for k in np.unique(owner[owner >= 0]).tolist():
                mine = owner == k
                self._claims[k] = (unattended_flat[mine], self._claim_plane(unattended_flat[mine]))
            if self.claim_memory:
                self._kept = {int(h): int(k) for h, k in zip(unattended_ids.tolist(), owner.tolist()) if k >= 0}
        return self._claims.get(robot, (np.zeros(0, dtype=np.int64), self._no_claim))

    def _shepherd_claim(self, robot: int) -> tuple[np.ndarray, np.ndarray]:
        """``shepherd_claims``: the flat cell of the human the shepherd's plan sends ``robot`` to, and its plane.

        The planner plans once per round (at the first robot observed) and keeps
        its state over the episode, as the shepherd driving the robots would,
        whatever the robots actually do.
        """
        engine = self.engine
        self._planner.plan(engine)
        human = self._planner.claims.get(robot)
        if human is None or not engine.robot_inside[robot]:
            return np.zeros(0, dtype=np.int64), self._no_claim
        rows, cols = cells_of_points(engine.human_xy[human:human + 1], self._map.cell_size_m, self._map.shape)
        cells = (rows * self._map.shape[1] + cols).astype(np.int64)
        plane = self._cell_claim_planes.get(int(cells[0]))
        if plane is None:
            if len(self._cell_claim_planes) >= _CLAIM_PLANE_CACHE_SIZE:
                self._cell_claim_planes.clear()
            plane = self._cell_claim_planes[int(cells[0])] = self._claim_plane(cells)
        return cells, plane

    def _claim_plane(self, cells: np.ndarray) -> np.ndarray:
        """The padded ``claim_distance`` plane of a claimant of the humans on the flat ``cells``."""
        rows, cols = self._map.shape
        h = self.half
        plane = np.ones((rows + 2 * h, cols + 2 * h), dtype=np.float32)
        moves = np.stack([self._moves_from(int(c)) for c in cells]).min(axis=0).reshape(rows, cols)
        plane[h:h + rows, h:h + cols] = np.minimum(moves / (2.0 * self._scale), 1.0)
        return plane

    def _mark(self, plane: np.ndarray, xy: np.ndarray, r0: int, c0: int, inv_cell: float) -> None:
        """Set ``plane`` to 1 on the window cells holding the points ``xy``."""
        w, h = self.window, self.half
        rows = np.floor(xy[:, 1] * inv_cell).astype(np.int64) - (r0 - h)
        cols = np.floor(xy[:, 0] * inv_cell).astype(np.int64) - (c0 - h)
        keep = (rows >= 0) & (rows < w) & (cols >= 0) & (cols < w)
        plane[rows[keep], cols[keep]] = 1.0

    def _planes_from_positions(self, planes: np.ndarray, robot: int, r0: int, c0: int) -> int:
        """Wall and exit planes from the map, bodies rasterised from their centres; returns the humans inside."""
        engine = self.engine
        w = self.window
        planes[:2] = self._layers[:2, r0:r0 + w, c0:c0 + w]
        inv_cell = 1.0 / engine.grid_map.cell_size_m
        humans_inside = np.asarray(engine.human_inside, dtype=bool)
        n_inside = int(humans_inside.sum())
        if n_inside:
            self._mark(planes[2], engine.human_xy[humans_inside], r0, c0, inv_cell)
        others = np.array(engine.robot_inside, dtype=bool)
        others[robot] = False
        if others.any():
            self._mark(planes[3], engine.robot_xy[others], r0, c0, inv_cell)
        return n_inside

    def _planes_from_codes(self, planes: np.ndarray, r0: int, c0: int) -> int:
        """Grid mode: wall, exit, human and robot planes cut from the padded code grid; returns the humans inside."""
        codes = self.engine.code_grid()
        h, w = self.half, self.window
        padded = self._padded_codes
        padded[h:h + codes.shape[0], h:h + codes.shape[1]] = codes
        np.equal(padded[r0:r0 + w, c0:c0 + w], _PLANE_CODES, out=planes[:4], casting="unsafe")
        planes[3, h, h] = 0.0  # the observer itself
        return int(np.count_nonzero(codes == HUMAN))

    def __call__(self, robot: int) -> np.ndarray:
        """Robot ``robot``'s ``local`` observation, a fresh ``(local_size(window),)`` float32 array."""
        engine = self.engine
        grid_map = engine.grid_map
        if grid_map is not self._map:
            self._refresh(grid_map)
        w = self.window
        out = np.zeros(self.size, dtype=np.float32)
        planes = out[: self._n_planes].reshape(self._n_channels, w, w)
        r0, c0 = engine.robot_cell(robot)
        planes[4] = self._layers[2, r0:r0 + w, c0:c0 + w]
        g = out[self._n_planes:]
        if engine.mode == "grid" and engine.robot_inside[robot]:
            n_inside = self._planes_from_codes(planes, r0, c0)
            rows, cols = grid_map.shape
            g[4], g[5] = (c0 + 0.5) / cols, (r0 + 0.5) / rows
        else:
            n_inside = self._planes_from_positions(planes, robot, r0, c0)
            width, height = grid_map.size_m
            x, y = engine.robot_xy[robot]
            g[4], g[5] = min(max(x / width, 0.0), 1.0), min(max(y / height, 0.0), 1.0)
        rows, cols, follows = self._humans()
        following = follows == robot
        needy = self._best_exit[rows, cols] < 0
        needy_flat = np.unique(rows[needy] * grid_map.shape[1] + cols[needy])
        planes[5] = self._needy_distance(needy_flat)[r0:r0 + w, c0:c0 + w]
        h = self.half
        rr, cc = rows[following] - (r0 - h), cols[following] - (c0 - h)
        keep = (rr >= 0) & (rr < w) & (cc >= 0) & (cc < w)
        planes[6][rr[keep], cc[keep]] = 1.0
        if self.exit_view:
            planes[7] = self._view_plane[r0:r0 + w, c0:c0 + w]
        n_humans = engine.config.n_humans
        if self._planner is not None:
            claimed, plane = self._shepherd_claim(robot)
            planes[-1] = plane[r0:r0 + w, c0:c0 + w]
            g[-1] = len(claimed) / n_humans if n_humans else 0.0
        elif self.claim:
            unattended = needy & (follows < 0)
            ids = np.flatnonzero(np.asarray(engine.human_inside, dtype=bool))[unattended]
            claimed, plane = self._claims_of(robot, rows[unattended] * grid_map.shape[1] + cols[unattended],
                                             follows, ids)
            planes[-1] = plane[r0:r0 + w, c0:c0 + w]
            g[-1] = len(claimed) / n_humans if n_humans else 0.0
        if n_humans:
            g[0] = n_inside / n_humans
            g[2] = int(needy.sum()) / n_humans
            g[3] = int(following.sum()) / n_humans
        if self.relative:
            relative_plane(planes[4], h, self._scale, far=self._no_exit_path[r0:r0 + w, c0:c0 + w])
            relative_plane(planes[5], h, 2.0 * self._scale)
            if self.claim:
                relative_plane(planes[-1], h, 2.0 * self._scale)
        g[1] = engine.clock.fraction_used
        g[6:8] = engine.robot_heading[robot]
        if self.compass:
            g[8:10] = downhill(planes[5], h)
            g[10:12] = downhill(planes[4], h)
        return out


def downhill(plane: np.ndarray, centre: int) -> tuple[float, float]:
    """Unit direction ``(x, y)`` from ``plane[centre, centre]`` to its lowest lower neighbour, or ``(0, 0)``.

    The 8 neighbours in :data:`~evac2d.actions.ACTION_OFFSETS` order, the first
    of equal values wins; ``x`` runs along the columns, ``y`` down the rows.
    """
    best, best_value = (0, 0), float(plane[centre, centre]) - 1e-6
    for dr, dc in ACTION_OFFSETS[:STAY]:
        value = float(plane[centre + dr, centre + dc])
        if value < best_value:
            best, best_value = (dr, dc), value
    norm = math.hypot(*best)
    return (best[1] / norm, best[0] / norm) if norm else (0.0, 0.0)


# ------------------------------------------------------------- continuous
def _nearest(offsets: np.ndarray, count: int, scale: float, limit: float | None) -> np.ndarray:
    """Rows ``(dx/scale, dy/scale, 1)`` of the ``count`` nearest offsets (within ``limit``), padded."""
    out = np.zeros((count, 3), dtype=np.float32)
    if len(offsets):
        dist = np.hypot(offsets[:, 0], offsets[:, 1])
        keep = dist <= limit if limit is not None else np.ones(len(dist), dtype=bool)
        order = np.argsort(dist[keep], kind="stable")[:count]
        chosen = offsets[keep][order]
        out[: len(chosen), :2] = np.clip(chosen / scale, -1.0, 1.0)
        out[: len(chosen), 2] = 1.0
    return out


def continuous_observation(engine, robot: int) -> np.ndarray:  # type: ignore[no-untyped-def]
    """The ``continuous`` observation of ``robot`` (see the module docstring)."""
    grid_map = engine.grid_map
    width, height = grid_map.size_m
    diagonal = float(np.hypot(width, height))
    vision_m = engine.config.vision * grid_map.cell_size_m
    robot_xy = engine.robot_xy
    own = robot_xy[robot]
    v_max = engine.config.physics.robot_max_speed_mps
    velocity = engine.robot_velocity[robot]
    cell = grid_map.cell_size_m
    doors = np.array([[(np.mean([c for _, c in g]) + 0.5) * cell, (np.mean([r for r, _ in g]) + 0.5) * cell]
                      for g in grid_map.exit_groups])
    others = np.delete(np.arange(len(robot_xy)), robot)
    others = others[engine.robot_inside[others]]
    humans = engine.human_xy[engine.human_inside]
    parts = [
        np.clip(np.array([own[0] / width, own[1] / height, velocity[0] / v_max, velocity[1] / v_max]), -1, 1),
        _nearest(doors - own, N_EXITS, diagonal, None).ravel(),
        _nearest(robot_xy[others] - own, N_ROBOTS, vision_m, vision_m).ravel(),
        _nearest(humans - own, N_HUMANS, vision_m, vision_m).ravel(),
    ]
    return np.concatenate(parts).astype(np.float32)
