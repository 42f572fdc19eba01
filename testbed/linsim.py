"""Exact discretisation and simulation of LTI systems (no Euler anywhere).

    Ad, Bd = zoh(A, B, dt)                 # x[k+1] = Ad x[k] + Bd u[k], u held over the step
    x = simulate(A, B, u, dt, x0)          # states at t_k, shape (N + 1, n) for u of shape (N, m)

The zero-order hold is exact for inputs that are constant over each step, such as
the mean road velocity of :meth:`testbed.road.RoadProfile.at_speed`.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg


def zoh(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation by one matrix exponential of ``[[A, B], [0, 0]] dt``."""
    n, m = A.shape[0], B.shape[1]
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = A, B
    e = scipy.linalg.expm(block * dt)
    return e[:n, :n], e[:n, n:]


def simulate(A: np.ndarray, B: np.ndarray, u: np.ndarray, dt: float, x0: np.ndarray | None = None) -> np.ndarray:
    """Simulate ``x' = A x + B u`` with ``u`` held over each step of ``dt`` seconds.

    Args:
        u: inputs, shape (N,) or (N, m).
        x0: initial state, shape (n,); zeros by default.
    Returns:
        states at ``t = 0, dt, ..., N dt``, shape (N + 1, n).
    """
    u = np.asarray(u, dtype=float)
    if u.ndim == 1:
        u = u[:, None]
    Ad, Bd = zoh(A, np.asarray(B, dtype=float).reshape(A.shape[0], -1), dt)
    x = np.empty((u.shape[0] + 1, A.shape[0]))
    x[0] = 0.0 if x0 is None else x0
    drive = u @ Bd.T  # precomputed: the loop is one small matvec per step
    AdT = Ad.T
    for k in range(u.shape[0]):
        x[k + 1] = x[k] @ AdT + drive[k]
    return x
