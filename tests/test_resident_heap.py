"""The live estimator keeps its heap resident, so a crossing's arrays do not page-fault.

Each case runs in a fresh interpreter (malloc settings are per process): the reserve is
touched at start, then 24 MB of 1 MB arrays are allocated and written, as an analysis does,
and the minor page faults of that are counted. With the reserve they land on pages already
mapped; with glibc's thresholds held at their defaults (the user's MALLOC_* variables, which
the module leaves alone) every array is a fresh mapping and each of its pages faults."""
import os
import subprocess
import sys

import pytest

from cp_estimator.nodes import resident_heap

CODE = ("import resource, numpy as np\n"
        "from cp_estimator.nodes.resident_heap import keep_heap_resident\n"
        "print(keep_heap_resident({mb}))\n"
        "f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt\n"
        "arrays = [np.ones(1 << 17) for _ in range(24)]\n"
        "print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0)\n")
GLIBC = bool(os.confstr("CS_GNU_LIBC_VERSION")) if hasattr(os, "confstr") else False


def run(mb, **env):
    clean = {k: v for k, v in os.environ.items()
             if k not in resident_heap.USER_VARIABLES and k != "GLIBC_TUNABLES"}
    clean.update(env)
    out = subprocess.run([sys.executable, "-c", CODE.format(mb=mb)], env=clean,
                         capture_output=True, text=True, check=True).stdout.splitlines()
    return out[0], int(out[1])


@pytest.mark.skipif(not GLIBC, reason="glibc's malloc only")
def test_reserved_heap_takes_a_crossing_without_faults():
    line, faults = run(64)
    assert line.startswith("heap: 64 MB pre-touched and kept"), line
    assert faults < 300, f"{faults} page faults for 24 MB on a 64 MB reserve"


@pytest.mark.skipif(not GLIBC, reason="glibc's malloc only")
def test_the_users_malloc_settings_are_kept_and_then_each_array_faults():
    line, faults = run(64, MALLOC_MMAP_THRESHOLD_="131072", MALLOC_TRIM_THRESHOLD_="131072")
    assert line == "heap: left to the malloc tunables set in the environment"
    assert faults > 3000, f"only {faults} page faults for 24 MB of fresh mappings"


def test_zero_changes_nothing_and_bad_sizes_are_refused():
    assert resident_heap.keep_heap_resident(0) == "heap: glibc's defaults (heap_reserve_mb=0)"
    for bad in (-1, resident_heap.MAX_RESERVE_MB + 1):
        with pytest.raises(ValueError, match="heap_reserve_mb"):
            resident_heap.keep_heap_resident(bad)


def test_glibc_tunables_count_as_the_users_choice():
    assert resident_heap._user_tuned({"GLIBC_TUNABLES": "glibc.malloc.trim_threshold=1"})
    assert not resident_heap._user_tuned({"GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX2"})
