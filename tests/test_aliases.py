"""The modules' old names (oymb/_aliases.py): what README.md documents keeps working, as the same
objects, without ``import oymb`` importing torch; the package's own code imports the new names."""

import ast
import importlib
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import oymb
from oymb._aliases import OLD_NAMES

ROOT = Path(__file__).resolve().parents[1]


def test_every_old_name_is_a_module_that_is_no_longer_a_file():
    assert len(OLD_NAMES) == 33 and len(set(OLD_NAMES.values())) == 33
    for old, new in OLD_NAMES.items():
        assert not (ROOT / "oymb" / f"{old}.py").exists(), old
        assert (ROOT / "oymb" / f"{new.replace('.', '/')}.py").is_file(), new


@pytest.mark.parametrize("old", sorted(OLD_NAMES))
def test_an_old_name_is_the_new_module_itself(old):
    module = importlib.import_module(f"oymb.{old}")
    assert module is importlib.import_module(f"oymb.{OLD_NAMES[old]}")
    assert module.__name__ == module.__spec__.name == f"oymb.{OLD_NAMES[old]}"
    assert getattr(oymb, old) is module and sys.modules[f"oymb.{old}"] is module


def test_the_readmes_imports_give_the_same_objects():
    from oymb.config import TrainConfig
    from oymb.reference import train_reference
    from oymb.run import train
    from oymb.sb3 import OYMBReplayBuffer

    from oymb.experiments.run import train as new_train
    from oymb.integrations.sb3 import OYMBReplayBuffer as NewBuffer
    from oymb.training.config import TrainConfig as NewConfig
    from oymb.training.reference import train_reference as new_reference

    assert (TrainConfig, train, train_reference, OYMBReplayBuffer) == (NewConfig, new_train, new_reference,
                                                                       NewBuffer)
    import oymb.trainer
    import oymb.variants

    assert oymb.trainer.LockstepTrainer is importlib.import_module("oymb.training.trainer").LockstepTrainer
    assert oymb.variants.VARIANTS is importlib.import_module("oymb.core.variants").VARIANTS
    assert oymb.make_goal_env is importlib.import_module("oymb.envs.tasks").make_goal_env
    with pytest.raises(AttributeError):
        oymb.no_such_module  # noqa: B018


def test_import_oymb_registers_robo_and_imports_no_module_it_does_not_need():
    script = ("import sys, gymnasium, oymb\n"
              "env = gymnasium.make('oymb/RoboEasy-v0')\n"
              "print(type(env.unwrapped).__module__)\n"
              "tops = ('oymb', 'torch', 'stable_baselines3')\n"
              "print(sorted(m for m in sys.modules if m.split('.')[0] in tops))\n")
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True,
                         cwd=ROOT).stdout.splitlines()
    assert out[0] == "oymb.envs.robo"
    assert ast.literal_eval(out[1]) == ["oymb", "oymb._aliases", "oymb.envs", "oymb.envs.goal_envs",
                                        "oymb.envs.robo", "oymb.envs.tasks"]


def old_name_imports(source: str) -> list[str]:
    """The ``oymb`` modules ``source`` imports by an old name."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        else:
            continue
        found += [n for n in names if n.count(".") == 1 and n.startswith("oymb.") and n[5:] in OLD_NAMES]
    return found


def test_the_repository_imports_modules_by_their_new_names():
    """The training fingerprint walks the imports by file: an old name would hide the code behind it."""
    paths = [*(ROOT / "oymb").rglob("*.py"), *(ROOT / "benchmarks").glob("*.py"),
             *(ROOT / "tests").glob("*.py")]
    sources = {path: path.read_text() for path in paths if path.name != "test_aliases.py"}
    for path in (ROOT / "notebooks").glob("*.ipynb"):
        cells = json.loads(path.read_text())["cells"]
        sources[path] = "\n".join("".join(c["source"]) for c in cells if c["cell_type"] == "code")
    for path, source in sources.items():
        assert not old_name_imports(source), f"{path.relative_to(ROOT)} imports {old_name_imports(source)}"


def test_the_fingerprint_refuses_an_old_name_in_training_code(tmp_path):
    shutil.copytree(ROOT / "oymb", tmp_path / "oymb", ignore=shutil.ignore_patterns("__pycache__"))
    trainer = tmp_path / "oymb" / "training" / "trainer.py"
    trainer.write_text(trainer.read_text().replace("from oymb.core.agent import",
                                                   "import oymb.plots  # noqa\nfrom oymb.core.agent import"))
    done = subprocess.run([sys.executable, str(tmp_path / "oymb" / "experiments" / "provenance.py")],
                          capture_output=True, text=True)
    assert done.returncode != 0 and "imports oymb.plots, which has no source here" in done.stderr
