"""The pinned CPU numerics (mprrl/infra/numerics.py): in effect in every stage, refused when too late, and the same
bytes whichever code path the CPU would choose."""
import os
import platform
import shutil
import subprocess
import sys

import pytest
from conftest import ROOT, STAGES, identical

from mprrl.infra import numerics

x86 = pytest.mark.skipif(platform.machine() not in ("x86_64", "AMD64"), reason="the pins cover x86-64 only")
UNPINNED = {k: v for k, v in os.environ.items() if k not in numerics.PINS and k != "MPRRL_NUMERICS"}


def python(code, **env):
    """Run `code` in a fresh interpreter from the repository root with the pins cleared, then `env`."""
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env={**UNPINNED, **env}, capture_output=True, text=True)
    return out.returncode, out.stdout.strip(), out.stderr.strip()


@x86
def test_importing_infra_pins_torch_and_numpy_in_a_fresh_process():
    rc, out, err = python("import mprrl.infra as infra, os, torch, numpy; "
                          "print(torch.backends.cpu.get_cpu_capability(), os.environ['MKL_CBWR'], "
                          "os.environ['OPENBLAS_CORETYPE'])")
    assert rc == 0, err
    assert out == "AVX2 COMPATIBLE Haswell"


@x86
def test_native_mode_leaves_the_libraries_alone():
    rc, out, err = python("import mprrl.infra as infra, os; print(infra.numerics.mode(), os.environ.get('MKL_CBWR'))",
                          MPRRL_NUMERICS="native")
    assert (rc, out) == (0, "native None"), err


@x86
def test_a_stage_refuses_to_run_when_numpy_loaded_before_the_pins(tmp_path):
    code = ("import sys, numpy; sys.argv = ['01_collect_demos.py', '--profile', 'smoke', 'domain=maze', "
            f"'artifacts_dir={tmp_path}/a']; exec(open('01_collect_demos.py').read())")
    rc, out, err = python(code)
    assert rc == 2
    assert "numpy was imported before infra pinned the CPU numerics" in err
    assert not (tmp_path / "a").exists()


@x86
def test_fingerprints_differ_between_pinned_and_native():
    code = "import mprrl.infra.artifacts as a; print(a.fingerprint({'x': 1}))"
    pinned, native = python(code)[1], python(code, MPRRL_NUMERICS="native")[1]
    assert pinned and native and pinned != native


# A small Adam fit whose bytes depend on MKL's sgemm branch and ATen's vector kernels (measured: MKL's
# default and AVX-512 paths, and ATen's AVX-512 one, each give other bytes than the pins), and a batch of
# 9x9 inverses through numpy's OpenBLAS (its SkylakeX kernel gives other bytes than Haswell's).
FIT = """
import mprrl.infra as infra, hashlib, numpy as np, torch
torch.set_num_threads(1); torch.manual_seed(0)
net = torch.nn.Sequential(torch.nn.Linear(19, 256), torch.nn.ReLU(), torch.nn.Linear(256, 256), torch.nn.Tanh(),
                          torch.nn.Linear(256, 10))
opt = torch.optim.Adam(net.parameters(), 1e-3)
x, y = torch.randn(4096, 19), torch.randn(4096, 10)
for i in range(100):
    idx = torch.randint(0, 4096, (256,))
    out = net(x[idx])
    loss = ((out - y[idx]) ** 2).mean() + 1e-3 * out.logsumexp(-1).mean()
    opt.zero_grad(); loss.backward(); opt.step()
a = np.random.default_rng(0).standard_normal((64, 9, 9))
inv = np.linalg.inv(a @ a.transpose(0, 2, 1) + np.eye(9))
print(hashlib.sha256(b"".join(p.detach().numpy().tobytes() for p in net.parameters())).hexdigest()[:16],
      hashlib.sha256(inv.tobytes()).hexdigest()[:16])
"""
# FIT's digests under the pins, measured on an AMD EPYC (Zen 4, AVX-512) with torch 2.13.0+cpu (MKL 2024.2)
# and numpy 2.4.6. Another x86-64 CPU with AVX2 must print the same: that is the cross-CPU guarantee.
PINNED_DIGESTS = "5c63be95d53f4bc4 878313e651a2c031"


@x86
def test_the_pins_give_the_same_bytes_whichever_path_the_cpu_offers():
    """MKL_ENABLE_INSTRUCTIONS and ATEN_CPU_CAPABILITY stand for what a CPU offers; the pins must win."""
    runs = {what: python(FIT, **env) for what, env in {
        "this CPU": {}, "MKL limited to AVX2": {"MKL_ENABLE_INSTRUCTIONS": "AVX2"},
        "MKL allowed AVX-512": {"MKL_ENABLE_INSTRUCTIONS": "AVX512"}}.items()}
    assert all(rc == 0 for rc, _, _ in runs.values()), runs
    assert len({out for _, out, _ in runs.values()}) == 1, runs
    native = python(FIT, MPRRL_NUMERICS="native", ATEN_CPU_CAPABILITY="avx512", OPENBLAS_CORETYPE="SkylakeX")
    if native[0] == 0 and "AVX512" in python("import torch; print(torch.backends.cpu.get_cpu_capability())")[1]:
        assert native[1] != runs["this CPU"][1], "on an AVX-512 CPU the native paths should differ from the pins"


@x86
def test_the_pinned_bytes_are_those_of_the_reference_cpu():
    rc, out, err = python(FIT)
    assert rc == 0, err
    cpu = next((line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo") if line.startswith("model name")),
               platform.processor())
    assert out == PINNED_DIGESTS, (f"{cpu}: the pinned numerics give other bytes than the reference CPU "
                                   f"({out} against {PINNED_DIGESTS}); the cross-CPU guarantee does not hold here")


def stage(number, *args, **env):
    out = subprocess.run([sys.executable, STAGES[number], "--profile", "smoke", "domain=maze", *args], cwd=ROOT,
                         env={**os.environ, **env}, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]


@x86
def test_stage02_models_are_byte_identical_when_mkl_is_limited_to_avx2(maze_smoke_chain, tmp_path):
    """Stage 02 on the maze's smoke settings, twice from the same demos: as this CPU runs it (the shared smoke
    chain), and with MKL told the CPU has no AVX-512. The pinned numerics make every tensor of every model equal."""
    first = maze_smoke_chain.upto(2)
    second = tmp_path / "b"
    shutil.copytree(first / "demos", second / "demos")
    stage(2, f"artifacts_dir={second}", f"results_dir={second / 'results'}", "--case", "T",
          MKL_ENABLE_INSTRUCTIONS="AVX2")
    models = sorted(p.relative_to(second) for p in (second / "skills").rglob("*.pt"))
    assert models, "stage 02 wrote no model"
    for model in models:
        assert identical(first / model, second / model), model
