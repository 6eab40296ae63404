"""A study on a two-node Ray cluster (ray.cluster_utils.Cluster, loopback only): the worker node
removed partway into a job, the study finishes with the rows of one process, for a lockstep, an
SB3 and an rl-baselines3-zoo job."""

import os
import threading
import time

import pytest
from study_helpers import SB3_CELL, gunzipped, in_this_process, study_file

from oymb.experiments.result_files import csv_bytes
from oymb.experiments.study import LOCAL_ONLY, load_study, run_study

CLUSTER_STUDIES = {
    "lockstep": '[cells.lander]\ntask = "lunarlander"\nruns = 2\nepisodes = 12\n',
    "sb3": SB3_CELL.replace("cells.s", "cells.lander") + 'n_envs = 2\nruns = 1\ntimesteps = 1500\n'
           'algo_kwargs = { learning_starts = 50, batch_size = 16, buffer_size = 2000 }\n',
    "zoo": '[cells.lander]\nrunner = "zoo"\nzoo = "tqc"\nenv = "FetchReach-v4"\nvariants = ["her"]\n'
           'timesteps = 300\neval_freq = 150\neval_episodes = 2\nhyperparams = { learning_starts = 100 }\n',
}


@pytest.fixture(scope="module")
def cluster():
    """The cluster's head node, without CPUs, for both cases: each adds its own worker node."""
    from ray.cluster_utils import Cluster

    assert all(os.environ[k] == v for k, v in LOCAL_ONLY.items())  # set by conftest
    head = Cluster(initialize_head=True, head_node_args={"num_cpus": 0})
    yield head
    head.shutdown()


@pytest.mark.parametrize("kind", CLUSTER_STUDIES)
def test_a_study_survives_a_node_dying_mid_job_with_the_rows_of_one_process(tmp_path, kind, cluster):
    import ray

    path = study_file(tmp_path, CLUSTER_STUDIES[kind])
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
        worker = cluster.add_node(num_cpus=1)
        runner.join(timeout=600)
        assert not runner.is_alive() and not failed, failed
    finally:
        ray.shutdown()
        cluster.remove_node(worker)  # the next case starts with no worker node
    (cell,) = load_study(path)
    assert set(done) == {"lander"} and cell.runner == kind
    assert gunzipped(tmp_path / "out" / "lander" / "lander.csv.gz") == csv_bytes(in_this_process(cell))
