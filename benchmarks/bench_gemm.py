"""A batched matrix product in one fixed order, against MKL's pinned (COMPATIBLE) and native paths.

Issue 51, item 2: a float path fixed on every x86-64 CPU with AVX2 and fast. The candidate,
``fixed_bmm``: each output element adds its k products in order p = 0, 1, ..., k - 1, each product
and each sum rounded (a multiply, then an add: no FMA contraction, no reassociation), vectorised
across outputs (four rows share each loaded row of B, four consecutive p share each load and
store of the accumulators, the inner loop runs over a row's outputs). Its bytes are then fixed
by IEEE arithmetic alone: whatever instruction set numba compiles it for, whatever the batch,
the thread count or the other operands' sizes. ``fixed_bmm_fma`` (plain loops in the same order
with numba's ``contract`` flag, so LLVM fuses into FMA where the target has it) is the control: its
bytes follow the target, so the identity check can fail.

The operands are the 11 products of one step of the lockstep trainer (30-agent LunarLander, HER
and OYMB, hidden (64, 32), batch 64, 11 inputs, 4 actions: the agents' forward pass, the update's
stacked target + online forward pass and its backward pass, transposed operands as the trainer
passes them), captured after a warm-up. Each emulation is a fresh process with other settings:

- numba's target (``NUMBA_CPU_NAME`` / ``NUMBA_CPU_FEATURES``: the host, Haswell and Zen 2 with
  AVX2 + FMA only, Skylake-AVX512, generic x86-64 with SSE2 only; checked in the machine code: no
  zmm register where AVX-512 is off, no ymm where AVX is off);
- torch's (``ATEN_CPU_CAPABILITY`` avx2, avx512, default: with ``OYMB_KERNELS=native`` where it is
  not avx2, or ``import oymb`` would pin it back) and MKL's (``MKL_CBWR`` COMPATIBLE or AUTO,
  ``MKL_ENABLE_INSTRUCTIONS`` AVX2 / SSE4_2 / AVX512) settings;
- one thread or two (torch's, and numba's for ``fixed_bmm_parallel``, the same loops over agents
  in ``prange``), agent subsets (7 agents, every other agent) and half the minibatch rows.

Printed: for each path, whether its bytes are the same in every emulation; whether the fixed
product equals the pinned MKL path's bytes call by call; the time of each call and of the 11 a
step on the pinned, native and fixed paths; a training step with ``torch.bmm`` replaced by the
fixed product, against the pinned and native steps (alternating blocks, as bench_kernels);
whether 200 training steps with the fixed product give the same weights in every emulation, and
the weights torch.bmm gives on the pinned path; and whether benchmarks/same_bytes.py's lockstep
jobs give the same rows on the fixed product as on the pinned torch.bmm.
Fails (exit 1) when an emulation does not run what it names: numba's machine code (where freshly
compiled) with zmm or ymm registers its target lacks, or torch on another capability than asked.
Needs numba (``pip install -e '.[bench]'``). Run: make bench  (or python benchmarks/bench_gemm.py --help)
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ASKED = {name: os.environ.get(name) for name in ("ATEN_CPU_CAPABILITY", "MKL_CBWR")}
"""The settings this process was started with, before ``import oymb`` can pin them."""
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from oymb.kernels import MODE, PINNED  # noqa: E402  (standard library only: loads no torch, no numpy)

BOUNDS = os.environ.get("BENCH_BOUNDSCHECK") == "1"
HASWELL = ("64bit avx avx2 bmi bmi2 cmov crc32 cx16 cx8 f16c fma fsgsbase fxsr invpcid lzcnt mmx movbe "
           "pclmul popcnt rdrnd sahf sse sse2 sse3 sse4.1 sse4.2 ssse3 xsave xsaveopt").split()
ZEN2 = HASWELL + "adx clflushopt clwb clzero prfchw rdseed sha sse4a xsavec xsaves".split()
SKYLAKE_AVX512 = HASWELL + ("adx avx512bw avx512cd avx512dq avx512f avx512vl clflushopt clwb prfchw "
                            "rdseed xsavec xsaves").split()
GENERIC = "64bit cmov cx8 fxsr mmx sse sse2".split()
TARGETS = {"haswell": HASWELL, "znver2": ZEN2, "skylake-avx512": SKYLAKE_AVX512, "x86-64": GENERIC}
"""numba targets to emulate: the CPU name and the features it may use (every other one off)."""


# ----------------------------------------------------------------------------- the kernels


try:
    import numpy as np
    from numba import njit, prange
except ImportError:  # the driver runs without numba; the workers say it is missing
    njit = None

if njit is not None:
    jit = njit(boundscheck=BOUNDS, nogil=True, cache=True)

    @jit
    def rows4(Ab, Bc, Cb, acc):
        """Cb (m, n) = Ab (m, k) @ Bc (k, n), Bc contiguous, in the fixed order."""
        m, k = Ab.shape
        n = Bc.shape[1]
        k4 = k - k % 4
        i = 0
        while i < m:
            r_n = min(4, m - i)
            acc[:, :n] = 0.0
            if r_n == 4:
                for p in range(0, k4, 4):
                    a00 = Ab[i, p]; a01 = Ab[i, p + 1]; a02 = Ab[i, p + 2]; a03 = Ab[i, p + 3]  # noqa: E702
                    a10 = Ab[i + 1, p]; a11 = Ab[i + 1, p + 1]; a12 = Ab[i + 1, p + 2]  # noqa: E702
                    a13 = Ab[i + 1, p + 3]
                    a20 = Ab[i + 2, p]; a21 = Ab[i + 2, p + 1]; a22 = Ab[i + 2, p + 2]  # noqa: E702
                    a23 = Ab[i + 2, p + 3]
                    a30 = Ab[i + 3, p]; a31 = Ab[i + 3, p + 1]; a32 = Ab[i + 3, p + 2]  # noqa: E702
                    a33 = Ab[i + 3, p + 3]
                    for j in range(n):
                        b0 = Bc[p, j]; b1 = Bc[p + 1, j]; b2 = Bc[p + 2, j]; b3 = Bc[p + 3, j]  # noqa: E702
                        acc[0, j] = (((acc[0, j] + a00 * b0) + a01 * b1) + a02 * b2) + a03 * b3
                        acc[1, j] = (((acc[1, j] + a10 * b0) + a11 * b1) + a12 * b2) + a13 * b3
                        acc[2, j] = (((acc[2, j] + a20 * b0) + a21 * b1) + a22 * b2) + a23 * b3
                        acc[3, j] = (((acc[3, j] + a30 * b0) + a31 * b1) + a32 * b2) + a33 * b3
                for p in range(k4, k):
                    a0 = Ab[i, p]; a1 = Ab[i + 1, p]; a2 = Ab[i + 2, p]; a3 = Ab[i + 3, p]  # noqa: E702
                    for j in range(n):
                        bv = Bc[p, j]
                        acc[0, j] += a0 * bv
                        acc[1, j] += a1 * bv
                        acc[2, j] += a2 * bv
                        acc[3, j] += a3 * bv
            else:
                for r in range(r_n):
                    for p in range(k):
                        a0 = Ab[i + r, p]
                        for j in range(n):
                            acc[r, j] += a0 * Bc[p, j]
            for r in range(r_n):
                for j in range(n):
                    Cb[i + r, j] = acc[r, j]
            i += 4

    @jit
    def one(A, B, C, b, Bc, acc, At, Bt, Ct):
        """C[b] = A[b] @ B[b]: rows of C vectorised, or (few outputs a row) C^T = B^T A^T, the same sums."""
        m, k = A.shape[1], A.shape[2]
        n = B.shape[2]
        if n >= 16 or n >= m:
            for p in range(k):
                for j in range(n):
                    Bc[p, j] = B[b, p, j]
            rows4(A[b], Bc, C[b], acc)
        else:
            for i in range(m):
                for p in range(k):
                    At[p, i] = A[b, i, p]
            for p in range(k):
                for j in range(n):
                    Bt[j, p] = B[b, p, j]
            rows4(Bt, At, Ct, acc)
            for i in range(m):
                for j in range(n):
                    C[b, i, j] = Ct[j, i]

    @jit
    def scratch(A, B, C):
        m, k = A.shape[1], A.shape[2]
        n = B.shape[2]
        if k != B.shape[1] or C.shape != (A.shape[0], m, n) or B.shape[0] != A.shape[0]:
            raise ValueError("fixed_bmm: the shapes do not match")
        return (np.empty((k, n), np.float32), np.empty((4, max(m, n)), np.float32),
                np.empty((k, m), np.float32), np.empty((n, k), np.float32), np.empty((n, m), np.float32))

    @jit
    def fixed_bmm(A, B, C):
        """C[b] = A[b] @ B[b] for every b, each output's k products added in order (module docstring)."""
        Bc, acc, At, Bt, Ct = scratch(A, B, C)
        for b in range(A.shape[0]):
            one(A, B, C, b, Bc, acc, At, Bt, Ct)
        return C

    @njit(boundscheck=BOUNDS, nogil=True, cache=True, parallel=True)
    def fixed_bmm_parallel(A, B, C):
        """``fixed_bmm`` with the agents shared among numba's threads."""
        scratch(A, B, C)
        for b in prange(A.shape[0]):
            Bc, acc, At, Bt, Ct = scratch(A, B, C)
            one(A, B, C, b, Bc, acc, At, Bt, Ct)
        return C

    @njit(boundscheck=BOUNDS, nogil=True, cache=True, fastmath={"contract"})
    def fixed_bmm_fma(A, B, C):
        """The control: the plain loops in the same order, LLVM allowed to fuse into FMA."""
        for b in range(A.shape[0]):
            for i in range(A.shape[1]):
                for j in range(B.shape[2]):
                    C[b, i, j] = 0.0
                for p in range(A.shape[2]):
                    a = A[b, i, p]
                    for j in range(B.shape[2]):
                        C[b, i, j] += a * B[b, p, j]
        return C


def torch_bmm(fixed_bmm):
    """``torch.bmm``'s signature (``out=``) over ``fixed_bmm``: to put in its place in a trainer."""
    import torch

    def bmm(a, b, out=None):
        if out is None:
            out = torch.empty(a.shape[0], a.shape[1], b.shape[2])
        fixed_bmm(a.numpy(), b.numpy(), out.numpy())
        return out

    return bmm


def reference(A, B):
    """The fixed order written in numpy (elementwise float32 products and sums, each rounded)."""
    import numpy as np

    C = np.zeros((A.shape[0], A.shape[1], B.shape[2]), np.float32)
    for p in range(A.shape[2]):
        C = C + A[:, :, p, None] * B[:, None, p, :]
    return C


# ----------------------------------------------------------------------------- the workers


def digest(x) -> str:
    import numpy as np

    return hashlib.sha256(np.ascontiguousarray(x).tobytes()).hexdigest()[:16]


def capture(path: str, warmup: int) -> None:
    """Save the operands of the 11 products of one lockstep step (as the trainer passes them)."""
    import numpy as np
    import torch

    from oymb.training.config import TrainConfig
    from oymb.training.trainer import LockstepTrainer

    torch.set_num_threads(1)
    trainer = LockstepTrainer(TrainConfig("lunarlander", runs=15))
    for _ in range(warmup):
        trainer.step()
    plain, calls = torch.bmm, []

    def record(a, b, out=None):  # each operand contiguous, and whether the trainer passed its transpose
        calls.append(tuple(x for t in (a, b) for x in (
            t.clone() if t.is_contiguous() else t.transpose(1, 2).contiguous(), not t.is_contiguous())))
        return plain(a, b, out=out)

    torch.bmm = record
    try:
        trainer.step()
    finally:
        torch.bmm = plain
    arrays = {}
    for i, (a, a_transposed, b, b_transposed) in enumerate(calls):
        arrays[f"a{i}"], arrays[f"b{i}"] = a.numpy(), b.numpy()
        arrays[f"t{i}"] = np.array([a_transposed, b_transposed])
    np.savez(path, **arrays)


def operands(path: str):
    """The captured products: (name, A, B), A and B with the trainer's strides."""
    import numpy as np

    saved = np.load(path)
    found = []
    for i in range(len([k for k in saved if k.startswith("a")])):
        a, b = saved[f"a{i}"], saved[f"b{i}"]
        ta, tb = saved[f"t{i}"]
        a, b = (a.swapaxes(1, 2) if ta else a), (b.swapaxes(1, 2) if tb else b)
        left, right = "x".join(map(str, a.shape)), "x".join(map(str, b.shape[1:]))
        name = f"{left}{'^T' if ta else ''} @ {right}{'^T' if tb else ''}"
        found.append((name, a, b))
    return found


def machine_code(kernel) -> dict | None:
    """Which vector registers and FMA instructions the compiled kernel uses (None: loaded from
    numba's cache, compiled by an earlier emulation of the same target, which says)."""
    text = "".join(kernel.inspect_asm(signature) or "" for signature in kernel.signatures)
    return {"zmm": "zmm" in text, "ymm": "ymm" in text, "fma": "vfmadd" in text} if text.strip() else None


def hashes(path: str, train_steps: int) -> dict:
    """Each path's bytes for each captured product, and a short training run's weights."""
    import numba
    import numpy as np
    import torch

    threads = int(os.environ.get("BENCH_THREADS", "1"))
    torch.set_num_threads(threads)
    fixed, parallel, fma = fixed_bmm, fixed_bmm_parallel, fixed_bmm_fma
    found = {"capability": torch.backends.cpu.get_cpu_capability(), "threads": threads, "asked": ASKED,
             "numba_threads": numba.get_num_threads(), "calls": {}}
    for name, a, b in operands(path):
        out = np.empty((a.shape[0], a.shape[1], b.shape[2]), np.float32)
        row = {"fixed": digest(fixed(a, b, out)), "fixed_parallel": digest(parallel(a, b, out)),
               "fixed_fma": digest(fma(a, b, out)), "reference": digest(reference(a, b)),
               "torch": digest(torch.bmm(torch.from_numpy(a), torch.from_numpy(b)).numpy())}
        # the same products for fewer agents and fewer rows: each a slice of the full result?
        full = {"fixed": fixed(a, b, out.copy()),
                "torch": torch.bmm(torch.from_numpy(a), torch.from_numpy(b)).numpy()}
        subsets = {"7 agents": (slice(0, 7), slice(None)),
                   "every other agent": (slice(None, None, 2), slice(None)),
                   "half the rows": (slice(None), slice(0, max(1, a.shape[1] // 2)))}
        for path_name, result in full.items():
            same = True
            for agents, rows in subsets.values():
                sa, sb = np.ascontiguousarray(a[agents][:, rows]), np.ascontiguousarray(b[agents])
                if path_name == "fixed":
                    part = fixed(sa, sb, np.empty((sa.shape[0], sa.shape[1], sb.shape[2]), np.float32))
                else:
                    part = torch.bmm(torch.from_numpy(sa), torch.from_numpy(sb)).numpy()
                same &= bool(np.array_equal(part, result[agents][:, rows]))
            row[f"{path_name}_subsets"] = same
        found["calls"][name] = row
    found["code"] = {"fixed": machine_code(fixed), "fixed_fma": machine_code(fma)}
    if train_steps:
        from oymb.training.config import TrainConfig
        from oymb.training.trainer import LockstepTrainer

        plain = torch.bmm
        for name, bmm in (("training", torch_bmm(fixed)), ("training_torch", plain)):
            torch.bmm = bmm
            try:
                trainer = LockstepTrainer(TrainConfig("lunarlander", runs=15))
                for _ in range(train_steps):
                    trainer.step()
            finally:
                torch.bmm = plain
            found[name] = digest(trainer.dqn.weights.numpy())
    return found


def timings(path: str, rounds: int, repeats: int) -> dict:
    """Seconds of each captured product on the fixed kernel and on torch.bmm (this process's kernels)."""
    import time

    import numpy as np
    import torch

    torch.set_num_threads(1)
    fixed = fixed_bmm
    calls = operands(path)
    seconds = {name: {"fixed": [], "torch": []} for name, _, _ in calls}
    for _, a, b in calls:
        fixed(a, b, np.empty((a.shape[0], a.shape[1], b.shape[2]), np.float32))
    for _ in range(rounds):
        for name, a, b in calls:
            out = torch.empty(a.shape[0], a.shape[1], b.shape[2])
            ta, tb = torch.from_numpy(a), torch.from_numpy(b)
            for path_name in ("fixed", "torch"):
                started = time.perf_counter()
                for _ in range(repeats):
                    if path_name == "fixed":
                        fixed(a, b, out.numpy())
                    else:
                        torch.bmm(ta, tb, out=out)
                seconds[name][path_name].append((time.perf_counter() - started) / repeats)
    return {name: {k: float(np.median(v)) for k, v in row.items()} for name, row in seconds.items()}


TRAINER = """
import json, sys, time
import torch
sys.path.insert(0, {bench!r})
from oymb.training.config import TrainConfig
from oymb.training.trainer import LockstepTrainer
from bench_gemm import fixed_bmm, torch_bmm
torch.set_num_threads(1)
if {fixed}:
    torch.bmm = torch_bmm(fixed_bmm)
trainer = LockstepTrainer(TrainConfig("lunarlander", runs={runs}))
for _ in range({warmup}):
    trainer.step()
print(json.dumps({{"capability": torch.backends.cpu.get_cpu_capability()}}), flush=True)
for line in sys.stdin:
    started = time.perf_counter()
    for _ in range({steps}):
        trainer.step()
    print(json.dumps({{"seconds": (time.perf_counter() - started) / {steps}}}), flush=True)
"""


# ----------------------------------------------------------------------------- the driver


CACHE = None
"""The run's folder for numba's compiled kernels (numba keys them by target CPU and features)."""


def environments() -> tuple[dict, dict]:
    clean = {k: v for k, v in os.environ.items()
             if k not in PINNED and k != MODE and not k.startswith("NUMBA_")}
    clean["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), clean.get("PYTHONPATH")]))
    clean["NUMBA_NUM_THREADS"] = "1"
    if CACHE:
        clean["NUMBA_CACHE_DIR"] = CACHE  # one compile per numba target, not per process
    return {**clean, MODE: "pinned", **PINNED}, {**clean, MODE: "native"}


def features(enabled: list[str]) -> str:
    """An LLVM feature string: every feature this LLVM knows, on where ``enabled`` names it."""
    import llvmlite.binding as llvm

    known = sorted(llvm.get_host_cpu_features())
    return ",".join(f"{'+' if name in enabled else '-'}{name}" for name in known)


def emulations() -> dict[str, dict]:
    """Each emulation's environment."""
    pinned, native = environments()
    found = {"pinned (numba for the host)": pinned}
    for name, enabled in TARGETS.items():
        found[f"pinned, numba for {name}"] = {**pinned, "NUMBA_CPU_NAME": name,
                                              "NUMBA_CPU_FEATURES": features(enabled)}
    found |= {
        "pinned, two threads": {**pinned, "BENCH_THREADS": "2", "NUMBA_NUM_THREADS": "2"},
        # OYMB_KERNELS=native, so that import oymb keeps the capability asked for
        "COMPATIBLE, ATEN_CPU_CAPABILITY=avx512": {**native, **PINNED, "ATEN_CPU_CAPABILITY": "avx512"},
        "COMPATIBLE, ATEN_CPU_CAPABILITY=default": {**native, **PINNED, "ATEN_CPU_CAPABILITY": "default"},
        "pinned, MKL_ENABLE_INSTRUCTIONS=SSE4_2": {**pinned, "MKL_ENABLE_INSTRUCTIONS": "SSE4_2"},
        "pinned, MKL_ENABLE_INSTRUCTIONS=AVX512": {**pinned, "MKL_ENABLE_INSTRUCTIONS": "AVX512"},
        "native": native,
        "native, two threads": {**native, "BENCH_THREADS": "2", "NUMBA_NUM_THREADS": "2"},
        "native, MKL_ENABLE_INSTRUCTIONS=AVX2": {**native, "MKL_ENABLE_INSTRUCTIONS": "AVX2"},
        "native, MKL_ENABLE_INSTRUCTIONS=SSE4_2": {**native, "MKL_ENABLE_INSTRUCTIONS": "SSE4_2"},
        "native, ATEN_CPU_CAPABILITY=avx2, numba for haswell": {
            **native, "ATEN_CPU_CAPABILITY": "avx2", "NUMBA_CPU_NAME": "haswell",
            "NUMBA_CPU_FEATURES": features(HASWELL)},
    }
    return found


def same_bytes() -> dict:
    """benchmarks/same_bytes.py's lockstep jobs, their rows' hash on torch.bmm and on the fixed product."""
    import torch

    sys.path.insert(0, str(Path(__file__).parent))
    from same_bytes import CASES

    from oymb.experiments.jobs import RUNNERS
    from oymb.experiments.result_files import csv_bytes

    found, plain = {}, torch.bmm
    for runner, spec in CASES:
        if runner != "lockstep":
            continue  # SB3's networks run torch.nn.Linear (addmm), not torch.bmm
        row = {}
        for name, bmm in (("torch", plain), ("fixed", torch_bmm(fixed_bmm))):
            torch.bmm = bmm
            try:
                frame = RUNNERS[runner].train(RUNNERS[runner].from_spec(dict(spec)))[0]
            finally:
                torch.bmm = plain
            row[name] = hashlib.sha256(csv_bytes(frame)).hexdigest()[:16]
        found[f"{spec['task']} {'+'.join(spec['variants'])}"] = row
    return found


def run_self(args: list[str], env: dict) -> dict:
    done = subprocess.run([sys.executable, __file__, *args], capture_output=True, text=True, env=env)
    if done.returncode:
        raise RuntimeError(f"{' '.join(args)} failed:\n{done.stderr[-3000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def identity(path: str, train_steps: int) -> list[str]:
    """Run every emulation, print the outcome; returns the emulations that did not compile what they name."""
    found = {name: run_self(["--hashes", path, "--train-steps", str(train_steps)], env)
             for name, env in emulations().items()}
    wrong = []
    def described(code: dict | None) -> str:
        if code is None:
            return "from the cache"
        return ", ".join(k for k, v in code.items() if v) or "scalar SSE"

    for name, facts in found.items():
        code = facts["code"]["fixed"]
        target = next((t for t in TARGETS if f"numba for {t}" in name), None)
        enabled = TARGETS.get(target, [])
        if code and target and ("avx512f" not in enabled and code["zmm"]
                                or "avx" not in enabled and code["ymm"]):
            wrong.append(f"{name}: the fixed kernel uses {'zmm' if code['zmm'] else 'ymm'} registers")
        asked = facts["asked"]["ATEN_CPU_CAPABILITY"]
        if asked and facts["capability"] != asked.upper():
            wrong.append(f"{name}: torch runs {facts['capability']} where ATEN_CPU_CAPABILITY={asked} "
                         "was asked")
        print(f"  {name}: torch {facts['capability']}, {facts['threads']} thread(s); the fixed kernel's "
              f"code: {described(code)}; the FMA control's: {described(facts['code']['fixed_fma'])}")
    calls = list(next(iter(found.values()))["calls"])

    def distinct(path_name: str, names) -> int:
        return len({tuple(found[n]["calls"][c][path_name] for c in calls) for n in names})

    cbwr = [n for n in found if found[n]["asked"]["MKL_CBWR"] == "COMPATIBLE"]  # whatever else
    native_names = [n for n in found if found[n]["asked"]["MKL_CBWR"] is None]
    every = list(found)
    print(f"identity of the 11 products' bytes over {len(every)} emulations (distinct results):")
    for path_name, names, what in (
            ("fixed", every, "fixed order (numba)"),
            ("fixed_parallel", every, "fixed order, agents in prange"),
            ("fixed_fma", every, "control: fixed loops with FMA contraction allowed"),
            ("torch", cbwr, "torch.bmm, MKL_CBWR=COMPATIBLE (the pinned path's MKL)"),
            ("torch", native_names, "torch.bmm, native (MKL's own branch)")):
        count = distinct(path_name, names)
        print(f"  {what}: {count} distinct over {len(names)} emulations "
              f"({'identical' if count == 1 else 'NOT identical'})")
    first = found[next(iter(found))]["calls"]
    print("  fixed order equals the numpy reference on every call in every emulation: "
          f"{all(r['fixed'] == r['reference'] for f in found.values() for r in f['calls'].values())}")
    print("  fixed order unchanged for 7 agents, every other agent and half the rows: "
          f"{all(r['fixed_subsets'] for f in found.values() for r in f['calls'].values())}; "
          "torch.bmm pinned: "
          f"{all(r['torch_subsets'] for n in cbwr for r in found[n]['calls'].values())}")
    equal = [c for c in calls if first[c]["fixed"] == first[c]["torch"]]
    print(f"  fixed order equals the pinned MKL path byte for byte on {len(equal)} of {len(calls)} calls; "
          f"differs on: {', '.join(c for c in calls if c not in equal) or 'none'}")
    if train_steps:
        groups = {}
        for n, f in found.items():
            groups.setdefault(f["training"], []).append(n)
        print(f"  {train_steps} training steps with the fixed product in place of torch.bmm: "
              f"{len(groups)} distinct weights over {len(found)} emulations:")
        for names in groups.values():
            print(f"    the same weights: {'; '.join(names)}")
        same = all(found[n]["training"] == found[n]["training_torch"] for n in cbwr)
        print(f"  and the same weights as torch.bmm on the pinned path (MKL COMPATIBLE) gives: {same}")
    return wrong


def speed(path: str, rounds: int) -> None:
    pinned, native = environments()
    per_call = {}
    for _ in range(rounds):  # alternating processes: the machine's speed drifts
        for name, env in (("pinned", pinned), ("native", native)):
            for call, row in run_self(["--time", path, "--rounds", "3"], env).items():
                per_call.setdefault(call, {}).setdefault(name, []).append(row)
    import numpy as np

    totals = {"fixed": 0.0, "pinned MKL": 0.0, "native MKL": 0.0}
    print("time a call (one thread, median of alternating pinned and native processes):")
    for call, rows in per_call.items():
        fixed = float(np.median([r["fixed"] for name in rows for r in rows[name]]))
        pinned_s = float(np.median([r["torch"] for r in rows["pinned"]]))
        native_s = float(np.median([r["torch"] for r in rows["native"]]))
        totals["fixed"] += fixed
        totals["pinned MKL"] += pinned_s
        totals["native MKL"] += native_s
        print(f"  {call}: fixed {fixed * 1e6:.0f} us, pinned MKL {pinned_s * 1e6:.0f} us, "
              f"native MKL {native_s * 1e6:.0f} us")
    fixed, pinned_s, native_s = (totals[k] for k in ("fixed", "pinned MKL", "native MKL"))
    print(f"  the 11 a step: fixed {fixed * 1e3:.2f} ms, pinned MKL {pinned_s * 1e3:.2f} ms, "
          f"native MKL {native_s * 1e3:.2f} ms (fixed / native {fixed / native_s:.2f}, "
          f"pinned / native {totals['pinned MKL'] / totals['native MKL']:.2f})")


def training(args) -> None:
    import numpy as np

    pinned, native = environments()
    workers = {}
    for name, env, fixed in (("pinned", pinned, False), ("fixed", pinned, True), ("native", native, False)):
        code = TRAINER.format(bench=str(Path(__file__).parent), fixed=fixed, runs=15, warmup=args.warmup,
                              steps=args.steps)
        workers[name] = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE,
                                         stdout=subprocess.PIPE, text=True, env=env)
    for process in workers.values():
        json.loads(process.stdout.readline())
    seconds = {name: [] for name in workers}
    for _ in range(args.blocks):
        for name, process in workers.items():
            process.stdin.write("go\n")
            process.stdin.flush()
            seconds[name].append(json.loads(process.stdout.readline())["seconds"])
    for process in workers.values():
        process.stdin.close()
        process.wait()
    s = {name: np.array(v) for name, v in seconds.items()}
    print(f"30-agent LunarLander step (median of {args.blocks} alternating blocks of {args.steps}): pinned "
          f"{np.median(s['pinned']) * 1e3:.2f} ms, pinned with the fixed product "
          f"{np.median(s['fixed']) * 1e3:.2f} ms, "
          f"native {np.median(s['native']) * 1e3:.2f} ms")
    print("  ratios (medians of per-block ratios): pinned / native "
          f"{np.median(s['pinned'] / s['native']):.2f}, "
          f"fixed / native {np.median(s['fixed'] / s['native']):.2f}, fixed / pinned "
          f"{np.median(s['fixed'] / s['pinned']):.2f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--warmup", type=int, default=300, help="training steps before capturing or timing")
    parser.add_argument("--blocks", type=int, default=7, help="alternating timed training blocks")
    parser.add_argument("--steps", type=int, default=100, help="steps per timed training block")
    parser.add_argument("--rounds", type=int, default=3, help="alternating pinned / native timing processes")
    parser.add_argument("--train-steps", type=int, default=200, help="training steps per emulation (0: none)")
    parser.add_argument("--capture", help=argparse.SUPPRESS)
    parser.add_argument("--hashes", help=argparse.SUPPRESS)
    parser.add_argument("--time", help=argparse.SUPPRESS)
    parser.add_argument("--same-bytes", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--identity-only", action="store_true", help="skip the timings")
    args = parser.parse_args()
    if njit is None:
        sys.exit("bench_gemm needs numba: pip install -e '.[bench]' (make bench installs it)")
    if args.capture:
        return capture(args.capture, args.warmup)
    if args.hashes:
        return print(json.dumps(hashes(args.hashes, args.train_steps)))
    if args.time:
        return print(json.dumps(timings(args.time, args.rounds, 50)))
    if args.same_bytes:
        return print(json.dumps(same_bytes()))
    global CACHE
    with tempfile.TemporaryDirectory() as folder:
        path, CACHE = str(Path(folder) / "operands.npz"), str(Path(folder) / "numba")
        pinned, _ = environments()
        done = subprocess.run([sys.executable, __file__, "--capture", path, "--warmup", str(args.warmup)],
                              env=pinned)
        if done.returncode:
            sys.exit("capturing the trainer's products failed")
        print("emulations:")
        wrong = identity(path, args.train_steps)
        pinned, _ = environments()
        print("benchmarks/same_bytes.py's lockstep jobs, pinned, torch.bmm against the fixed product:")
        for job, row in run_self(["--same-bytes"], pinned).items():
            print(f"  {job}: {'the same bytes' if row['torch'] == row['fixed'] else 'DIFFERENT bytes'} "
                  f"({row['torch']}, {row['fixed']})")
        if not args.identity_only:
            speed(path, args.rounds)
            training(args)
    if wrong:
        sys.exit("gemm benchmark FAILED: " + "; ".join(wrong))


if __name__ == "__main__":
    main()
