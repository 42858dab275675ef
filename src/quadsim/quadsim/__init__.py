import os as _os

# One BLAS thread: the cores do 3x3 and 4x4 linear algebra at set-up (the command filter's
# matrix exponential), where an OpenBLAS worker thread only spins on the second core (~0.1 s of
# CPU per run, stolen from the other nodes and the recorder on a 2-core machine).
_os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
