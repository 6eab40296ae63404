"""OYMB in other libraries: Stable-Baselines3's replay buffer."""
