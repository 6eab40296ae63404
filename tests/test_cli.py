"""The command line a researcher types (issue: learning core)."""

import json
import subprocess
import sys

import pandas as pd

from oymb.cli import main
from oymb.envs.tasks import TASKS
from oymb.training.episodes import COLUMNS

REQUIRED = ["task", "variant", "run", "episode", "steps", "success", "cumulative_successes",
            "epsilon", "lam", "nonzero_fraction", "loss"]


def test_help_lists_the_tasks():
    out = subprocess.run([sys.executable, "-m", "oymb", "train", "--help"], capture_output=True,
                         text=True, check=True).stdout
    for name in TASKS:
        assert name in out
    assert "--lam-limit" in out and "--out" in out


def test_a_command_that_trains_nothing_answers_without_importing_torch(tmp_path):
    """Help, a refused flag and reused results: none of them waits seconds for torch."""
    fast = ["train", "--task", "robo-easy", "--runs", "1", "--episodes", "1", "--out", str(tmp_path)]
    assert main(fast) == 0  # trained here, where torch is loaded anyway
    script = f"""import sys
from oymb.cli import main
for argv in (["train", "--help"], ["train", "--task", "robo-easy", "--lam", "x"], {fast!r}):
    try:
        print(main(argv))
    except SystemExit as e:
        print(e.code)
print("torch" in sys.modules)
"""
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True)
    assert done.stdout.splitlines()[-4:] == ["0", "2", "0", "False"], done.stdout + done.stderr
    assert "reused the results" in done.stderr


def test_train_writes_the_tidy_csv_and_provenance_json(tmp_path):
    out = tmp_path / "x"
    assert main(["train", "--task", "robo-easy", "--runs", "2", "--episodes", "4", "--out", str(out)]) == 0
    frame = pd.read_csv(out / "robo-easy.csv.gz")
    assert set(REQUIRED) <= set(frame.columns) and list(frame.columns) == COLUMNS
    assert len(frame) == 2 * 2 * 4
    assert set(frame.variant) == {"her", "oymb"} and set(frame.run) == {0, 1}
    assert frame.groupby(["variant", "run"]).episode.apply(list).map(lambda e: e == [0, 1, 2, 3]).all()
    running = frame.groupby(["variant", "run"]).success.cumsum()
    assert (running == frame.cumulative_successes).all()
    meta = json.loads((out / "robo-easy.json").read_text())
    assert meta["config"]["runs"] == 2 and meta["config"]["episodes"] == 4
    assert meta["config"]["lam"] == 0.25 and meta["config"]["delta"] == 1.0
    prov = meta["provenance"]
    assert prov["git_commit"] and prov["versions"]["torch"].startswith("2.13.0")
    assert {"platform", "cpus"} <= set(prov["machine"]) and meta["wall_time_s"] >= 0
