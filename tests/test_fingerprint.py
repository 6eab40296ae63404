"""Results are keyed by the code that trains them: editing analysis code keeps every result
and checkpoint usable and rebuilds only figures and tables (docs/design.md, "Checkpoints and
results")."""

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

from resume_helpers import CHECKPOINT, EVERY_TENTH_SECOND, TRAIN_ARGS

ROOT = Path(__file__).resolve().parents[1]
FAST = ["--task", "robo-easy", "--runs", "1", "--episodes", "3"]
HALF_DONE = TRAIN_ARGS  # the kill-and-resume tests' run


def package_copy(tmp_path: Path) -> Path:
    root = tmp_path / "copy"
    shutil.copytree(ROOT / "oymb", root / "oymb", ignore=shutil.ignore_patterns("__pycache__"))
    return root


def oymb(package_root: Path, *args: str, wait=True, cwd: Path):
    env = {**os.environ, "PYTHONPATH": str(package_root)}
    command = [sys.executable, "-m", "oymb", *args]
    if not wait:
        return subprocess.Popen(command, env=env, cwd=cwd, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
    return subprocess.run(command, env=env, cwd=cwd, capture_output=True, text=True, timeout=300)


def fingerprint(package_root: Path) -> str:
    env = {**os.environ, "PYTHONPATH": str(package_root)}
    script = "from oymb.experiments.provenance import code_fingerprint as f; print(f())"
    return subprocess.run([sys.executable, "-c", script], env=env, cwd=package_root,
                          capture_output=True, text=True, check=True).stdout


def edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new))


def test_analysis_edits_keep_results_and_checkpoints_and_training_edits_do_not(tmp_path):
    copy, out = package_copy(tmp_path), tmp_path / "out"
    assert oymb(copy, "train", *FAST, "--out", str(out), cwd=tmp_path).returncode == 0
    half = oymb(copy, "train", *HALF_DONE, *EVERY_TENTH_SECOND, "--out", str(out), wait=False, cwd=tmp_path)
    manifest = out / CHECKPOINT / "manifest.json"
    deadline = time.monotonic() + 120
    while not manifest.exists():
        assert half.poll() is None and time.monotonic() < deadline
        time.sleep(0.02)
    half.send_signal(signal.SIGKILL)
    half.wait()
    before = fingerprint(copy)
    edit(copy / "oymb" / "analysis" / "plots.py", 'ylabel="cumulative real-goal successes"',
         'ylabel="successes so far"')
    edit(copy / "oymb" / "cli.py", '"train HER and its samplers on one task"', '"train the variants"')
    edit(copy / "oymb" / "analysis" / "report.py", '"""A GitHub-flavoured Markdown table."""',
         '"""A Markdown table."""')
    assert fingerprint(copy) == before
    reused = oymb(copy, "train", *FAST, "--out", str(out), cwd=tmp_path)
    assert reused.returncode == 0 and "reused the results" in reused.stderr
    resumed = oymb(copy, "train", *HALF_DONE, "--out", str(out), cwd=tmp_path)
    assert resumed.returncode == 0 and "resuming from" in resumed.stderr, resumed.stderr
    edit(copy / "oymb" / "training" / "trainer.py", '"""The training loop:', '"""The training loop (edited):')
    assert fingerprint(copy) != before
    refused = oymb(copy, "train", *FAST, "--out", str(out), cwd=tmp_path)
    assert refused.returncode == 2 and "holds results of other training code;" in refused.stderr


def test_a_module_the_trainer_starts_importing_joins_the_fingerprint(tmp_path):
    copy = package_copy(tmp_path)
    before = fingerprint(copy)
    edit(copy / "oymb" / "analysis" / "plots.py", "VARIANT_LABELS", "VARIANT_NAMES")  # not training code yet
    assert fingerprint(copy) == before
    edit(copy / "oymb" / "training" / "trainer.py", "from oymb.core.agent import",
         "import oymb.analysis.plots  # noqa\nfrom oymb.core.agent import")
    assert fingerprint(copy) != before
