"""The Makefile decides by content what to rebuild (docs/design.md, "Make and results").

Each test runs the real Makefile in a temporary copy of the sources, on the smoke pipeline's
root, with papermill replaced by a stand-in that writes every file a job declares (so nothing
trains) and logs which job it ran.
"""

import hashlib
import os
import random
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from oymb.experiments import freshness

REPO = Path(__file__).resolve().parents[1]
ROOT = "build/smoke"
TASKS = ["lunarlander", "mountaincar", "robo-easy", "robo-medium", "robo-hard"]
ALL_JOBS = {*(f"task-{t}" for t in TASKS), "figure1", "robo", "report", "sb3"}
STAND_IN = """\
import json, sys
from pathlib import Path

out = Path(sys.argv[2])
spec = json.loads((out.parent.parent / ".make" / f"{out.stem}.stale").read_text())
with open("papermill.log", "a") as log:
    log.write(out.stem + "\\n")
for path in spec["outputs"]:
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(" ".join(sys.argv[1:]) + "\\n")
"""


class Copy:
    """A copy of the Makefile and the sources it hashes, and the make that runs there."""

    def __init__(self, where: Path, of: "Copy | None" = None):
        """The repository's sources copied to ``where``; or, with ``of``, that copy as it is now,
        file times kept (make's stamps with them)."""
        self.dir = where
        if of is not None:
            shutil.copytree(of.dir, where, symlinks=True, dirs_exist_ok=True)
            return
        for name in ("oymb", "notebooks"):
            shutil.copytree(REPO / name, where / name, ignore=shutil.ignore_patterns("__pycache__"))
        for name in ("Makefile", "pyproject.toml"):
            shutil.copy(REPO / name, where / name)
        (where / "papermill.py").write_text(STAND_IN)
        (where / "venv").mkdir()
        (where / "venv" / ".installed").touch()  # newer than pyproject.toml: no install

    def run(self, *args: str) -> str:
        """make's output (papermill is the stand-in; the venv counts as installed)."""
        done = subprocess.run(
            ["make", "--no-print-directory", f"VENV={self.dir / 'venv'}", f"PYTHON={sys.executable}",
             f"PAPERMILL={sys.executable} papermill.py", "SMOKE_SB3_AFTER=", *args, f"{ROOT}/all"],
            cwd=self.dir, capture_output=True, text=True, env={**os.environ, "MAKEFLAGS": ""})
        assert done.returncode == 0, done.stdout + done.stderr
        return done.stdout

    def make(self, *args: str) -> tuple[str, set[str]]:
        """What make said (its output but the commands it echoed) and the jobs it ran."""
        said = [line for line in self.run(*args).splitlines(keepends=True)
                if not line.startswith(("mkdir -p ", sys.executable))]
        log = self.dir / "papermill.log"
        ran = set(log.read_text().split()) if log.exists() else set()
        log.unlink(missing_ok=True)
        return "".join(said), ran

    def files(self) -> dict[str, str]:
        """Every file's SHA-256 but the stamps (ignored by git) and the venv's (its bytecode
        cache), by path."""
        return {p.relative_to(self.dir).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
                for p in self.dir.rglob("*")
                if p.is_file() and p.suffix != ".stale" and self.dir / "venv" not in p.parents}


@pytest.fixture(scope="module")
def built_once(tmp_path_factory) -> Copy:
    """The smoke root built once from a fresh copy: every job runs, and the second make does
    nothing and says nothing. Each test changes a copy of it (``built``), not this one."""
    copy = Copy(tmp_path_factory.mktemp("built"))
    out, ran = copy.make()
    assert ran == ALL_JOBS, out
    assert copy.make() == ("", set())  # the second make does nothing and says nothing
    return copy


@pytest.fixture
def built(built_once, tmp_path) -> Copy:
    """A copy of the built smoke root, as make left it (its file times and stamps too): a make
    there does nothing until the test changes something."""
    return Copy(tmp_path, of=built_once)


def results(copy: Copy) -> Path:
    return copy.dir / ROOT / "results"


def test_a_removed_task_retrains_alone_and_the_report_follows(built):
    for suffix in (".csv.gz", ".json"):
        (results(built) / f"mountaincar{suffix}").unlink()
    out, ran = built.make()
    assert ran == {"task-mountaincar", "report"}
    assert out == f"{ROOT}/results/mountaincar.csv.gz: missing; rebuilding task-mountaincar\n"
    assert built.make() == ("", set())


def test_removed_results_retrain_every_job_that_writes_them(built):
    shutil.rmtree(results(built))
    _, ran = built.make()
    assert ran == ALL_JOBS - {"robo", "sb3"}  # robo writes no results and reads none; sb3 writes a study
    shutil.rmtree(built.dir / ROOT / "study" / "S-sb3-bitflip-4")
    _, ran = built.make()
    assert ran == {"sb3"}  # its study's cell, rebuilt by the notebook that trains and renders it


def test_a_damaged_csv_is_named_in_one_line_and_only_its_task_rebuilds(built):
    csv = results(built) / "robo-hard.csv.gz"
    data = bytearray(csv.read_bytes())
    data[3] ^= 1
    csv.write_bytes(bytes(data))
    out, ran = built.make()
    assert out.splitlines() == [
        f"{ROOT}/results/robo-hard.csv.gz: its SHA-256 does not match the one recorded in "
        f"{ROOT}/.make/task-robo-hard.json (edited or damaged); rebuilding task-robo-hard"]
    assert ran == {"task-robo-hard", "report"}


def test_a_fresh_clone_runs_nothing_whatever_the_file_times(built):
    before = built.files()
    stamps = list(built.dir.rglob("*.stale"))
    for stamp in stamps:
        stamp.unlink()  # git ignores them: a clone has none
    clock = random.Random(0)
    for path in built.dir.rglob("*"):  # a clone's file times: any order
        os.utime(path, (t := 1.7e9 + clock.uniform(0, 100), t))
    for path in (built.dir / "oymb").rglob("*.py"):  # sources newer than every output
        os.utime(path, (2e9, 2e9))
    os.utime(built.dir / "venv" / ".installed", (3e9, 3e9))  # installed after the clone
    out = built.run("-n")
    assert "papermill" not in out and "freshness.py check" in out
    assert built.make() == ("", set())
    assert built.files() == before
    assert len(list(built.dir.rglob("*.stale"))) == len(stamps)


def test_training_code_or_parameters_make_results_stale(built):
    with open(built.dir / "oymb" / "training" / "trainer.py", "a") as f:
        f.write("# another training code\n")
    out = built.run("-n")
    assert "task-lunarlander: build/code/lockstep-paper.txt changed since it was made; rebuilding" in out
    ran = {line.split()[3].split("/")[-1].removesuffix(".ipynb")
           for line in out.splitlines() if "papermill.py" in line}
    assert ran == {*(f"task-{t}" for t in TASKS), "figure1", "report"}
    trainer = Path("oymb", "training", "trainer.py")
    (built.dir / trainer).write_text((REPO / trainer).read_text())
    out, ran = built.make("SMOKE_TASK_ARGS=-p runs 3 -p episodes 3")
    assert ran == {*(f"task-{t}" for t in TASKS), "report"}
    assert "task-robo-easy: made with other parameters" in out


def test_a_job_that_does_not_write_what_it_declares_fails(tmp_path):
    stamp = tmp_path / ".make" / "job.stale"
    assert freshness.check(stamp, [], [str(tmp_path / "out.csv")], ["-p", "x", "1"]).startswith(
        "job: no record of what made it")
    assert stamp.stat().st_mtime > 0  # to run
    with pytest.raises(ValueError, match="job did not write .*out.csv"):
        freshness.record(stamp)
    (tmp_path / "out.csv").write_text("a\n")
    freshness.record(stamp)
    assert freshness.check(stamp, [], [str(tmp_path / "out.csv")], ["-p", "x", "1"]) is None
    assert stamp.stat().st_mtime == 0  # current


def test_touching_plots_reruns_only_the_notebooks_that_draw(built):
    plots = built.dir / "oymb" / "analysis" / "plots.py"
    plots.write_text(plots.read_text().replace('ylabel="cumulative real-goal successes"', 'ylabel="so far"'))
    said, ran = built.make()
    assert ran == {"figure1", "robo", "report", "sb3"}, said  # sb3's figure takes its colours


def test_adding_a_sampler_reruns_nothing_and_changing_oymbs_reruns_what_trains_it(built):
    samplers = built.dir / "oymb" / "core" / "samplers"
    (samplers / "oymb_twice.py").write_text(
        (samplers / "oymb.py").read_text().replace("class OYMBSampler", "class OYMBTwiceSampler"))
    registry = built.dir / "oymb" / "core" / "variants.py"
    entry = '    Variant("oymb-twice", "again", "oymb.core.samplers.oymb_twice:OYMBTwiceSampler"),\n'
    registry.write_text(registry.read_text().replace(")\nDEFAULT_VARIANTS", entry + ")\nDEFAULT_VARIANTS", 1))
    said, ran = built.make()
    assert ran == set(), said
    oymb = samplers / "oymb.py"
    oymb.write_text(oymb.read_text() + "# another OYMB\n")
    said, ran = built.make()
    assert ran == {*(f"task-{t}" for t in TASKS), "figure1", "report"}, said
