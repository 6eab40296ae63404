"""Studies on Ray: a study file, jobs split by runs, skipped when finished, retried when a
node dies, and refused with one line when the file is bad."""

import gzip
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import pandas as pd
import pytest

from oymb.config import TrainConfig
from oymb.result_files import csv_bytes
from oymb.study import LOCAL_ONLY, StudyError, arm_name, load_study, plan, run_study
from oymb.trainer import LockstepTrainer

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


def test_the_smoke_study_runs_on_embedded_ray_and_a_rerun_skips_finished_jobs(tmp_path):
    out = tmp_path / "s"
    command = [sys.executable, "-m", "oymb", "study", str(ROOT / "studies" / "smoke.toml"),
               "--out", str(out), "--chunk-runs", "3"]
    first = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert first.returncode == 0, first.stderr
    jobs = sorted(out.glob("jobs/*/*.csv.gz"))
    assert jobs
    before = {p: p.stat().st_mtime_ns for p in jobs}
    again = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0 and {p: p.stat().st_mtime_ns for p in jobs} == before
    for cell in load_study(ROOT / "studies" / "smoke.toml"):
        assert gunzipped(out / cell.name / f"{cell.name}.csv.gz") == csv_bytes(one_process(cell.config))


def test_a_study_survives_a_node_dying_mid_job_with_the_rows_of_one_process(tmp_path):
    import ray
    from ray.cluster_utils import Cluster

    assert all(os.environ[k] == v for k, v in LOCAL_ONLY.items())  # set by conftest
    path = study_file(tmp_path, '[cells.lander]\ntask = "lunarlander"\nruns = 4\nepisodes = 12\n')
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
    assert set(done) == {"lander"}
    assert gunzipped(tmp_path / "out" / "lander" / "lander.csv.gz") == csv_bytes(one_process(cell.config))


def test_run_study_refuses_a_bad_chunk_size(tmp_path):
    with pytest.raises(StudyError, match="--chunk-runs must be a positive integer, got 0"):
        run_study(ROOT / "studies" / "smoke.toml", tmp_path, chunk_runs=0)
