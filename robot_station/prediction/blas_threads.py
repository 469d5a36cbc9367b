"""Run a command with a single BLAS thread.

The predictor's linear algebra is small (20 x 20 per channel, at most 400 x 400 correlated). A multi-threaded
OpenBLAS on a busy 2-core machine makes such calls up to 50x slower (its threads spin against each other and
the control loop), so the robot station and the benchmarks run with ``OPENBLAS_NUM_THREADS=1``. The variable is
read when numpy is first imported, hence a re-executed child process when it is not set.
"""

from __future__ import annotations

import os
import subprocess
import sys

__all__ = ["BLAS_ENV", "rerun_single_threaded"]

BLAS_ENV = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def rerun_single_threaded(module: str, argv: list[str] | None) -> int | None:
    """If ``OPENBLAS_NUM_THREADS`` is unset, run ``python -m module argv`` with one BLAS thread and return its exit
    code; otherwise return ``None`` (the caller goes on in this process)."""
    if os.environ.get("OPENBLAS_NUM_THREADS"):
        return None
    env = dict(os.environ, **BLAS_ENV)
    args = list(sys.argv[1:] if argv is None else argv)
    return subprocess.call([sys.executable, "-m", module, *args], env=env)
