"""BLAS on one thread for a block of code.

The matrices here are tiny (12 x 12 to 42 x 42, and many small matrix-vector products): a second
BLAS thread only adds contention. ``threadpoolctl.threadpool_limits`` finds the process's BLAS
libraries anew on every call, by reading its loaded libraries (0.3 to 1.6 ms, more than a run's
envelope takes); :func:`one_blas_thread` finds them again only after a new module was imported.
"""

from __future__ import annotations

import sys

from threadpoolctl import ThreadpoolController


def _controller() -> ThreadpoolController:
    """The process's BLAS libraries, looked for again whenever a module was imported since (a
    module may load a BLAS of its own: slycot's, a solver's)."""
    global _found
    if _found is None or _found[0] != len(sys.modules):
        import numpy  # noqa: F401  (numpy's and scipy's BLAS loaded before they are looked for)
        import scipy.linalg  # noqa: F401

        _found = (len(sys.modules), ThreadpoolController())
    return _found[1]


_found: tuple[int, ThreadpoolController] | None = None


def one_blas_thread():
    """A context manager: every BLAS library of the process on one thread inside it, restored after."""
    return _controller().limit(limits=1, user_api="blas")
