"""The numerically sensitive tests again, under two other BLAS kernels than this machine's.

OpenBLAS chooses its matrix kernel from the processor when it loads, and a kernel may round a row
of a product differently by where the row sits in the matrix. A test that compares float results
exactly across batch positions then passes on one machine and fails on another. Running the tests
that compare computations of different shapes under OPENBLAS_CORETYPE=Haswell and Sandybridge
(two kernels with different rounding, both runnable on any x86-64 processor with AVX2) catches
such a test on any machine, before it lands.
"""
import os
import platform
import subprocess
import sys

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CORE_TYPES = ("Haswell", "Sandybridge")
# The tests that compare float results of different shapes or batch positions (a sample against
# a batch of one, a micro-batch against the whole batch, a BatchGraph against each window alone),
# and notebook 5, which does so too.
SENSITIVE = ["tests/test_uncertainty.py", "tests/test_episode_graphs.py", "tests/test_model.py",
             "tests/test_layers.py", "tests/test_training.py::test_micro_batches_give_the_gradients_of_the_whole_batch",
             "tests/test_notebooks.py::test_the_notebook_runs_top_to_bottom_in_its_quick_mode[5_swarmnet_plus.ipynb]"]
PROBE = "import numpy as np; a = np.ones((64, 64)); print(float((a @ a).sum()))"


def kernel_env(core):
    """This process's environment with OpenBLAS told to use `core`'s kernel, one thread each (the
    two core types run side by side)."""
    return {**os.environ, "OPENBLAS_CORETYPE": core, "OPENBLAS_NUM_THREADS": "1", "MPLBACKEND": "Agg"}


def why_not(core):
    """None if this machine can run numpy under `core`'s kernel, else the reason."""
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return f"OPENBLAS_CORETYPE names x86 kernels; this is {platform.machine()}"
    blas = np.__config__.CONFIG.get("Build Dependencies", {}).get("blas", {}).get("name", "")
    if "openblas" not in blas.lower():
        return f"numpy uses {blas or 'an unknown BLAS'}, not OpenBLAS, which alone reads OPENBLAS_CORETYPE"
    probe = subprocess.run([sys.executable, "-c", PROBE], env={**kernel_env(core), "OPENBLAS_VERBOSE": "2"},
                           capture_output=True, text=True, timeout=60)   # VERBOSE: it names the kernel it took
    if probe.returncode != 0:                                      # SIGILL: instructions the CPU lacks
        return f"this processor cannot run OpenBLAS's {core} kernel (exit {probe.returncode})"
    if f"Core: {core}" not in probe.stdout + probe.stderr:
        return f"OpenBLAS did not take OPENBLAS_CORETYPE={core}: {(probe.stdout + probe.stderr).strip()[:200]}"
    return None


@pytest.fixture(scope="module")
def runs():
    """Both core types' runs of SENSITIVE, started together: {core: Popen, or the reason it cannot run}."""
    started = {}
    for core in CORE_TYPES:
        reason = why_not(core)
        started[core] = reason or subprocess.Popen(
            [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *SENSITIVE], cwd=ROOT,
            env=kernel_env(core), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    yield started
    for run in started.values():
        if not isinstance(run, str) and run.poll() is None:
            run.kill()


@pytest.mark.parametrize("core", CORE_TYPES)
def test_the_numerically_sensitive_tests_pass_under_another_blas_kernel(runs, core):
    run = runs[core]
    if isinstance(run, str):
        pytest.skip(run)
    output, _ = run.communicate(timeout=300)
    assert run.returncode == 0, f"under OPENBLAS_CORETYPE={core}:\n{output[-4000:]}"
