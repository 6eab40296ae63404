"""The float kernels (oymb/kernels.py): pinned before torch and numpy load in every process that
imports oymb, recorded in every result, and part of a result's identity, so a result made on
native kernels is never taken for a pinned one."""

import gzip
import json
import os
import subprocess
import sys

import pytest

from oymb.experiments.jobs import identity, same_job
from oymb.kernels import PINNED
from oymb.training.config import TrainConfig

CLEAN = {k: v for k, v in os.environ.items() if k not in PINNED and k != "OYMB_KERNELS"}


def python(code: str, **env: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env={**CLEAN, **env})


def test_import_oymb_pins_the_kernels_before_torch_and_numpy_load():
    done = python("import json, os, oymb, torch\n"
                  "from oymb.kernels import kernel_settings\n"
                  "print(json.dumps([kernel_settings(), torch.backends.cpu.get_cpu_capability()]))")
    assert done.returncode == 0, done.stderr
    settings, capability = json.loads(done.stdout)
    assert settings == {"mode": "pinned", **PINNED}
    assert capability in ("AVX2", "DEFAULT")  # AVX2 where the CPU has it, never AVX512


def test_a_library_loaded_before_oymb_without_the_settings_is_recorded():
    done = python("import numpy, oymb, json\nfrom oymb.kernels import kernel_settings\n"
                  "print(json.dumps(kernel_settings()))")
    assert json.loads(done.stdout)["loaded_before_pinning"] == ["numpy"]
    pinned = python("import numpy, oymb, json\nfrom oymb.kernels import kernel_settings\n"
                    "print(json.dumps(kernel_settings()))", **PINNED)  # as make and Ray start them
    assert "loaded_before_pinning" not in json.loads(pinned.stdout)


def test_native_kernels_are_a_setting_a_result_records_and_is_never_taken_for_pinned(tmp_path):
    out = tmp_path / "native"
    done = subprocess.run([sys.executable, "-m", "oymb", "train", "--task", "robo-easy", "--runs", "1",
                           "--episodes", "2", "--out", str(out)], capture_output=True, text=True,
                          env={**CLEAN, "OYMB_KERNELS": "native"})
    assert done.returncode == 0, done.stderr
    made = json.loads((out / "robo-easy.json").read_text())
    assert made["kernels"] == {"mode": "native", **dict.fromkeys(PINNED)}
    cpu = made["provenance"]["machine"]["cpu"]
    assert cpu["model"] and "sse2" in cpu["isa"] and cpu["torch_capability"]
    config = TrainConfig("robo-easy", runs=1, episodes=2).resolve()
    assert identity(config)["kernels"]["mode"] == "pinned"
    assert same_job(out / "robo-easy.json", config) is False


def test_an_unknown_mode_is_refused_in_one_line():
    done = python("import oymb", OYMB_KERNELS="fast")
    assert done.returncode != 0
    last = done.stderr.strip().splitlines()[-1]
    assert last == "ValueError: OYMB_KERNELS='fast': expected one of pinned, native"


@pytest.mark.parametrize("mode", ["pinned", "native"])
def test_make_starts_every_process_on_the_kernels_of_its_mode(tmp_path, mode):
    from pathlib import Path

    made = tmp_path / "kernels.mk"
    root = Path(__file__).resolve().parents[1]
    subprocess.run([sys.executable, str(root / "oymb" / "kernels.py"), str(made)], check=True,
                   env={**CLEAN, "OYMB_KERNELS": mode})
    lines = made.read_text().splitlines()
    assert lines[0] == f"export OYMB_KERNELS := {mode}"
    assert lines[1:] == ([f"export {k} := {v}" for k, v in PINNED.items()] if mode == "pinned" else [])


OUTER = {"ATEN_CPU_CAPABILITY": "default", "MKL_CBWR": "AUTO", "ONEDNN_MAX_CPU_ISA": "SSE41"}
"""Other kernel settings a user's shell may hold: each changes a native job's bytes here."""
SMALL = ("robo-easy", 3, 4)
"""task, runs, episodes: a job whose bytes follow the kernels (native ones differ: the test below),
and the lockstep cell tests/test_study_embedded.py trains on the embedded Ray under OUTER."""


def cli_csv(out, **env: str) -> bytes:
    task, runs, episodes = SMALL
    done = subprocess.run([sys.executable, "-m", "oymb", "train", "--task", task, "--runs", str(runs),
                           "--episodes", str(episodes), "--out", str(out)],
                          capture_output=True, text=True, env={**CLEAN, **env})
    assert done.returncode == 0, done.stderr
    return gzip.decompress((out / f"{task}.csv.gz").read_bytes())


def test_kernel_settings_in_the_outer_environment_change_no_byte_of_a_job(tmp_path):
    """In the CLI and in a notebook job: a pinned job's CSV is this process's (pinned) bytes
    whatever the shell says, where native kernels would differ. (A study job on the embedded Ray
    under the same shell: tests/test_study_embedded.py, whose lockstep cell is this job.)"""
    from study_helpers import ROOT, one_process

    from oymb.experiments.result_files import csv_bytes

    task, runs, episodes = SMALL
    config = TrainConfig(task, runs=runs, episodes=episodes).resolve()
    pinned = csv_bytes(one_process(config))
    assert cli_csv(tmp_path / "native", OYMB_KERNELS="native", **OUTER) != pinned  # they matter
    assert cli_csv(tmp_path / "cli", **OUTER) == pinned

    notebook = subprocess.run([sys.executable, "-m", "papermill", "--no-progress-bar", "-k", "python3",
                               str(ROOT / "notebooks" / "task.ipynb"), str(tmp_path / "task.ipynb"),
                               "-p", "task", task, "-p", "runs", str(runs), "-p", "episodes",
                               str(episodes), "-p", "root", str(tmp_path / "nb")],
                              capture_output=True, text=True, env={**CLEAN, **OUTER}, timeout=600)
    assert notebook.returncode == 0, notebook.stderr
    assert gzip.decompress((tmp_path / "nb" / "results" / f"{task}.csv.gz").read_bytes()) == pinned
    made = json.loads((tmp_path / "nb" / "results" / f"{task}.json").read_text())
    assert made["kernels"] == {"mode": "pinned", **PINNED}
