"""One list of settings: TrainConfig's fields are the CLI's flags and a study cell's keys, and
the variant registry is the only place a sampler is named (docs/design.md, "Samplers")."""

import pytest

from oymb.cli import build_parser, main
from oymb.core import variants
from oymb.core.samplers.her import UniformSampler
from oymb.experiments.result_files import csv_bytes
from oymb.experiments.study import CELL_KEYS, load_study
from oymb.training.config import TrainConfig, settings
from oymb.training.trainer import LockstepTrainer

RUN_ONLY = {"--threads", "--checkpoint-every", "--out", "--replace-stale", "--help"}
"""Flags of how a job runs, not of what it computes: not settings."""


def train_flags() -> set[str]:
    train = build_parser()._subparsers._group_actions[0].choices["train"]
    return {flag for action in train._actions for flag in action.option_strings if flag.startswith("--")}


def test_the_cli_flags_and_the_study_keys_are_the_config_fields():
    fields = {s.name for s in settings()}
    assert train_flags() - RUN_ONLY == {"--" + name.replace("_", "-") for name in fields}
    assert CELL_KEYS == fields - {"first_run"}  # a study splits runs into jobs itself
    assert {"batch_size", "capacity", "her_success", "per_alpha"} <= CELL_KEYS


def test_a_study_cell_takes_every_setting_the_cli_takes(tmp_path):
    path = tmp_path / "every.toml"
    path.write_text("""[defaults]
her_success = "task"

[cells.every]
task = "robo-easy"
variants = ["her", "per", "oymb", "oymb-per"]
runs = 2
episodes = 3
seed = 7
lam = 0.5
delta = 1.0
lam_limit = 0.5
per_alpha = 0.7
per_beta = 0.5
per_eps = 0.001
her_strategy = "future"
her_k = 2
capacity = 2000
batch_size = 16
epsilon_horizon = 0.5
""")
    (cell,) = load_study(path)
    cli = build_parser().parse_args([
        "train", "--task", "robo-easy", "--variants", "her,per", "oymb,oymb-per", "--runs", "2",
        "--episodes", "3", "--seed", "7", "--lam", "0.5", "--delta", "1", "--lam-limit", "0.5",
        "--per-alpha", "0.7", "--per-beta", "0.5", "--per-eps", "0.001", "--her-strategy", "future",
        "--her-k", "2", "--capacity", "2000", "--batch-size", "16", "--epsilon-horizon", "0.5",
        "--her-success", "task"])
    from oymb.cli import config_from

    assert config_from(cli).resolve() == cell.config


@pytest.mark.parametrize("args,message", [
    (["--variants", "her,best"], "unknown variant 'best'; expected one of: her, oymb, per, oymb-per"),
    (["--her-success", "close"], "invalid choice: 'close'"),
    (["--per-eps", "0"], "per_eps must be > 0, got 0.0"),
    (["--per-beta", "1.5"], "per_beta must lie in [0, 1], got 1.5"),
])
def test_bad_sampler_settings_get_one_line_and_exit_2(tmp_path, capsys, args, message):
    with pytest.raises(SystemExit) as exit_:  # test_reliability runs one such case as a real process
        main(["train", "--task", "robo-easy", *args, "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and err.count("\n") == 1 and message in err
    assert not (tmp_path / "out").exists()


def test_a_new_sampler_is_one_registry_entry_away(monkeypatch):
    copy = variants.Variant("uniform-copy", "HER again", "oymb.core.samplers.her:UniformSampler")
    assert copy.sampler_class is UniformSampler
    monkeypatch.setitem(variants.VARIANTS, copy.name, copy)
    config = TrainConfig("robo-easy", runs=2, episodes=4, variants=("her", "uniform-copy"))
    frame = LockstepTrainer(config).run()
    ours, theirs = (frame[frame.variant == v].drop(columns="variant").reset_index(drop=True)
                    for v in ("uniform-copy", "her"))
    assert csv_bytes(ours) == csv_bytes(theirs)  # the same sampler on the same seeds
