"""Test controllers built from Riccati equations (scipy), in the controllers.law format.

These are stand-ins with the shapes of the paper's designs, so the simulation can be tested
without the LMI synthesis: an LQR state feedback, and an observer-based LQG dynamic output
feedback on the measured deflections (Ak, Bk, Ck; Akd = 0 or a split of Ak for the delayed
controller-state path of Theorem 1).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from controllers.law import Controller
from testbed.plant import LinearPlant


def _lqr(plant: LinearPlant) -> np.ndarray:
    """u = K x minimising body acceleration with stroke, tyre-load and force penalties."""
    p = plant
    C1, D1 = p.C1, p.D1
    w = {"susp_defl": 1e3, "tyre_defl": 3e3}
    Q = C1.T @ C1
    for name, weight in w.items():
        i = p.state_index(name)
        Q[i, i] += weight
    R = D1.T @ D1 + 1e-7
    N = C1.T @ D1
    P = scipy.linalg.solve_continuous_are(p.A, p.B2, Q, R, s=N)
    return -np.linalg.solve(R, p.B2.T @ P + N.T)  # (1, n), u = K x


def state_feedback(plant: LinearPlant) -> Controller:
    return Controller(kind="state_feedback", name="test-lqr", states=plant.states, K=_lqr(plant))


def lqg(plant: LinearPlant, delayed_fraction: float = 0.0) -> Controller:
    """LQG output feedback; ``delayed_fraction`` moves that part of the observer's own
    dynamics into Akd (so Ak + Akd is the LQG loop and the delay path is exercised)."""
    p = plant
    K = _lqr(p)
    W = p.B1 @ p.B1.T * 0.1  # road-velocity intensity, m^2/s
    V = np.eye(p.Cy.shape[0]) * 1e-8  # sensor noise intensity, m^2 s
    S = scipy.linalg.solve_continuous_are(p.A.T, p.Cy.T, W + 1e-10 * np.eye(p.n), V)
    L = S @ p.Cy.T @ np.linalg.inv(V)
    A_obs = p.A + p.B2 @ K - L @ p.Cy
    Akd = delayed_fraction * (p.B2 @ K)
    return Controller(kind="output_feedback", name="test-lqg", states=p.states, Ak=A_obs - Akd, Akd=Akd,
                      Bk=L, Ck=K, Cy=p.Cy, y_names=p.y_names)
