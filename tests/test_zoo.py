"""rl-baselines3-zoo: a zoo cell is the zoo's own run (the rows of ``python -m rl_zoo3.train`` on
the same entry and seed), OYMB trains from the zoo's command line with this repository's
hyperparameter module, and a bad zoo cell is refused with one line."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from oymb.experiments import zoo_runner
from oymb.experiments.study import StudyError, load_study
from oymb.integrations.zoo import ENTRIES, entry, packaged, with_oymb

ROOT = Path(__file__).resolve().parents[1]
SMALL = {"learning_starts": 100}
"""A few hundred steps: learning starts inside the budget."""
STEPS, EVAL_FREQ, EVAL_EPISODES = 300, 150, 2


def small_cell(**settings) -> zoo_runner.ZooConfig:
    return zoo_runner.from_spec({"zoo": "tqc", "env": "FetchReach-v4", "timesteps": STEPS,
                                 "eval_freq": EVAL_FREQ, "eval_episodes": EVAL_EPISODES, "hyperparams": SMALL,
                                 **settings})


def test_the_entries_are_the_zoos_own_under_todays_ids():
    tqc = packaged("tqc")
    assert entry("tqc", "FetchReach-v4") == tqc["FetchReach-v1"]  # unchanged
    assert ENTRIES["FetchReach-v4"] == "FetchReach-v1"
    reach = with_oymb("tqc")["FetchReach-v4"]
    assert reach["replay_buffer_class"].__name__ == "OYMBReplayBuffer"
    assert {k: v for k, v in reach.items() if k != "replay_buffer_class"} == {
        k: v for k, v in tqc["FetchReach-v1"].items() if k != "replay_buffer_class"}
    assert reach["normalize"] is True and reach["n_timesteps"] == 20000


def test_a_zoo_cell_gives_the_rows_of_the_zoos_command_line_with_oymb(tmp_path):
    """The OYMB arm through the runner, and ``python -m rl_zoo3.train`` with this repository's
    hyperparameter module and the same seed: the same training returns and evaluations."""
    config = small_cell(variants=["oymb"], seed=3)
    rows, steps = zoo_runner.train(config)
    assert steps == STEPS
    command = [sys.executable, "-m", "rl_zoo3.train", "--algo", "tqc", "--env", "FetchReach-v4",
               "--gym-packages", "gymnasium_robotics", "-conf", "oymb.integrations.zoo.tqc",
               "-n", str(STEPS), "--seed", "3", "--num-threads", "1", "--eval-freq", str(EVAL_FREQ),
               "--eval-episodes", str(EVAL_EPISODES), "--device", "cpu", "-f", str(tmp_path / "logs"),
               "-params", "learning_starts:100",
               "replay_buffer_kwargs:dict(goal_selection_strategy='future', n_sampled_goal=4, lam=0.25)"]
    done = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, timeout=600,
                          env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert done.returncode == 0, done.stderr[-2000:]
    (run,) = (tmp_path / "logs" / "tqc").iterdir()
    saved = yaml.unsafe_load((run / "FetchReach-v4" / "config.yml").read_text())  # the zoo's own record
    assert dict(saved)["replay_buffer_class"].__name__ == "OYMBReplayBuffer"
    monitor = pd.read_csv(run / "0.monitor.csv", skiprows=1)
    trained = rows[rows.phase == "train"]
    assert list(trained["return"]) == list(monitor.r)
    evaluated = rows[rows.phase == "eval"]
    zoo = np.load(run / "evaluations.npz")
    assert list(evaluated.timesteps) == list(zoo["timesteps"]) == [EVAL_FREQ, 2 * EVAL_FREQ]
    np.testing.assert_array_equal(evaluated.eval_return, zoo["results"].mean(axis=1))
    np.testing.assert_array_equal(evaluated.eval_success, zoo["successes"].mean(axis=1))
    drawn = trained.batch_real + trained.batch_relabelled + trained.batch_rest
    assert drawn.iloc[-1] == 256  # the entry's batch


BAD_ZOO_CELLS = [
    ('zoo = "ppo"\nenv = "FetchReach-v4"\n', "rl_zoo3 has no ppo entry for 'FetchReach-v4'"),
    ('zoo = "sac"\nenv = "FetchPush-v4"\n', "rl_zoo3 has no sac entry for 'FetchPush-v4'"),
    ('zoo = "tq"\nenv = "FetchReach-v4"\n', "zoo must be one of rl_zoo3's algorithms"),
    ('zoo = "tqc"\nenv = "FetchReach-v4"\nhyperparams = { learning_rat = 0.1 }\n',
     "the zoo's tqc takes no key 'learning_rat'"),
    ('zoo = "tqc"\nenv = "FetchReach-v4"\nhyperparams = { seed = 3 }\n', "(the runner sets it)"),
    ('zoo = "tqc"\nenv = "FetchReach-v4"\nalgo = "SAC"\n', "unknown key 'algo'"),
    ('zoo = "tqc"\nenv = "FetchReach-v4"\nvariants = ["per"]\n', "variants must be a non-empty list"),
    ('zoo = "tqc"\n', "no env"),
    ('zoo = "tqc"\nenv = "FetchReach-v1"\n', "env must be one of the ids"),
    ('zoo = "tqc"\nenv = "FetchReach-v9"\n', "env must be one of the ids"),
    ('zoo = "tqc"\nenv = "FetchReach-v4"\nhyperparams = { replay_buffer_kwargs = "dict(lam=0.9)" }\n',
     "replay_buffer_kwargs may not set lam; set it on the cell"),
    ('zoo = "tqc"\nenv = "FetchReach-v4"\nhyperparams = { n_timesteps = 500 }\n', "set timesteps instead"),
    ('zoo = "tqc"\nenv = "FetchReach-v4"\nhyperparams = { env_kwargs = { reward_type = "dense" } }\n',
     "env_kwargs is not accepted (set the cell's env_kwargs"),
    ('zoo = "tqc"\nenv = "FetchReach-v4"\nhyperparams = { policy_kwargs = "dict(net_arch=[64" }\n',
     "is not a Python expression the zoo can evaluate"),
    ('zoo = "tqc"\nenv = "FetchReach-v4"\nreal_split = "x"\n', "real_split must be one of"),
    ('zoo = "tqc"\nenv = "FetchReach-v4"\nlam_limit = 5.0\n', "OYMB's schedule: lam_limit"),
    ('zoo = "tqc"\nenv = "FetchReach-v4"\ndelta = nan\n', "delta"),
    ('zoo = "tqc"\nenv = "PointMaze_UMaze-v3"\n', "or name the entry it takes"),
    ('zoo = "tqc"\nenv = "PointMaze_UMaze-v3"\nentry = "Nowhere-v1"\n', "entry must be one of"),
    ('zoo = "tqc"\nenv = "FetchReach-v4"\nenv_kwargs = 3\n', "env_kwargs must be a table"),
]


@pytest.mark.parametrize("text,message", BAD_ZOO_CELLS, ids=[m for _, m in BAD_ZOO_CELLS])
def test_a_bad_zoo_cell_is_one_line(tmp_path, text, message):
    path = tmp_path / "study.toml"
    path.write_text(f'[cells.a]\nrunner = "zoo"\n{text}')
    with pytest.raises(StudyError) as caught:
        load_study(path)
    assert message in str(caught.value) and "\n" not in str(caught.value)


def test_a_bad_zoo_cell_is_exit_2_before_anything_starts(tmp_path):
    path = tmp_path / "study.toml"
    path.write_text('[cells.a]\nrunner = "zoo"\n' + BAD_ZOO_CELLS[0][0])
    done = subprocess.run([sys.executable, "-m", "oymb", "study", str(path), "--out", str(tmp_path / "out")],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and done.stderr.count("\n") == 1 and "no ppo entry" in done.stderr
    assert not (tmp_path / "out").exists()


def test_the_cluster_file_reads_as_the_zoos_three_harder_fetch_tasks():
    cells = load_study(ROOT / "studies" / "zoo-cluster.toml")
    assert [c.name for c in cells] == ["Z-FetchPush-v4", "Z-FetchPickAndPlace-v4", "Z-FetchSlide-v4"]
    for cell in cells:  # the entries' own budgets (timesteps 0) at batch 2048
        assert cell.config.timesteps == 0 and entry("tqc", cell.config.env)["batch_size"] == 2048
    assert [entry("tqc", c.config.env)["n_timesteps"] for c in cells] == [1e6, 1e6, 3e6]


def test_a_maze_reports_success_under_the_key_every_recorder_reads():
    import gymnasium as gym
    import gymnasium_robotics

    from oymb.integrations.zoo.wrappers import IsSuccess

    gym.register_envs(gymnasium_robotics)
    env = IsSuccess(gym.make("PointMaze_UMaze-v3", continuing_task=False))
    _, info = env.reset(seed=0)
    assert info["is_success"] == float(info["success"])
    for _ in range(20):
        *_, info = env.step(env.action_space.sample())
        assert info["is_success"] == float(info["success"])
    env.close()


def test_a_zoo_cell_on_a_task_without_an_entry_takes_another_entry_and_a_wrapper():
    """PointMaze at the FetchReach TQC entry: its episodes and greedy evaluations are recorded."""
    config = small_cell(env="PointMaze_UMaze-v3", entry="FetchReach-v4", variants=["her"], timesteps=700,
                        eval_freq=350, env_kwargs={"continuing_task": False},
                        hyperparams={"learning_starts": 400,  # past its first episode (300 steps at most)
                                     "env_wrapper": "oymb.integrations.zoo.wrappers.IsSuccess"})
    rows, steps = zoo_runner.train(config)
    evaluations = rows[rows.phase == "eval"]
    assert steps == 700 and (rows.phase == "train").any()
    assert list(evaluations.timesteps) == [350, 700]
    assert evaluations.eval_success.between(0, 1).all()  # the wrapper's key: not NaN
