"""Training from a ``TrainConfig``: the lockstep trainer (every run of every variant in one loop),
its environments, episode record and guards, and the plain one-agent reference it is checked against."""
