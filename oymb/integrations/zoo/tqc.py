"""rl-baselines3-zoo's TQC entries for goal envs, with OYMBReplayBuffer: the zoo's
``-conf oymb.integrations.zoo.tqc``."""

from oymb.integrations.zoo import with_oymb

hyperparams = with_oymb("tqc")
