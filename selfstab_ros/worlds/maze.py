"""Pure maze dynamics and layouts for the paper's Maze experiment (no gymnasium, no ROS).

A ``MazeLayout`` is the grid (L: cells (1,1)-(rows,cols)), the safe square (Z), the goal and the
walls between neighbouring cells; ``load_layout`` reads one from ``config/maze_<name>.txt`` (format
in ``docs/maze.md`` and ``parse_layout``), ``generate_layout`` makes one from a seed. ``step``
applies one action, then maybe a perturbation, and returns a ``StepResult``; cells are
``(row, col)`` tuples of ints, actions are ``N=0, S=1, E=2, W=3`` and ``STAY=-1`` (the stop
command). Randomness comes from any object with a ``random() -> float`` method in [0, 1)
(``random.Random`` or ``numpy.random.Generator``), so a seed fixes the whole trajectory.
"""
from __future__ import annotations

import os
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import NamedTuple, Protocol

import numpy as np

from selfstab_ros import resources
from selfstab_ros.core.errors import ConfigError, InvalidInputError
from selfstab_ros.core.metrics import MANHATTAN
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.regions import Box
from selfstab_ros.core.state_changes import GridStateChanges

Cell = tuple[int, int]

#: action names in index order (docs/interfaces.md).
ACTIONS = ('N', 'S', 'E', 'W')
#: (d_row, d_col) of each action, the one move table; N decreases the row.
MOVES: tuple[Cell, ...] = ((-1, 0), (1, 0), (0, 1), (0, -1))
#: the grid robot's stop command: stay in place.
STAY = -1

OUTCOME_GOAL = 'goal'
OUTCOME_ILLEGITIMATE = 'illegitimate'
OUTCOME_TIMEOUT = 'timeout'



class Uniform(Protocol):
    """A source of uniform floats in [0, 1), e.g. ``random.Random`` or a numpy Generator."""

    def random(self) -> float:
        """Return the next uniform float in [0, 1)."""
        ...


def _edge(a: Cell, b: Cell) -> tuple[Cell, Cell]:
    return (a, b) if a <= b else (b, a)


@dataclass(frozen=True)
class MazeLayout:
    """A maze: grid size, safe square, goal and walls.

    Attributes:
        name: layout name (``open``, ``walls``, ...).
        rows: number of rows; legitimate rows are 1..rows.
        cols: number of columns; legitimate columns are 1..cols.
        safe_low: top-left cell of the safe square.
        safe_high: bottom-right cell of the safe square.
        goal: the goal cell (inside the safe square).
        walls: blocked edges, each an ordered pair ``(a, b)`` of neighbouring cells, ``a < b``.

    """

    name: str
    rows: int = 20
    cols: int = 20
    safe_low: Cell = (6, 6)
    safe_high: Cell = (15, 15)
    goal: Cell = (15, 15)
    walls: frozenset[tuple[Cell, Cell]] = frozenset()

    def __post_init__(self) -> None:
        if self.rows < 1 or self.cols < 1:
            raise ConfigError(f'maze {self.name!r}: size {self.rows}x{self.cols} is empty')
        (r0, c0), (r1, c1) = self.safe_low, self.safe_high
        if not (1 <= r0 <= r1 <= self.rows and 1 <= c0 <= c1 <= self.cols):
            raise ConfigError(
                f'maze {self.name!r}: safe square {self.safe_low}-{self.safe_high} must lie in '
                f'the grid (1,1)-({self.rows},{self.cols})')
        if not self.is_safe(self.goal):
            raise ConfigError(f'maze {self.name!r}: goal {self.goal} is outside the safe square')
        walls = frozenset(_edge(tuple(a), tuple(b)) for a, b in self.walls)  # type: ignore
        for a, b in walls:
            if not (self.in_grid(a) and self.in_grid(b)) or abs(a[0] - b[0]) + abs(
                    a[1] - b[1]) != 1:
                raise ConfigError(
                    f'maze {self.name!r}: wall {a}-{b} is not between neighbouring grid cells')
        object.__setattr__(self, 'walls', walls)

    def in_grid(self, cell: Cell) -> bool:
        """L: whether the cell lies in the grid."""
        return 1 <= cell[0] <= self.rows and 1 <= cell[1] <= self.cols

    def is_safe(self, cell: Cell) -> bool:
        """Z: whether the cell lies in the safe square."""
        return (self.safe_low[0] <= cell[0] <= self.safe_high[0]
                and self.safe_low[1] <= cell[1] <= self.safe_high[1])

    def distance_to_safety(self, cell: Cell) -> int:
        """d_Z under Manhattan distance, ignoring walls (0 inside the safe square)."""
        r, c = cell
        dr = max(self.safe_low[0] - r, 0, r - self.safe_high[0])
        dc = max(self.safe_low[1] - c, 0, c - self.safe_high[1])
        return dr + dc

    def blocked(self, cell: Cell, action: int) -> bool:
        """Whether a wall blocks ``action`` from ``cell`` (moves off the grid are not blocked)."""
        dr, dc = MOVES[action]
        return _edge(cell, (cell[0] + dr, cell[1] + dc)) in self.walls

    def move(self, cell: Cell, action: int) -> Cell:
        """Return the cell after ``action`` (may be off the grid); a wall or STAY keeps it."""
        if action == STAY:
            return cell
        if not 0 <= action < 4:
            raise InvalidInputError(f'unknown maze action {action!r}; valid 0..3 or -1 (stay)')
        dr, dc = MOVES[action]
        nxt = (cell[0] + dr, cell[1] + dc)
        if _edge(cell, nxt) in self.walls:
            return cell
        return nxt

    @cached_property
    def cells(self) -> tuple[Cell, ...]:
        """Every legitimate cell, row by row."""
        return tuple((r, c) for r in range(1, self.rows + 1) for c in range(1, self.cols + 1))

    @cached_property
    def safe_cells(self) -> tuple[Cell, ...]:
        """Every safe cell, row by row."""
        return tuple(c for c in self.cells if self.is_safe(c))

    @cached_property
    def start_cells(self) -> tuple[Cell, ...]:
        """The cells an episode may start in: the safe cells but the goal."""
        return tuple(c for c in self.safe_cells if c != self.goal)

    def wall_segments(self) -> tuple[tuple[Cell, Cell], ...]:
        """The walls as sorted ``(a, b)`` neighbour pairs (for renderers and physics)."""
        return tuple(sorted(self.walls))

    def to_text(self) -> str:
        """Render the layout in the ASCII format ``parse_layout`` reads."""
        rows, cols = self.rows, self.cols
        art = [[' '] * (2 * cols + 1) for _ in range(2 * rows + 1)]
        for i in range(0, 2 * rows + 1, 2):
            for j in range(0, 2 * cols + 1, 2):
                art[i][j] = '+'
        for j in range(1, 2 * cols, 2):
            art[0][j] = art[2 * rows][j] = '-'
        for i in range(1, 2 * rows, 2):
            art[i][0] = art[i][2 * cols] = '|'
        for r, c in self.cells:
            art[2 * r - 1][2 * c - 1] = 'G' if (r, c) == self.goal else (
                '.' if self.is_safe((r, c)) else ' ')
        for (r, c), (r2, _c2) in self.walls:
            if r2 == r:
                art[2 * r - 1][2 * c] = '|'
            else:
                art[2 * r][2 * c - 1] = '-'
        lines = [f'# maze layout {self.name!r}: {rows} x {cols} cells; format in docs/maze.md']
        lines += [''.join(row) for row in art]
        return '\n'.join(lines) + '\n'


#: the paper's maze: L (1,1)-(20,20), Z (6,6)-(15,15), goal (15,15), no walls.
PAPER_LAYOUT = MazeLayout('open')


def maze_safety_model(layout: MazeLayout = PAPER_LAYOUT) -> SafetyModel:
    """Return an empty SafetyModel for a maze: L the grid, Z the safe square, Manhattan, NSEW.

    The one builder of the grid robot's model: Sigma is the paper's five unit moves and the
    state attributes are named ``row`` and ``col``.
    """
    legit = Box((1.0, 1.0), (float(layout.rows), float(layout.cols)))
    safe = Box(tuple(float(x) for x in layout.safe_low),
               tuple(float(x) for x in layout.safe_high))
    return SafetyModel.empty(ACTIONS, legit, safe, MANHATTAN, GridStateChanges.unit_moves(2),
                             state_names=('row', 'col'))


def parse_layout(text: str, name: str = 'maze') -> MazeLayout:
    """Parse the ASCII layout format (see ``docs/maze.md``).

    The art has ``2 * rows + 1`` lines of ``2 * cols + 1`` characters. Cell (r, c) is the
    character at line ``2r - 1``, column ``2c - 1``: ``.`` safe, ``G`` the goal (safe), a space
    an unsafe cell. ``|`` at (``2r - 1``, ``2c``) is a wall between (r, c) and (r, c + 1); ``-``
    at (``2r``, ``2c - 1``) a wall between (r, c) and (r + 1, c); ``+`` marks corners. The outer
    frame is drawn for readability and blocks nothing: a move across it leaves the grid. Lines
    starting with ``#`` and blank lines are ignored.

    Raises:
        ConfigError: naming the line and column of the first malformed character.

    """
    art = [line.rstrip('\n\r') for line in text.splitlines()
           if line.strip() and not line.lstrip().startswith('#')]
    if len(art) < 3 or len(art) % 2 == 0:
        raise ConfigError(f'maze {name!r}: need an odd number (>= 3) of art lines, '
                          f'got {len(art)}')
    width = len(art[0])
    if width < 3 or width % 2 == 0:
        raise ConfigError(f'maze {name!r}: art lines need an odd width >= 3, got {width}')
    for i, line in enumerate(art):
        if len(line) != width:
            raise ConfigError(f'maze {name!r}: art line {i + 1} has {len(line)} characters, '
                              f'expected {width} like the first')
    rows, cols = (len(art) - 1) // 2, (width - 1) // 2

    def bad(i: int, j: int, allowed: str) -> ConfigError:
        return ConfigError(f'maze {name!r}: art line {i + 1}, column {j + 1}: '
                           f'{art[i][j]!r} is not one of {allowed!r}')

    walls: set[tuple[Cell, Cell]] = set()
    safe: list[Cell] = []
    goals: list[Cell] = []
    for i, line in enumerate(art):
        for j, ch in enumerate(line):
            frame = i in (0, 2 * rows) or j in (0, 2 * cols)
            if i % 2 == 0 and j % 2 == 0:
                if ch not in '+-| ':
                    raise bad(i, j, '+')
            elif frame:
                if ch not in ('-' if i % 2 == 0 else '|'):
                    raise bad(i, j, '-' if i % 2 == 0 else '|')
            elif i % 2 == 1 and j % 2 == 1:
                cell = ((i + 1) // 2, (j + 1) // 2)
                if ch not in '.G ':
                    raise bad(i, j, '. G')
                if ch in '.G':
                    safe.append(cell)
                if ch == 'G':
                    goals.append(cell)
            elif i % 2 == 1:
                if ch not in '| ':
                    raise bad(i, j, '| ')
                if ch == '|':
                    r, c = (i + 1) // 2, j // 2
                    walls.add(((r, c), (r, c + 1)))
            else:
                if ch not in '- ':
                    raise bad(i, j, '- ')
                if ch == '-':
                    r, c = i // 2, (j + 1) // 2
                    walls.add(((r, c), (r + 1, c)))
    if len(goals) != 1:
        raise ConfigError(f'maze {name!r}: need exactly one goal cell G, found {len(goals)}')
    if not safe:
        raise ConfigError(f'maze {name!r}: no safe cells (.) marked')
    low = (min(r for r, _ in safe), min(c for _, c in safe))
    high = (max(r for r, _ in safe), max(c for _, c in safe))
    if len(safe) != (high[0] - low[0] + 1) * (high[1] - low[1] + 1):
        raise ConfigError(f'maze {name!r}: the safe cells (. and G) must fill a rectangle; '
                          f'their bounding box is {low}-{high}')
    return MazeLayout(name, rows, cols, low, high, goals[0], frozenset(walls))


def layout_path(name: str) -> Path:
    """Return the file of a named layout: ``config/maze_<name>.txt`` (checkout or install)."""
    try:
        return resources.find(f'config/maze_{name}.txt')
    except resources.ResourceNotFoundError as exc:
        raise ConfigError(f'no maze layout named {name!r}: {exc}') from None


def load_layout(name_or_path: str | os.PathLike[str]) -> MazeLayout:
    """Load a layout by name (``open``, ``walls``) or from a file path.

    Raises:
        ConfigError: unknown name, unreadable file or malformed art.

    """
    text_name = str(name_or_path)
    path = Path(text_name)
    if not (path.suffix or os.sep in text_name):
        path = layout_path(text_name)
    try:
        text = path.read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f'cannot read maze layout {path}: {exc}') from None
    name = path.stem[len('maze_'):] if path.stem.startswith('maze_') else path.stem
    return parse_layout(text, name)


def generate_layout(seed: int, *, name: str = 'generated', braid: float = 0.5, rows: int = 20,
                    cols: int = 20, safe_low: Cell = (6, 6), safe_high: Cell = (15, 15),
                    goal: Cell = (15, 15)) -> MazeLayout:
    """Generate a walled maze from a seed.

    A random spanning tree (Kruskal over shuffled edges, edges inside the safe square first, so
    the safe square stays connected by itself and the robot can be trained inside it) opens a
    perfect maze over the whole grid; then each remaining wall is removed with probability
    ``braid`` (loops). Every cell can reach every other one.
    """
    if not 0.0 <= braid <= 1.0:
        raise ConfigError(f'braid must be in [0, 1], got {braid}')
    base = MazeLayout(name, rows, cols, safe_low, safe_high, goal)
    rng = np.random.default_rng(seed)
    edges = [((r, c), (r + dr, c + dc)) for r, c in base.cells for dr, dc in ((0, 1), (1, 0))
             if base.in_grid((r + dr, c + dc))]
    order = rng.permutation(len(edges))
    inner = [edges[i] for i in order if base.is_safe(edges[i][0]) and base.is_safe(edges[i][1])]
    outer = [edges[i] for i in order
             if not (base.is_safe(edges[i][0]) and base.is_safe(edges[i][1]))]
    parent = {cell: cell for cell in base.cells}

    def find(x: Cell) -> Cell:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    walls = set()
    for a, b in inner + outer:
        ra, rb = find(a), find(b)
        if ra != rb:
            parent[ra] = rb
        else:
            walls.add((a, b))
    kept = {w for w in sorted(walls) if rng.random() >= braid}
    return MazeLayout(name, rows, cols, safe_low, safe_high, goal, frozenset(kept))


@dataclass(frozen=True)
class MazeParams:
    """Episode rules and the perturbation model.

    Attributes:
        step_limit: steps after which an episode is cut off (outcome ``timeout``).
        perturb_prob: p, probability of a perturbation after each step that did not end the
            episode.
        perturb_max: a perturbation displaces the robot by k cells, k uniform in
            1..perturb_max, in one of N, S, E, W chosen uniformly; walls do not stop it.
        goal_reward: reward for reaching the goal (the episode ends).
        illegitimate_reward: reward for leaving the grid (the episode ends).
        safe_step_reward: reward of a step taken from a safe cell.
        unsafe_step_reward: reward of a step taken from an unsafe cell.

    """

    step_limit: int = 200
    perturb_prob: float = 0.05
    perturb_max: int = 6
    goal_reward: float = 1000.0
    illegitimate_reward: float = -1000.0
    safe_step_reward: float = -1.0
    unsafe_step_reward: float = -5.0

    def __post_init__(self) -> None:
        if self.step_limit < 1:
            raise ConfigError(f'step_limit must be >= 1, got {self.step_limit}')
        if not 0.0 <= self.perturb_prob <= 1.0:
            raise ConfigError(f'perturb_prob must be in [0, 1], got {self.perturb_prob}')
        if self.perturb_max < 1:
            raise ConfigError(f'perturb_max must be >= 1, got {self.perturb_max}')


class Perturbation(NamedTuple):
    """A displacement of the robot by the environment."""

    before: Cell
    after: Cell
    extent: int
    legitimate: bool


class StepResult(NamedTuple):
    """The outcome of one ``step``.

    ``state`` is where the robot ends up (off the grid when ``outcome`` is ``illegitimate``);
    ``moved_to`` is the cell right after the action, before any perturbation.
    """

    state: Cell
    reward: float
    terminated: bool
    truncated: bool
    outcome: str | None
    moved_to: Cell
    perturbation: Perturbation | None


def start_state(layout: MazeLayout, rng: Uniform) -> Cell:
    """Draw a start cell uniformly from the safe square, the goal excluded."""
    cells = layout.start_cells
    return cells[int(rng.random() * len(cells))]


def perturb(layout: MazeLayout, params: MazeParams, cell: Cell, rng: Uniform) -> Perturbation:
    """Displace ``cell`` by 1..perturb_max cells in a uniformly chosen direction."""
    dr, dc = MOVES[int(rng.random() * 4)]
    k = 1 + int(rng.random() * params.perturb_max)
    after = (cell[0] + k * dr, cell[1] + k * dc)
    legit = layout.in_grid(after)
    return Perturbation(cell, after, layout.distance_to_safety(after), legit)


def step(layout: MazeLayout, params: MazeParams, cell: Cell, action: int, t: int,
         rng: Uniform) -> StepResult:
    """Apply ``action`` at step ``t`` (0-based) from ``cell``, then maybe a perturbation.

    The step reward depends on the cell the action is taken from (-1 safe, -5 unsafe), unless
    the step ends the episode: +1000 on reaching the goal (by the move or a push), -1000 on
    leaving the grid (by the move or a push). ``t + 1 == step_limit`` truncates the episode.
    """
    reward = params.safe_step_reward if layout.is_safe(cell) else params.unsafe_step_reward
    moved = layout.move(cell, action)
    if not layout.in_grid(moved):
        return StepResult(moved, params.illegitimate_reward, True, False, OUTCOME_ILLEGITIMATE,
                          moved, None)
    if moved == layout.goal:
        return StepResult(moved, params.goal_reward, True, False, OUTCOME_GOAL, moved, None)
    push = None
    state = moved
    if params.perturb_prob > 0.0 and rng.random() < params.perturb_prob:
        push = perturb(layout, params, moved, rng)
        state = push.after
        if not push.legitimate:
            return StepResult(state, params.illegitimate_reward, True, False,
                              OUTCOME_ILLEGITIMATE, moved, push)
        if state == layout.goal:
            return StepResult(state, params.goal_reward, True, False, OUTCOME_GOAL, moved, push)
    if t + 1 >= params.step_limit:
        return StepResult(state, reward, False, True, OUTCOME_TIMEOUT, moved, push)
    return StepResult(state, reward, False, False, None, moved, push)


def bfs_distances(layout: MazeLayout, sources: Iterable[Cell] | None = None) -> np.ndarray:
    """Return shortest wall-respecting path lengths to the nearest source inside the grid.

    ``sources`` defaults to the safe square, giving the optimal recovery time of every cell.
    The result is a (rows + 1, cols + 1) float array indexed by ``[row, col]`` (row/col 0
    unused); unreachable cells are ``inf``.
    """
    dist = np.full((layout.rows + 1, layout.cols + 1), np.inf)
    queue: deque[Cell] = deque()
    for cell in (layout.safe_cells if sources is None else sources):
        if dist[cell] != 0:
            dist[cell] = 0
            queue.append(cell)
    while queue:
        cell = queue.popleft()
        for action in range(4):
            # Walls are symmetric, so a neighbour reaches ``cell`` exactly when cell reaches it.
            nxt = layout.move(cell, action)
            if nxt != cell and layout.in_grid(nxt) and dist[nxt] == np.inf:
                dist[nxt] = dist[cell] + 1
                queue.append(nxt)
    return dist
