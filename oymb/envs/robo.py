"""Robo: a 10x10 maze with a noisy forward LIDAR (paper section 4.1 and Table 1; the layout,
start and goals are this project's, since the paper's maze figure is missing; docs/design.md,
"Robo").

The maze, start, goals and LIDAR table below are the single source of these facts: the
environment, its tests and the figures all read them.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

MAZE: tuple[str, ...] = (
    "##########",
    "#S.....E.#",
    "########.#",
    "#M.......#",
    "#.####.###",
    "#.#..#...#",
    "#.#.####.#",
    "#...#....#",
    "###H#.####",
    "##########",
)
"""Rows top to bottom; ``#`` is a wall, every other character an open cell."""

START: tuple[int, int] = (1, 1)
START_HEADING: int = 1
"""Headings: 0 north, 1 east, 2 south, 3 west."""

GOALS: dict[str, tuple[int, int]] = {"easy": (1, 7), "medium": (3, 1), "hard": (8, 3)}

LIDAR_TABLE: tuple[tuple[int, int, int], ...] = (
    (1, 10, 30),
    (2, 31, 80),
    (3, 81, 150),
    (4, 151, 300),
)
"""(k, low, high): a wall k squares ahead reads uniformly in [low, high]; the last row is k >= 4."""

HEADING_STEPS: tuple[tuple[int, int], ...] = ((-1, 0), (0, 1), (1, 0), (0, -1))
HEADING_ARROWS = "^>v<"
FORWARD, TURN_LEFT, TURN_RIGHT = 0, 1, 2

WALLS = np.array([[c == "#" for c in row] for row in MAZE], dtype=bool)
MAX_DISTANCE = float(np.hypot(WALLS.shape[0] - 1, WALLS.shape[1] - 1))


def cells_to_wall(cell: tuple[int, int], heading: int) -> int:
    """Number of squares from ``cell`` to the first wall straight ahead (adjacent wall = 1)."""
    dr, dc = HEADING_STEPS[heading]
    k, (r, c) = 1, (cell[0] + dr, cell[1] + dc)
    while not WALLS[r, c]:
        k, r, c = k + 1, r + dr, c + dc
    return k


def lidar_range(k: int) -> tuple[int, int]:
    """The inclusive LIDAR reading range for a wall ``k`` squares ahead."""
    for rows_k, low, high in LIDAR_TABLE:
        if k <= rows_k:
            return low, high
    return LIDAR_TABLE[-1][1], LIDAR_TABLE[-1][2]


def goal_distance(cells: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """Euclidean distance in tiles between cells and goals, ignoring walls (batched)."""
    return np.linalg.norm(np.asarray(cells, float) - np.asarray(goal, float), axis=-1)


class RoboEnv(gym.Env):
    """A robot in a 10x10 maze must reach one goal cell, seeing only a goal distance and a LIDAR.

    ## Description
    The maze is ``MAZE``: row 0 is the top, column 0 the left, a cell is ``(row, col)``. The
    task (``goal``) picks which cell of ``GOALS`` is live: ``easy`` (1, 7) is a straight shot,
    ``medium`` (3, 1) a U-turn, ``hard`` (8, 3) several corridors with dead ends. Given several
    names (``robo-multi``), each reset draws the episode's goal uniformly among them from the
    env's own ``np_random``.

    ## Action Space
    ``Discrete(3)``: 0 forward one cell, 1 turn left, 2 turn right (90 degrees). Forward into a
    wall leaves the agent where it is.

    ## Observation Space
    ``Box(2,)`` float32 ``[distance_to_goal, lidar]``: the Euclidean distance in tiles between the
    agent's cell and the goal, ignoring walls, and a noisy LIDAR reading of the wall ahead:

    | squares to the wall ahead (k) | reading, uniform integer |
    |---|---|
    | 1 | [10, 30] |
    | 2 | [31, 80] |
    | 3 | [81, 150] |
    | >= 4 | [151, 300] |

    ## Rewards
    1 on entering the goal cell, 0 otherwise.

    ## Starting State
    Cell (1, 1) heading east, every episode.

    ## Episode End
    Terminated on entering the episode's goal cell (another goal's cell is an open cell).
    Truncated by the registered time limit: 150 steps for easy and medium, 300 for hard and
    for the three goals together.

    ## Arguments
    ``goal``: ``"easy"``, ``"medium"`` or ``"hard"``, or a sequence of them (a goal drawn per
    episode); ``render_mode``: ``None``, ``"rgb_array"``
    or ``"ansi"``.
    """

    metadata = {"render_modes": ["rgb_array", "ansi"], "render_fps": 4}
    CELL_PIXELS = 32

    def __init__(self, goal: str | tuple[str, ...] = "easy", render_mode: str | None = None):
        self.goal_names = (goal,) if isinstance(goal, str) else tuple(goal)
        for name in self.goal_names or ("",):
            if name not in GOALS:
                raise ValueError(f"unknown Robo goal {name!r}; expected one of {sorted(GOALS)}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"unknown render_mode {render_mode!r}; expected one of "
                f"{self.metadata['render_modes']} or None"
            )
        self._set_goal(self.goal_names[0])
        self.render_mode = render_mode
        self.action_space = spaces.Discrete(3)
        self.observation_space = spaces.Box(
            low=np.array([0.0, LIDAR_TABLE[0][1]], dtype=np.float32),
            high=np.array([MAX_DISTANCE, LIDAR_TABLE[-1][2]], dtype=np.float32),
            dtype=np.float32,
        )
        self.cell = np.array(START, dtype=np.int64)
        self.heading = START_HEADING

    def _set_goal(self, name: str) -> None:
        self.goal_name = name
        self.goal = np.array(GOALS[name], dtype=np.int64)

    def _lidar(self) -> int:
        low, high = lidar_range(cells_to_wall(tuple(self.cell), self.heading))
        return int(self.np_random.integers(low, high + 1))

    def _obs(self) -> np.ndarray:
        distance = math.hypot(self.cell[0] - self.goal[0], self.cell[1] - self.goal[1])
        return np.array([distance, self._lidar()], dtype=np.float32)

    def _info(self) -> dict[str, Any]:
        return {"cell": self.cell.copy(), "heading": self.heading}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if len(self.goal_names) > 1:
            self._set_goal(self.goal_names[int(self.np_random.integers(len(self.goal_names)))])
        self.cell = np.array(START, dtype=np.int64)
        self.heading = START_HEADING
        return self._obs(), self._info()

    def step(self, action):
        if not self.action_space.contains(action):
            raise ValueError(f"invalid action {action!r}; expected 0, 1 or 2")
        if action == FORWARD:
            ahead = self.cell + HEADING_STEPS[self.heading]
            if not WALLS[ahead[0], ahead[1]]:
                self.cell = ahead
        else:
            self.heading = (self.heading + (-1 if action == TURN_LEFT else 1)) % 4
        terminated = bool(self.cell[0] == self.goal[0] and self.cell[1] == self.goal[1])
        return self._obs(), float(terminated), terminated, False, self._info()

    def render(self):
        if self.render_mode == "ansi":
            return self._render_text()
        if self.render_mode == "rgb_array":
            return self._render_rgb()
        return None

    def _render_text(self) -> str:
        grid = [["#" if wall else "." for wall in row] for row in WALLS]
        grid[START[0]][START[1]] = "S"
        grid[self.goal[0]][self.goal[1]] = "G"
        grid[self.cell[0]][self.cell[1]] = HEADING_ARROWS[self.heading]
        return "\n".join("".join(row) for row in grid) + "\n"

    def _render_rgb(self) -> np.ndarray:
        return draw_maze(
            goals={self.goal_name: tuple(self.goal)},
            agent=(tuple(self.cell), self.heading),
            cell_pixels=self.CELL_PIXELS,
        )


COLOURS = {
    "wall": (40, 40, 40),
    "open": (235, 235, 235),
    "start": (60, 170, 75),
    "goal": (140, 80, 170),
    "agent": (230, 120, 20),
}


def draw_maze(
    goals: dict[str, tuple[int, int]],
    agent: tuple[tuple[int, int], int] | None = None,
    cell_pixels: int = 32,
) -> np.ndarray:
    """An RGB picture of the maze: walls, start, the given goals and optionally the agent."""
    h, w = WALLS.shape
    image = np.empty((h * cell_pixels, w * cell_pixels, 3), dtype=np.uint8)

    def fill(cell: tuple[int, int], colour: tuple[int, int, int], margin: int = 0) -> None:
        r0, c0 = cell[0] * cell_pixels + margin, cell[1] * cell_pixels + margin
        r1, c1 = (cell[0] + 1) * cell_pixels - margin, (cell[1] + 1) * cell_pixels - margin
        image[r0:r1, c0:c1] = colour

    for r in range(h):
        for c in range(w):
            fill((r, c), COLOURS["wall" if WALLS[r, c] else "open"], margin=0)
            if not WALLS[r, c]:
                image[r * cell_pixels, c * cell_pixels :] = 200  # faint grid line
    fill(START, COLOURS["start"], margin=1)
    for cell in goals.values():
        fill(cell, COLOURS["goal"], margin=1)
    if agent is not None:
        (r, c), heading = agent
        fill((r, c), COLOURS["agent"], margin=cell_pixels // 4)
        dr, dc = HEADING_STEPS[heading]
        centre = np.array([r + 0.5, c + 0.5]) * cell_pixels
        for t in np.linspace(0, 0.45 * cell_pixels, cell_pixels):
            pr, pc = (centre + t * np.array([dr, dc])).astype(int)
            image[pr - 1 : pr + 2, pc - 1 : pc + 2] = (0, 0, 0)
    return image
