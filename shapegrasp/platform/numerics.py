"""One set of float kernels on every x86-64 machine, so that a run repeats on another one.

NumPy, OpenBLAS, MKL, oneDNN and torch each pick SIMD kernels for the CPU they find when they
load, and AVX-512 kernels sum and round in another order than AVX2 ones. A completion differs
by a fraction of a millimetre, and contact physics can turn that into another grasp: on a
2-core AMD EPYC with AVX-512, two tests that held on earlier machines failed (a contact 0.03
mm short of its bound, a Barrett grasp that dropped a bar), and both arm benches held other
runs than the same code had in the previous session. Every process of the project therefore
asks for the x86-64-v3 kernels (AVX2 and FMA, which nearly every x86-64 server has), as MKL's
conditional numerical reproducibility does for its own routines. A variable already set
wins, so `ATEN_CPU_CAPABILITY=default` (and the others) gives a machine its fastest kernels
back. The libraries read these when they load: `import shapegrasp` sets them, and a process
that loaded NumPy or torch before it keeps its machine's kernels (a warning says so).
"""

from __future__ import annotations

import os
import platform
import sys
import warnings

X86_64_V3 = {
    "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",
    "OPENBLAS_CORETYPE": "Haswell",
    "MKL_CBWR": "AVX2",
    "MKL_ENABLE_INSTRUCTIONS": "AVX2",
    "ONEDNN_MAX_CPU_ISA": "AVX2",
    "ATEN_CPU_CAPABILITY": "avx2",
}
"""what each library reads to keep to AVX2 kernels on a machine with AVX-512"""
X86_64 = platform.machine().lower() in ("x86_64", "amd64")
"""whether this machine is one that `X86_64_V3` names kernels of"""


def pin_cpu_kernels() -> None:
    """Set `X86_64_V3` in this process's environment (which its children inherit) where
    unset, on x86-64; elsewhere the kernels are the platform's own."""
    if not X86_64:
        return
    for name, value in X86_64_V3.items():
        os.environ.setdefault(name, value)
    if loaded := [name for name in ("numpy", "torch") if name in sys.modules]:
        warnings.warn(
            f"{' and '.join(loaded)} loaded before shapegrasp: this process computes with its "
            "machine's own SIMD kernels, and its floats may differ from another machine's",
            RuntimeWarning,
            stacklevel=2,
        )
