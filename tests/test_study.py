"""Studies on Ray: a study file of lockstep and Stable-Baselines3 cells, jobs split by runs,
skipped when finished, retried when a node dies, and refused with one line when the file is
bad."""

import gzip
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import pandas as pd
import pytest

from oymb.experiments.result_files import csv_bytes
from oymb.experiments.study import (
    LOCAL_ONLY,
    Cell,
    StudyError,
    arm_name,
    load_hypotheses,
    load_study,
    parse_overrides,
    plan,
    run_study,
)
from oymb.experiments.study import study_file as recorded_study_file
from oymb.training.config import TrainConfig
from oymb.training.trainer import LockstepTrainer

ROOT = Path(__file__).resolve().parents[1]


def gunzipped(path: Path) -> bytes:
    return gzip.decompress(path.read_bytes())


def load_study_text(text: str):
    with tempfile.TemporaryDirectory() as folder:
        return load_study(study_file(Path(folder), text))


def study_file(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "study.toml"
    path.write_text(text)
    return path


BAD_STUDIES = [
    ('[cells.a]\ntask = "lunar"\n', "unknown task 'lunar'"),
    ('[cells.a]\ntask = "robo-easy"\nrun = 2\n', "unknown key 'run'"),
    ('[cells.a]\ntask = "robo-easy"\nruns = 0\n', "runs must be a positive integer, got 0"),
    ('[cells.a]\ntask = "robo-easy"\nepisodes = -3\n', "episodes must be a positive integer, got -3"),
    ('[cells.a]\ntask = "robo-easy"\nlam = 2.0\n', "lam must lie in [0, 1], got 2.0"),
    ('[cells.a]\ntask = "robo-easy"\nepsilon_horizon = 0\n', "epsilon_horizon must lie in (0, 1], got 0"),
    ('[cells.a]\ntask = "robo-easy"\nvariants = ["her", "best"]\n', "variants must be drawn from"),
    ('[cells.a]\nruns = 2\n', "no task"),
    ('[cell.a]\ntask = "robo-easy"\n', "unknown top-level key 'cell'"),
    ('[cells.a\ntask = "robo-easy"\n', "is not valid TOML"),
    ("", "no cells"),
]


@pytest.mark.parametrize("text,message", BAD_STUDIES, ids=[m for _, m in BAD_STUDIES])
def test_a_bad_study_file_is_one_line_and_exit_2_before_anything_starts(tmp_path, text, message):
    out = tmp_path / "out"
    result = subprocess.run([sys.executable, "-m", "oymb", "study", str(study_file(tmp_path, text)),
                             "--out", str(out)], capture_output=True, text=True, timeout=120)
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1 and message in result.stderr and "Traceback" not in result.stderr
    assert not out.exists()


SB3_CELL = ('[cells.s]\nrunner = "sb3"\nalgo = "DQN"\nenv = "BitFlippingEnv"\n'
            'env_kwargs = { n_bits = 4, continuous = false, max_steps = 4 }\n')
BAD_SB3_CELLS = [
    ('runner = "sb3"\nalgo = "PPO"\nenv = "BitFlippingEnv"\ntimesteps = 100\n', "algo must be one of"),
    ('runner = "sb3"\nalgo = "DQN"\nenv = "CartPole-v1"\ntimesteps = 100\n', "is not a goal env"),
    ('runner = "sb3"\nalgo = "DQN"\nenv = "NoSuchEnv-v0"\ntimesteps = 100\n', "env 'NoSuchEnv-v0'"),
    ('runner = "sb3"\nalgo = "DQN"\nenv = "BitFlippingEnv"\nenv_kwargs = { continuous = true }\n'
     'timesteps = 100\n', "DQN needs discrete actions"),
    ('runner = "sb3"\nalgo = "SAC"\nenv = "BitFlippingEnv"\ntimesteps = 100\n',
     "SAC needs continuous actions"),
    ('runner = "sb3"\nalgo = "DQN"\nenv = "BitFlippingEnv"\ntimesteps = 100\ntask = "robo-easy"\n',
     "unknown key 'task'"),
    ('runner = "sb3"\nalgo = "DQN"\nenv = "BitFlippingEnv"\ntimesteps = 100\n'
     'algo_kwargs = { learning_rat = 0.1 }\n', "DQN takes no argument 'learning_rat'"),
    ('runner = "sb3"\nalgo = "DQN"\nenv = "BitFlippingEnv"\ntimesteps = 100\nalgo_kwargs = { seed = 3 }\n',
     "the runner sets it"),
    ('runner = "sb3"\nalgo = "DQN"\nenv = "BitFlippingEnv"\n', "no timesteps"),
    ('runner = "sb3"\nalgo = "DQN"\nenv = "BitFlippingEnv"\ntimesteps = 100\nvariants = ["per"]\n',
     "variants must be a non-empty list drawn from ('her', 'oymb')"),
    ('runner = "sb4"\ntask = "robo-easy"\n', "unknown runner 'sb4'"),
]


@pytest.mark.parametrize("text,message", BAD_SB3_CELLS, ids=[m for _, m in BAD_SB3_CELLS])
def test_a_bad_sb3_cell_is_one_line(text, message):
    with pytest.raises(StudyError) as caught:
        load_study_text(f"[cells.a]\n{text}")
    assert message in str(caught.value) and "\n" not in str(caught.value)


def test_a_bad_sb3_cell_is_exit_2_before_anything_starts(tmp_path):
    out = tmp_path / "out"
    path = study_file(tmp_path, '[cells.ok]\ntask = "robo-easy"\n[cells.a]\n' + BAD_SB3_CELLS[1][0])
    result = subprocess.run([sys.executable, "-m", "oymb", "study", str(path), "--out", str(out)],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and result.stderr.count("\n") == 1 and "is not a goal env" in result.stderr
    assert not out.exists()


def test_a_study_without_sb3_cells_never_imports_stable_baselines3(tmp_path):
    check = ("import sys\nfrom pathlib import Path\n"
             "from oymb.experiments.study import finished, job_paths, load_study, plan\n"
             f"cells = load_study({str(ROOT / 'studies' / 'beyond.toml')!r})\n"
             "jobs = [j for arm in plan(cells, 10).values() for j in arm]\n"
             f"assert not any(finished(*job_paths(Path({str(tmp_path)!r}), j), j.config) for j in jobs)\n"
             "assert 'stable_baselines3' not in sys.modules, 'imported'\n")
    result = subprocess.run([sys.executable, "-c", check], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr


def test_sb3_cells_share_their_her_runs_and_run_one_seed_per_job():
    text = (SB3_CELL + 'runs = 3\ntimesteps = 100\n' + SB3_CELL.replace("cells.s", "cells.t") +
            'runs = 2\ntimesteps = 100\nlam = 0.5\n')
    cells = {c.name: c for c in load_study_text(text)}
    assert cells["s"].runner == "sb3"
    jobs = plan(list(cells.values()), 10)
    her, oymb, half = (arm_name(arm) for arm in cells["s"].arms + cells["t"].arms[1:])
    assert sorted(jobs) == sorted([her, oymb, half]) and her.startswith("DQN-BitFlippingEnv-her-")
    assert [j.name for j in jobs[her]] == ["runs-0000-0000", "runs-0001-0001", "runs-0002-0002"]
    assert [j.config.lam for j in jobs[half]] == [0.5, 0.5]


def test_arms_split_into_chunks_of_runs_seeded_as_the_whole():
    cell = load_study(ROOT / "studies" / "smoke.toml")[0]
    jobs = plan([cell], 2)
    assert sorted(jobs) == sorted(arm_name(arm) for arm in cell.arms)
    for arm in jobs.values():
        assert [(j.config.first_run, j.config.runs) for j in arm] == [(0, 2), (2, 1)]
        assert all(j.config.episodes == cell.config.episodes for j in arm)


def test_cells_on_the_same_seeds_share_their_her_runs_and_the_runs_they_have_in_common():
    text = (
        '[cells.paper]\ntask = "mountaincar"\nruns = 4\nepisodes = 2\n'
        '[cells.lam-half]\ntask = "mountaincar"\nruns = 2\nepisodes = 2\nlam = 0.5\nlam_limit = 0.5\n'
        '[cells.paper-again]\ntask = "mountaincar"\nruns = 2\nepisodes = 2\nvariants = ["oymb"]\n'
    )
    cells = {c.name: c for c in load_study_text(text)}
    jobs = plan(list(cells.values()), 2)
    her, oymb, half = (arm_name(arm) for arm in cells["paper"].arms + cells["lam-half"].arms[1:])
    assert sorted(jobs) == sorted([her, oymb, half])
    assert arm_name(cells["lam-half"].arms[0]) == her  # lambda does not matter to HER
    assert [j.name for j in jobs[her]] == ["runs-0000-0001", "runs-0002-0003"]
    assert [j.name for j in jobs[half]] == ["runs-0000-0001"]


def one_process(config: TrainConfig) -> pd.DataFrame:
    return LockstepTrainer(config).run()


def one_thread(train):
    """``train()`` with one torch thread, as a study's job runs."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return train()
    finally:
        torch.set_num_threads(threads)


def in_this_process(cell: Cell) -> pd.DataFrame:
    """The cell's rows trained here, in one process: one lockstep job, or every SB3 run."""
    if cell.runner == "lockstep":
        return one_process(cell.config)
    from oymb.experiments import sb3_runner

    frames = [one_thread(lambda arm=arm: sb3_runner.train(arm)[0]) for arm in cell.arms]
    return pd.concat(frames).sort_values(["variant", "run", "episode"], kind="stable").reset_index(drop=True)


def sb3_by_hand(cell: Cell) -> pd.DataFrame:
    """The SB3 cell's runs made directly with SB3 (as notebooks/sb3.ipynb does): per variant and
    seed, each finished episode's steps so far and ``is_success``."""
    from stable_baselines3 import DQN, HerReplayBuffer
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.envs import BitFlippingEnv

    from oymb.integrations.sb3 import OYMBReplayBuffer

    class Episodes(BaseCallback):
        def __init__(self):
            super().__init__()
            self.rows = []

        def _on_step(self):
            self.rows += [(self.num_timesteps, int(info["is_success"]))
                          for done, info in zip(self.locals["dones"], self.locals["infos"]) if done]
            return True

    config, frames = cell.config, []
    for variant in config.variants:
        buffer, extra = (HerReplayBuffer, {}) if variant == "her" else (OYMBReplayBuffer, {"lam": config.lam})
        for seed in range(config.seed, config.seed + config.runs):
            env = make_vec_env(lambda: BitFlippingEnv(**config.env_kwargs), config.n_envs)
            model = DQN("MultiInputPolicy", env, replay_buffer_class=buffer, seed=seed,
                        replay_buffer_kwargs=dict(goal_selection_strategy=config.her_strategy,
                                                  n_sampled_goal=config.her_k, **extra),
                        **config.algo_kwargs)
            record = Episodes()
            one_thread(lambda model=model, record=record: model.learn(config.timesteps, callback=record))
            frames.append(pd.DataFrame(record.rows, columns=["timesteps", "success"]).assign(
                variant=variant, seed=seed))
    return pd.concat(frames, ignore_index=True)


def test_the_smoke_study_runs_lockstep_and_sb3_cells_on_embedded_ray_and_a_rerun_does_nothing(tmp_path):
    out = tmp_path / "s"
    command = [sys.executable, "-m", "oymb", "study", str(ROOT / "studies" / "smoke.toml"),
               "--out", str(out), "--chunk-runs", "3"]
    first = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert first.returncode == 0, first.stderr
    jobs = sorted(out.glob("jobs/*/*.csv.gz"))
    assert jobs
    def written():  # every file but the lock, which each run takes
        return {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.name != ".study.lock"}

    before = written()
    again = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0 and written() == before
    cells = load_study(ROOT / "studies" / "smoke.toml")
    assert {cell.runner for cell in cells} == {"lockstep", "sb3"}
    digest = hashlib.sha256((ROOT / "studies" / "smoke.toml").read_bytes()).hexdigest()
    for cell in cells:
        assert gunzipped(out / cell.name / f"{cell.name}.csv.gz") == csv_bytes(in_this_process(cell))
        made = json.loads((out / cell.name / f"{cell.name}.json").read_text())
        assert made["study_file"]["sha256"] == digest  # the study file each result came from
    (sb3,) = (cell for cell in cells if cell.runner == "sb3")
    rows = pd.read_csv(out / sb3.name / f"{sb3.name}.csv.gz")
    assert len(list(out.glob("jobs/DQN-*/*.csv.gz"))) == 2 * sb3.config.runs  # one job per run
    same = ["variant", "seed", "timesteps", "success"]
    assert rows[same].equals(sb3_by_hand(sb3)[same])
    assert (rows.cumulative_successes == rows.groupby(["variant", "run"]).success.cumsum()).all()
    oymb = rows[rows.variant == "oymb"]
    batch = oymb.batch_real + oymb.batch_relabelled + oymb.batch_rest
    assert batch.isin([0, 16]).all() and batch.iloc[-1] == 16  # 0: no minibatch sampled yet
    assert rows[rows.variant == "her"].batch_real.isna().all()
    # each buffer's share of successful tuples, once minibatches are drawn
    assert rows.batch_success.dropna().between(0, 1).all()
    assert (rows.groupby("variant").batch_success.count() > 0).all()


CLUSTER_STUDIES = {
    "lockstep": '[cells.lander]\ntask = "lunarlander"\nruns = 4\nepisodes = 12\n',
    "sb3": SB3_CELL.replace("cells.s", "cells.lander") + 'n_envs = 2\nruns = 2\ntimesteps = 1500\n'
           'algo_kwargs = { learning_starts = 50, batch_size = 16, buffer_size = 2000 }\n',
}


@pytest.mark.parametrize("kind", CLUSTER_STUDIES)
def test_a_study_survives_a_node_dying_mid_job_with_the_rows_of_one_process(tmp_path, kind):
    import ray
    from ray.cluster_utils import Cluster

    assert all(os.environ[k] == v for k, v in LOCAL_ONLY.items())  # set by conftest
    path = study_file(tmp_path, CLUSTER_STUDIES[kind])
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 0})
    worker = cluster.add_node(num_cpus=1)
    try:
        ray.init(address=cluster.address, log_to_driver=False)
        assert all(n["NodeManagerAddress"] == "127.0.0.1" for n in ray.nodes())  # loopback only
        done, failed = {}, []

        def study():
            try:
                done.update(run_study(path, tmp_path / "out", address=cluster.address, chunk_runs=2,
                                      progress=False))
            except BaseException as e:
                failed.append(e)

        runner = threading.Thread(target=study)
        runner.start()
        deadline = time.monotonic() + 120
        while ray.available_resources().get("CPU", 0) > 0:  # until a job holds the worker's CPU
            assert time.monotonic() < deadline and runner.is_alive(), failed
            time.sleep(0.2)
        time.sleep(1)  # partway into the first job, on the only worker node
        assert runner.is_alive() and not list((tmp_path / "out").glob("jobs/*/*.json"))
        cluster.remove_node(worker)
        cluster.add_node(num_cpus=1)
        runner.join(timeout=600)
        assert not runner.is_alive() and not failed, failed
    finally:
        ray.shutdown()
        cluster.shutdown()
    (cell,) = load_study(path)
    assert set(done) == {"lander"} and cell.runner == kind
    assert gunzipped(tmp_path / "out" / "lander" / "lander.csv.gz") == csv_bytes(in_this_process(cell))


def test_run_study_refuses_a_bad_chunk_size(tmp_path):
    with pytest.raises(StudyError, match="--chunk-runs must be a positive integer, got 0"):
        run_study(ROOT / "studies" / "smoke.toml", tmp_path, chunk_runs=0)


def test_the_confirmatory_study_is_registered_with_its_hypotheses():
    path = ROOT / "studies" / "confirm.toml"
    cells = {cell.name: cell for cell in load_study(path)}
    assert {cell.config.seed for cell in cells.values()} == {10000}  # fresh seeds
    found = {h.family: h for h in load_hypotheses(path)}
    assert {f: len(h.cells) * len(h.compare) for f, h in found.items()} == {
        "replication": 3, "rivals": 16, "multiple goals": 3, "difficulty": 10, "robotics": 1}
    assert {c for h in found.values() for c in h.cells} == set(cells)  # every cell is tested


def test_a_hypothesis_naming_an_unknown_cell_or_variant_is_refused(tmp_path):
    base = '[cells.a]\ntask = "robo-easy"\n'
    for bad, message in [('cells = ["b"]\ncompare = [["oymb", "her"]]', "unknown cell 'b'"),
                         ('cells = ["a"]\ncompare = [["per", "her"]]', "both variants of cell 'a'")]:
        study = tmp_path / "study.toml"
        study.write_text(base + f'[hypotheses.h]\nfamily = "f"\ntext = "t"\n{bad}\n')
        with pytest.raises(StudyError, match=message):
            load_study(study)


def test_set_overrides_a_setting_in_every_cell_and_the_results_say_so(tmp_path):
    cells = load_study(ROOT / "studies" / "fetch-cluster.toml", parse_overrides(["timesteps=300", "runs=1"]))
    assert [(c.config.timesteps, c.config.runs) for c in cells] == [(300, 1)]
    assert recorded_study_file(ROOT / "studies" / "smoke.toml", {"runs": 1})["overrides"] == {"runs": 1}
    for bad in ("timesteps", "=3", "timesteps=[1,"):
        with pytest.raises(StudyError, match="expected KEY=VALUE"):
            parse_overrides([bad])
