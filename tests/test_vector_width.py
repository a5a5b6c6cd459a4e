"""The kernels' vector width: 512 bits where the CPU has AVX-512, 256 on request, same bits."""

from __future__ import annotations

import os
import subprocess
import sys

import llvmlite.binding as llvm
import pytest

AVX512 = bool(llvm.get_host_cpu_features().get("avx512f", False))
needs_avx512 = pytest.mark.skipif(not AVX512, reason="the CPU has no AVX-512")

REPORT = (
    "import numba, imptune.numba_setup as s; "
    "print('BITS', s.VECTOR_BITS, repr(numba.config.CPU_FEATURES or '')[-20:])"
)


def _run(code: str, **env: str) -> subprocess.CompletedProcess[str]:
    base = {k: v for k, v in os.environ.items()
            if k not in ("IMPTUNE_VECTOR_BITS", "NUMBA_CPU_FEATURES")}  # fmt: skip
    return subprocess.run([sys.executable, "-c", code], env={**base, **env},
                          capture_output=True, text=True, timeout=300)  # fmt: skip


def _bits(res: subprocess.CompletedProcess[str]) -> str:
    assert res.returncode == 0, res.stderr
    return next(x for x in res.stdout.splitlines() if x.startswith("BITS"))


def test_256_keeps_llvm_default_features():
    line = _bits(_run(REPORT, IMPTUNE_VECTOR_BITS="256"))
    assert line == "BITS 256 ''"


@needs_avx512
def test_avx512_cpu_compiles_for_512_bit_vectors_by_default():
    line = _bits(_run(REPORT))
    assert line.startswith("BITS 512 ") and line.endswith("-prefer-256-bit'")


def test_a_bad_value_is_named_and_import_goes_on():
    res = _run(REPORT, IMPTUNE_VECTOR_BITS="wide")
    _bits(res)
    assert "IMPTUNE_VECTOR_BITS='wide' is not 256 or 512" in res.stderr


def test_the_users_own_cpu_features_are_left_alone():
    features = llvm.get_host_cpu_features().flatten()
    line = _bits(_run(REPORT, NUMBA_CPU_FEATURES=features))
    assert line.startswith("BITS 256 ") and "prefer-256-bit" not in line


def test_too_late_to_change_when_numba_code_generation_has_started():
    # a Numba function defined first creates Numba's code generator with its features
    code = "import numba\n@numba.njit\ndef f(x):\n    return x\n" + REPORT.replace("; ", "\n")
    line = _bits(_run(code))
    assert line == "BITS 256 ''"


@needs_avx512
def test_both_widths_give_the_same_bits():
    code = (
        "import hashlib, imptune; r = imptune.simulate('paper'); "
        "h = hashlib.sha256(); [h.update(getattr(r, k).tobytes()) for k in "
        "('q', 'qd', 'tau', 'x', 'contact_force', 'interaction_force')]; "
        "print('RUN', repr(r.objective), h.hexdigest())"
    )
    runs = []
    for bits in ("512", "256"):
        res = _run(code, IMPTUNE_VECTOR_BITS=bits)
        assert res.returncode == 0, res.stderr
        runs.append(next(x for x in res.stdout.splitlines() if x.startswith("RUN")))
    assert runs[0] == runs[1]
