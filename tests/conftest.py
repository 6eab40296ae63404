import oymb  # noqa: F401, I001 (first: it fixes the float kernels before numpy and torch load)
import fcntl
import os
from pathlib import Path

import numpy as np
import pytest
import torch
from resume_helpers import run_cli

from oymb.core.buffer import HerReplayMemory  # noqa: F401 (make_memory's type)
from oymb.envs.tasks import make_goal_env
from oymb.experiments.study import LOCAL_ONLY

os.environ.update(LOCAL_ONLY)  # every Ray instance a test starts listens on 127.0.0.1 only
# one torch thread, as every job and notebook trains: the tests run two at a time beside the
# smoke pipeline, where a second intra-op thread only spins (a third more CPU time, no faster)
torch.set_num_threads(1)

# make test runs the tests on two workers, `pytest -n 2 --dist loadgroup --no-loadscope-reorder`:
# each file's tests run together on one worker, as under --dist loadfile (they share its module
# fixtures), but the tests of a file in SPLIT share nothing, each take a minute or more, and
# spread over both workers; and the workers take the files longest first, so that no long file
# starts last while the other worker waits for it. The seconds are what --durations gave under
# make pytest on a quiet 2-core machine (a file's, or in SPLIT its longest test's): only their
# order matters; a file not listed is short and comes after them, in the order pytest collects it.
LONGEST_FIRST = {
    "test_new_study.py": 90, "test_study_cluster.py": 41, "test_kernels.py": 38, "test_why.py": 38,
    "test_checkpoints.py": 29, "test_plugin.py": 27, "test_zoo.py": 25, "test_reliability.py": 24,
    "test_committed.py": 21, "test_sb3.py": 21, "test_study_embedded.py": 20, "test_reference.py": 19,
    "test_readme.py": 18, "test_one_pool.py": 16, "test_trainer.py": 15, "test_instruments.py": 13,
    "test_fingerprint.py": 11, "test_make.py": 11, "test_capped.py": 9,
}
SPLIT = {"test_readme.py", "test_study_embedded.py", "test_fingerprint.py"}


def pytest_collection_modifyitems(config, items):
    for item in items:
        name = item.path.name
        item.add_marker(pytest.mark.xdist_group(item.nodeid if name in SPLIT else name))
    if getattr(config.option, "loadgroup", False):  # an xdist worker's, of --dist loadgroup
        items.sort(key=lambda item: -LONGEST_FIRST.get(item.path.name, 0))


@pytest.fixture(scope="session")
def uninterrupted_run(tmp_path_factory) -> Path:
    """resume_helpers.run_cli's run to the end, once per session: under xdist the workers share the
    session's folder, and the first to ask makes it while the other waits. Read it, don't write."""
    base = tmp_path_factory.getbasetemp()
    shared = (base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base) / "uninterrupted"
    with open(f"{shared}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (shared / "robo-medium.json").exists():
            assert run_cli(shared).returncode == 0
    return shared


@pytest.fixture(scope="session")
def robo_env():
    return make_goal_env("robo-easy")


def make_memory(env, n_agents=1, capacity=None, strategy="final", her_k=4, her_success="equal"):
    length = env.spec.max_episode_steps
    copies = 1 + (her_k if strategy == "future" else 1)
    return HerReplayMemory(env, n_agents, capacity or copies * length, length, strategy, her_k, her_success)


def resumed_after_a_kill(config, folder, saves: tuple[int, ...], lost_steps: int):
    """A trainer resumed from a checkpoint chain: ``config`` trained, checkpointed each time its
    finished episodes reach one of ``saves``, then ``lost_steps`` steps a kill would lose; the
    new trainer restored from the chain (asserting it found one), ready to ``run``."""
    from oymb.experiments.checkpoint import Checkpoints
    from oymb.training.trainer import LockstepTrainer

    trainer = LockstepTrainer(config)
    checkpoints = Checkpoints(folder, config.task, {"test": 1})
    for stop in saves:
        while len(trainer.rows) < stop:
            trainer.step()
        checkpoints.save(trainer, 0.0)
    for _ in range(lost_steps):
        trainer.step()
    resumed = LockstepTrainer(config)
    assert Checkpoints(folder, config.task, {"test": 1}).restore(resumed, replace_stale=False)
    return resumed


def rows(n: int, reward: np.ndarray, obs_dim=2, goal_dim=2):
    """n placeholder tuples with the given rewards (their slot number in obs[..., 1])."""
    obs = np.zeros((n, obs_dim), np.float32)
    return (obs, np.zeros((n, goal_dim), np.float32), np.zeros(n, np.int64),
            np.asarray(reward, np.float32), obs.copy(), np.zeros(n, np.float32))
