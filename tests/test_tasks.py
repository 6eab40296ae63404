"""The task table, pinned to paper Table 3 (docs/design.md, "Tasks")."""

import pytest

from oymb.envs.tasks import BITFLIP_SIZES, BITFLIP_TASKS, PAPER_TASKS, TASKS, get_task, make_goal_env

TABLE3 = {  # name: (episode length, episodes, runs, lambda, delta, lambda limit)
    "lunarlander": (1000, 1000, 15, 0.65, 0.996, 0.01),
    "mountaincar": (250, 250, 10, 0.05, 1, 0.05),
    "robo-easy": (150, 250, 5, 0.25, 1, 0.25),
    "robo-medium": (150, 250, 5, 0.25, 1, 0.25),
    "robo-hard": (300, 250, 5, 0.25, 1, 0.25),
}


def test_task_table_is_the_papers_table():
    assert PAPER_TASKS == tuple(TABLE3)
    # the two other LunarLander success definitions train under LunarLander's settings
    # and robo-multi, the three Robo goals drawn per episode, under robo-hard's
    assert list(TASKS) == [*TABLE3, "lunarlander-touchdown", "lunarlander-gentle", "robo-multi",
                           *BITFLIP_TASKS]
    for n, name in zip(BITFLIP_SIZES, BITFLIP_TASKS):  # the SB3 cells' 10,000 steps, 12 runs, lambda 0.25
        t = TASKS[name]
        assert (t.episode_length, t.episodes, t.runs, t.lam, t.delta, t.lam_limit) == (n, 10_000 // n, 12,
                                                                                       0.25, 1.0, 0.25)
    rows = {**TABLE3, "lunarlander-touchdown": TABLE3["lunarlander"],
            "lunarlander-gentle": TABLE3["lunarlander"], "robo-multi": TABLE3["robo-hard"]}
    for name, row in rows.items():
        t = TASKS[name]
        assert (t.episode_length, t.episodes, t.runs, t.lam, t.delta, t.lam_limit) == row
        assert t.dqn.hidden == (64, 32) and t.dqn.batch_size == 64
        assert (t.dqn.epsilon_start, t.dqn.epsilon_end) == (1.0, 0.01)


@pytest.mark.parametrize("lookup", [get_task, make_goal_env])
def test_unknown_task_lists_the_valid_names(lookup):
    with pytest.raises(ValueError) as e:
        lookup("lunar")
    assert "'lunar'" in str(e.value)
    for name in TASKS:
        assert name in str(e.value)
