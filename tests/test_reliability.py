"""Checkpoints, resume after a kill, atomic results and input validation (issue: reliability)."""

import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from resume_helpers import checkpoint_files, kill_after, run_cli

from oymb.cli import main
from oymb.experiments.run import train
from oymb.training.config import TrainConfig


@pytest.fixture(scope="module")
def uninterrupted(uninterrupted_run, tmp_path_factory) -> Path:
    """A copy of the session's uninterrupted run, which test_finished_results... runs again in."""
    out = tmp_path_factory.mktemp("uninterrupted") / "out"
    shutil.copytree(uninterrupted_run, out)
    return out


@pytest.mark.parametrize("checkpoints", [1, 4, 10], ids=["early", "mid", "late"])
def test_sigkill_then_resume_gives_the_same_bytes(tmp_path, uninterrupted, checkpoints):
    assert kill_after(tmp_path, checkpoints, signal.SIGKILL) == -signal.SIGKILL
    assert not (tmp_path / "robo-medium.csv.gz").exists()  # no result passes for a finished one
    assert checkpoint_files(tmp_path) >= 1
    assert run_cli(tmp_path).returncode == 0
    expected = uninterrupted / "robo-medium.csv.gz"
    assert (tmp_path / "robo-medium.csv.gz").read_bytes() == expected.read_bytes()
    ours = json.loads((tmp_path / "robo-medium.json").read_text())
    theirs = json.loads((uninterrupted / "robo-medium.json").read_text())
    assert ours["config"] == theirs["config"] and ours["agent_steps"] == theirs["agent_steps"]
    assert not (tmp_path / ".robo-medium.checkpoint").exists()  # removed once complete


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_sigint_and_sigterm_checkpoint_then_resume(tmp_path, uninterrupted, sig):
    assert kill_after(tmp_path, 2, sig) == 128 + sig
    assert run_cli(tmp_path).returncode == 0
    expected = (uninterrupted / "robo-medium.csv.gz").read_bytes()
    assert (tmp_path / "robo-medium.csv.gz").read_bytes() == expected


def test_a_checkpoint_from_another_config_is_refused(tmp_path):
    assert kill_after(tmp_path, 1, signal.SIGKILL) == -signal.SIGKILL
    result = run_cli(tmp_path, "--seed", "3")
    assert result.returncode == 2
    assert "different config or code version" in result.stderr
    assert checkpoint_files(tmp_path) >= 1  # kept


def test_finished_results_are_reused_and_never_overwritten_by_another_config(tmp_path, uninterrupted):
    before = (uninterrupted / "robo-medium.csv.gz").stat().st_mtime_ns
    assert run_cli(uninterrupted).returncode == 0  # the same job: nothing to do
    result = run_cli(uninterrupted, "--lam", "0.5", "--lam-limit", "0.5")
    assert result.returncode == 2 and "holds results of other settings;" in result.stderr
    assert (uninterrupted / "robo-medium.csv.gz").stat().st_mtime_ns == before


BAD_INPUTS = [
    (["--task", "lunar"], "invalid choice: 'lunar'"),
    (["--task", "robo-easy", "--episodes", "0"], "'0' must be a positive integer"),
    (["--task", "robo-easy", "--runs", "-2"], "'-2' must be a positive integer"),
    (["--task", "robo-easy", "--episodes", "many"], "'many' is not an integer"),
    (["--task", "robo-easy", "--lam", "abc"], "'abc' is not a number"),
    (["--task", "robo-easy", "--lam", "1.5"], "lam must lie in [0, 1], got 1.5"),
    (["--task", "robo-easy", "--lam", "-0.1"], "lam must lie in [0, 1], got -0.1"),
    (["--task", "robo-easy", "--delta", "0"], "delta must be > 0, got 0.0"),
    (["--task", "robo-easy", "--delta", "-1"], "delta must be > 0, got -1.0"),
    (["--task", "lunarlander", "--lam-limit", "0.9"], "lam_limit 0.9 is on the wrong side"),
    (["--task", "robo-easy", "--delta", "1.1", "--lam-limit", "0.1"], "wrong side"),
    (["--task", "robo-easy", "--capacity", "400", "--batch-size", "500"],
     "batch_size 500 is larger than the memory capacity 400"),
    (["--task", "robo-easy", "--capacity", "100"], "capacity 100 is too small; need at least 300"),
    (["--task", "robo-easy", "--epsilon-horizon", "0"], "epsilon_horizon must lie in (0, 1], got 0.0"),
    (["--task", "robo-easy", "--epsilon-horizon", "1.5"], "epsilon_horizon must lie in (0, 1], got 1.5"),
    (["--task", "robo-easy", "--first-run", "-1"], "'-1' must be a non-negative integer"),
]


@pytest.fixture
def results_dir(tmp_path) -> Path:
    """An --out that already holds results, which bad input must not touch."""
    out = tmp_path / "results"
    out.mkdir()
    (out / "robo-easy.csv.gz").write_text("precious\n")
    (out / "robo-easy.json").write_text("{}\n")
    return out


def snapshot(folder: Path) -> dict:
    return {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in folder.iterdir()}


@pytest.mark.parametrize("args,message", BAD_INPUTS, ids=[" ".join(a) for a, _ in BAD_INPUTS])
def test_bad_input_is_one_clear_line_and_touches_nothing(args, message, results_dir, capsys):
    before = snapshot(results_dir)
    with pytest.raises(SystemExit) as exit_:
        main(["train", *args, "--out", str(results_dir)])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err and "Traceback" not in err
    assert snapshot(results_dir) == before


def test_unwritable_out_is_refused(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    with pytest.raises(SystemExit) as exit_:
        main(["train", "--task", "robo-easy", "--out", str(blocker / "sub")])
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and err.count("\n") == 1 and "is not a writable directory" in err
    assert blocker.read_text() == "not a folder"


def test_a_real_process_exits_2_with_one_line(tmp_path):
    result = subprocess.run([sys.executable, "-m", "oymb", "train", "--task", "robo-easy",
                             "--lam", "2", "--out", str(tmp_path)], capture_output=True, text=True)
    assert result.returncode == 2
    assert result.stderr.strip().count("\n") == 0 and "lam must lie in [0, 1], got 2.0" in result.stderr
    assert list(tmp_path.iterdir()) == []


def test_atomic_write_leaves_the_old_file_when_interrupted(tmp_path, monkeypatch):
    from oymb.experiments import result_files as results

    target = tmp_path / "r.csv"
    target.write_text("complete\n")

    def crash(*_):
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "replace", crash)
    with pytest.raises(KeyboardInterrupt):
        results.atomic_write_text(target, "half")
    assert target.read_text() == "complete\n"
    assert [p.name for p in tmp_path.iterdir()] == ["r.csv"]


def test_training_without_a_bar_says_how_it_ended_and_when_it_reused_results(tmp_path, capsys):
    config = TrainConfig("robo-easy", runs=1, episodes=2)
    train(config, tmp_path, progress=False)
    assert "robo-easy: 4/4 episodes" in capsys.readouterr().err
    train(config, tmp_path, progress=False)
    assert f"robo-easy: reused the results in {tmp_path}" in capsys.readouterr().err
