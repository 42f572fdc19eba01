"""controllers.blas.one_blas_thread: every BLAS library on one thread inside, restored after."""

import scipy.linalg  # noqa: F401  (its BLAS loaded, as wherever the helper is used)
from threadpoolctl import threadpool_info, threadpool_limits

from controllers.blas import one_blas_thread


def _blas_threads() -> dict[str, int]:
    return {lib["filepath"]: lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"}


def test_one_blas_thread_limits_every_blas_library_and_restores_them():
    with threadpool_limits(2, user_api="blas"):
        before = _blas_threads()
        assert any(n == 2 for n in before.values())  # numpy's and scipy's OpenBLAS at least
        for _ in range(2):  # the libraries are found once; the second use must limit as well
            with one_blas_thread():
                assert _blas_threads() == dict.fromkeys(before, 1)
            assert _blas_threads() == before
        import slycot  # noqa: F401  (a module imported since may bring a BLAS of its own: it is found)

        with one_blas_thread():
            assert set(_blas_threads().values()) == {1}
