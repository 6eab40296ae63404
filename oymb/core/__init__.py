"""The method: the HER memory, the minibatch samplers (the OYMB box, prioritised replay), the variant
registry, the schedules and the batched DQN agents."""
