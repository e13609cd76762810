"""One compute thread per process: torch, OpenMP and the OpenBLAS libraries under numpy and
scipy.

The pipeline's numerical work is many small problems (batches of 1-64 configurations, 448
L-BFGS-B variables, 28-variable Gauss-Newton steps), and the parallel stages already run one
process per core. Extra BLAS threads only contend: with numpy's and scipy's OpenBLAS at their
default of one thread per core, scipy's L-BFGS-B update alone took 0.10 s over 34 calls where one
thread takes 0.9 ms (measured on this 2-core machine with torch busy in between), and they let
results depend on the thread count. :func:`use_one_thread` pins every pool that threadpoolctl
finds, and torch's intra-op pool, to one thread.
"""

from __future__ import annotations

import os

THREAD_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")
"""Environment variables read by the thread pools when their libraries load (and inherited by
worker processes)."""


def use_one_thread() -> None:
    """Pin this process (and, through the environment, the processes it starts) to one
    compute thread: the variables above for libraries not yet loaded, threadpoolctl for those
    already loaded, and ``torch.set_num_threads(1)`` when torch is loaded."""
    import sys

    for name in THREAD_VARIABLES:
        os.environ[name] = "1"
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1)
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)
