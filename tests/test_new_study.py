"""A study is one file: in a copy of the repository, a new exploratory study file, with no other file
changed, is trained, rendered, reported and checked by make and the committed-data test alone, and
every other target stays fresh."""

import os
import re
import subprocess
from pathlib import Path

import pandas as pd
import pytest

from oymb.experiments.studies import study_headers

ROOT = Path(__file__).resolve().parents[1]

NEW = """[study]
kind = "exploratory"
record = "data/new"

# A new exploratory study: two small cells of BitFlipping, one hypothesis, the standard analyses.

[defaults]
seed = 99000
runs = 2
episodes = 5

[cells.N-bitflip-8]
task = "bitflip-8"

[cells."N-bitflip-8-lam-0.5"]
task = "bitflip-8"
lam = 0.5
lam_limit = 0.5

[hypotheses.new]
family = "new"
text = "OYMB helps HER on 8-bit BitFlipping"
cells = ["N-bitflip-8", "N-bitflip-8-lam-0.5"]
compare = [["oymb", "her"]]
"""



def run(clone: Path, *command: str, env: dict) -> str:
    found = subprocess.run(command, cwd=clone, env=env, capture_output=True, text=True, timeout=900)
    assert found.returncode == 0, f"{' '.join(command)}:\n{found.stdout[-3000:]}\n{found.stderr[-3000:]}"
    return found.stdout


def git(clone: Path, *args: str) -> str:
    return subprocess.run(["git", *args], cwd=clone, capture_output=True, text=True, check=True).stdout


@pytest.fixture(scope="module")
def clone(tmp_path_factory) -> tuple[Path, dict]:
    """The committed repository cloned, sharing this checkout's virtual environment (its own code
    first on the path), with studies/new.toml added and committed: the one file changed."""
    clone = tmp_path_factory.mktemp("copy") / "repo"
    subprocess.run(["git", "clone", "--quiet", str(ROOT), str(clone)], check=True)
    (clone / ".venv").symlink_to(ROOT / ".venv")
    # the shared environment is installed: the clone's install files must not look newer than it,
    # or make would reinstall it, editable, from the clone
    for name in ("pyproject.toml", "environment.yml"):
        os.utime(clone / name, (0, 0))
    git(clone, "config", "user.email", "test@example.invalid")
    git(clone, "config", "user.name", "test")
    (clone / "studies" / "new.toml").write_text(NEW)
    git(clone, "add", "studies/new.toml")
    git(clone, "commit", "--quiet", "-m", "studies/new.toml")
    env = {**os.environ, "PYTHONPATH": str(clone), "CI": "true"}
    return clone, env


def test_make_trains_renders_and_reports_a_new_study_and_leaves_every_other_target_fresh(clone):
    clone, env = clone
    run(clone, "make", "new", "STUDY_ARGS=--chunk-runs 2", env=env)
    assert {"N-bitflip-8", "N-bitflip-8-lam-0.5"} <= {p.name for p in (clone / "data" / "new").iterdir()}
    assert (clone / "data" / "notebooks" / "new.ipynb").exists()
    judged = pd.read_csv(clone / "data" / "tables" / "new_hypotheses.csv")
    assert set(judged.cell) == {"N-bitflip-8", "N-bitflip-8-lam-0.5"} and set(judged.hypothesis) == {"new"}
    assert (clone / "data" / "figures" / "new_forest.png").exists()
    # its comparisons reached the findings, REPORT.md's tables and a page of its own
    findings = pd.read_csv(clone / "data" / "tables" / "findings.csv")
    assert {"new/N-bitflip-8:oymb/her", "new/N-bitflip-8-lam-0.5:oymb/her"} <= set(findings.key)
    assert (findings[findings.study == "new"].kind == "exploratory").all()
    assert (
        "new/N-bitflip-8:oymb/her" in (clone / "REPORT.md").read_text()
        or (findings[findings.study == "new"].verdict == "inconclusive").all()
    )  # REPORT lists decided leads only
    assert "new/N-bitflip-8:oymb/her" in (clone / "docs" / "studies" / "new.md").read_text()
    # committed as any study's data is, the committed-data test checks it with the others
    git(clone, "add", "-A")
    git(clone, "commit", "--quiet", "-m", "data: studies/new.toml's cells")
    committed = sorted(str(p.relative_to(clone)) for p in (clone / "tests").glob("test_committed*.py"))
    tested = run(
        clone,
        ".venv/bin/python",
        "-m",
        "pytest",
        "-q",
        "-p",
        "no:cacheprovider",
        "-k",
        "new",
        *committed,
        env=env,
    )
    assert re.search(r"\b[1-9]\d* passed", tested) and "failed" not in tested, tested
    # nothing else has anything to do: no training, no notebook, no findings
    targets = ["reproduce", *(h.target for h in study_headers(clone / "studies"))]  # "new" among them
    assert "new" in targets
    planned = run(clone, "make", "-n", *targets, env=env)
    recipes = [
        line
        for line in planned.splitlines()
        if "oymb study" in line or "papermill" in line or "oymb.analysis.findings" in line
    ]
    assert all("oymb study" in line for line in recipes), recipes  # a study target always asks its runner,
    # which finds every job done (a sub-make under -n still says what it would render)
    assert git(clone, "status", "--porcelain", "--untracked-files=no") == ""
