"""Study grids: ``[grids.NAME]`` expands a product of keys into named cells that are ordinary
cells (the same configs, arms and jobs as written out by hand), ``oymb study FILE --list``
prints them as a study file, and a bad grid is refused with one line."""

import tomllib

import pytest
from study_helpers import ROOT, study_file

from oymb.cli import main
from oymb.experiments.study import StudyError, arm_name, listing, load_hypotheses, load_study, plan

CONFIRM = ROOT / "studies" / "confirm.toml"

SB3_DQN = {"learning_rate": "5e-4", "batch_size": 32, "buffer_size": 100000, "learning_starts": 100,
           "gradient_steps": 2, "train_freq": 1, "exploration_final_eps": 0.02, "target_update_interval": 500}
"""The registered difficulty cells' DQN settings."""

DIFFICULTY = """
[grids.N-bitflip]
name = "N-bitflip-{n_bits}-{her_strategy}"
runner = "sb3"
algo = "DQN"
env = "BitFlippingEnv"
env_kwargs = { continuous = false }
n_envs = 2
variants = ["her", "oymb"]
runs = 12
timesteps = 10000
her_k = 4
lam = 0.25
seed = 10000
algo_kwargs = {ALGO}

[grids.N-bitflip.product]
env_kwargs = [
    { n_bits = 8, max_steps = 8 }, { n_bits = 10, max_steps = 10 }, { n_bits = 12, max_steps = 12 },
    { n_bits = 15, max_steps = 15 }, { n_bits = 18, max_steps = 18 },
]
her_strategy = ["final", "future"]
""".replace(
    "{ALGO}", "{ " + ", ".join(f"{k} = {v}" for k, v in SB3_DQN.items()) + " }")


def test_a_grid_gives_the_registered_difficulty_cells_exactly(tmp_path):
    registered = {c.name: c for c in load_study(CONFIRM) if c.name.startswith("N-bitflip-")}
    cells = load_study(study_file(tmp_path, DIFFICULTY))
    assert sorted(c.name for c in cells) == sorted(registered)
    assert [c.name for c in cells[:3]] == ["N-bitflip-8-final", "N-bitflip-8-future", "N-bitflip-10-final"]
    for cell in cells:  # the same configs, so the same arms: their committed jobs are reused
        assert cell.config == registered[cell.name].config, cell.name
        assert [arm_name(a) for a in cell.arms] == [arm_name(a) for a in registered[cell.name].arms]
    assert plan(cells, chunk_runs=20).keys() == plan(list(registered.values()), chunk_runs=20).keys()


def test_a_dotted_key_sets_one_entry_of_a_table_setting(tmp_path):
    text = DIFFICULTY.replace('name = "N-bitflip-{n_bits}-{her_strategy}"', 'name = "N-{n_bits}"').replace(
        DIFFICULTY[DIFFICULTY.index("env_kwargs = [\n"):], '"env_kwargs.n_bits" = [4, 6]\n')
    cells = load_study(study_file(tmp_path, text))
    assert [c.name for c in cells] == ["N-4", "N-6"]
    assert [c.config.env_kwargs for c in cells] == [{"continuous": False, "n_bits": 4},
                                                     {"continuous": False, "n_bits": 6}]


def test_exclude_drops_the_combinations_it_names(tmp_path):
    text = DIFFICULTY.replace('seed = 10000\n',
                              'seed = 10000\nexclude = [{ n_bits = 18, her_strategy = "final" }]\n')
    names = [c.name for c in load_study(study_file(tmp_path, text))]
    assert len(names) == 9 and "N-bitflip-18-final" not in names and "N-bitflip-18-future" in names


def test_grid_cells_take_defaults_and_overrides_and_sit_beside_cells(tmp_path):
    text = ('[defaults]\nepisodes = 3\n[cells.A]\ntask = "robo-easy"\n'
            '[grids.B]\nname = "B-{task}-{lam}"\nruns = 2\n[grids.B.product]\n'
            'task = ["robo-easy", "robo-hard"]\nlam = [0.05, 0.5]\n')
    cells = load_study(study_file(tmp_path, text), {"runs": 1})
    assert [c.name for c in cells] == ["A", "B-robo-easy-0.05", "B-robo-easy-0.5", "B-robo-hard-0.05",
                                       "B-robo-hard-0.5"]
    assert {c.config.episodes for c in cells} == {3} and {c.config.runs for c in cells} == {1}
    assert [c.config.lam for c in cells[1:]] == [0.05, 0.5, 0.05, 0.5]


def test_a_dotted_key_sets_one_entry_of_a_table_the_defaults_hold(tmp_path):
    text = ('[defaults]\nrunner = "sb3"\nalgo = "DQN"\nenv = "BitFlippingEnv"\ntimesteps = 100\n'
            'env_kwargs = { continuous = false, max_steps = 4 }\n'
            '[grids.g]\nname = "g-{n_bits}"\n[grids.g.product]\n"env_kwargs.n_bits" = [4]\n')
    (cell,) = load_study(study_file(tmp_path, text))
    assert cell.config.env_kwargs == {"continuous": False, "max_steps": 4, "n_bits": 4}


def test_a_listing_keeps_any_string_as_it_was(tmp_path):
    text = '[cells."odd.name"]\ntask = "robo-easy"\n'
    (cell,) = load_study(study_file(tmp_path, text))
    spec = {"task": "robo-easy", "note": 'quote " and é😀 and \x7f'}
    listed = listing([type(cell)(cell.name, cell.config, spec)])
    assert tomllib.loads(listed)["cells"]["odd.name"] == spec


def test_the_listing_is_a_study_file_of_the_same_cells(tmp_path):
    for source in (CONFIRM, study_file(tmp_path, DIFFICULTY), ROOT / "studies" / "beyond.toml"):
        cells = load_study(source)
        (tmp_path / "again").mkdir(exist_ok=True)
        again = load_study(study_file(tmp_path / "again", listing(cells)))
        assert [(c.name, c.config) for c in again] == [(c.name, c.config) for c in cells], source


def test_oymb_study_list_prints_the_cells_and_trains_nothing(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["study", str(study_file(tmp_path, DIFFICULTY)), "--list", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert printed.count("[cells.") == 10 and "[cells.N-bitflip-18-future]\n" in printed
    assert "env_kwargs = { continuous = false, n_bits = 18, max_steps = 18 }" in printed
    assert not out.exists()


def test_the_registered_confirmatory_file_is_unchanged_and_reads_as_before():
    assert len(load_study(CONFIRM)) == 19 and len(load_hypotheses(CONFIRM)) == 5


BAD_GRIDS = [
    ('[grids.g]\ntask = "robo-easy"\n[grids.g.product]\nlam = [0.1]\n', "needs name = a cell-name template"),
    ('[grids.g]\nname = "g-{lam}"\ntask = "robo-easy"\n', "needs a [grids.g.product] table"),
    ('[grids.g]\nname = "g-{lam}"\ntask = "robo-easy"\n[grids.g.product]\nlam = []\n',
     "needs a [grids.g.product] table"),
    ('[grids.g]\nname = "g-{runs}"\ntask = "robo-easy"\n[grids.g.product]\nlam = [0.1]\n',
     "cannot be filled from the product's keys ['lam']"),
    ('[cells."g-0.1"]\ntask = "robo-easy"\n[grids.g]\nname = "g-{lam}"\ntask = "robo-easy"\n'
     '[grids.g.product]\nlam = [0.1]\n', "cell 'g-0.1' is named twice"),
    ('[grids.g]\nname = "g"\ntask = "robo-easy"\n[grids.g.product]\nlam = [0.1, 0.2]\n',
     "cell 'g' is named twice"),
    ('[grids.g]\nname = "g-{lam}"\ntask = "robo-easy"\n[grids.g.product]\nlam = [2.0]\n',
     "lam must lie in [0, 1], got 2.0"),
    ('[grids.g]\nname = "g-{n}"\ntask = "robo-easy"\n[grids.g.product]\n"task.n" = [1]\n',
     "product key 'task.n': 'task' is not a table"),
    ('[grids.g]\nname = "g-{lam}"\ntask = "robo-easy"\nexclude = [{ lam = 0.3 }]\n'
     '[grids.g.product]\nlam = [0.1]\n',
     "exclude {'lam': 0.3} matches no combination of the product"),
    ('[grids.g]\nname = "g-{lam}"\ntask = "robo-easy"\nexclude = { lam = 0.1 }\n'
     '[grids.g.product]\nlam = [0.1]\n',
     "exclude must be a list of tables of name fields"),
]


@pytest.mark.parametrize("text,message", BAD_GRIDS, ids=[m for _, m in BAD_GRIDS])
def test_a_bad_grid_is_one_line(tmp_path, text, message):
    with pytest.raises(StudyError) as caught:
        load_study(study_file(tmp_path, text))
    assert message in str(caught.value) and "\n" not in str(caught.value)
