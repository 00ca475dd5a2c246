"""One BLAS thread per process of the product, unless the user chose a number.

The analysis and the simulator make only small BLAS calls (a 32 x n matrix-vector product
per block of candidate frequencies, least squares of a few columns, a 100-DOF eigenproblem),
where OpenBLAS's pool of one thread per core gains nothing and its idle workers spin after
each call. Measured on the 2-core machine: replay of the demo bag took 5.7 s of CPU for
4.4 s wall (4.2 s for 4.2 s with one thread), the default study 14.5 -> 13.0 s wall; in the
live graph the spinning takes CPU from the simulator, the recorder and DDS.

OpenBLAS reads its thread count once, when it loads, so this only acts before numpy is
imported: cp_estimator and cp_sim call it from their package ``__init__`` (every entry point
imports them first). Only the environment is touched; child processes inherit it.
"""
import os
import sys

#: what OpenBLAS reads, in its order; any of them set = the user's choice, kept
THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "GOTO_NUM_THREADS", "OMP_NUM_THREADS")


def one_blas_thread_unless_set() -> bool:
    """Set OPENBLAS_NUM_THREADS=1 if numpy is not loaded and no thread count is set."""
    if "numpy" in sys.modules or any(os.environ.get(v) for v in THREAD_VARIABLES):
        return False
    os.environ["OPENBLAS_NUM_THREADS"] = "1"
    return True
