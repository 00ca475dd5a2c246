"""One BLAS thread per process, unless the user chose a number (set before numpy loads).

The analysis and the simulator make only small BLAS calls (a 32 x n matrix-vector product
per block of candidate frequencies, least squares of a few columns, a 100-DOF eigenproblem),
where OpenBLAS's pool of one thread per core gains nothing and its idle workers spin after
each call. Measured on the 2-core machine: replay of the demo bag took 5.7 s of CPU for
4.4 s wall (4.4 s with one thread, same wall), the default study 14.5 -> 13.4 s wall; in the
live graph the spinning takes CPU from the simulator, the recorder and DDS. Only the
environment is touched (and only while numpy is not loaded): children inherit it.
"""
import os as _os
import sys as _sys

if "numpy" not in _sys.modules and not any(
        _os.environ.get(v) for v in ("OPENBLAS_NUM_THREADS", "GOTO_NUM_THREADS", "OMP_NUM_THREADS")):
    _os.environ["OPENBLAS_NUM_THREADS"] = "1"
