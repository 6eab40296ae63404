"""Robo, pinned to docs/design.md, "Robo", from the outside."""

import math
import warnings
from collections import deque

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import oymb  # noqa: F401  (registers the ids)
from oymb.envs import robo

F, L, R = robo.FORWARD, robo.TURN_LEFT, robo.TURN_RIGHT
IDS = {"easy": "oymb/RoboEasy-v0", "medium": "oymb/RoboMedium-v0", "hard": "oymb/RoboHard-v0"}
SHORTEST = {
    "easy": [F] * 6,
    "medium": [F] * 7 + [R, F, F, R] + [F] * 7,
    "hard": [F] * 7 + [R, F, F, R] + [F] * 7 + [L, F, F, F, F, L, F, F, R, F],
}


def shortest_length(goal: tuple[int, int]) -> int:
    """Breadth-first search over (cell, heading): the fewest actions from the start to goal."""
    start = (robo.START, robo.START_HEADING)
    seen, queue = {start: 0}, deque([start])
    while queue:
        (cell, heading) = state = queue.popleft()
        if cell == goal:
            return seen[state]
        dr, dc = robo.HEADING_STEPS[heading]
        ahead = (cell[0] + dr, cell[1] + dc)
        nexts = [
            (cell if robo.WALLS[ahead] else ahead, heading),
            (cell, (heading - 1) % 4),
            (cell, (heading + 1) % 4),
        ]
        for n in nexts:
            if n not in seen:
                seen[n] = seen[state] + 1
                queue.append(n)
    raise AssertionError("goal unreachable")


@pytest.mark.parametrize("name", IDS)
def test_check_env_passes_with_warnings_as_errors(name):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make(IDS[name]).unwrapped, skip_render_check=False)


def test_maze_is_the_spec_maze():
    assert robo.WALLS.shape == (10, 10)
    assert robo.MAZE[robo.START[0]][robo.START[1]] == "S"
    for name, letter in (("easy", "E"), ("medium", "M"), ("hard", "H")):
        r, c = robo.GOALS[name]
        assert robo.MAZE[r][c] == letter
    assert robo.GOALS == {"easy": (1, 7), "medium": (3, 1), "hard": (8, 3)}
    assert robo.WALLS[0].all() and robo.WALLS[-1].all()
    assert robo.WALLS[:, 0].all() and robo.WALLS[:, -1].all()


@pytest.mark.parametrize("name,length", [("easy", 6), ("medium", 18), ("hard", 28)])
def test_shortest_action_sequence_reaches_goal_exactly(name, length):
    assert shortest_length(robo.GOALS[name]) == length
    assert len(SHORTEST[name]) == length
    env = gym.make(IDS[name])
    env.reset(seed=0)
    for i, action in enumerate(SHORTEST[name]):
        _, reward, terminated, truncated, _ = env.step(action)
        last = i == length - 1
        assert reward == (1.0 if last else 0.0)
        assert terminated == last and not truncated


def test_walls_stop_the_agent():
    env = robo.RoboEnv("easy")
    env.reset(seed=0)
    env.step(L)  # face north, a wall is adjacent
    for _ in range(3):
        _, _, _, _, info = env.step(F)
        assert tuple(info["cell"]) == robo.START
    env.step(L)  # face west, a wall is adjacent
    _, _, _, _, info = env.step(F)
    assert tuple(info["cell"]) == robo.START


def test_distance_and_start():
    expected = {"easy": 6.0, "medium": 2.0, "hard": math.sqrt(53)}
    for name, distance in expected.items():
        obs, info = gym.make(IDS[name]).reset(seed=1)
        assert obs[0] == pytest.approx(distance, abs=1e-6)
        assert tuple(info["cell"]) == robo.START and info["heading"] == 1


@pytest.mark.parametrize(
    "actions,k",
    [([], 8), ([F] * 7, 1), ([F] * 6, 2), ([F] * 5, 3), ([F] * 4, 4), ([R], 1), ([F] * 7 + [R], 3)],
)
def test_lidar_reads_in_the_table_range_and_covers_it(actions, k):
    low, high = {1: (10, 30), 2: (31, 80), 3: (81, 150)}.get(k, (151, 300))
    env = robo.RoboEnv("hard")
    env.reset(seed=3)
    for a in actions:
        env.step(a)
    assert robo.cells_to_wall(tuple(env.cell), env.heading) == k
    readings = {int(env._obs()[1]) for _ in range(6000)}
    assert min(readings) == low and max(readings) == high
    assert readings == set(range(low, high + 1))


@pytest.mark.parametrize("name,limit", [("easy", 150), ("medium", 150), ("hard", 300)])
def test_time_limits(name, limit):
    env = gym.make(IDS[name])
    assert env.spec.max_episode_steps == limit
    env.reset(seed=0)
    for step in range(1, limit + 1):
        _, _, terminated, truncated, _ = env.step(L)
        assert not terminated
        assert truncated == (step == limit)


def test_seeded_resets_repeat_the_lidar_noise():
    def readings(seed):
        env = robo.RoboEnv("easy")
        obs = [env.reset(seed=seed)[0]]
        obs += [env.step(a)[0] for a in (F, L, R, F)]
        return np.array(obs)

    assert np.array_equal(readings(7), readings(7))
    assert not np.array_equal(readings(7), readings(8))


def test_render_modes():
    env = robo.RoboEnv("medium", render_mode="ansi")
    env.reset(seed=0)
    text = env.render()
    lines = text.splitlines()
    assert len(lines) == 10 and lines[1][1] == ">" and lines[3][1] == "G"
    env = robo.RoboEnv("medium", render_mode="rgb_array")
    env.reset(seed=0)
    image = env.render()
    assert image.shape == (320, 320, 3) and image.dtype == np.uint8
    assert tuple(image[5, 5]) == robo.COLOURS["wall"]
    with pytest.raises(ValueError, match="render_mode"):
        robo.RoboEnv("easy", render_mode="human")
    with pytest.raises(ValueError, match="expected one of"):
        robo.RoboEnv("impossible")
