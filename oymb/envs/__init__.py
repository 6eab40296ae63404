"""The environments: the paper's Robo maze, every task as a goal env, and the task table."""
