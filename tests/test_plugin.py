"""A new sampler is a plugin (docs/design.md, "Adding a sampler"): added to a copy of the repository
through the documented steps only (its module, one registry entry), with a setting of its own, it
trains beside ``her`` and ``oymb``, and ``make reproduce``, ``make study`` and ``make confirm`` in
that copy still reuse every committed result: nothing trains, no notebook reruns."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd

REPO = Path(__file__).resolve().parents[1]

SAMPLER = '''"""The OYMB box with its guaranteed share capped by reuse (the variant ``oymb-cap``)."""

import numpy as np

from oymb.core.box import SCHEDULE_OPTIONS
from oymb.core.buffer import HER, REAL
from oymb.core.registry import Option
from oymb.core.sampler import draw
from oymb.core.samplers.oymb import OYMBSampler


class OYMBCapSampler(OYMBSampler):
    """OYMB, its share at most ``reuse_cap`` draws per pooled tuple per update on average."""

    settings = SCHEDULE_OPTIONS + (
        Option("reuse_cap", "number", 8.0, "Most draws per pooled tuple per update, on average.",
               lambda v: v > 0, "be > 0"),)

    def sample(self, memory, uniforms, agents):
        pooled = memory.count[REAL][agents] + memory.count[HER][agents]
        cap = self.config.reuse_cap * pooled / uniforms.shape[1]
        return draw(memory, np.minimum(self.share.lam[self.local(agents)], cap), uniforms, agents)
'''
ENTRY = '''    Variant("oymb-cap", "HER + OYMB, capped", "oymb.core.samplers.oymb_cap:OYMBCapSampler"),
)
DEFAULT_VARIANTS'''


def run(copy: Path, *args: str, check: bool = True) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(copy), "MAKEFLAGS": ""}
    done = subprocess.run(args, cwd=copy, capture_output=True, text=True, env=env)
    assert not check or done.returncode == 0, done.stdout + done.stderr
    return done


def files(root: Path) -> dict[str, bytes]:
    """What git would see under ``root`` (data/): not what .gitignore leaves out, make's freshness
    stamps (``.make/*.stale``), the study locks and the studies' job caches (``*/jobs/``)."""
    def kept(path: Path) -> bool:
        parts = path.relative_to(root).parts
        return not (path.suffix == ".stale" or path.name.endswith(".lock") or parts[1:2] == ("jobs",))

    return {p.relative_to(root).as_posix(): p.read_bytes()
            for p in root.rglob("*") if p.is_file() and kept(p)}


def test_a_new_sampler_with_its_own_setting_leaves_every_committed_result_valid(tmp_path):
    copy = tmp_path / "repo"
    copy.mkdir()
    for name in ("oymb", "notebooks", "studies", "data", "docs"):
        shutil.copytree(REPO / name, copy / name, ignore=shutil.ignore_patterns("__pycache__"))
    for name in ("Makefile", "pyproject.toml", "REPORT.md"):  # REPORT.md: the findings job's output
        shutil.copy(REPO / name, copy / name)
    (copy / "venv").mkdir()
    (copy / "venv" / ".installed").touch()  # newer than pyproject.toml: no install
    # the documented steps: the sampler's module and its registry entry
    (copy / "oymb" / "core" / "samplers" / "oymb_cap.py").write_text(SAMPLER)
    registry = copy / "oymb" / "core" / "variants.py"
    registry.write_text(registry.read_text().replace(")\nDEFAULT_VARIANTS", ENTRY, 1))
    before = files(copy / "data")

    out = copy / "trained"
    run(copy, sys.executable, "-m", "oymb", "train", "--task", "robo-easy", "--runs", "2", "--episodes", "3",
        "--variants", "her,oymb,oymb-cap", "--reuse-cap", "0.5", "--out", str(out))
    frame = pd.read_csv(out / "robo-easy.csv.gz")
    assert list(frame.variant.unique()) == ["her", "oymb", "oymb-cap"]
    refused = run(copy, sys.executable, "-m", "oymb", "train", "--task", "robo-easy", "--reuse-cap", "0",
                  "--variants", "oymb-cap", "--out", str(tmp_path / "no"), check=False)
    assert refused.returncode == 2 and "reuse_cap must be > 0, got 0.0" in refused.stderr

    make = ["make", "--no-print-directory", f"VENV={copy / 'venv'}", f"PYTHON={sys.executable}",
            f"PY={sys.executable}", "PAPERMILL=false"]  # a notebook that ran would fail make
    said = run(copy, *make, "-n", "reproduce").stdout
    assert "papermill" not in said and "false " not in said, said
    for target in ("study", "confirm"):
        run(copy, *make, target)
    assert files(copy / "data") == before
