"""The sb3 runner (oymb/experiments/sb3_runner.py): its rows, its fingerprint, and SAC on
FetchReach-v4 (gymnasium-robotics, in the dev extra)."""

from dataclasses import replace
from pathlib import Path

from oymb.experiments.jobs import RUNNERS, identity
from oymb.experiments.provenance import code_fingerprint, code_parts
from oymb.experiments.sb3_runner import SB3Config, train
from oymb.experiments.study import load_study

ROOT = Path(__file__).resolve().parents[1]


def test_the_sb3_fingerprint_covers_the_runner_its_variants_buffers_and_the_sb3_version_not_the_trainer():
    sources, entries = code_parts("experiments.sb3_runner", ("her", "oymb"), "sb3_buffer")
    names = {p.name for p in sources}
    assert {"sb3_runner.py", "sb3.py", "box.py", "schedules.py", "__init__.py"} <= names
    assert not names & {"trainer.py", "jobs.py", "study.py", "provenance.py", "config.py", "variants.py",
                        "sampler.py", "oymb.py"}
    assert [e.split("'")[1] for e in entries] == ["her", "oymb"]
    her_only = {p.name for p in code_parts("experiments.sb3_runner", ("her",), "sb3_buffer")[0]}
    assert "sb3.py" not in her_only  # a change to OYMBReplayBuffer leaves SB3's HER arms as they were
    config = SB3Config("DQN", "BitFlippingEnv", 100)
    assert identity(config)["code_fingerprint"] == RUNNERS["sb3"].fingerprint(config) != code_fingerprint()
    assert identity(config)["config"]["runner"] == "sb3"
    assert "lam" not in identity(config.for_variant("her"))["config"]  # settings it does not read


def test_the_sb3_study_holds_the_notebooks_comparison_and_its_future_twin():
    cells = {cell.name: cell.config for cell in load_study(ROOT / "studies" / "sb3.toml")}
    final = cells["sb3-bitflip-15-final"]
    assert replace(cells["sb3-bitflip-15-future"], her_strategy="final") == final
    assert (final.algo, final.env_kwargs, final.n_envs, final.runs, final.seed, final.timesteps,
            final.her_strategy, final.her_k, final.lam) == (
        "DQN", {"n_bits": 15, "continuous": False, "max_steps": 15}, 2, 12, 0, 10_000, "final", 4, 0.25)
    assert final.algo_kwargs == dict(learning_rate=5e-4, train_freq=1, gradient_steps=2, learning_starts=100,
                                     exploration_final_eps=0.02, target_update_interval=500,
                                     batch_size=32, buffer_size=100_000)


def test_sac_trains_on_fetch_reach_with_both_buffers():
    (cell,) = load_study(ROOT / "studies" / "fetch.toml")
    small = {**cell.config.algo_kwargs, "buffer_size": 5000, "learning_starts": 100, "batch_size": 64}
    config = replace(cell.config, runs=1, timesteps=200, algo_kwargs=small)
    rows, steps, diagnostics = train(config)
    assert steps == 2 * 200 and set(rows.variant) == {"her", "oymb"}
    assert (rows.groupby("variant").episode.max() == 3).all()  # 50-step episodes
    oymb = rows[rows.variant == "oymb"].iloc[-1]
    assert oymb.batch_real + oymb.batch_relabelled + oymb.batch_rest == 64 and oymb.batch_relabelled > 0
    # diagnostics at the end of each run; TD errors are DQN's only
    assert list(diagnostics.variant) == ["her", "oymb"] and (diagnostics.timesteps == 200).all()
    assert diagnostics.distinct_share.between(0, 1).all() and diagnostics.td_rest.isna().all()
    assert diagnostics.real_pool.isna().tolist() == [True, False]  # HER keeps no success pools
