"""A study of lockstep and Stable-Baselines3 cells on the embedded Ray: every cell written, a
second run does nothing, and the rows are those of the same runs made in one process (and, for
SB3, made with SB3 directly). make smoke runs studies/smoke.toml the same way; this study is the
smallest that still has every part: runs split into jobs, a HER arm shared by two cells, and
one job per SB3 run."""

import hashlib
import json
import os
import subprocess
import sys

import pandas as pd
import pytest
from study_helpers import SB3_CELL, gunzipped, in_this_process, sb3_by_hand, study_file

from oymb.experiments.result_files import csv_bytes, read_diagnostics
from oymb.experiments.study import load_study

STUDY = (
    '[cells.easy]\ntask = "robo-easy"\nruns = 3\nepisodes = 4\n'
    # the same seeds at another lambda: its HER runs are two of easy's, trained once
    '[cells.easy-lam-half]\ntask = "robo-easy"\nruns = 2\nepisodes = 4\nlam = 0.5\nlam_limit = 0.5\n'
    + SB3_CELL.replace("cells.s", "cells.bitflip") + 'n_envs = 2\nruns = 2\ntimesteps = 300\n'
    'algo_kwargs = { learning_starts = 50, batch_size = 16, buffer_size = 1000, '
    'policy_kwargs = { net_arch = [32] } }\n'
)


def test_a_study_runs_lockstep_and_sb3_cells_on_embedded_ray_and_a_rerun_does_nothing(tmp_path):
    """Run from a shell holding other kernel settings than the pinned ones (test_kernels' OUTER,
    under which native kernels change the easy cell's bytes): each cell still gives the rows
    this (pinned) process makes."""
    from test_kernels import CLEAN, OUTER, SMALL

    assert SMALL == ("robo-easy", 3, 4)  # the easy cell, whose native bytes test_kernels shows differ
    path, out = study_file(tmp_path, STUDY), tmp_path / "s"
    command = [sys.executable, "-m", "oymb", "study", str(path), "--out", str(out), "--chunk-runs", "2"]
    first = subprocess.run(command, capture_output=True, text=True, timeout=600, env={**CLEAN, **OUTER})
    assert first.returncode == 0, first.stderr
    jobs = sorted(p for p in out.glob("jobs/*/*.csv.gz") if ".diagnostics" not in p.name)
    assert jobs and all(p.with_name(p.name.replace(".csv", ".diagnostics.csv")).exists() for p in jobs)
    def written():  # every file but the lock, which each run takes
        return {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.name != ".study.lock"}

    before = written()
    again = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0 and written() == before
    cells = load_study(path)
    assert [cell.runner for cell in cells] == ["lockstep", "lockstep", "sb3"]
    # easy's two chunks per variant, one oymb job at lambda 0.5 (HER shared), one job per SB3 run
    assert sorted(p.name for p in out.glob("jobs/robo-easy-*/runs-????-????.csv.gz")) == [
        "runs-0000-0001.csv.gz"] * 3 + ["runs-0002-0002.csv.gz"] * 2
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    for cell in cells:
        assert gunzipped(out / cell.name / f"{cell.name}.csv.gz") == csv_bytes(in_this_process(cell))
        made = json.loads((out / cell.name / f"{cell.name}.json").read_text())
        assert made["study_file"]["sha256"] == digest  # the study file each result came from
    (sb3,) = (cell for cell in cells if cell.runner == "sb3")
    rows = pd.read_csv(out / sb3.name / f"{sb3.name}.csv.gz")
    assert len(list(out.glob("jobs/DQN-*/runs-????-????.csv.gz"))) == 2 * sb3.config.runs  # one job per run
    for cell in cells:  # each cell's diagnostics, its jobs' together, verified with its rows
        folder = out / cell.name
        side = read_diagnostics(folder / f"{cell.name}.csv.gz", folder / f"{cell.name}.json")
        assert side is not None and set(side.variant) == set(cell.config.variants)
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


CONNECT = """
import os, sys
if sys.argv[1] == "ray-first":
    import ray
from oymb.experiments.study import connect
connect(None)
import ray
from ray._private.worker import global_worker
print(sorted({n["NodeManagerAddress"] for n in ray.nodes()}), global_worker.node.gcs_address)
ray.shutdown()
"""


@pytest.mark.parametrize("order", ["oymb-first", "ray-first"])
def test_the_embedded_ray_listens_on_loopback_only_whatever_the_environment_says(order):
    outer = {k: v for k, v in os.environ.items()
             if k not in ("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "RAY_ADDRESS")}
    done = subprocess.run([sys.executable, "-c", CONNECT, order], capture_output=True, text=True,
                          timeout=300, env=outer)
    assert done.returncode == 0, done.stderr
    nodes, gcs = done.stdout.strip().rsplit(" ", 1)
    assert nodes == "['127.0.0.1']" and gcs.startswith("127.0.0.1:"), done.stdout
