"""Pinned CPU numerics: the same bytes from the same commit on any x86-64 CPU with AVX2 (Intel or AMD).

The math libraries choose their kernels by the CPU they find, and different kernels round differently:
  - torch's BLAS (MKL) picks an ISA branch per CPU and vendor; only its COMPATIBLE branch is the same
    on Intel and AMD (MKL's AVX2 branch is Intel-only: elsewhere it falls back to AUTO);
  - torch's own kernels (ATen) pick AVX-512 where the CPU has it;
  - numpy's BLAS/LAPACK (OpenBLAS, used by the peg's impedance controller) picks a kernel per core type:
    on an AVX-512 CPU the SkylakeX one, else Haswell; numpy's own loops pick AVX-512 likewise.
Measured on an AMD EPYC (AVX-512): MKL's default path and ATen's AVX-512 path give other skill models
than COMPATIBLE / avx2, and OpenBLAS's SkylakeX kernel gives another peg trajectory than Haswell's.
The pins below choose, for each library, a path every AVX2 CPU runs the same way. They cost speed
(`make bench` measures it); `MPRRL_NUMERICS=native` keeps each library's own choice (faster, numbers tied
to the CPU). The pins enter every fingerprint (mprrl/infra/artifacts.fingerprint), so the two never mix.

The variables are read when the libraries load, so this must run before numpy or torch is imported:
`import infra` does it (mprrl/infra/__init__.py), and every stage imports infra first.
"""
import os
import platform
import sys

PINS = {
    "MKL_CBWR": "COMPATIBLE",               # MKL: the one branch that is the same on Intel and AMD
    "ATEN_CPU_CAPABILITY": "avx2",          # ATen: AVX2 kernels, not AVX-512 where the CPU has it
    "ONEDNN_MAX_CPU_ISA": "AVX2",           # oneDNN (torch's bf16 matmuls): likewise
    "OPENBLAS_CORETYPE": "Haswell",         # numpy's OpenBLAS: the AVX2 kernels on every CPU
    "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",  # numpy's own loops: no AVX-512
}
LIBRARIES = ("numpy", "torch")


def mode():
    """'pinned' (the default), 'native' (MPRRL_NUMERICS=native) or 'unpinned' (a CPU the pins do not cover)."""
    if os.environ.get("MPRRL_NUMERICS", "pinned") == "native":
        return "native"
    return "pinned" if platform.machine() in ("x86_64", "AMD64") else "unpinned"


def pin():
    """Set the pins (unless native); remember whether a library was loaded before they could act."""
    global LOADED_TOO_EARLY
    if mode() != "pinned":
        return
    missing = {k: v for k, v in PINS.items() if os.environ.get(k) != v}
    LOADED_TOO_EARLY = [lib for lib in LIBRARIES if lib in sys.modules] if missing else []
    os.environ.update(missing)


def environment():
    """The variables a child process needs for the same numerics (Ray workers get them at start)."""
    return {"MPRRL_NUMERICS": "native"} if mode() == "native" else {k: os.environ[k] for k in PINS if k in os.environ}


def check():
    """Raise if numpy or torch was imported before the pins were set (they then have no effect)."""
    if LOADED_TOO_EARLY:
        raise RuntimeError(f"{', '.join(LOADED_TOO_EARLY)} was imported before infra pinned the CPU numerics "
                           f"(mprrl/infra/numerics.py): import infra first, or export {' '.join(PINS)} beforehand")


LOADED_TOO_EARLY = []
pin()
