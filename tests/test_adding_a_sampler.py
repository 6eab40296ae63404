"""The worked example of docs/design.md, "Adding a sampler": a sampler defined here, registered at
run time, trained beside HER and resumed from the middle of its job to the same bytes; and the
registry's own checks of a sampler's declared settings."""

import numpy as np
import pytest

from oymb.core.box import SCHEDULE_OPTIONS
from oymb.core.registry import Option, Variant
from oymb.core.sampler import draw
from oymb.core.samplers.oymb import OYMBSampler
from oymb.core.variants import VARIANTS, register
from oymb.experiments.jobs import identity
from oymb.experiments.result_files import csv_bytes
from oymb.training.config import TrainConfig
from oymb.training.trainer import LockstepTrainer


class HalfShareSampler(OYMBSampler):
    """OYMB's box at half of each agent's lambda."""

    settings = SCHEDULE_OPTIONS

    def sample(self, memory, uniforms, agents):
        return draw(memory, self.share.lam[self.local(agents)] / 2, uniforms, agents)


@pytest.fixture
def half():
    register(Variant("oymb-half", "HER + OYMB at half lambda", f"{__name__}:HalfShareSampler"))
    yield VARIANTS["oymb-half"]
    del VARIANTS["oymb-half"]


def test_a_sampler_registered_here_trains_resumes_and_has_its_own_identity(half):
    config = TrainConfig("robo-easy", runs=2, episodes=6, variants=("her", "oymb-half"), lam=0.5)
    whole = LockstepTrainer(config)
    rows = whole.run()
    assert set(rows.variant) == {"her", "oymb-half"}
    halves = rows[rows.variant == "oymb-half"]
    assert (halves.real_fraction + halves.her_fraction <= 0.25 + 1e-9).all()  # at most half of 0.5
    first = LockstepTrainer(config)
    for _ in range(200):
        first.step()
    resumed = LockstepTrainer(config)
    resumed.load_state_dicts([first.state_dict()])
    assert csv_bytes(resumed.run()) == csv_bytes(rows)
    assert csv_bytes(resumed.diagnostics_frame()) == csv_bytes(whole.diagnostics_frame())
    # its identity holds its own entry and module, and leaves HER's arm as it was
    assert identity(config.resolve().for_variant("her")) == identity(TrainConfig(
        "robo-easy", runs=2, episodes=6, variants=("her",), lam=0.5).resolve().for_variant("her"))
    assert identity(config.resolve())["code_fingerprint"] != identity(
        TrainConfig("robo-easy", runs=2, episodes=6, lam=0.5).resolve())["code_fingerprint"]


def test_a_registered_name_or_an_undeclared_setting_is_refused(half):
    with pytest.raises(ValueError, match="'oymb-half' is registered already"):
        register(half)
    capped = type("Capped", (OYMBSampler,), {"settings": (Option("cap", "number", 1.0, "A cap."),)})
    globals()["Capped"] = capped
    with pytest.raises(ValueError, match="declares setting 'cap', which no entry of oymb/core/variants.py"):
        register(Variant("oymb-cap-setting", "capped", f"{__name__}:Capped"))


@pytest.mark.parametrize("value,message", [
    (True, "lam must be a finite number, got True"),
    (float("nan"), "lam must be a finite number, got nan"),
    (1.5, "lam must lie in [0, 1], got 1.5"),
])
def test_a_declared_setting_checks_its_value_in_one_line(value, message):
    with pytest.raises(ValueError) as caught:
        TrainConfig("robo-easy", lam=value, delta=1.0, lam_limit=0.5).resolve()
    assert str(caught.value) == message


def test_numbers_are_one_setting_however_written_and_unread_settings_are_not_an_arms():
    from oymb.experiments.study import arm_name

    as_int = TrainConfig("robo-easy", lam=1, delta=1, lam_limit=1).resolve()
    as_float = TrainConfig("robo-easy", lam=1.0, delta=1.0, lam_limit=1.0).resolve()
    assert identity(as_int) == identity(as_float)
    assert arm_name(as_int.for_variant("oymb")) == arm_name(as_float.for_variant("oymb"))
    her = identity(as_int.for_variant("her"))["config"]
    assert not {"lam", "delta", "lam_limit", "per_alpha"} & set(her)
    per = TrainConfig("robo-easy", variants=("per",), per_alpha=np.float64(0.5).item()).resolve()
    assert identity(per)["config"]["per_alpha"] == 0.5 and "lam" not in identity(per)["config"]
