"""The product's processes run one BLAS thread unless the user chose a number.

cp_estimator and cp_sim set OPENBLAS_NUM_THREADS=1 when they are imported before numpy and
no thread count is set: OpenBLAS's idle workers spin after every small call, which cost the
demo bag's replay 29 % more CPU and the study 8 % of its wall time (cp_msgs_py/blas_threads.py).
Each case runs in a fresh interpreter: the setting only acts before numpy loads."""
import os
import subprocess
import sys

import pytest

CODE = ("import os, sys\n"
        "{pre}"
        "import {pkg}\n"
        "import numpy, scipy.linalg\n"
        "a = numpy.random.rand(200, 200); a @ a; scipy.linalg.lu_factor(a)\n"
        "print(os.environ.get('OPENBLAS_NUM_THREADS'), len(os.listdir('/proc/self/task')))\n")


def run(pkg, pre="", **env):
    clean = {k: v for k, v in os.environ.items()
             if k not in ("OPENBLAS_NUM_THREADS", "GOTO_NUM_THREADS", "OMP_NUM_THREADS")}
    clean.update(env)
    out = subprocess.run([sys.executable, "-c", CODE.format(pkg=pkg, pre=pre)], env=clean,
                         capture_output=True, text=True, check=True).stdout.split()
    return out[0], int(out[1])


@pytest.mark.parametrize("pkg", ["cp_estimator", "cp_sim"])
def test_one_blas_thread_by_default(pkg):
    value, threads = run(pkg)
    assert value == "1"
    if os.path.isdir("/proc/self/task"):
        assert threads == 1          # numpy's and scipy's OpenBLAS started no workers


@pytest.mark.parametrize("var", ["OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"])
def test_the_users_choice_is_kept(var):
    value, _ = run("cp_estimator", **{var: "2"})
    assert value == ("2" if var == "OPENBLAS_NUM_THREADS" else "None")


def test_nothing_is_changed_once_numpy_is_loaded():
    value, _ = run("cp_estimator", pre="import numpy\n")
    assert value == "None"
