"""The HER replay memory: relabelling, pools and the ring (docs/design.md, "HER")."""

import numpy as np
import pytest
from conftest import make_memory, rows
from hypothesis import given, settings
from hypothesis import strategies as st

from oymb.core.buffer import HER, REAL
from oymb.envs import robo
from oymb.envs.tasks import make_goal_env

F, L, R = robo.FORWARD, robo.TURN_LEFT, robo.TURN_RIGHT


def play(env, memory, actions, agent=0, seed=0):
    """Run ``actions`` in env, storing every transition in memory, then relabel."""
    obs, _ = env.reset(seed=seed)
    memory.start_episode(agent, obs["achieved_goal"])
    for a in actions:
        nxt, r, term, trunc, _ = env.step(a)
        memory.add(np.array([agent]), obs["observation"][None], obs["desired_goal"][None],
                   np.array([a]), np.array([r], np.float32), nxt["observation"][None],
                   np.array([term], np.float32), nxt["achieved_goal"][None])
        obs = nxt
        if term or trunc:
            break
    memory.end_episode(agent, np.random.default_rng(0))
    return obs


def test_final_relabels_with_the_last_achieved_goal_and_recomputes_distance(robo_env):
    memory = make_memory(robo_env)
    last = play(robo_env, memory, [F, F, F, L, R])  # ends at (1, 4) facing east
    n = 5
    assert memory.size[0] == 2 * n
    goal = memory.goal[0, n : 2 * n]
    assert (goal == last["achieved_goal"]).all() and tuple(goal[0]) == (1, 4)
    # rewards come from compute_reward: 1 from the step that first enters (1, 4) on
    assert memory.reward[0, n : 2 * n].tolist() == [0, 0, 1, 1, 1]
    assert memory.terminated[0, n : 2 * n].tolist() == [0, 0, 1, 1, 1]
    assert memory.reward[0, :n].sum() == 0  # the real goal (1, 7) was never reached
    # distance features are to the relabelled goal, never to the real one
    cells = [(1, 1), (1, 2), (1, 3), (1, 4), (1, 4)]
    for i, cell in enumerate(cells):
        assert memory.obs[0, n + i, 0] == pytest.approx(np.hypot(*np.subtract(cell, (1, 4))))
        assert memory.obs[0, i, 0] == pytest.approx(np.hypot(*np.subtract(cell, (1, 7))))
        assert memory.obs[0, n + i, 1] == memory.obs[0, i, 1]  # the LIDAR is untouched
    assert memory.next_obs[0, n + 2, 0] == 0.0
    assert memory.her_indices[0].tolist() == [n + 2, n + 3, n + 4]
    assert memory.real_indices[0].tolist() == []


def test_a_real_success_fills_the_real_pool_and_is_not_duplicated(robo_env):
    memory = make_memory(robo_env)
    play(robo_env, memory, [F] * 6)
    assert memory.size[0] == 6  # g' == g: no relabelled copy
    assert memory.real_indices[0].tolist() == [5]
    assert memory.her_indices[0].tolist() == []


def test_future_strategy_stores_k_goals_per_step_from_the_future(robo_env):
    memory = make_memory(robo_env, strategy="future", her_k=3)
    play(robo_env, memory, [F, F, L, F])
    n = 4
    assert memory.size[0] == n + 3 * n
    goals = memory.goal[0, n : 4 * n].reshape(n, 3, 2)
    cells = np.array([(1, 1), (1, 2), (1, 3), (1, 3), (1, 3)], np.float32)  # s_0 .. s_4
    for t in range(n):
        future = {tuple(c) for c in cells[t + 1 :]}
        assert {tuple(g) for g in goals[t]} <= future
    recomputed = robo_env.compute_reward(cells[1:].repeat(3, 0), goals.reshape(-1, 2), None)
    assert np.array_equal(memory.reward[0, n : 4 * n], recomputed)


def test_mountaincar_rewards_under_the_task_rule_are_its_compute_reward():
    env = make_goal_env("mountaincar")
    memory = make_memory(env, her_success="task")
    last = play(env, memory, [2] * 40)
    n = 40
    expected = (memory.next_obs[0, n : 2 * n, 0] >= last["achieved_goal"][0]).astype(np.float32)
    assert np.array_equal(memory.reward[0, n : 2 * n], expected)
    assert expected[-1] == 1.0 and expected.sum() > 1  # the car passes g' before the last step


@pytest.mark.parametrize("task", ["mountaincar", "lunarlander", "lunarlander-gentle"])
@pytest.mark.parametrize("rule", ["equal", "task"])
def test_relabelled_successes_follow_her_success_in_random_play(task, rule):
    env = make_goal_env(task)
    memory = make_memory(env, her_success=rule)
    actions = np.random.default_rng(1).integers(env.action_space.n, size=env.spec.max_episode_steps)
    last = play(env, memory, actions.tolist(), seed=3)
    n = memory.size[0] // 2
    final = last["achieved_goal"]
    achieved = np.array(memory._episode_achieved[0, 1 : n + 1])  # s_1 .. s_T, each step's next state
    if rule == "equal":
        expected = np.all(achieved == final, axis=-1)
        assert expected[-1]  # the last step reaches g' = s_T by definition
    else:
        expected = env.compute_reward(achieved, np.repeat(final[None], n, 0), None) == 1
    assert np.array_equal(memory.reward[0, n : 2 * n] == 1, expected)
    assert sorted(memory.her_indices[0].tolist()) == (n + np.flatnonzero(expected)).tolist()
    assert np.array_equal(memory.terminated[0, n : 2 * n] == 1, expected | (memory.terminated[0, :n] == 1))


def test_robo_relabels_alike_under_both_rules(robo_env):
    memories = {rule: make_memory(robo_env, her_success=rule) for rule in ("equal", "task")}
    for memory in memories.values():
        play(robo_env, memory, [F, F, L, R, F, R, F, L])
    assert np.array_equal(memories["equal"].rows, memories["task"].rows)
    assert memories["equal"].her_indices[0].tolist() == memories["task"].her_indices[0].tolist()


def test_gather_returns_the_chosen_slots_per_agent(robo_env):
    memory = make_memory(robo_env, n_agents=2)
    memory.insert(REAL, np.array([0, 0, 1]), *rows(3, [0, 1, 1]))
    memory.obs[0, :2, 1] = [10, 11]
    memory.obs[1, :1, 1] = [20]
    batch = memory.gather(np.array([[1, 0], [0, 0]]))
    assert batch.obs[..., 1].tolist() == [[11, 10], [20, 20]]
    assert batch.reward.tolist() == [[1, 0], [1, 1]]


@settings(max_examples=60, deadline=None)
@given(
    capacity=st.integers(300, 340),
    ops=st.lists(
        st.tuples(st.sampled_from([REAL, HER]), st.integers(1, 40), st.floats(0, 1)),
        min_size=1, max_size=40,
    ),
)
def test_ring_overwrites_leave_no_stale_index(robo_env, capacity, ops):
    """Random interleavings of adds and draws: pools always match what the slots hold."""
    memory = make_memory(robo_env, capacity=capacity)
    kind_of = {}  # slot -> kind of the reward-1 tuple written last, the reference model
    rng = np.random.default_rng(0)
    written = 0
    for kind, n, share in ops:
        rewards = (rng.random(n) < share).astype(np.float32)
        slots = memory.insert(kind, np.zeros(n, np.int64), *rows(n, rewards))
        for slot, r in zip(slots, rewards):
            kind_of.pop(int(slot), None)
            if r:
                kind_of[int(slot)] = kind
        for k in (REAL, HER):
            pool = (memory.real_indices if k == REAL else memory.her_indices)[0]
            assert len(set(pool.tolist())) == len(pool)
            assert set(pool.tolist()) == {s for s, kk in kind_of.items() if kk == k}
            assert (memory.reward[0, pool] == 1).all()
        written += n
        assert memory.size[0] == min(capacity, written)
