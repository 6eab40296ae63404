import numpy as np
import pandas as pd
import pytest

from oymb.analysis.sb3_plots import cumulative_by_step, mean_band, step_grid, successes_by_step


def episodes() -> pd.DataFrame:
    """Two HER seeds and one OYMB seed; HER seed 1 succeeds fast and stops having episodes at
    step 6, long before the budget of 20."""
    rows = [
        ("her", 0, 5, 0), ("her", 0, 10, 1), ("her", 0, 15, 0), ("her", 0, 20, 1),
        ("her", 1, 2, 1), ("her", 1, 4, 1), ("her", 1, 6, 1),
        ("oymb", 0, 10, 1), ("oymb", 0, 10, 1), ("oymb", 0, 18, 0),  # two episodes end on one step
    ]
    return pd.DataFrame(rows, columns=["variant", "seed", "timesteps", "success"])


def test_step_grid_ends_at_the_budget():
    assert step_grid(20, 10).tolist() == [0, 10, 20]
    assert step_grid(25, 10).tolist() == [0, 10, 20, 25]
    with pytest.raises(ValueError):
        step_grid(10, 0)


def test_every_seed_has_a_value_at_every_step():
    table = successes_by_step(episodes(), budget=20)
    assert table.index.tolist() == list(range(21))
    assert table.columns.tolist() == [("her", 0), ("her", 1), ("oymb", 0)]
    assert not table.isna().any().any()
    her0 = table[("her", 0)]
    assert her0[0] == 0 and her0[9] == 0 and her0[10] == 1 and her0[19] == 1 and her0[20] == 2
    # the seed whose episodes ended early keeps its final count at every later step
    her1 = table[("her", 1)]
    assert her1[1] == 0 and her1[2] == 1 and her1[5] == 2 and (her1[6:] == 3).all()
    oymb = table[("oymb", 0)]
    assert oymb[9] == 0 and (oymb[10:] == 2).all()


def test_the_mean_is_over_every_seed_not_only_those_with_episodes_left():
    table = successes_by_step(episodes(), budget=20)
    mean, low, high = mean_band(table["her"].to_numpy())
    assert mean[20] == pytest.approx((2 + 3) / 2)  # seed 1 (3, ended at step 6) still counts
    assert mean[12] == pytest.approx((1 + 3) / 2)
    assert (low <= mean + 1e-12).all() and (mean <= high + 1e-12).all()
    assert low[20] >= 2 and high[20] <= 3


def test_rows_in_any_order_give_the_same_table():
    frame = episodes()
    shuffled = frame.sample(frac=1.0, random_state=1)
    pd.testing.assert_frame_equal(successes_by_step(frame, 20, 5), successes_by_step(shuffled, 20, 5))


def test_a_frame_without_steps_is_refused():
    with pytest.raises(ValueError, match="timesteps"):
        successes_by_step(episodes().drop(columns="timesteps"), 20)


def test_the_figure_draws_both_variants_against_steps():
    ax = cumulative_by_step(episodes(), budget=20, title="t", every=1)
    labels = [line.get_label() for line in ax.get_lines() if not line.get_label().startswith("_")]
    assert labels == ["HerReplayBuffer (mean of 2 seeds)", "OYMBReplayBuffer (mean of 1 seeds)"]
    mean_line = next(line for line in ax.get_lines() if line.get_label() == labels[0])
    np.testing.assert_array_equal(mean_line.get_xdata(), np.arange(21))
    assert mean_line.get_ydata()[-1] == pytest.approx(2.5)
    assert ax.get_xlabel() == "environment steps"
