"""Figure 1's diagnostic: the non-zero-reward share of minibatches drawn after each episode."""

from oymb.analysis.diagnostics import composition_trace
from oymb.core.schedules import ManualSchedule
from oymb.training.config import TrainConfig


def test_trace_has_a_row_per_episode_and_oymb_keeps_its_floor():
    config = TrainConfig("robo-easy", runs=2, episodes=4)
    trace = composition_trace(config, ManualSchedule(starts=(0, 2), values=(0.25, 0.5)), draws=40)
    assert len(trace) == 2 * 2 * 4
    assert ((trace["min"] <= trace["mean"]) & (trace["mean"] <= trace["max"])).all()
    oymb = trace[trace.variant == "oymb"]
    assert oymb.lam.tolist() == [0.25, 0.25, 0.5, 0.5] * 2
    # every OYMB batch holds at least the box's guaranteed share, given the pools it had
    n = (64 * oymb.lam).round()
    n_real = n.clip(upper=oymb.real_pool)
    guaranteed = n_real + (n - n_real).where(oymb.her_pool > 0, 0)
    assert (oymb["min"] >= guaranteed / 64).all()
    assert (guaranteed > 0).any()
    assert trace[trace.variant == "her"].lam.isna().all()
