"""rl-baselines3-zoo's SAC entries for goal envs, with OYMBReplayBuffer: the zoo's
``-conf oymb.integrations.zoo.sac``."""

from oymb.integrations.zoo import with_oymb

hyperparams = with_oymb("sac")
