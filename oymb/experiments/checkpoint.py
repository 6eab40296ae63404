"""Checkpoints of a training job: data only (``.npz`` arrays and JSON), verified before use.

A checkpoint folder ``<out>/.<task>.checkpoint/`` holds a ``manifest.json`` and state files,
oldest first. The first file holds the trainer's whole state; each later one only the memory
rows added since (while the ring has not wrapped), so a checkpoint costs little even late in
a long run. Checkpoint ``k`` is files 0..k. The manifest records every file's size and
SHA-256; a resume checks them all and continues from the last checkpoint whose files verify.
Nothing here ever unpickles: arrays load with ``allow_pickle=False``.
"""

from __future__ import annotations

import hashlib
import io
import json
import shutil
import time
from pathlib import Path

import numpy as np

from oymb.experiments.result_files import ResultError, atomic_write_bytes

FORMAT = 2
"""The checkpoint format: 2 is npz + JSON (1 was pickles, never read)."""
TREE = "__tree__"
"""The npz entry holding the state's structure as JSON, arrays replaced by references."""


def flatten(value, arrays: dict[str, np.ndarray]):
    """``value`` as JSON-able data, every array moved into ``arrays`` and referenced by key."""
    import torch  # here, not at the top: a command that trains nothing need not load torch

    if isinstance(value, torch.Tensor):
        key = f"a{len(arrays)}"
        arrays[key] = value.detach().cpu().numpy()
        return {"__tensor__": key}
    if isinstance(value, np.ndarray):
        key = f"a{len(arrays)}"
        arrays[key] = value
        return {"__array__": key}
    if isinstance(value, dict):
        if not all(isinstance(k, str) for k in value):
            raise TypeError(f"state keys must be strings, got {list(value)!r}")
        return {"__dict__": {k: flatten(v, arrays) for k, v in value.items()}}
    if isinstance(value, (list, tuple)):
        return [flatten(v, arrays) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    raise TypeError(f"cannot store a {type(value).__name__} in a checkpoint")


def unflatten(tree, arrays):
    if isinstance(tree, list):
        return [unflatten(v, arrays) for v in tree]
    if isinstance(tree, dict):
        if "__array__" in tree:
            return arrays[tree["__array__"]]
        if "__tensor__" in tree:
            import torch

            return torch.from_numpy(np.array(arrays[tree["__tensor__"]]))
        return {k: unflatten(v, arrays) for k, v in tree["__dict__"].items()}
    return tree


def encode(state: dict) -> bytes:
    """``state`` (nested dicts, lists, arrays, tensors, numbers, strings) as npz bytes."""
    arrays: dict[str, np.ndarray] = {}
    tree = json.dumps(flatten(state, arrays))
    buffer = io.BytesIO()
    np.savez(buffer, **{TREE: np.frombuffer(tree.encode(), np.uint8)}, **arrays)
    return buffer.getvalue()


def decode(data: bytes) -> dict:
    """The state ``encode`` wrote; raises ``ValueError`` for anything else (a pickle included)."""
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
        return unflatten(json.loads(arrays.pop(TREE).tobytes()), arrays)
    except Exception as e:  # a zip, npy or JSON error of any kind: not a state file
        raise ValueError(f"not a checkpoint state file ({type(e).__name__}: {e})") from None


def sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


class CheckpointError(Exception):
    """A checkpoint that cannot be used; the message says why and what to do."""


class Checkpoints:
    """The checkpoint chain of one job in ``out``; ``identity`` is what it must match."""

    def __init__(self, out: Path, task: str, identity: dict):
        self.dir = out / f".{task}.checkpoint"
        self.manifest = self.dir / "manifest.json"
        self.identity = identity
        self.entries: list[dict] = []
        """The manifest's files, oldest first: name, size, sha256, episodes_done, elapsed."""
        self.memory_mark: np.ndarray | None = None
        self.elapsed = 0.0

    def _read_manifest(self) -> dict:
        """The manifest; ``ValueError`` saying why when it is unreadable or malformed."""
        try:
            manifest = json.loads(self.manifest.read_text())
            entries = manifest["files"]
            if not all(isinstance(e, dict) and {"name", "size", "sha256"} <= set(e) for e in entries):
                raise ValueError("a file entry lacks its name, size or sha256")
            return manifest
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise ValueError(f"checkpoint manifest {self.manifest} is unreadable ({e})") from None

    def _verified(self, entries: list[dict]) -> tuple[list[dict], str | None]:
        """The longest verifying prefix of ``entries`` (their decoded states), and what was
        wrong with the first file that did not verify."""
        states = []
        for entry in entries:
            path = self.dir / entry["name"]
            if Path(entry["name"]).name != entry["name"] or not path.is_file():
                return states, f"{path} is missing"
            data = path.read_bytes()
            if len(data) != entry["size"]:
                return states, f"{path} has {len(data)} bytes, the manifest says {entry['size']}"
            if sha256(data) != entry["sha256"]:
                return states, f"{path} does not match its SHA-256 in the manifest"
            try:
                states.append(decode(data))
            except ValueError as e:
                return states, f"{path} is {e}"
        return states, None

    def restore(self, trainer, replace_stale: bool, say=print) -> bool:
        """Load the last verified checkpoint into ``trainer``; False if there is none to use.

        A checkpoint of another config or code version, or a chain none of whose checkpoints
        verifies, is a ``CheckpointError`` unless ``replace_stale`` (then it is removed). A
        damaged file later in the chain costs the checkpoints from it on; ``say`` gets one
        line saying which file and how much work is redone.
        """
        if not self.manifest.exists():  # none yet (a kill before the first manifest was written)
            return False
        try:
            manifest = self._read_manifest()
        except ValueError as e:
            return self._unusable(str(e), replace_stale, say)
        if manifest.get("format") != FORMAT or manifest.get("identity") != self.identity:
            if replace_stale:
                say(f"checkpoint {self.dir} is of another config or code version: "
                    "starting afresh (--replace-stale)")
                self.remove()
                return False
            raise CheckpointError(
                f"checkpoint {self.dir} was made by a different config or code version "
                "(or checkpoint format); use the same command and code to resume, "
                "or pass --replace-stale to start afresh"
            )
        entries = manifest["files"]
        states, problem = self._verified(entries)
        if not states:
            return self._unusable(f"no checkpoint in {self.dir} verifies: {problem}", replace_stale, say)
        try:
            trainer.load_state_dicts([s["trainer"] for s in states])
        except Exception as e:  # verified bytes that still do not fit this trainer
            return self._unusable(f"checkpoint {self.dir} does not fit this job ({e})", replace_stale, say)
        self.entries = entries[: len(states)]
        if problem:
            lost = entries[-1].get("episodes_done", "?")
            say(f"{problem}: resuming from the checkpoint before it "
                f"({self.entries[-1].get('episodes_done', '?')} episodes done, the latest had {lost})")
        self.memory_mark = trainer.memory.size.copy()
        self.elapsed = states[-1]["elapsed"]
        return True

    def _unusable(self, why: str, replace_stale: bool, say=print) -> bool:
        if not replace_stale:
            raise CheckpointError(f"{why}; pass --replace-stale to start afresh")
        say(f"{why}: starting afresh (--replace-stale)")
        self.remove()
        return False

    def save(self, trainer, elapsed: float) -> None:
        """Add a checkpoint (a full one when the memory cannot be saved incrementally); a
        failed write raises ``ResultError`` and leaves the previous checkpoint as it was."""
        try:
            self.dir.mkdir(exist_ok=True)
        except OSError as e:
            raise ResultError(f"could not write {self.dir}: {e.strerror or e}") from None
        state = trainer.state_dict(self.memory_mark)
        full = not trainer.memory.is_incremental(state["memory"])
        data = encode({"trainer": state, "elapsed": elapsed})
        index = 0 if full else len(self.entries)
        name = f"state-{index:05d}-{time.time_ns()}.npz"
        atomic_write_bytes(self.dir / name, data)
        entry = {"name": name, "size": len(data), "sha256": sha256(data),
                 "episodes_done": len(trainer.rows), "elapsed": round(elapsed, 3)}
        entries = [entry] if full else [*self.entries, entry]
        manifest = {"format": FORMAT, "identity": self.identity, "files": entries}
        try:
            atomic_write_bytes(self.manifest, json.dumps(manifest, indent=1).encode())
        except ResultError:
            (self.dir / name).unlink(missing_ok=True)
            raise
        listed = {e["name"] for e in entries} | {self.manifest.name}
        for stale in self.dir.iterdir():
            if stale.name not in listed and not stale.name.startswith("."):
                stale.unlink(missing_ok=True)
        self.entries = entries
        self.memory_mark = trainer.memory.size.copy()

    def remove(self) -> None:
        shutil.rmtree(self.dir, ignore_errors=True)
