"""A job leaves nothing in the temporary directory: SB3's logger folders go with it."""

import tempfile

import pandas as pd
from stable_baselines3.common.logger import configure

from oymb.experiments import jobs


class LoggingRunner:
    """A runner whose training makes SB3's logger as SB3's models do (verbose 0: a folder
    ``SB3-<time>`` under the temporary directory, never removed)."""

    def from_dict(self, values):
        return values

    def train(self, config):
        configure(None, [""])
        return pd.DataFrame({"run": [0]}), 1, None

    def fingerprint(self, config):
        return "none"


def test_a_job_leaves_no_logger_folder_behind(tmp_path, monkeypatch):
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))
    monkeypatch.setitem(jobs.RUNNERS, "logging", LoggingRunner())
    assert jobs.run_job({"runner": "logging"})["agent_steps"] == 1
    assert list(scratch.iterdir()) == [] and tempfile.tempdir == str(scratch)
    LoggingRunner().train(None)  # outside a job the folder stays
    assert [p.name[:4] for p in scratch.iterdir()] == ["SB3-"]
