"""Checkpoints hold data only, are verified before use, have one writer, and lose nothing
when a write fails (README, "Resuming")."""

import errno
import gzip
import hashlib
import json
import pickle
import shutil
import signal
import time
from pathlib import Path

import pandas as pd
import pytest
from resume_helpers import CHECKPOINT, kill_after, run_cli, running

from oymb.analysis.report import load_results
from oymb.experiments import result_files
from oymb.experiments.result_files import ResultError
from oymb.experiments.run import JobError, train
from oymb.training.config import TrainConfig


@pytest.fixture(scope="module")
def uninterrupted(uninterrupted_run) -> bytes:
    return (uninterrupted_run / "robo-medium.csv.gz").read_bytes()


@pytest.fixture(scope="module")
def killed(tmp_path_factory) -> Path:
    """A real run's folder, SIGKILLed with a chain of at least four checkpoint files."""
    out = tmp_path_factory.mktemp("killed")
    assert kill_after(out, 4, signal.SIGKILL) == -signal.SIGKILL
    return out


def manifest(out: Path) -> dict:
    return json.loads((out / CHECKPOINT / "manifest.json").read_text())


def damaged(killed: Path, tmp_path: Path, damage) -> Path:
    out = tmp_path / "out"
    shutil.copytree(killed, out)
    damage(out, manifest(out)["files"])
    return out


def truncate(out, files):
    path = out / CHECKPOINT / files[-1]["name"]
    path.write_bytes(path.read_bytes()[: files[-1]["size"] // 2])


def flip_a_byte(out, files):
    path = out / CHECKPOINT / files[-1]["name"]
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))


def remove_a_middle_file(out, files):
    (out / CHECKPOINT / files[len(files) // 2]["name"]).unlink()


def name_a_file_that_is_not_there(out, files):
    listed = manifest(out)
    listed["files"].append({**files[-1], "name": "state-99999-0.npz"})
    (out / CHECKPOINT / "manifest.json").write_text(json.dumps(listed))


DAMAGES = [truncate, flip_a_byte, remove_a_middle_file, name_a_file_that_is_not_there]


@pytest.mark.parametrize("damage", DAMAGES)
def test_a_damaged_chain_resumes_from_the_last_good_checkpoint_to_the_same_result(
        killed, tmp_path, uninterrupted, damage):
    out = damaged(killed, tmp_path, damage)
    result = run_cli(out)
    assert result.returncode == 0, result.stderr
    assert "Traceback" not in result.stderr
    said = [line for line in result.stderr.splitlines() if "resuming from the checkpoint before it" in line]
    assert len(said) == 1 and CHECKPOINT in said[0] and "episodes done" in said[0]
    assert (out / "robo-medium.csv.gz").read_bytes() == uninterrupted


def damage_the_first_file(out, files):
    path = out / CHECKPOINT / files[0]["name"]
    path.write_bytes(path.read_bytes()[:100])


def test_a_chain_with_no_verified_checkpoint_stops_with_one_line_then_starts_over_when_asked(
        killed, tmp_path, uninterrupted):
    out = damaged(killed, tmp_path, damage_the_first_file)
    result = run_cli(out)
    assert result.returncode == 2 and result.stderr.count("\n") == 1 and "Traceback" not in result.stderr
    assert "no checkpoint" in result.stderr and "verifies" in result.stderr
    assert "--replace-stale" in result.stderr
    assert not (out / "robo-medium.csv.gz").exists()
    again = run_cli(out, "--replace-stale")
    assert again.returncode == 0 and (out / "robo-medium.csv.gz").read_bytes() == uninterrupted


class Planted:
    """A pickle whose loading creates a marker file."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return (Path.touch, (self.marker,))


@pytest.mark.parametrize("fix_the_manifest", [False, True], ids=["as-is", "manifest-updated"])
def test_a_planted_pickle_is_refused_and_never_loaded(killed, tmp_path, fix_the_manifest):
    marker = tmp_path / "marker"
    out = tmp_path / "out"
    shutil.copytree(killed, out)
    listed = manifest(out)
    planted = pickle.dumps({"trainer": Planted(marker)})
    (out / CHECKPOINT / listed["files"][0]["name"]).write_bytes(planted)
    if fix_the_manifest:  # as a deliberate attacker would
        listed["files"][0].update(size=len(planted), sha256=hashlib.sha256(planted).hexdigest())
        (out / CHECKPOINT / "manifest.json").write_text(json.dumps(listed))
    result = run_cli(out)
    assert result.returncode == 2 and result.stderr.count("\n") == 1 and "Traceback" not in result.stderr
    assert not marker.exists()
    assert run_cli(out, "--replace-stale").returncode == 0
    assert not marker.exists()


def test_a_second_trainer_on_the_same_out_exits_2_and_the_first_finishes(tmp_path, uninterrupted):
    first = running(tmp_path, 1)
    first.send_signal(signal.SIGSTOP)  # paused with the lock held, so it cannot finish first
    try:
        started = time.monotonic()
        second = run_cli(tmp_path)
    finally:
        first.send_signal(signal.SIGCONT)
    assert time.monotonic() - started < 20
    assert second.returncode == 2 and second.stderr.count("\n") == 1
    assert str(tmp_path) in second.stderr and f"process {first.pid}" in second.stderr
    assert first.wait(timeout=300) == 0
    assert (tmp_path / "robo-medium.csv.gz").read_bytes() == uninterrupted


def test_a_killed_trainers_lock_does_not_block_the_next(tmp_path, uninterrupted):
    assert kill_after(tmp_path, 1, signal.SIGKILL) == -signal.SIGKILL
    result = run_cli(tmp_path)
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "robo-medium.csv.gz").read_bytes() == uninterrupted


def failing_fsync(monkeypatch, allowed: int):
    """Let ``allowed`` file writes through, then fail every one with ENOSPC."""
    calls = {"n": 0}
    real = result_files.os.fsync

    def fsync(fd):
        calls["n"] += 1
        if calls["n"] > allowed:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(fd)

    monkeypatch.setattr(result_files.os, "fsync", fsync)


def failing_write(monkeypatch, name: str) -> None:
    """Every atomic write of a file called ``name`` fails as a full disk does."""
    real = result_files.atomic_write_bytes

    def failing(path, data):
        if Path(path).name == name:
            raise ResultError(f"could not write {path}: No space left on device")
        return real(path, data)

    monkeypatch.setattr(result_files, "atomic_write_bytes", failing)


def never_retrains(monkeypatch) -> None:
    """A test fails if the trainer runs."""
    import oymb.training.trainer

    monkeypatch.setattr(oymb.training.trainer.LockstepTrainer, "run", lambda *a: pytest.fail("retrained"))


CONFIG = TrainConfig("robo-easy", runs=1, episodes=6)


@pytest.fixture(scope="module")
def expected(tmp_path_factory) -> bytes:
    out = tmp_path_factory.mktemp("expected")
    train(CONFIG, out, progress=False)
    return (out / "robo-easy.csv.gz").read_bytes()


def finished_neighbour(out: Path) -> dict:
    """Another task's finished result in the same folder, which nothing may touch."""
    train(TrainConfig("robo-medium", runs=1, episodes=2), out, progress=False)
    return {p.name: p.read_bytes() for p in out.glob("robo-medium.*")}


def test_a_failed_checkpoint_write_keeps_the_previous_checkpoint_and_results(tmp_path, monkeypatch, expected):
    neighbour = finished_neighbour(tmp_path)
    failing_fsync(monkeypatch, allowed=2)  # the first checkpoint (state file, manifest) is written
    with pytest.raises(JobError) as error:
        train(CONFIG, tmp_path, progress=False, checkpoint_every=0)
    message = str(error.value)
    assert "\n" not in message and "No space left on device" in message
    assert ".robo-easy.checkpoint" in message
    monkeypatch.undo()
    assert len(manifest_of(tmp_path)["files"]) == 1  # the previous checkpoint, intact
    assert {p.name: p.read_bytes() for p in tmp_path.glob("robo-medium.*")} == neighbour
    train(CONFIG, tmp_path, progress=False)
    assert (tmp_path / "robo-easy.csv.gz").read_bytes() == expected


def manifest_of(out: Path) -> dict:
    return json.loads((out / ".robo-easy.checkpoint" / "manifest.json").read_text())


def test_a_failed_result_write_loses_nothing_and_names_the_path(tmp_path, monkeypatch, expected):
    neighbour = finished_neighbour(tmp_path)
    failing_write(monkeypatch, "robo-easy.json")
    with pytest.raises(JobError, match=r"could not write .*robo-easy\.json: No space left on device"):
        train(CONFIG, tmp_path, progress=False, checkpoint_every=0)
    monkeypatch.undo()
    assert not (tmp_path / "robo-easy.csv.gz").exists()  # never a CSV without its JSON
    assert (tmp_path / ".robo-easy.checkpoint" / "manifest.json").exists()  # kept for a resume
    assert {p.name: p.read_bytes() for p in tmp_path.glob("robo-medium.*")} == neighbour
    train(CONFIG, tmp_path, progress=False)
    assert (tmp_path / "robo-easy.csv.gz").read_bytes() == expected


def test_the_report_refuses_an_edited_results_csv(tmp_path):
    train(CONFIG, tmp_path, progress=False)
    assert len(load_results(tmp_path, tasks=("robo-easy",))) == 2 * 6
    csv = tmp_path / "robo-easy.csv.gz"
    frame = pd.read_csv(csv)
    lines = gzip.decompress(csv.read_bytes()).decode().splitlines()
    lines[1] = lines[1].replace(f",{frame.steps[0]},", f",{frame.steps[0] + 1},", 1)
    csv.write_bytes(gzip.compress(("\n".join(lines) + "\n").encode(), mtime=0))
    with pytest.raises(ResultError) as error:
        load_results(tmp_path, tasks=("robo-easy",))
    assert "\n" not in str(error.value) and "robo-easy.csv.gz does not match" in str(error.value)


def plain_result(out: Path, expected: bytes) -> bytes:
    """``out``'s robo-easy result as an earlier version saved it: a plain CSV, its JSON recording
    the plain file's SHA-256. Returns the plain bytes."""
    plain = gzip.decompress(expected)
    (out / "robo-easy.csv").write_bytes(plain)
    (out / "robo-easy.csv.gz").unlink()
    meta = json.loads((out / "robo-easy.json").read_text())
    meta["csv_sha256"] = hashlib.sha256(plain).hexdigest()
    (out / "robo-easy.json").write_text(json.dumps(meta))
    return plain


def test_a_plain_csv_result_is_compressed_not_retrained(tmp_path, expected, capfd, monkeypatch):
    train(CONFIG, tmp_path, progress=False)
    before = json.loads((tmp_path / "robo-easy.json").read_text())
    plain = plain_result(tmp_path, expected)
    never_retrains(monkeypatch)
    frame = train(CONFIG, tmp_path, progress=False)
    assert "compressed its plain results" in capfd.readouterr().err
    assert not (tmp_path / "robo-easy.csv").exists()
    assert (tmp_path / "robo-easy.csv.gz").read_bytes() == expected  # the bytes a fresh run writes
    assert gzip.decompress(expected) == plain and len(frame) == 2 * 6
    after = json.loads((tmp_path / "robo-easy.json").read_text())
    assert after == {**before, "compressed": {"csv_sha256_plain": hashlib.sha256(plain).hexdigest(),
                                              "git_commit": before["provenance"]["git_commit"]}}
    assert len(load_results(tmp_path, tasks=("robo-easy",))) == 2 * 6


def test_a_damaged_plain_csv_result_is_left_as_it_is(tmp_path, expected):
    train(CONFIG, tmp_path, progress=False)
    plain = bytearray(plain_result(tmp_path, expected))
    plain[-2] ^= 1
    (tmp_path / "robo-easy.csv").write_bytes(bytes(plain))
    meta = (tmp_path / "robo-easy.json").read_bytes()
    with pytest.raises(JobError, match=r"robo-easy\.csv does not match .* restore it or train it again"):
        train(CONFIG, tmp_path, progress=False)
    assert (tmp_path / "robo-easy.csv").read_bytes() == bytes(plain)
    assert (tmp_path / "robo-easy.json").read_bytes() == meta


def test_a_failed_write_while_compressing_keeps_the_plain_result_and_never_retrains(tmp_path, expected,
                                                                                    monkeypatch):
    train(CONFIG, tmp_path, progress=False)
    plain = plain_result(tmp_path, expected)
    meta = (tmp_path / "robo-easy.json").read_bytes()
    failing_write(monkeypatch, "robo-easy.csv.gz")
    never_retrains(monkeypatch)
    kept = r"No space left on device; the plain results in .*robo-easy\.csv are kept"
    with pytest.raises(JobError, match=kept):
        train(CONFIG, tmp_path, progress=False, replace_stale=True)
    assert (tmp_path / "robo-easy.csv").read_bytes() == plain
    assert (tmp_path / "robo-easy.json").read_bytes() == meta and not (tmp_path / "robo-easy.csv.gz").exists()


def test_a_plain_csv_left_beside_its_compressed_result_is_removed(tmp_path, expected):
    train(CONFIG, tmp_path, progress=False)
    plain = plain_result(tmp_path, expected)
    train(CONFIG, tmp_path, progress=False)  # compresses it
    (tmp_path / "robo-easy.csv").write_bytes(plain)  # as a stop before its removal leaves it
    stranger = b"task,variant\n"
    train(CONFIG, tmp_path, progress=False)
    assert not (tmp_path / "robo-easy.csv").exists()
    (tmp_path / "robo-easy.csv").write_bytes(stranger)  # not the compressed result's: left alone
    train(CONFIG, tmp_path, progress=False)
    assert (tmp_path / "robo-easy.csv").read_bytes() == stranger
    assert (tmp_path / "robo-easy.csv.gz").read_bytes() == expected
