"""OYMB in rl-baselines3-zoo: the zoo's own packaged hyperparameter entries, for the
environment ids gymnasium-robotics registers today, with ``OYMBReplayBuffer`` where the entry
has HER's buffer.

rl_zoo3 2.9.2 packages its goal-env entries under the ``-v1`` ids (``FetchReach-v1``, ...), which
gymnasium-robotics 1.4 no longer registers; ``ENTRIES`` maps each current id to the entry the zoo
has for it, unchanged. The modules beside this one (``oymb.integrations.zoo.tqc`` and ``.sac``,
the algorithms whose files have goal-env entries) are hyperparameter files for the zoo's own
command line (README.md, "OYMB in Stable-Baselines3")::

    python -m rl_zoo3.train --algo tqc --env FetchReach-v4 --gym-packages gymnasium_robotics \\
        -conf oymb.integrations.zoo.tqc
"""

from __future__ import annotations

from pathlib import Path

ENTRIES = {f"Fetch{task}-v4": f"Fetch{task}-v1" for task in ("Reach", "Push", "Slide", "PickAndPlace")}
"""gymnasium-robotics' ids, each with the id of the zoo's entry for it."""


def packaged(algo: str) -> dict:
    """The zoo's packaged hyperparameter file for ``algo`` (``rl_zoo3/hyperparams/<algo>.yml``),
    read as the zoo reads it (``yaml.safe_load``)."""
    import rl_zoo3
    import yaml

    path = Path(rl_zoo3.__file__).parent / "hyperparams" / f"{algo}.yml"
    if not path.is_file():
        raise ValueError(f"rl_zoo3 has no hyperparameter file for algo {algo!r}")
    return yaml.safe_load(path.read_text())


def entry(algo: str, env: str) -> dict:
    """The zoo's ``algo`` entry for ``env`` (through ``ENTRIES``), unchanged; ``ValueError`` in one
    line when the zoo has none (it would otherwise fall back to its untuned ``default`` entry)."""
    entries = packaged(algo)
    name = ENTRIES.get(env, env)
    if name not in entries:
        current = {old: new for new, old in ENTRIES.items()}
        known = sorted(current.get(k, k) for k in entries if k != "default")
        raise ValueError(f"rl_zoo3 has no {algo} entry for {env!r}; it has entries for {', '.join(known)}")
    return dict(entries[name])


def uses_her(hyperparams: dict) -> bool:
    return str(hyperparams.get("replay_buffer_class", "")).split(".")[-1] == "HerReplayBuffer"


def with_oymb(algo: str) -> dict:
    """Every entry of the zoo's ``algo`` file that uses HER's buffer, under the ids of
    ``ENTRIES``, with ``OYMBReplayBuffer`` instead (its settings at their defaults; the zoo's
    ``--hyperparams replay_buffer_kwargs:"dict(lam=0.5, ...)"`` sets them)."""
    from oymb.integrations.sb3 import OYMBReplayBuffer

    found = {}
    for env in ENTRIES:
        try:
            hyperparams = entry(algo, env)
        except ValueError:
            continue
        if uses_her(hyperparams):
            found[env] = {**hyperparams, "replay_buffer_class": OYMBReplayBuffer}
    return found
