"""Independent closed-loop analysis: no LMI, no solver; numpy/scipy linear algebra only.

    cl = closed_loop(plant, controller, lam)     # the loop at one fault level, delay kept apart
    hinf_norm(A, B, C, D)                       # Hamiltonian bisection (Boyd-Balakrishnan / Bruinsma-Steinbuch)
    delay_margin(cl)                            # exact: Hamiltonian crossings (rank-one) or Chen-Gu-Nett (general)
    delay_hinf_norm(cl, tau)                    # frequency sweep of the delay system, refined locally
    energy_to_peak(cl, rows, tau)               # sup |r(t)| / ||w||_2 = ||r||_H2: Gramian (tau = 0) or sweep

Closed loop with one delay tau (paper eqs. 13-16; output feedback xbar = [x; xk], state
feedback xbar = x)::

    xbar' = A0 xbar + A1 xbar(t - tau) + Bw w
    z1    = C0 xbar + C1d xbar(t - tau)
    z2    = E0 xbar + E1 xbar(t - tau),    u = U1 xbar(t - tau)

The actuator delays ``u`` (u = lambda u_d(t - tau)); for output feedback with ``Akd`` the
controller state is delayed by the same tau, as in the paper's model (9), (13).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.linalg
import scipy.optimize

from controllers.law import Controller
from testbed.plant import LinearPlant


@dataclasses.dataclass(frozen=True)
class Loop:
    A0: np.ndarray
    A1: np.ndarray
    Bw: np.ndarray
    C0: np.ndarray
    C1d: np.ndarray
    E0: np.ndarray
    E1: np.ndarray
    U1: np.ndarray

    @property
    def A(self) -> np.ndarray:
        """The delay-free closed loop."""
        return self.A0 + self.A1


def closed_loop(plant: LinearPlant, c: Controller, lam: float) -> Loop:
    """The closed loop of ``plant`` and ``c`` at fault level ``lam`` (u = lam u_d)."""
    c.check_plant(plant.states)
    A, B1, B2, C1, D1, C2, D2 = plant.A, plant.B1, plant.B2, plant.C1, plant.D1, plant.C2, plant.D2
    n = plant.n
    if c.kind == "output_feedback":
        nk = c.order
        Cy = c.Cy
        A0 = np.block([[A, np.zeros((n, nk))], [c.Bk @ Cy, c.Ak]])
        A1 = np.block([[np.zeros((n, n)), lam * B2 @ c.Ck], [np.zeros((nk, n)), c.Akd]])
        Bw = np.vstack([B1, np.zeros((nk, 1))])
        zx = np.zeros((1, nk))
        Kd = np.hstack([np.zeros((1, n)), lam * c.Ck])  # u as a function of xbar(t - tau)
        C0 = np.hstack([C1, zx])
        E0 = np.hstack([C2, np.zeros((C2.shape[0], nk))])
    elif c.kind == "state_feedback":
        A0, A1, Bw = A.copy(), lam * B2 @ c.K, B1.copy()
        Kd, C0, E0 = lam * c.K, C1.copy(), C2.copy()
    else:  # passive
        A0, A1, Bw = A.copy(), np.zeros_like(A), B1.copy()
        Kd, C0, E0 = np.zeros((1, n)), C1.copy(), C2.copy()
    return Loop(A0=A0, A1=A1, Bw=Bw, C0=C0, C1d=D1 @ Kd, E0=E0, E1=D2 @ Kd, U1=Kd)


def max_real_pole(A: np.ndarray) -> float:
    return float(np.max(np.linalg.eigvals(A).real))


def _sigma_max(A, B, C, D, w: float) -> float:
    G = C @ np.linalg.solve(1j * w * np.eye(A.shape[0]) - A, B) + D
    return float(np.linalg.svd(G, compute_uv=False)[0])


def hinf_norm(A, B, C, D=None, rtol: float = 1e-7) -> tuple[float, float, float]:
    """H-infinity norm of a stable ``C (sI - A)^-1 B + D``: (lower, upper, peak frequency rad/s).

    Two-sided: ``lower`` is a singular value actually attained, ``upper = lower (1 + 2 rtol)`` has
    no imaginary-axis Hamiltonian eigenvalue, so the norm lies in [lower, upper]. Unstable A: inf.
    """
    A, B, C = (np.atleast_2d(np.asarray(v, float)) for v in (A, B, C))
    D = np.zeros((C.shape[0], B.shape[1])) if D is None else np.atleast_2d(np.asarray(D, float))
    poles = np.linalg.eigvals(A)
    if np.max(poles.real) >= 0:
        return np.inf, np.inf, np.nan
    cands = [0.0] + [abs(p) for p in poles]
    vals = [_sigma_max(A, B, C, D, w) for w in cands]
    k = int(np.argmax(vals))
    lb, wpk = max(vals[k], float(np.linalg.svd(D, compute_uv=False)[0])), cands[k]
    n = A.shape[0]
    for _ in range(60):
        g = lb * (1 + 2 * rtol)
        R = g * g * np.eye(D.shape[1]) - D.T @ D
        S = g * g * np.eye(D.shape[0]) - D @ D.T
        Ri = np.linalg.inv(R)
        F = A + B @ Ri @ D.T @ C
        H = np.block([[F, g * B @ Ri @ B.T], [-g * C.T @ np.linalg.solve(S, C), -F.T]])
        ev = np.linalg.eigvals(H)
        scale = max(1.0, np.max(np.abs(ev)))
        w = np.sort(np.abs(ev[np.abs(ev.real) < 1e-8 * scale].imag))
        w = np.unique(np.round(w, 12))
        if w.size == 0:
            return lb, g, wpk
        mids = [w[0]] if w.size == 1 else list(0.5 * (w[:-1] + w[1:]))
        vals = [_sigma_max(A, B, C, D, m) for m in mids + list(w)]
        k = int(np.argmax(vals))
        if vals[k] <= lb * (1 + rtol):  # no progress: lb is the norm within rtol
            return lb, g, wpk
        lb, wpk = vals[k], (mids + list(w))[k]
    return lb, lb * (1 + 2 * rtol), wpk


def delay_margin(cl: Loop) -> float:
    """Smallest delay tau >= 0 at which the loop loses stability (exact; inf if none).

    The delay-free loop must be stable (caller checks). Rank-one delayed part (no Akd): the
    crossings |L(jw)| = 1 of ``L(s) = U (sI - A0)^-1 b`` are the imaginary eigenvalues of one
    Hamiltonian, ``tau = arg L(jw) mod 2 pi / w``. General (Akd): a root of
    ``det(sI - A0 - z A1) = 0`` reaches ``s = jw`` with ``z = exp(-jw tau)`` on the unit circle, so
    the crossings are the phases theta in [0, pi] at which ``A0 + exp(j theta) A1`` gains or loses
    a right-half-plane eigenvalue: a 361-point (0.5 degree) sweep of theta counts them and bisection pins each
    to machine precision (Chen-Gu-Nett's exact Kronecker test, :func:`delay_margin_kronecker`,
    agrees and serves as its cross-check, but costs 0.1-0.5 s per fault level).
    """
    A0, A1 = cl.A0, cl.A1
    if not np.any(A1):
        return np.inf
    U, s, Vt = np.linalg.svd(A1)
    if s.size < 2 or s[1] <= 1e-12 * s[0]:
        b, c = U[:, :1] * s[0], Vt[:1]
        return _delay_margin_rank_one(A0, b, c)
    return _delay_margin_phase_sweep(A0, A1)


def _delay_margin_rank_one(A0, b, c) -> float:
    n = A0.shape[0]
    H = np.block([[A0, b @ b.T], [-c.T @ c, -A0.T]])
    ev = np.linalg.eigvals(H)
    scale = max(1.0, np.max(np.abs(ev)))
    ws = ev.imag[(np.abs(ev.real) < 1e-7 * scale) & (ev.imag > 0)]
    best = np.inf
    for w in ws:
        L = complex((c @ np.linalg.solve(1j * w * np.eye(n) - A0, b))[0, 0])
        if abs(abs(L) - 1) > 1e-5:
            continue
        tau = np.mod(np.angle(L), 2 * np.pi) / w
        best = min(best, tau)
    return float(best)


def _rhp_count(A0, A1, theta: np.ndarray) -> np.ndarray:
    M = A0[None] + np.exp(1j * theta)[:, None, None] * A1[None]
    return np.sum(np.linalg.eigvals(M).real > 0, axis=1)


def _delay_margin_phase_sweep(A0, A1, points: int = 361) -> float:
    theta = np.linspace(0.0, np.pi, points)
    count = _rhp_count(A0, A1, theta)
    best = np.inf
    for k in np.nonzero(np.diff(count))[0]:
        a, b = theta[k], theta[k + 1]
        for _ in range(9):  # multisection on the count: 16 sub-intervals per step, to ~1e-13 rad
            sub = np.linspace(a, b, 17)
            change = np.nonzero(np.diff(_rhp_count(A0, A1, sub)))[0]
            if change.size == 0:
                break
            a, b = sub[change[0]], sub[change[0] + 1]
        th = 0.5 * (a + b)
        ev = np.linalg.eigvals(A0 + np.exp(1j * th) * A1)
        s = ev[np.argmin(np.abs(ev.real))]
        w = s.imag
        if abs(w) < 1e-12:
            continue
        # z = exp(j theta) = exp(-j w tau); for w < 0 the conjugate root crosses at -w with phase -theta
        tau = np.mod(-th, 2 * np.pi) / w if w > 0 else np.mod(th, 2 * np.pi) / -w
        best = min(best, tau)
    return float(best)


def delay_margin_kronecker(cl: Loop) -> float:
    """Chen-Gu-Nett (1995) exact delay margin by a quadratic eigenvalue problem of size 2 n^2."""
    return _delay_margin_kronecker(cl.A0, cl.A1)


def _delay_margin_kronecker(A0, A1) -> float:
    n = A0.shape[0]
    I = np.eye(n)
    P2, P1, P0 = np.kron(A1, I), np.kron(A0, I) + np.kron(I, A0), np.kron(I, A1)
    N2 = n * n
    Z, In = np.zeros((N2, N2)), np.eye(N2)
    lhs = np.block([[Z, In], [-P0, -P1]])
    rhs = np.block([[In, Z], [Z, P2]])
    zs = scipy.linalg.eigvals(lhs, rhs)
    zs = zs[np.isfinite(zs)]
    zs = zs[np.abs(np.abs(zs) - 1) < 1e-6]
    best = np.inf
    for z in zs:
        z = z / abs(z)
        ev = np.linalg.eigvals(A0 + z * A1)
        scale = max(1.0, np.max(np.abs(ev)))
        for s in ev[np.abs(ev.real) < 1e-6 * scale]:
            w = s.imag
            if abs(w) < 1e-12:
                continue
            zz = z if w > 0 else np.conj(z)
            tau = np.mod(-np.angle(zz), 2 * np.pi) / abs(w)
            best = min(best, tau)
    return float(best)


def _state_response(cl: Loop, tau: float, w: np.ndarray):
    """xbar(jw) per unit w and the delay factor e^{-jw tau}, batched over w: shapes (N, n), (N,)."""
    n = cl.A0.shape[0]
    e = np.exp(-1j * w * tau)
    M = 1j * w[:, None, None] * np.eye(n) - cl.A0[None] - e[:, None, None] * cl.A1[None]
    return np.linalg.solve(M, np.broadcast_to(cl.Bw, (w.size, n, 1)))[:, :, 0], e


def _outputs(X, e, C0, Cd) -> np.ndarray:
    """|(C0 + e Cd) xbar| for every frequency and output row: shape (N, rows)."""
    return np.abs(X @ C0.T + e[:, None] * (X @ Cd.T))


def _grid(cl: Loop) -> np.ndarray:
    fast = max(10.0, np.max(np.abs(np.linalg.eigvals(cl.A0))), np.max(np.abs(np.linalg.eigvals(cl.A))))
    # four decades above the fastest pole: outputs with a 1/w roll-off (tyre force) need the tail
    return np.logspace(-3, np.log10(fast) + 4, 3000)


def delay_hinf_norm(cl: Loop, tau: float, X=None, e=None, w=None) -> tuple[float, float]:
    """Peak gain w -> z1 of the delay system at ``tau``: dense log sweep, then local refinement.

    Valid only if the loop is stable at ``tau`` (caller checks with :func:`delay_margin`).
    ``X, e, w`` may pass a response already computed by :func:`_state_response` on ``w``.
    Returns (norm, peak frequency rad/s).
    """
    if X is None:
        w = _grid(cl)
        X, e = _state_response(cl, tau, w)
    g = _outputs(X, e, cl.C0, cl.C1d)[:, 0]
    k = int(np.argmax(g))
    lo, hi = w[max(k - 1, 0)], w[min(k + 1, w.size - 1)]

    def neg_gain(x: float) -> float:
        Xi, ei = _state_response(cl, tau, np.array([x]))
        return -_outputs(Xi, ei, cl.C0, cl.C1d)[0, 0]

    res = scipy.optimize.minimize_scalar(neg_gain, bounds=(lo, hi), method="bounded", options={"xatol": 1e-10 * hi})
    if -res.fun > g[k]:
        return float(-res.fun), float(res.x)
    return float(g[k]), float(w[k])


def energy_to_peak(cl: Loop, rows: np.ndarray, rows_d: np.ndarray, tau: float = 0.0, X=None, e=None,
                   w=None) -> np.ndarray:
    """sup_t |r_i(t)| per unit sqrt(disturbance energy) for outputs ``rows xbar + rows_d xbar(t - tau)``.

    For one disturbance input this is the H2 norm of each output (Cauchy-Schwarz, attained):
    ``sqrt(c Wc c^T)`` with the controllability Gramian Wc of the delay-free loop (tau = 0), or
    ``sqrt((1/pi) int_0^inf |G(jw)|^2 dw)`` by a dense sweep for tau > 0 (``X, e, w`` as above;
    the grid must start near 0: the response below 1e-3 rad/s is taken as flat).
    """
    if tau == 0.0:
        W = scipy.linalg.solve_continuous_lyapunov(cl.A, -cl.Bw @ cl.Bw.T)
        Cr = rows + rows_d
        return np.sqrt(np.clip(np.einsum("ij,jk,ik->i", Cr, W, Cr), 0.0, None))
    if X is None:
        w = _grid(cl)
        X, e = _state_response(cl, tau, w)
    G = _outputs(X, e, rows, rows_d)
    head = G[0] ** 2 * w[0]  # [0, w0]: flat continuation
    return np.sqrt((np.trapezoid(G ** 2, w, axis=0) + head) / np.pi)


def sampled_loop(plant: LinearPlant, c: Controller, lam: float, dt: float, delay_steps: int = 0) -> np.ndarray:
    """Transition matrix of the sampled closed loop: exact ZOH of plant and controller at ``dt``.

    The controller's inputs (y, and xk(k - D) for Akd) are held over each step; the actuator
    applies ``lam u_d`` computed ``delay_steps`` = D samples earlier. The delay line holds the
    scalar u_d (or, with a non-zero Akd, the controller state).
    """
    return sampled_loops(plant, c, [lam], dt, delay_steps)[0]


def sampled_loops(plant: LinearPlant, c: Controller, lams, dt: float, delay_steps: int = 0) -> list[np.ndarray]:
    """:func:`sampled_loop` for several fault levels (one pair of matrix exponentials)."""
    from testbed.linsim import zoh

    Ad, Bd = zoh(plant.A, plant.B2, dt)
    ctrl = zoh(c.Ak, np.hstack([c.Akd, c.Bk]), dt) if c.kind == "output_feedback" else None
    return [_sampled(plant, c, lam, Ad, Bd, ctrl, delay_steps) for lam in lams]


def _sampled(plant, c, lam, Ad, Bd, ctrl, D):
    n = plant.n
    if c.kind == "output_feedback":
        nk = c.order
        Phi, G = ctrl
        Gd, Gy = G[:, :nk], G[:, nk:]
        if np.any(c.Akd):  # state [x, xk(k), xk(k-1), ..., xk(k-D)]
            N = n + nk * (D + 1)
            T = np.zeros((N, N))
            xk = lambda j: slice(n + nk * j, n + nk * (j + 1))  # noqa: E731
            T[:n, :n] = Ad
            T[:n, xk(D)] = lam * Bd @ c.Ck
            T[xk(0), :n] = Gy @ c.Cy
            T[xk(0), xk(0)] += Phi
            T[xk(0), xk(D)] += Gd
            for j in range(1, D + 1):
                T[xk(j), xk(j - 1)] = np.eye(nk)
            return T
        core = np.block([[Ad, np.zeros((n, nk))], [Gy @ c.Cy, Phi]])
        ud = np.hstack([np.zeros((1, n)), c.Ck])
        drive = np.vstack([lam * Bd, np.zeros((nk, 1))])
    else:
        K = c.K if c.kind == "state_feedback" else np.zeros((1, n))
        core, ud, drive = Ad, K, lam * Bd
    # state [z, u_d(k-1), ..., u_d(k-D)]; u applied at k is lam u_d(k - D)
    nz = core.shape[0]
    T = np.zeros((nz + D, nz + D))
    T[:nz, :nz] = core
    if D == 0:
        T[:nz, :nz] += drive @ ud
        return T
    T[:nz, nz + D - 1:nz + D] = drive
    T[nz:nz + 1, :nz] = ud
    for j in range(1, D):
        T[nz + j, nz + j - 1] = 1.0
    return T
