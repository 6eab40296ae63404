"""Study files: lockstep and Stable-Baselines3 cells planned into jobs split by runs, arms shared
between cells, hypotheses and overrides read, and a bad file refused with one line
(test_study_embedded.py and test_study_cluster.py run studies on Ray)."""

import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
from study_helpers import ROOT, SB3_CELL, study_file

from oymb.cli import main
from oymb.experiments.jobs import run_job
from oymb.experiments.study import (
    StudyError,
    arm_name,
    load_hypotheses,
    load_study,
    parse_overrides,
    plan,
    run_study,
)
from oymb.experiments.study import study_file as recorded_study_file
from oymb.training.config import TrainConfig


def load_study_text(text: str):
    with tempfile.TemporaryDirectory() as folder:
        return load_study(study_file(Path(folder), text))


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
def test_a_bad_study_file_is_one_line_and_exit_2_before_anything_starts(tmp_path, capsys, text, message):
    out = tmp_path / "out"  # oymb's own main, in this process (the SB3 test below runs `python -m oymb`)
    with pytest.raises(SystemExit) as exited:
        main(["study", str(study_file(tmp_path, text)), "--out", str(out)])
    stderr = capsys.readouterr().err
    assert exited.value.code == 2
    assert stderr.count("\n") == 1 and message in stderr and "Traceback" not in stderr
    assert not out.exists()


BAD_SB3_CELLS = [
    ('runner = "sb3"\nalgo = "PPO"\nenv = "BitFlippingEnv"\ntimesteps = 100\n', "algo must be one of"),
    ('runner = "sb3"\nalgo = "DQN"\nenv = "CartPole-v1"\ntimesteps = 100\n', "is not a goal env"),
    ('runner = "sb3"\nalgo = "DQN"\nenv = "NoSuchEnv-v0"\ntimesteps = 100\n', "env 'NoSuchEnv-v0'"),
    ('runner = "sb3"\nalgo = "DQN"\nenv = "BitFlippingEnv"\nenv_kwargs = { continuous = true }\n'
     'timesteps = 100\n', "DQN needs discrete actions"),
    ('runner = "sb3"\nalgo = "SAC"\nenv = "BitFlippingEnv"\ntimesteps = 100\n',
     "SAC needs continuous actions"),
    ('runner = "sb3"\nalgo = "DQN"\nenv = "BitFlippingEnv"\ntimesteps = 100\ntask = "robo-easy"\n',
     "unknown key 'task'"),
    ('runner = "sb3"\nalgo = "DQN"\nenv = "BitFlippingEnv"\ntimesteps = 100\n'
     'algo_kwargs = { learning_rat = 0.1 }\n', "DQN takes no argument 'learning_rat'"),
    ('runner = "sb3"\nalgo = "DQN"\nenv = "BitFlippingEnv"\ntimesteps = 100\nalgo_kwargs = { seed = 3 }\n',
     "the runner sets it"),
    ('runner = "sb3"\nalgo = "DQN"\nenv = "BitFlippingEnv"\n', "no timesteps"),
    ('runner = "sb3"\nalgo = "DQN"\nenv = "BitFlippingEnv"\ntimesteps = 100\nvariants = ["per"]\n',
     "variants must be a non-empty list drawn from ('her', 'oymb', 'oymb-real', 'oymb-her', 'oymb-capped')"),
    ('runner = "sb4"\ntask = "robo-easy"\n', "unknown runner 'sb4'"),
]


@pytest.mark.parametrize("text,message", BAD_SB3_CELLS, ids=[m for _, m in BAD_SB3_CELLS])
def test_a_bad_sb3_cell_is_one_line(text, message):
    with pytest.raises(StudyError) as caught:
        load_study_text(f"[cells.a]\n{text}")
    assert message in str(caught.value) and "\n" not in str(caught.value)


def test_a_bad_sb3_cell_is_exit_2_before_anything_starts(tmp_path):
    out = tmp_path / "out"
    path = study_file(tmp_path, '[cells.ok]\ntask = "robo-easy"\n[cells.a]\n' + BAD_SB3_CELLS[1][0])
    result = subprocess.run([sys.executable, "-m", "oymb", "study", str(path), "--out", str(out)],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and result.stderr.count("\n") == 1 and "is not a goal env" in result.stderr
    assert not out.exists()


@pytest.mark.parametrize("change,named", [
    ({"kernels": {"mode": "native"}},
     "other float kernels (recorded native, this process pinned: import oymb"),
    ({"code_fingerprint": "0000000000000000"}, "other training code;"),
    ({"config": {"episodes": 1}}, "other settings;"),
])
def test_a_finished_job_of_another_identity_is_refused_naming_what_differs(tmp_path, change, named):
    import json

    from oymb.experiments.jobs import identity
    from oymb.experiments.study import finished

    config = TrainConfig("robo-easy", runs=1, episodes=2).resolve().for_variant("her")
    meta = tmp_path / "runs-0000-0000.json"
    meta.write_text(json.dumps({**identity(config), **change}))
    with pytest.raises(StudyError) as caught:
        finished(tmp_path / "runs-0000-0000.csv.gz", meta, config)
    assert named in str(caught.value) and "use another --out" in str(caught.value)
    assert "\n" not in str(caught.value)


def test_a_study_without_sb3_cells_never_imports_stable_baselines3(tmp_path):
    check = ("import sys\nfrom pathlib import Path\n"
             "from oymb.experiments.study import finished, job_paths, load_study, plan\n"
             f"cells = load_study({str(ROOT / 'studies' / 'beyond.toml')!r})\n"
             "jobs = [j for arm in plan(cells, 10).values() for j in arm]\n"
             f"assert not any(finished(*job_paths(Path({str(tmp_path)!r}), j), j.config) for j in jobs)\n"
             "assert 'stable_baselines3' not in sys.modules, 'imported'\n")
    result = subprocess.run([sys.executable, "-c", check], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr


def test_sb3_cells_share_their_her_runs_and_run_one_seed_per_job():
    text = (SB3_CELL + 'runs = 3\ntimesteps = 100\n' + SB3_CELL.replace("cells.s", "cells.t") +
            'runs = 2\ntimesteps = 100\nlam = 0.5\n')
    cells = {c.name: c for c in load_study_text(text)}
    assert cells["s"].runner == "sb3"
    jobs = plan(list(cells.values()), 10)
    her, oymb, half = (arm_name(arm) for arm in cells["s"].arms + cells["t"].arms[1:])
    assert sorted(jobs) == sorted([her, oymb, half]) and her.startswith("DQN-BitFlippingEnv-her-")
    assert [j.name for j in jobs[her]] == ["runs-0000-0000", "runs-0001-0001", "runs-0002-0002"]
    assert [j.config.lam for j in jobs[half]] == [0.5, 0.5]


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


def test_run_study_refuses_a_bad_chunk_size(tmp_path):
    with pytest.raises(StudyError, match="--chunk-runs must be a positive integer, got 0"):
        run_study(ROOT / "studies" / "smoke.toml", tmp_path, chunk_runs=0)


def test_the_confirmatory_study_is_registered_with_its_hypotheses():
    path = ROOT / "studies" / "confirm.toml"
    cells = {cell.name: cell for cell in load_study(path)}
    assert {cell.config.seed for cell in cells.values()} == {10000}  # fresh seeds
    found = {h.family: h for h in load_hypotheses(path)}
    assert {f: len(h.cells) * len(h.compare) for f, h in found.items()} == {
        "replication": 3, "rivals": 16, "multiple goals": 3, "difficulty": 10, "robotics": 1}
    assert {c for h in found.values() for c in h.cells} == set(cells)  # every cell is tested


def test_the_second_confirmatory_study_is_registered_with_its_hypotheses_and_plan():
    """Fresh seeds no other study's runs touch; every cell tested and planned from an earlier
    cell (oymb.analysis.confirm2); the rule judged for harm on every lockstep task and BitFlipping
    cell of the first (FetchReach at the zoo's entry, by its own hypothesis)."""
    from oymb.analysis.confirm2 import PLANNED

    path = ROOT / "studies" / "confirm-2.toml"
    cells = {cell.name: cell for cell in load_study(path)}
    assert {cell.config.seed for cell in cells.values()} == {70000}
    used = range(70000, 70000 + max(cell.config.runs for cell in cells.values()))
    for other in sorted(set((ROOT / "studies").glob("*.toml")) - {path}):
        for cell in load_study(other):
            first = cell.config.seed
            assert not set(range(first, first + cell.config.runs)) & set(used), (other.name, cell.name)
    found = {h.name: h for h in load_hypotheses(path)}
    assert {c for h in found.values() for c in h.cells} == set(cells) == set(PLANNED)
    no_harm = found["rule-no-harm"]
    assert (no_harm.claim, no_harm.compare) == ("non-inferior", (("oymb-capped", "her"),))
    def setting(cell):
        config = cell.config
        return config.task if cell.runner == "lockstep" else (
            config.env, config.env_kwargs["n_bits"], config.her_strategy)

    first = {setting(cell) for cell in load_study(ROOT / "studies" / "confirm.toml")
             if cell.runner == "lockstep" or cell.config.env == "BitFlippingEnv"}
    judged = {setting(cells[c]) for c in no_harm.cells}
    assert judged == first - {("BitFlippingEnv", 18, "final")}  # HER never succeeded there: no ratio


def test_a_hypothesis_naming_an_unknown_cell_or_variant_is_refused(tmp_path):
    base = '[cells.a]\ntask = "robo-easy"\n'
    for bad, message in [('cells = ["b"]\ncompare = [["oymb", "her"]]', "unknown cell 'b'"),
                         ('cells = ["a"]\ncompare = [["per", "her"]]', "all variants of cell 'a'")]:
        study = tmp_path / "study.toml"
        study.write_text(base + f'[hypotheses.h]\nfamily = "f"\ntext = "t"\n{bad}\n')
        with pytest.raises(StudyError, match=message):
            load_study(study)


def test_a_hypothesis_may_claim_non_inferiority_and_is_judged_so(tmp_path):
    import pandas as pd

    from oymb.analysis.confirm_report import hypothesis_table

    base = '[cells.a]\ntask = "robo-easy"\n[hypotheses.h]\nfamily = "f"\ntext = "t"\ncells = ["a"]\n'
    study = tmp_path / "study.toml"
    study.write_text(base + 'compare = [["oymb", "her"]]\nclaim = "non-inferior"\n')
    (h,) = load_hypotheses(study)
    assert h.claim == "non-inferior"
    runs = np.arange(12)
    finals = {"her": 100 + 3 * (runs % 4), "oymb": 98 + 3 * (runs % 4)}  # 2% fewer: within the margin
    frame = pd.DataFrame([{"variant": v, "run": r, "episode": 0, "cumulative_successes": float(finals[v][r])}
                          for v in finals for r in runs])
    (row,) = hypothesis_table({"a": frame}, [h]).itertuples()
    assert (row.verdict, row.claim_verdict) == ("at least as well", "reproduced")
    study.write_text(base + 'compare = [["oymb", "her"]]\nclaim = "better"\n')
    with pytest.raises(StudyError,
                       match="claim must be one of 'helps', 'non-inferior', 'keeps-half', got 'better'"):
        load_hypotheses(study)


def _finals_frame(finals: dict):
    import pandas as pd

    return pd.DataFrame([{"variant": v, "run": r, "episode": 0, "cumulative_successes": float(x)}
                         for v, runs in finals.items() for r, x in enumerate(runs)])


def test_identical_arms_are_at_least_as_well_not_inconclusive(tmp_path):
    """A rule that reduces to the baseline on a task gives the same runs: their ratio is 1 with
    the interval [1, 1], and a non-inferiority claim holds."""
    from oymb.analysis.confirm_report import hypothesis_table

    study = tmp_path / "study.toml"
    study.write_text('[cells.a]\ntask = "robo-easy"\n[hypotheses.h]\nfamily = "f"\ntext = "t"\n'
                     'cells = ["a"]\ncompare = [["oymb", "her"]]\nclaim = "non-inferior"\n')
    same = 20 + 7 * (np.arange(12) % 5)
    (row,) = hypothesis_table({"a": _finals_frame({"her": same, "oymb": same})},
                              load_hypotheses(study)).itertuples()
    assert (row.ratio, row.ratio_ci_low, row.ratio_ci_high, row.p_value) == (1, 1, 1, 1)
    assert (row.verdict, row.claim_verdict) == ("at least as well", "reproduced")


def test_a_hypothesis_may_claim_half_of_the_boxs_gain(tmp_path):
    """"keeps-half" judges the variant against the per-run midpoint of the box and the baseline:
    three quarters of the gain kept is reproduced, a quarter is not."""
    from oymb.analysis.confirm_report import hypothesis_table

    base = ('[cells.a]\ntask = "robo-easy"\nvariants = ["her", "oymb", "oymb-capped"]\n'
            '[hypotheses.h]\nfamily = "f"\ntext = "t"\ncells = ["a"]\nclaim = "keeps-half"\n')
    study = tmp_path / "study.toml"
    study.write_text(base + 'compare = [["oymb-capped", "oymb", "her"]]\n')
    (h,) = load_hypotheses(study)
    runs = np.arange(16)
    her, box = 100 + 5 * (runs % 4), 200 + 5 * (runs % 3)
    for kept, verdicts in [(0.75, ("helps", "reproduced")), (0.25, ("hurts", "not reproduced"))]:
        frame = _finals_frame({"her": her, "oymb": box, "oymb-capped": her + kept * (box - her)})
        (row,) = hypothesis_table({"a": frame}, [h]).itertuples()
        assert row.baseline == "(oymb + her) / 2"
        mean_her, mean_box = her.mean(), box.mean()
        midpoint = (mean_box + mean_her) / 2
        assert row.ratio == pytest.approx((mean_her + kept * (mean_box - mean_her)) / midpoint)
        assert (row.verdict, row.claim_verdict) == verdicts
    study.write_text(base + 'compare = [["oymb-capped", "her"]]\n')
    with pytest.raises(StudyError,
                       match=r"compare \['oymb-capped', 'her'\] must be \[variant, box, baseline\]"):
        load_hypotheses(study)


def test_a_hypothesis_may_judge_steps_to_greedy_success_or_evaluation_success(tmp_path):
    """Steps to the first greedy evaluation at 90% success are judged as speed (the baseline's
    mean steps over the variant's; a run that never got there counts its budget); the last
    evaluation's success rate is judged as it is."""
    import pandas as pd

    from oymb.analysis.confirm_report import hypothesis_table

    base = '[cells.a]\ntask = "robo-easy"\n[hypotheses.h]\nfamily = "f"\ntext = "t"\ncells = ["a"]\n'
    study = tmp_path / "study.toml"
    rows = []
    for run in range(12):
        reach = {"her": 4000 if run else None, "oymb": 2000}  # HER's run 0 never gets there
        for variant, at in reach.items():
            rows.append({"variant": variant, "run": run, "phase": "train", "episode": 0, "timesteps": 6000,
                         "cumulative_successes": 10.0, "eval_success": np.nan})
            for step in range(1000, 6001, 1000):
                rows.append({"variant": variant, "run": run, "phase": "eval", "episode": 0,
                             "timesteps": step, "cumulative_successes": np.nan,
                             "eval_success": 1.0 if at is not None and step >= at else 0.5 * (run % 2)})
    frame = pd.DataFrame(rows)
    study.write_text(base + 'compare = [["oymb", "her"]]\nmetric = "steps_to_eval_success"\n')
    (row,) = hypothesis_table({"a": frame}, load_hypotheses(study)).itertuples()
    assert (row.metric, row.baseline_final_mean, row.variant_final_mean) == (
        "steps_to_eval_success", (11 * 4000 + 6000) / 12, 2000)
    assert row.ratio == pytest.approx((11 * 4000 + 6000) / 12 / 2000) and row.verdict == "helps"
    study.write_text(base + 'compare = [["oymb", "her"]]\nmetric = "eval_success"\n')
    (row,) = hypothesis_table({"a": frame}, load_hypotheses(study)).itertuples()
    assert (row.baseline_final_mean, row.variant_final_mean) == (11 / 12, 1.0)  # HER run 0 ends at 0
    study.write_text(base + 'compare = [["oymb", "her"]]\nmetric = "successes"\n')
    with pytest.raises(StudyError, match="metric must be one of 'final_successes', 'eval_success', "
                                         "'steps_to_eval_success', got 'successes'"):
        load_hypotheses(study)


def test_set_overrides_a_setting_in_every_cell_and_the_results_say_so(tmp_path):
    cells = load_study(ROOT / "studies" / "fetch-cluster.toml", parse_overrides(["timesteps=300", "runs=1"]))
    assert [(c.config.timesteps, c.config.runs) for c in cells] == [(300, 1)]
    assert recorded_study_file(ROOT / "studies" / "smoke.toml", {"runs": 1})["overrides"] == {"runs": 1}
    for bad in ("timesteps", "=3", "timesteps=[1,"):
        with pytest.raises(StudyError, match="expected KEY=VALUE"):
            parse_overrides([bad])


def resident_mib() -> float:
    status = Path("/proc/self/status").read_text().splitlines()
    (line,) = (line for line in status if line.startswith("VmRSS:"))
    return int(line.split()[1]) / 1024


@pytest.mark.skipif(not Path("/proc/self/clear_refs").exists(), reason="needs Linux's clear_refs")
def test_a_job_in_a_reused_worker_reports_its_own_peak_memory():
    """Ray runs many jobs in one worker: a small job after a big allocation reports its own peak."""
    big = np.ones(80_000_000)  # 610 MiB, touched
    del big
    before = resident_mib()
    peak = run_job(TrainConfig("robo-easy", runs=1, episodes=1).to_dict())["peak_rss_mib"]
    assert round(before, 1) <= peak < before + 300  # the job reports its peak to 0.1 MiB
