"""The float kernels every training process runs on, fixed before torch and numpy load.

Which code torch (ATen's CPU dispatch), MKL, oneDNN and numpy run for a float operation is
chosen from the CPU when each library loads, and a last-bit difference moves an argmax within
a few episodes. ``pin()`` (run by ``import oymb``, before anything here imports torch or numpy)
sets ``PINNED`` in the environment, so every x86-64 CPU with AVX2, Intel or AMD, runs the same
kernels and a result's bytes do not depend on the machine (docs/design.md, "Reproducibility").
Subprocesses inherit it; Ray workers get it through their runtime environment. A user may set
``OYMB_KERNELS=native`` to keep the libraries' own choice (faster); results then record it and
are never taken for pinned ones.

Run as a script (standard library only) it writes the settings as a makefile to include, so every
process make starts is pinned from its first instruction, whatever it imports first::

    python oymb/kernels.py build/kernels.mk
"""

from __future__ import annotations

import os
import platform
import sys
from pathlib import Path

PINNED = {
    "ATEN_CPU_CAPABILITY": "avx2",
    "MKL_CBWR": "COMPATIBLE",
    "ONEDNN_MAX_CPU_ISA": "AVX2",
    "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",
}
"""ATen's AVX2 kernels; MKL's COMPATIBLE branch (the one branch Intel documents as giving the
same results on Intel and non-Intel processors: on the latter every other named branch falls
back to AUTO); oneDNN at most AVX2; numpy without its AVX-512 loops."""
MODE = "OYMB_KERNELS"
"""``pinned`` (the default) or ``native``."""
MODES = ("pinned", "native")
LIBRARIES = ("torch", "numpy")


def mode() -> str:
    value = os.environ.get(MODE, "pinned")
    if value not in MODES:
        raise ValueError(f"{MODE}={value!r}: expected one of {', '.join(MODES)}")
    return value


def pin() -> None:
    """Set ``PINNED`` in this process's environment (``native`` mode: nothing). A library loaded
    already keeps what it chose: ``kernel_settings`` then says so."""
    if mode() == "pinned":
        os.environ.update(PINNED)


_AT_START = {name: os.environ.get(name) for name in PINNED}
_LOADED_BEFORE = tuple(name for name in LIBRARIES if name in sys.modules)
"""The libraries loaded before ``oymb``: their kernels were chosen by the environment the process
started with (a Ray worker's runtime environment pins them from the start)."""


def kernel_settings() -> dict:
    """What chose this process's float kernels: the mode and the settings in force (a result's
    identity holds it; the CPU it ran on is recorded beside, not in it)."""
    found = {"mode": mode(), **{name: os.environ.get(name) for name in PINNED}}
    if _LOADED_BEFORE and any(_AT_START[name] != found[name] for name in PINNED):
        found["loaded_before_pinning"] = list(_LOADED_BEFORE)
    return found


def runtime_env() -> dict:
    """The environment variables a Ray worker needs to run on the same kernels as this process."""
    return {name: value for name in (MODE, *PINNED) if (value := os.environ.get(name)) is not None}


def cpu() -> dict:
    """The CPU: its model, and the instruction-set flags that decide which kernels load."""
    model, flags = platform.processor() or platform.machine(), []
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "model name":
                model = value.strip()
            elif key.strip() == "flags":
                flags = value.split()
                break
    except OSError:
        pass
    isa = sorted(f for f in flags if f.startswith(("avx", "sse", "fma", "amx")) or f in ("f16c", "bmi2"))
    found = {"model": model, "isa": isa}
    if "torch" in sys.modules:
        found["torch_capability"] = sys.modules["torch"].backends.cpu.get_cpu_capability()
    return found


if __name__ == "__main__":
    target = Path(sys.argv[1])
    text = f"export {MODE} := {mode()}\n" + "".join(
        f"export {name} := {value}\n" for name, value in (PINNED.items() if mode() == "pinned" else ()))
    if not target.exists() or target.read_text() != text:
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(text)
