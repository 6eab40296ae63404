"""The committed data, one study at a time: every study with a ``[study]`` header (studies/*.toml,
read by ``oymb.experiments.studies.study_headers``) and the paper-scale results in data/results,
which have none (the case ``results``).

For each study: every cell of its file committed in its record, from one clean commit, at its
seeds, runs and pinned kernels, made from the study file as registered (its hash); a confirmatory
study, and an exploratory one whose file says it was fixed before any job ran, registered before
its data; every table its header names recomputed from the cells and equal to the committed one;
and REPORT.md or its study page showing each table and figure. What is particular to one study
(the decision rule by hand, the zoo's budget, the why-study's ordering, confirm's random play and
aggregates) follows as cases named by it.

Each study's cells are read once per session (``cells``) and each study's tables recomputed once
(``recomputed``): the why-study's gains read the cells of five other studies, the same objects the
other studies' cases check.
"""

import hashlib
import json
import shutil
from functools import cache
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from committed_helpers import (
    DATA,
    ROOT,
    assert_fixed_before_its_data,
    assert_report_shows,
    assert_same_table,
    git,
    registered_at,
)
from scipy import stats

from oymb.analysis import aggregates, confirm2, confirm_report, study_report, why, why_rule, zoo_report
from oymb.analysis.report import load_results, results_table
from oymb.analysis.stats import ALPHA, MARGIN, holm
from oymb.envs.tasks import PAPER_TASKS, TASKS
from oymb.experiments import provenance
from oymb.experiments.result_files import read_diagnostics, read_verified_csv
from oymb.experiments.studies import DEFAULT_NOTEBOOK, registered_digest, study_headers
from oymb.experiments.study import StudyError, cell_paths, check_record, finished, load_hypotheses, load_study

HEADERS = {h.name: h for h in study_headers(ROOT / "studies")}
STUDIES = sorted(HEADERS)
RESULTS = "results"
"""The paper-scale results (data/results/<task>.*): no study file, no header."""

SEED_BASES = {"beyond": 0, "sb3": 0, "confirm": 10000, "fidelity": 20000, "zoo": 30000,
              "zoo-maze-pilot": 32000, "zoo-compare": 33000, "zoo-task-pilot": 35000,
              "zoo-continuing-pilot": 36000, "zoo-umaze": 37000,
              "why-pilot": 40000, "why": 50000, "why-rule": 60000, "confirm-2": 70000}
"""Each committed study's seed base, as its file says (a study added since has its own base, or 0)."""
UNPINNED = {"confirm"}
"""Studies that ran before the kernels were pinned (their cells record no kernel settings)."""
GROWN = {"why-pilot": 2}
"""A pilot grown after its first cells ran (its file says so): the commits its cells ran at; each
cell made from the file as it was at its own commit, not as it is now."""
FIXED = {"why", "why-rule"}
"""Exploratory studies whose files say they were fixed before any of their jobs ran; with every
confirmatory study, their files are checked to precede their data."""
NOT_RECOMPUTED = {
    "sb3_bitflip": "notebooks/sb3.ipynb computes it inline; no oymb.analysis function to recompute it",
    "confirm_difficulty": "the random play of every task takes 20 s: test_confirm_difficulty_is_the_oymb_"
                          "her_verdicts_beside_random_play checks it against the verdicts and one task's",
}
"""The tables of a header that are not recomputed whole, and why."""


@pytest.fixture(scope="module", autouse=True)
def parsed_once():
    """Each source file parsed once for the code fingerprints ``finished`` compares (it walks the
    imports of the runner's modules again for every cell): keyed by the file's text, so a
    fingerprint is still that of the sources as they are."""
    walk = provenance._oymb_imports
    found = cache(lambda path, text: frozenset(walk(path)))
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(provenance, "_oymb_imports",
                      lambda path: set(found(Path(path), Path(path).read_text())))
        yield


def path_of(study: str) -> Path:
    return HEADERS[study].path


def record_of(study: str) -> Path:
    return ROOT / HEADERS[study].record


def meta(study: str, cell) -> dict:
    return json.loads(cell_paths(record_of(study), cell)[1].read_text())


@cache
def design(study: str) -> tuple:
    return tuple(load_study(path_of(study)))


@cache
def cells(study: str) -> why.Cells:
    """Rows and diagnostics of each committed cell, each checked against its JSON: read once."""
    return why.study_cells(path_of(study), record_of(study))


def frames(study: str) -> dict[str, pd.DataFrame]:
    return {name: frame for name, (frame, _) in cells(study).items()}


@cache
def paper_cells() -> why.Cells:
    found = {}
    for task in PAPER_TASKS:
        csv, meta_file = DATA / "results" / f"{task}.csv.gz", DATA / "results" / f"{task}.json"
        found[task] = (read_verified_csv(csv, meta_file), read_diagnostics(csv, meta_file))
    return found


@cache
def verdicts(study: str) -> pd.DataFrame:
    """The study's verdicts recomputed from its cells (by its own notebook's function)."""
    hypotheses = load_hypotheses(path_of(study))
    if HEADERS[study].notebook == "notebooks/confirm_2.ipynb":
        return confirm_report.hypothesis_table(frames(study), hypotheses,
                                               {name: d for name, (_, d) in cells(study).items()})
    if HEADERS[study].notebook == "notebooks/confirm.ipynb":
        return confirm_report.hypothesis_table(frames(study), hypotheses)
    return why.why_table(cells(study), hypotheses)


def every_cell() -> dict:
    """``why.every_cell`` from the cells read once here: the paper's tasks and why.STUDIES'."""
    found = {("paper", task): pair for task, pair in paper_cells().items()}
    for key, (file, folder) in why.STUDIES.items():
        name = Path(file).stem
        assert ROOT / HEADERS[name].record == DATA / folder, key
        found |= {(key, cell): pair for cell, pair in cells(name).items()}
    return found


def standard_tables(study: str) -> dict[str, pd.DataFrame]:
    prefix = HEADERS[study].prefix
    made = {stem.replace("study", prefix, 1): table
            for stem, table in study_report.study_tables(frames(study)).items()}
    made[f"{prefix}_time"] = study_report.time_table(path_of(study), record_of(study))
    hypotheses = load_hypotheses(path_of(study))
    if hypotheses:
        made[f"{prefix}_hypotheses"] = confirm_report.hypothesis_table(frames(study), hypotheses)
    return made


def zoo_tables(study: str) -> dict[str, pd.DataFrame]:
    runs = zoo_report.runs_table(frames(study), list(design(study)))
    made = {"runs": runs, "summary": zoo_report.summary_table(runs, list(design(study))),
            "comparison": zoo_report.comparison_table(runs),
            "time": study_report.time_table(path_of(study), record_of(study))}
    return {f"{HEADERS[study].prefix}_{stem}": table for stem, table in made.items()}


def confirm_tables(study: str) -> dict[str, pd.DataFrame]:
    every, hypotheses = frames(study), load_hypotheses(path_of(study))
    return {"confirm_verdicts": verdicts(study),
            "confirm_batches": confirm_report.batch_success(every, list(design(study))),
            "confirm_goals": confirm_report.goal_table(every["G-robo-multi"]),
            "confirm_fetch_steps": confirm_report.steps_table(every["F-fetchreach-sac"]),
            "confirm_learning": confirm_report.learning_table(every),
            "confirm_aggregates": aggregates.aggregate_table(aggregates.family_scores(every, hypotheses))}


def confirm_2_tables(study: str) -> dict[str, pd.DataFrame]:
    return {"confirm_2_verdicts": verdicts(study),
            "confirm_2_outcomes": confirm2.leads_table(verdicts(study)),
            "confirm_2_plan": confirm2.plan_table(path_of(study), ROOT),
            "confirm_2_cost": why_rule.cost_by_cell(path_of(study), record_of(study))}


def why_tables(study: str) -> dict[str, pd.DataFrame]:
    table, cell_list, found = verdicts(study), list(design(study)), cells(study)
    gains = why.gain_table(every_cell(), runners=why.every_runner(DATA, ROOT))
    found_leads = why.leads(table, tests=1)
    return {"why_verdicts": table,
            "why_crossing": why.family_table(table, cell_list, found, "crossing", "X-sb3-bitflip"),
            "why_settings": why.family_table(table, cell_list, found, "one setting", "X-lockstep-bitflip",
                                             base="X-lockstep-bitflip"),
            "why_mountaincar": why.family_table(table, cell_list, found, "mountaincar", "M-mountaincar"),
            "why_gains": gains, "why_ordering": why.ordering(gains),
            "why_ordering_by_runner": why.ordering_by_runner(gains),
            "why_cost": why.cost_table(path_of(study), record_of(study), load_hypotheses(path_of(study))),
            "why_leads": why.leads(table, tests=max(1, len(found_leads)))}


def why_rule_tables(study: str) -> dict[str, pd.DataFrame]:
    rule = why_rule.rule_table(verdicts(study), list(design(study)), cells(study))
    return {"why_rule_verdicts": verdicts(study), "why_rule_rule": rule,
            "why_rule_cost": why_rule.cost_by_cell(path_of(study), record_of(study)),
            "why_rule_leads": why.leads(verdicts(study), tests=len(rule))}


def why_pilot_tables(study: str) -> dict[str, pd.DataFrame]:
    jobs = {cell.name: meta(study, cell)["jobs"] for cell in design(study)}
    return {HEADERS[study].prefix: why.pilot_table(cells(study), jobs)}


RECOMPUTE = {  # by the notebook that writes a study's tables
    DEFAULT_NOTEBOOK: standard_tables, "notebooks/zoo.ipynb": zoo_tables,
    "notebooks/confirm.ipynb": confirm_tables, "notebooks/confirm_2.ipynb": confirm_2_tables,
    "notebooks/why.ipynb": why_tables,
    "notebooks/why_rule.ipynb": why_rule_tables, "notebooks/why_pilot.ipynb": why_pilot_tables,
}


@cache
def recomputed(study: str) -> dict[str, pd.DataFrame]:
    """Every table of ``study`` recomputed from its cells, once."""
    if study == RESULTS:
        return {"results": results_table(load_results(DATA / "results"))}
    make = RECOMPUTE.get(HEADERS[study].notebook)
    return {} if make is None else make(study)


def tables_of(study: str) -> tuple[str, ...]:
    return ("results",) if study == RESULTS else HEADERS[study].tables


def committed(name: str) -> pd.DataFrame:
    return pd.read_csv(DATA / "tables" / f"{name}.csv")



# Two halves of the file for the two workers of make test (conftest groups a file's tests on one
# worker): the why-study with the studies whose cells its gains read, and the rest; each half
# reads a study's cells once.
WITH_WHY = {"why", "beyond", "fidelity", "sb3", RESULTS, "why-pilot"}


def half(study: str) -> pytest.MarkDecorator:
    return pytest.mark.xdist_group(f"test_committed.py:{'why' if study in WITH_WHY else 'rest'}")


def by_study(values: list) -> list:
    """``values`` (studies, or tuples led by one) as parameters, each in its study's half."""
    rows = [v if isinstance(v, tuple) else (v,) for v in values]
    return [pytest.param(*row, marks=half(row[0])) for row in rows]


# ---- what every study's record holds

@pytest.mark.parametrize("study", by_study(STUDIES))
def test_every_cell_is_committed_from_one_clean_commit_at_its_seeds_runs_kernels_and_the_files_hash(study):
    path, out, cell_list = path_of(study), record_of(study), design(study)
    assert list(cells(study)) == [cell.name for cell in cell_list]  # every cell committed, rows verified
    if study not in GROWN:  # made from the file as it is now (its registered hash), whatever code made it
        assert [c.name for c in check_record(path, out)] == [c.name for c in cell_list]
    digest, commits, bases = registered_digest(path), set(), set()
    for cell in cell_list:
        saved = meta(study, cell)
        commit = saved["provenance"]["git_commit"]
        assert len(commit) == 40 and not commit.endswith("-dirty"), cell.name  # a clean tree's
        commits.add(commit)
        made_from = digest if study not in GROWN else registered_digest_at(commit, study)
        assert saved["study_file"]["sha256"] == made_from, cell.name
        if HEADERS[study].kind != "confirmatory":  # its config and today's runner code
            assert finished(*cell_paths(out, cell), cell.config), cell.name
        assert saved["config"]["seed"] == cell.config.seed, cell.name
        bases.add(cell.config.seed)
        if study in UNPINNED:
            assert "kernels" not in saved, cell.name
        else:
            assert saved["kernels"]["mode"] == "pinned", cell.name
        frame = cells(study)[cell.name][0]
        assert set(frame.variant) == set(cell.config.variants), cell.name
        for variant in cell.config.variants:
            mine = frame[frame.variant == variant]
            assert sorted(mine.run.unique()) == list(range(cell.config.runs)), (cell.name, variant)
            if cell.runner == "lockstep":  # whole runs: each of its episodes
                episodes = mine.groupby("run").episode.nunique()
                assert (episodes == cell.config.episodes).all(), (cell.name, variant)
    assert len(commits) == GROWN.get(study, 1)  # one code version (a grown pilot: one per growth)
    assert len(bases) == 1 and bases == ({SEED_BASES[study]} if study in SEED_BASES else bases)
    sessions = json.loads((out / "study.json").read_text())["sessions"]
    assert sessions and all(len(s["provenance"]["git_commit"]) == 40
                            and not s["provenance"]["git_commit"].endswith("-dirty") for s in sessions)


@cache
def registered_digest_at(commit: str, study: str) -> str:
    """The registered hash of ``study``'s file as it was at ``commit``."""
    return hashlib.sha256(registered_at(commit, f"studies/{path_of(study).name}")).hexdigest()


def test_no_two_studies_share_a_seed_base_but_the_first_ones_at_0():
    bases = [design(study)[0].config.seed for study in STUDIES]
    taken = [base for base in bases if base]
    assert len(taken) == len(set(taken))
    assert {study: design(study)[0].config.seed for study in SEED_BASES if study in HEADERS} == \
        {study: base for study, base in SEED_BASES.items() if study in HEADERS}


REGISTERED = [s for s in STUDIES if HEADERS[s].kind == "confirmatory" or s in FIXED]


@pytest.mark.parametrize("study", by_study(REGISTERED))
def test_the_study_file_was_registered_before_any_of_its_data_and_never_changed(study):
    sessions = json.loads((record_of(study) / "study.json").read_text())["sessions"]
    ran = tuple(session["provenance"]["git_commit"] for session in sessions)
    folder = HEADERS[study].record.removeprefix("data/")
    assert_fixed_before_its_data(f"studies/{path_of(study).name}", folder, also=ran)


TABLES = [(s, t) for s in [*STUDIES, RESULTS] for t in tables_of(s) if t not in NOT_RECOMPUTED]


@pytest.mark.parametrize(("study", "name"), by_study(TABLES))
def test_every_table_is_recomputed_from_the_cells_and_equals_the_committed_one(study, name):
    made = recomputed(study)
    assert name in made, f"no recomputation of {name} here for the notebook {HEADERS[study].notebook}"
    if made[name].empty:  # a study without that group of cells (fidelity has only A cells)
        assert not (DATA / "tables" / f"{name}.csv").read_text().strip(), name
    else:
        assert_same_table(committed(name), made[name], name)


@pytest.mark.parametrize("study", by_study([*STUDIES, RESULTS]))
def test_a_table_recomputed_but_not_in_the_header_is_empty_and_not_committed(study):
    for name, table in recomputed(study).items():
        if name not in tables_of(study):  # HER alone (a zoo pilot): no comparison, and none left from before
            assert table.empty and not (DATA / "tables" / f"{name}.csv").exists(), name


def test_only_the_named_tables_are_not_recomputed():
    assert set(NOT_RECOMPUTED) <= {t for s in STUDIES for t in tables_of(s)}
    assert set(NOT_RECOMPUTED) == {"sb3_bitflip", "confirm_difficulty"}  # no other table goes unchecked


@pytest.mark.parametrize("study", by_study([*STUDIES, RESULTS]))
def test_report_shows_every_table_verbatim_and_every_figure(study):
    if study == RESULTS:
        assert_report_shows(("results", "table2_hyperparameters", "table1_lidar", "sb3_bitflip"))
    else:
        assert_report_shows(HEADERS[study].tables, HEADERS[study].figures)


# ---- the paper-scale results

@half(RESULTS)
def test_results_every_task_is_committed_at_paper_scale_with_provenance_from_one_commit():
    commits = set()
    for name in PAPER_TASKS:
        task = TASKS[name]
        frame = paper_cells()[name][0]
        saved = json.loads((DATA / "results" / f"{name}.json").read_text())
        assert saved["config"]["runs"] == task.runs and saved["config"]["episodes"] == task.episodes
        counts = frame.groupby(["variant", "run"]).episode.nunique()
        assert set(counts.index.get_level_values(0)) == {"her", "oymb"}
        assert len(counts) == 2 * task.runs and (counts == task.episodes).all()
        commit = saved["provenance"]["git_commit"]
        assert len(commit) == 40 and not commit.endswith("-dirty")  # made from a clean commit
        commits.add(commit)
    assert len(commits) == 1  # one reproduction, one code version
    assert list(committed("results").task) == list(recomputed(RESULTS)["results"].task)


# ---- the studies judged by the one decision rule

JUDGED = {  # study: its families' sizes
    "confirm": None, "confirm-2": {"rule does not hurt": 14, "rule keeps half the gain": 7, "leads": 7,
                                   "robotics": 1, "secondary: greedy evaluation": 15},
    "why": {"crossing": 6, "one setting": 7, "mountaincar": 5},
    "why-rule": {"rule against HER": 9, "rule against OYMB": 9, "OYMB against HER": 9},
}
KEEPS_HALF = "rule-keeps-half"
"""confirm-2's hypothesis whose baseline is the midpoint of the box and HER."""


@pytest.mark.parametrize("study", by_study([s for s in JUDGED if s in HEADERS]))
def test_every_registered_comparison_is_judged_once_with_its_runs_by_holm_and_the_decision_rule(study):
    table, hypotheses = verdicts(study), load_hypotheses(path_of(study))
    runs = {cell.name: cell.config.runs for cell in design(study)}
    expected = [(h.name, h.family, cell, v, "(oymb + her) / 2" if h.name == KEEPS_HALF else b)
                for h in hypotheses for cell in h.cells for v, *_, b in h.compare]
    assert list(table[["hypothesis", "family", "cell", "variant", "baseline"]].itertuples(
        index=False, name=None)) == expected
    assert list(table.runs) == [runs[cell] for _, _, cell, _, _ in expected]
    if JUDGED[study] is None:
        assert len(expected) == 33
    else:
        assert table.family.value_counts().to_dict() == JUDGED[study]
    for family, part in table.groupby("family", sort=False):  # Holm within each family, by hand
        p = part.p_value.to_numpy()
        adjusted, running = np.empty(len(p)), 0.0
        for rank, i in enumerate(np.argsort(p, kind="stable")):
            running = max(running, min(1.0, (len(p) - rank) * p[i]))
            adjusted[i] = running
        np.testing.assert_allclose(part.p_holm, adjusted, rtol=1e-9, err_msg=family)  # 10 digits kept
        assert part.p_holm.to_numpy() == pytest.approx(holm(p))
    claims = {h.name: h.claim for h in hypotheses}
    for r in table.itertuples():  # the one decision rule, on Holm's adjusted p
        defined = not np.isnan([r.ratio, r.ratio_ci_low, r.ratio_ci_high]).any()
        significant = defined and r.p_holm < ALPHA
        helps, hurts = significant and r.ratio_ci_low > 1, significant and r.ratio_ci_high < 1
        at_least = claims[r.hypothesis] == "non-inferior" and defined and r.ratio_ci_low >= MARGIN
        assert r.verdict == ("helps" if helps else "at least as well" if at_least else
                             "hurts" if hurts else "inconclusive"), (r.cell, r.variant, r.baseline)


@pytest.mark.parametrize("study", by_study(["why", "why-rule"]))
def test_every_arm_of_every_cell_is_evaluated_greedily(study):
    for name, (_, diagnostics) in cells(study).items():
        for variant in next(c for c in design(study) if c.name == name).config.variants:
            assert np.isfinite(why.last_evaluation(diagnostics, variant)), (name, variant)


# ---- study by study

@half("confirm")
def test_confirm_a_permutation_p_and_a_ratio_straight_from_scipy():
    row = verdicts("confirm").iloc[0]
    by = confirm_report.finals(frames("confirm")[row.cell])
    variant, baseline = by[row.variant].to_numpy(float), by[row.baseline].to_numpy(float)
    assert row.ratio == pytest.approx(variant.mean() / baseline.mean(), rel=1e-9)
    p = stats.permutation_test((variant, baseline), lambda x, y, axis: x.mean(axis) - y.mean(axis),
                               permutation_type="samples", vectorized=True, n_resamples=10_000,
                               random_state=0).pvalue
    assert row.p_value == pytest.approx(p, rel=1e-9)


@half("confirm")
def test_confirm_difficulty_is_the_oymb_her_verdicts_beside_random_play():
    table, difficulty = committed("confirm_verdicts"), committed("confirm_difficulty")
    oymb_her = table[(table.variant == "oymb") & (table.baseline == "her")].reset_index(drop=True)
    assert list(difficulty.cell) == list(oymb_her.cell)
    for column in ("ratio", "ratio_ci_low", "ratio_ci_high", "p_holm"):
        np.testing.assert_allclose(difficulty[column], oymb_her[column], rtol=1e-12, equal_nan=True)
    assert list(difficulty.verdict) == list(oymb_her.verdict)
    bitflip = next(cell for cell in design("confirm") if cell.name == "N-bitflip-8-final")
    shown = difficulty.set_index("cell").random_play_success["N-bitflip-8-final"]
    assert shown == confirm_report.random_play(bitflip)


@half("confirm")
def test_confirm_aggregates_are_the_interquartile_means_of_each_familys_success_rates():
    shown, every = committed("confirm_aggregates").set_index(["family", "variant"]), frames("confirm")
    for h in load_hypotheses(path_of("confirm")):
        for variant in {v for pair in h.compare for v in pair}:
            runs = [every[name][every[name].variant == variant].groupby("run") for name in h.cells]
            rates = np.concatenate([[r.success.sum() / len(r) for _, r in by] for by in runs])
            row = shown.loc[(h.family, variant)]
            assert row.runs == len(rates) and row.cells == len(h.cells)
            assert row.iqm == pytest.approx(stats.trim_mean(rates, 0.25), rel=1e-9)
            assert row.iqm_ci_low <= row.iqm <= row.iqm_ci_high


@half("confirm")
def test_confirm_is_the_reports_first_study():
    report = (ROOT / "REPORT.md").read_text()
    assert report.index("## The confirmatory study") < report.index("## Beyond the paper")


@half("confirm")
def test_confirm_record_is_refused_when_its_study_file_or_a_cell_changed(tmp_path):
    record, study = tmp_path / "confirm", tmp_path / "confirm.toml"
    shutil.copytree(DATA / "confirm", record)
    study.write_text(path_of("confirm").read_text().replace("runs = 20", "runs = 21", 1))
    with pytest.raises(StudyError, match="was not made from .* as it is now"):
        check_record(study, record)
    name = design("confirm")[0].name
    (record / name / f"{name}.parquet").write_bytes(b"")
    with pytest.raises(Exception, match=name):
        check_record(path_of("confirm"), record)


@half("confirm-2")
def test_confirm_2_design_section_is_as_registered():
    fixed = git("log", "--diff-filter=A", "--format=%H", "--", "studies/confirm-2.toml")
    design_then = git("show", f"{fixed}:docs/design.md")
    section = design_then[design_then.index("## Second confirmatory study"):].split("\n## ", 1)[0]
    assert section in (ROOT / "docs" / "design.md").read_text()  # the section as registered, unchanged


@half("confirm-2")
def test_confirm_2_keeps_half_ratio_is_the_rule_over_the_midpoint_of_the_box_and_her():
    row = verdicts("confirm-2")[verdicts("confirm-2").hypothesis == KEEPS_HALF].iloc[0]
    final = confirm_report.finals(frames("confirm-2")[row.cell])
    midpoint = (final["oymb"] + final["her"]) / 2
    assert row.ratio == pytest.approx(final["oymb-capped"].mean() / midpoint.mean(), rel=1e-9)


@half("confirm-2")
def test_confirm_2_each_outcome_follows_its_lead_and_verdict():
    for r in recomputed("confirm-2")["confirm_2_outcomes"].itertuples():
        assert r.outcome == confirm2.outcome(r.hypothesis, r.verdict)


@half("why")
def test_why_gains_span_the_paper_confirm_and_why_and_every_cell_is_why_every_cell():
    assert set(recomputed("why")["why_gains"].study) >= {"paper", "confirm", "why"}
    shared = every_cell()  # what the why notebook reads, from the cells read once here
    assert list(shared) == list(why.every_runner(DATA, ROOT))


@half("why-rule")
def test_why_rule_every_cell_runs_three_arms_of_12_runs():
    for cell in design("why-rule"):
        assert set(cell.config.variants) == {"her", "oymb", "oymb-capped"}, cell.name
        assert cell.config.runs == 12, cell.name


ZOO = [s for s in STUDIES if HEADERS[s].notebook == "notebooks/zoo.ipynb"]


@pytest.mark.parametrize("study", by_study(ZOO))
def test_zoo_every_cell_trains_its_seeds_in_whole_episodes_to_its_budget_and_evaluates_on_time(study):
    for cell in design(study):
        frame = frames(study)[cell.name]
        train = frame[frame.phase == "train"]
        assert sorted(train.seed.unique()) == [cell.config.seed + i for i in range(cell.config.runs)]
        budget = cell.config.timesteps or 20_000  # 0: the FetchReach entry's n_timesteps
        for _, steps in train.groupby(["variant", "run"]).timesteps:  # whole episodes, to the budget
            lengths = steps.sort_values().diff().fillna(steps.min())  # each episode's steps
            assert steps.max() <= budget and budget - steps.max() < lengths.max()
        evals = frame[frame.phase == "eval"].groupby(["variant", "run"]).timesteps
        assert (evals.size() == budget // cell.config.eval_freq).all() and (evals.max() == budget).all()


@pytest.mark.parametrize("study", by_study(ZOO))
def test_zoo_runs_and_comparison_by_hand(study):
    prefix, every = HEADERS[study].prefix, frames(study)
    runs, comparison = recomputed(study)[f"{prefix}_runs"], recomputed(study)[f"{prefix}_comparison"]
    paired = [cell for cell in design(study) if "oymb" in cell.config.variants]
    assert list(comparison.get("cell", [])) == [cell.name for cell in paired]
    assert list(comparison.get("runs", [])) == [cell.config.runs for cell in paired]
    for r in runs.itertuples():  # by hand: the first evaluation at 90% or more, the last one
        frame = every[r.cell]
        evals = frame[(frame.phase == "eval") & (frame.run == r.run) & (frame.variant == r.variant)]
        reached = evals[evals.eval_success >= 0.9].timesteps
        assert np.isnan(r.steps_to_90pct) == (len(reached) == 0)
        assert len(reached) == 0 or r.steps_to_90pct == reached.min()
        assert r.final_eval_return == evals.sort_values("timesteps").eval_return.iloc[-1]


def test_the_studies_are_read_from_their_headers():
    assert set(SEED_BASES) <= set(STUDIES)  # none of the committed studies lost its header
