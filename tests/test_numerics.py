"""Every process of the project computes with the same float kernels on any x86-64 machine."""

from __future__ import annotations

import subprocess
import sys

from shapegrasp.platform.numerics import X86_64, X86_64_V3


def _python(code: str) -> subprocess.CompletedProcess:
    env = {"PATH": "/usr/bin:/bin"}  # none of the variables set beforehand
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env
    )


def test_importing_shapegrasp_first_keeps_numpy_and_torch_to_avx2_kernels():
    done = _python(
        "import shapegrasp, os, numpy, torch\n"
        "from numpy._core._multiarray_umath import __cpu_features__ as found\n"
        "print(torch.backends.cpu.get_cpu_capability(), found['X86_V4'] or found['AVX512_ICL'],"
        " found['AVX2'])\n"
        f"print(all(os.environ.get(k) == v for k, v in {X86_64_V3!r}.items()))"
    )
    assert done.returncode == 0, done.stderr
    kernels, avx512, avx2, pinned = done.stdout.split()
    assert pinned == str(X86_64)
    if X86_64:  # AVX2 where the machine has it (else torch's and NumPy's baseline), never AVX-512
        assert avx512 == "False" and kernels == ("AVX2" if avx2 == "True" else "DEFAULT")
    assert "Warning" not in done.stderr


def test_a_process_that_loaded_numpy_first_is_warned_that_its_kernels_are_its_machines():
    done = _python("import numpy, shapegrasp")
    assert done.returncode == 0, done.stderr
    assert ("numpy loaded before shapegrasp" in done.stderr) == X86_64
