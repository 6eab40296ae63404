"""The SHA-256 of a few small jobs' rows, one per line: every variant under the lockstep trainer and
both SB3 buffers. Run it on two checkouts on one machine with the same kernels (for example
``OYMB_KERNELS=native``, which the code before ``oymb/kernels.py`` also ran on) and compare the
outputs: a change that should move no number leaves every line as it was.

    PYTHONPATH=<checkout> OYMB_KERNELS=native python benchmarks/same_bytes.py
"""

import hashlib

import oymb  # noqa: F401 (first: it fixes the float kernels)
from oymb.experiments.jobs import RUNNERS
from oymb.experiments.result_files import csv_bytes

BITS = {"algo": "DQN", "env": "BitFlippingEnv", "env_kwargs": {"n_bits": 6}, "timesteps": 1500, "lam": 0.5}
CASES = [
    ("lockstep", {"task": "robo-medium", "runs": 2, "episodes": 6,
                  "variants": ["her", "oymb", "per", "oymb-per"]}),
    ("lockstep", {"task": "robo-hard", "runs": 2, "episodes": 5, "variants": ["oymb", "oymb-per"],
                  "her_strategy": "future"}),
    ("lockstep", {"task": "robo-multi", "runs": 2, "episodes": 8, "variants": ["her", "oymb", "oymb-goals"]}),
    ("lockstep", {"task": "mountaincar", "runs": 1, "episodes": 3, "variants": ["her", "oymb"],
                  "her_success": "task"}),
    ("sb3", {**BITS, "variants": ["her", "oymb"],
             "algo_kwargs": {"learning_starts": 100, "buffer_size": 2000}}),
    ("sb3", {**BITS, "variants": ["oymb"], "her_strategy": "final", "real_split": "per-goal", "n_envs": 2,
             "algo_kwargs": {"learning_starts": 100}}),
]

if __name__ == "__main__":
    for runner, spec in CASES:
        frame = RUNNERS[runner].train(RUNNERS[runner].from_spec(dict(spec)))[0]
        print(runner, spec.get("task", spec.get("env")), hashlib.sha256(csv_bytes(frame)).hexdigest()[:16],
              flush=True)
