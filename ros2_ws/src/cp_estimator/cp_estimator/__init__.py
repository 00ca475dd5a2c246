"""Imported before numpy by every entry point: one BLAS thread per process (cp_msgs_py.blas_threads)."""
from cp_msgs_py.blas_threads import one_blas_thread_unless_set

one_blas_thread_unless_set()
