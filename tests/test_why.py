"""The why-study's analysis (oymb/analysis/why.py): a cell's gain and candidates read from its
rows and diagnostics, and the ordering of gains by each candidate."""

import numpy as np
import pandas as pd
import pytest

from oymb.analysis.why import PREDICTORS, cell_facts, gain_table, ordering, pilot_table


def cell(her_finals, oymb_finals, her_share=0.1, oymb_share=0.3, episodes=4):
    rows = []
    for variant, finals, share in (("her", her_finals, her_share), ("oymb", oymb_finals, oymb_share)):
        for run, final in enumerate(finals):
            successes = np.zeros(episodes, int)
            successes[:final] = 1  # final successes in the first episodes
            rows += [{"variant": variant, "run": run, "episode": e, "success": int(successes[e]),
                      "cumulative_successes": int(successes[: e + 1].sum()), "nonzero_fraction": share}
                     for e in range(episodes)]
    return pd.DataFrame(rows)


def test_a_cells_gain_is_the_ratio_of_mean_finals_and_its_shares_are_read_per_arm():
    facts = cell_facts(cell([1, 3], [2, 4]))
    assert facts["runs"] == 2 and facts["her_final_mean"] == 2 and facts["oymb_final_mean"] == 3
    assert facts["gain"] == pytest.approx(1.5)
    assert facts["her_success_rate"] == pytest.approx(4 / 8)
    assert facts["her_batch_share"] == pytest.approx(0.1) and facts["extra_share"] == pytest.approx(0.2)
    assert np.isnan(facts["reuse"]) and np.isnan(facts["overestimation"])  # no diagnostics
    assert np.isnan(facts["reuse_per_update"])


def test_diagnostics_give_reuse_and_overestimation_against_hers():
    diagnostics = pd.DataFrame({
        "variant": ["her", "her", "oymb", "oymb"], "real_reuse_mean": [np.nan, np.nan, 10.0, 30.0],
        "relabelled_reuse_mean": [np.nan, np.nan, 20.0, 5.0], "q_start": [1.0, 1.0, 3.0, 5.0],
        "discounted_return": [0.5, 0.5, 0.0, 0.0], "updates": [10, 10, 10, 60]})
    facts = cell_facts(cell([1, 3], [2, 4]), diagnostics)
    assert facts["reuse"] == pytest.approx((20 + 30) / 2)  # the larger pool's, per period
    assert facts["reuse_per_update"] == pytest.approx((20 / 10 + 30 / 60) / 2)  # comparable across runners
    assert facts["overestimation"] == pytest.approx(4.0 - 0.5)
    sb3 = diagnostics.rename(columns={"updates": "samples"}).drop(columns=["q_start"])
    facts = cell_facts(cell([1, 3], [2, 4]), sb3)  # Stable-Baselines3 counts its period's samples
    assert facts["reuse_per_update"] == pytest.approx(1.25) and np.isnan(facts["overestimation"])


def test_a_candidate_that_orders_every_gain_comes_first_with_rho_one():
    cells = {("s", f"c{i}"): (cell([2, 2], [k, k], her_share=0.1, oymb_share=0.1 + 0.1 * k), None)
             for i, k in enumerate([1, 2, 3, 4])}
    table = gain_table(cells)
    assert list(table.gain) == pytest.approx([0.5, 1.0, 1.5, 2.0])
    ranked = ordering(table)
    assert set(ranked.predictor) == set(PREDICTORS)
    assert ranked.predictor[0] == "extra_share" and ranked.spearman_rho[0] == pytest.approx(1.0)
    assert ranked.set_index("predictor").cells["reuse_per_update"] == 0  # never measured: no rho
    assert np.isnan(ranked.set_index("predictor").spearman_rho["reuse_per_update"])


def test_the_ordering_ranks_a_gain_of_zero_and_leaves_out_a_cell_without_one():
    shares = {"c0": (0, 0.1), "c1": (1, 0.2), "c2": (2, 0.3), "c3": (3, 0.4)}  # OYMB's finals, its share
    cells = {("s", name): (cell([2, 2], [k, k], oymb_share=share), None)
             for name, (k, share) in shares.items()}
    cells[("s", "floor")] = (cell([0, 0], [1, 2], oymb_share=0.9), None)  # HER never succeeded: no gain
    ranked = ordering(gain_table(cells)).set_index("predictor")
    assert ranked.cells["extra_share"] == 4 and ranked.spearman_rho["extra_share"] == pytest.approx(1.0)


def test_a_cell_without_both_arms_or_whose_her_never_succeeds_has_no_gain():
    lone = cell([1, 1], [1, 1]).query("variant == 'her'")
    table = gain_table({("s", "lone"): (lone, None), ("s", "floor"): (cell([0, 0], [1, 2]), None)})
    assert list(table.cell) == ["floor"] and np.isnan(table.gain[0])


def test_the_pilot_table_says_who_learned_and_what_a_run_cost():
    frame = cell([0, 0], [1, 3])
    diagnostics = pd.DataFrame({"variant": ["oymb"] * 4, "run": [0, 0, 1, 1],
                                "eval_success": [0.0, 0.5, np.nan, 1.0]})
    jobs = {"c": [{"arm": "robo-hard-her-0a1b2c3d4e", "wall_time_s": 10.0},
                  {"arm": "robo-hard-oymb-0a1b2c3d4e", "wall_time_s": 30.0},
                  {"arm": "robo-hard-oymb-real-0a1b2c3d4e", "wall_time_s": 99.0},  # other variants'
                  {"arm": "robo-hard-oymb-her-0a1b2c3d4e", "wall_time_s": 99.0}]}  # (not HER's)
    table = pilot_table({"c": (frame, diagnostics)}, jobs).set_index("variant")
    assert table.runs_learning.to_dict() == {"her": 0, "oymb": 2}
    assert table.final_mean["oymb"] == 2 and table.last_eval_success["oymb"] == pytest.approx(0.75)
    assert np.isnan(table.last_eval_success["her"])
    assert table.seconds_per_run.to_dict() == {"her": 5.0, "oymb": 15.0}


WHY_STUDY = '''
[defaults]
seed = 50000
variants = ["her", "oymb"]
runs = 2
eval_episodes = 1

[cells.X-lockstep-bitflip]
task = "bitflip-8"
episodes = 40
eval_every = 20

[cells.X-sb3-bitflip]
runner = "sb3"
algo = "DQN"
env = "BitFlippingEnv"
env_kwargs = { n_bits = 4, continuous = false, max_steps = 4 }
timesteps = 400
eval_every = 200
algo_kwargs = { learning_starts = 50 }

[cells.S-target-update]
task = "bitflip-8"
episodes = 40
eval_every = 20
target_update = 50

[cells.M-mountaincar]
task = "mountaincar"
episodes = 3
eval_every = 3
variants = ["her", "oymb", "oymb-real", "oymb-her"]

[hypotheses.crossing]
family = "crossing"
text = "the agent or the task"
cells = ["X-lockstep-bitflip", "X-sb3-bitflip"]
compare = [["oymb", "her"]]

[hypotheses.one-setting]
family = "one setting"
text = "one setting"
cells = ["S-target-update"]
compare = [["oymb", "her"]]

[hypotheses.mountaincar]
family = "mountaincar"
text = "the parts"
cells = ["M-mountaincar"]
compare = [["oymb", "her"], ["oymb-real", "her"], ["oymb-her", "her"]]
'''


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    """A small why-study trained and its notebook rendered into a data root of its own."""
    import subprocess
    import sys

    from study_helpers import ROOT

    root = tmp_path_factory.mktemp("why")
    study = root / "why.toml"
    study.write_text(WHY_STUDY)
    data = root / "data"
    trained = subprocess.run([sys.executable, "-m", "oymb", "study", str(study), "--out", str(data / "why")],
                             capture_output=True, text=True, timeout=600)
    assert trained.returncode == 0, trained.stderr
    parameters = {"root": data, "study": study, "out": data / "why", "one_setting_base": "X-lockstep-bitflip",
                  "repository": ROOT}
    notebook = subprocess.run(
        [sys.executable, "-m", "papermill", "--no-progress-bar", "-k", "python3",
         str(ROOT / "notebooks" / "why.ipynb"), str(root / "why.ipynb"),
         *[part for key, value in parameters.items() for part in ("-p", key, str(value))]],
        capture_output=True, text=True, timeout=600, cwd=root)
    assert notebook.returncode == 0, notebook.stderr[-3000:]
    return study, data


def test_the_why_notebook_renders_every_table_from_the_cells(rendered):
    from oymb.analysis import why
    from oymb.experiments.study import load_hypotheses

    study, data = rendered
    tables = data / "tables"
    hypotheses = load_hypotheses(study)
    cells = why.study_cells(study, data / "why")
    verdicts = why.why_table(cells, hypotheses)
    assert (data / "figures" / "why_gain.png").stat().st_size > 0
    pd.testing.assert_frame_equal(pd.read_csv(tables / "why_verdicts.csv"), verdicts, check_dtype=False)
    assert list(verdicts.family) == ["crossing", "crossing", "one setting", "mountaincar", "mountaincar",
                                     "mountaincar"]
    assert verdicts.variant_eval.notna().all() and verdicts.baseline_eval.notna().all()  # all evaluate
    crossing = pd.read_csv(tables / "why_crossing.csv")
    assert list(zip(crossing.agent, crossing.task, crossing.moved)) == [
        ("lockstep", "bitflip-8", "episodes=40, capacity=640"),  # its budget, and the memory that follows it
        ("sb3", "bitflip-4", "(SB3 runner)")]
    assert list(crossing.columns) == why.FAMILY_COLUMNS
    assert list(crossing.cell) == ["X-lockstep-bitflip", "X-sb3-bitflip"]
    assert np.isnan(crossing.ratio_over_it[1])  # the reference's own row has no ratio over itself
    settings = pd.read_csv(tables / "why_settings.csv")
    assert list(settings.moved) == ["target_update=50"]
    cost = pd.read_csv(tables / "why_cost.csv").set_index("family")
    assert list(cost.index) == ["crossing", "one setting", "mountaincar", "all"]
    assert cost.paired_runs.to_dict() == {"crossing": 4, "one setting": 2, "mountaincar": 2, "all": 8}
    assert cost.jobs["crossing"] == 2 + 2 * 2  # a lockstep job per arm, an SB3 job per run
    assert cost.job_hours["all"] == pytest.approx(cost.job_hours.drop("all").sum())
    gains = pd.read_csv(tables / "why_gains.csv")
    assert set(gains.study) == {"why"} and len(gains) == 4  # only this root's cells
    assert set(pd.read_csv(tables / "why_ordering.csv").predictor) == set(PREDICTORS)
    within = pd.read_csv(tables / "why_ordering_by_runner.csv")
    assert set(within.runner) == {"lockstep", "sb3"} and len(within) == 2 * len(PREDICTORS)


def test_a_setting_moved_is_named_against_its_base_cell(tmp_path):
    from oymb.analysis.why import agent_and_task, moved_from_defaults, settings_moved
    from oymb.experiments.study import load_study

    path = tmp_path / "s.toml"
    path.write_text('[cells.a]\ntask = "bitflip-8"\n[cells.b]\ntask = "bitflip-8"\nhidden = [64, 64]\n'
                    'loss = "huber"\nruns = 3\n')
    a, b = load_study(path)
    assert settings_moved(b, a) == "hidden=64x64, loss=huber" and settings_moved(a, a) == "none"
    assert agent_and_task(a) == ("lockstep", "bitflip-8")
    assert moved_from_defaults(b) == "hidden=64x64, loss=huber" and moved_from_defaults(a) == "none"


def test_an_sb3_env_is_named_as_the_task_it_is_the_base_of(tmp_path):
    from study_helpers import SB3_CELL

    from oymb.analysis.why import agent_and_task, moved_from_defaults
    from oymb.experiments.study import load_study

    path = tmp_path / "s.toml"
    path.write_text(SB3_CELL + 'timesteps = 100\n[cells.r]\nrunner = "sb3"\nalgo = "DQN"\n'
                    'env = "oymb/RoboMedium-v0"\ntimesteps = 100\n')
    bits, robo = load_study(path)
    assert agent_and_task(bits) == ("sb3", "bitflip-4") and agent_and_task(robo) == ("sb3", "robo-medium")
    assert moved_from_defaults(robo) == "(SB3 runner)"


def test_leads_are_the_comparisons_with_a_verdict_or_an_interval_off_one_with_their_power():
    from oymb.analysis.power import power, runs_for
    from oymb.analysis.why import leads

    table = pd.DataFrame({
        "family": ["f", "f", "f"], "cell": ["a", "b", "c"], "variant": ["oymb"] * 3, "baseline": ["her"] * 3,
        "ratio": [2.0, 1.1, 0.5], "ratio_ci_low": [1.2, 0.8, 0.3], "ratio_ci_high": [3.0, 1.4, 0.9],
        "verdict": ["inconclusive", "inconclusive", "hurts"], "effect_d": [1.0, 0.1, -0.8]})
    found = leads(table, tests=2)
    none = leads(table[table.cell == "b"], tests=2)  # no lead: still the whole header
    assert none.empty and list(none.columns) == list(found.columns)
    assert list(found.columns)[:8] == ["family", "cell", "variant", "baseline", "ratio", "ratio_ci_low",
                                       "ratio_ci_high", "verdict"]
    assert list(found.cell) == ["a", "c"]
    exact = {"exact": True}  # a paired t-test's power, not the normal approximation's
    assert found["runs_for_80%_power"].tolist() == [runs_for(1.0, 0.025, **exact),
                                                    runs_for(-0.8, 0.025, **exact)]
    assert found.power_at_20.tolist() == pytest.approx([power(1.0, 20, 0.025, **exact),
                                                        power(-0.8, 20, 0.025, **exact)])
    assert leads(table, tests=2, target=0.9)["runs_for_90%_power"].tolist() == [
        runs_for(1.0, 0.025, 0.9, **exact), runs_for(-0.8, 0.025, 0.9, **exact)]


def test_a_ratio_over_anothers_resamples_the_shared_runs_together_and_names_its_reference():
    from scipy import stats

    from oymb.analysis.stats import CONFIDENCE, RESAMPLES
    from oymb.analysis.why import against, ratio_of_ratios

    rng = np.random.default_rng(0)
    doubled = pd.DataFrame({"oymb": rng.poisson(20, 12), "her": rng.poisson(10, 12)})
    even = pd.DataFrame({"oymb": rng.poisson(10, 20), "her": rng.poisson(10, 20)})
    value, low, high = ratio_of_ratios(doubled, even)
    shared = even.iloc[:12]  # the runs both have (the same seeds)
    expected = (doubled.oymb.mean() / doubled.her.mean()) / (shared.oymb.mean() / shared.her.mean())
    assert value == pytest.approx(expected) and low < value < high and low > 1
    value, low, high = ratio_of_ratios(doubled, doubled)
    assert value == 1 and np.isnan([low, high]).all()  # every resample gives 1: no interval
    # a shared arm (HER's, in two comparisons) is resampled as one: the contrast is then real / oymb
    real = pd.DataFrame({"oymb-real": rng.poisson(15, 12), "her": doubled.her})
    value, low, high = ratio_of_ratios(real, doubled)
    treated, reference = real["oymb-real"].to_numpy(), doubled.oymb.to_numpy()
    alone = stats.bootstrap((np.arange(12, dtype=float),), lambda i, axis=-1: (
        treated[i.astype(int)].mean(axis) / reference[i.astype(int)].mean(axis)), vectorized=True,
        method="BCa", n_resamples=RESAMPLES, confidence_level=CONFIDENCE, random_state=0).confidence_interval
    assert (low, high) == pytest.approx((alone.low, alone.high), rel=1e-3)  # (ties order apart)
    assert np.isnan(ratio_of_ratios(doubled, even.assign(her=0))).all()  # no ratio to divide by
    assert np.isnan(ratio_of_ratios(doubled, even.assign(oymb=0))).all()  # nor by a ratio of 0

    def rows_of(frame):
        return pd.DataFrame([{"variant": v, "run": r, "episode": 0, "cumulative_successes": int(x)}
                             for v in ("her", "oymb") for r, x in enumerate(frame[v])])

    cells = {"a": (rows_of(doubled), None), "b": (rows_of(even), None)}
    rows = pd.DataFrame({"cell": ["a", "b"], "variant": ["oymb", "oymb"], "baseline": ["her", "her"]})
    found = against(rows, cells, "b")
    assert list(found.against) == ["b", "b"] and np.isnan(found.ratio_over_it[1])  # the reference's own
    assert found.ratio_over_it[0] == pytest.approx(expected)


def test_the_committed_pilot_table_is_recomputed_from_its_cells_and_shown():
    import json

    from committed_helpers import DATA, ROOT, assert_report_shows, assert_same_table

    from oymb.analysis.why import study_cells
    from oymb.experiments.study import cell_paths, load_study

    study = ROOT / "studies" / "why-pilot.toml"
    cells = study_cells(study, DATA / "why-pilot")
    assert list(cells) == [cell.name for cell in load_study(study)]  # every cell committed
    jobs = {cell.name: json.loads(cell_paths(DATA / "why-pilot", cell)[1].read_text())["jobs"]
            for cell in load_study(study)}
    assert_same_table(pd.read_csv(DATA / "tables" / "why_pilot.csv"), pilot_table(cells, jobs), "why_pilot")
    assert_report_shows(("why_pilot",))


def test_a_family_table_shows_its_rows_settings_moved_and_ratios_over_the_reference(tmp_path):
    from oymb.analysis.why import FAMILY_COLUMNS, family_table
    from oymb.experiments.study import load_study

    path = tmp_path / "s.toml"
    path.write_text('[cells.a]\ntask = "bitflip-8"\n[cells.b]\ntask = "bitflip-8"\nbatch_size = 32\n')
    design = load_study(path)
    rng = np.random.default_rng(1)

    def rows_of(her, oymb):
        return pd.DataFrame([{"variant": v, "run": r, "episode": 0, "cumulative_successes": int(x)}
                             for v, xs in (("her", her), ("oymb", oymb)) for r, x in enumerate(xs)])

    her = rng.integers(20, 40, 8)
    treated = 2 * her + rng.integers(0, 9, 8)
    cells = {"a": (rows_of(her, her + rng.integers(0, 5, 8)), None), "b": (rows_of(her, treated), None)}
    verdicts = pd.DataFrame({"family": ["f", "f", "g"], "cell": ["a", "b", "a"], "variant": ["oymb"] * 3,
                             "baseline": ["her"] * 3, "ratio": [1.0, 2.0, 1.0],
                             **{c: 0.0 for c in FAMILY_COLUMNS if c not in
                                ("cell", "agent", "task", "moved", "variant", "baseline", "ratio", "verdict")
                                and not c.startswith("ratio_over")},
                             "verdict": ["inconclusive", "helps", "inconclusive"]})
    found = family_table(verdicts, design, cells, "f", "a", base="a")
    assert list(found.columns) == FAMILY_COLUMNS and list(found.cell) == ["a", "b"]  # its family only
    assert list(found.moved) == ["none", "batch_size=32"]
    first = cells["a"][0].groupby("variant").cumulative_successes.mean()
    expected = (treated.mean() / her.mean()) / (first["oymb"] / first["her"])
    assert np.isnan(found.ratio_over_it[0]) and found.ratio_over_it[1] == pytest.approx(expected)


def test_the_ordering_within_each_runner_ranks_its_own_cells():
    from oymb.analysis.why import ordering_by_runner

    cells = {("s", f"l{k}"): (cell([2, 2], [k, k], oymb_share=0.1 * k), None) for k in (1, 2, 3, 4)}
    for k in (1, 2, 3, 4):  # SB3's cells: the gain falls as OYMB's share grows
        frame = cell([2, 2], [k, k], oymb_share=0.5 - 0.1 * k)
        frame = frame.rename(columns={"nonzero_fraction": "batch_success"})
        cells[("s", f"b{k}")] = (frame, None)
    table = gain_table(cells, runners={("s", f"b{k}"): "sb3" for k in (1, 2, 3, 4)})
    assert list(table.runner) == ["lockstep"] * 4 + ["sb3"] * 4
    within = ordering_by_runner(table).set_index(["runner", "predictor"])
    assert within.spearman_rho["lockstep", "extra_share"] == pytest.approx(1.0)
    assert within.spearman_rho["sb3", "extra_share"] == pytest.approx(-1.0)
    assert (within.cells.xs("extra_share", level="predictor") == 4).all()
