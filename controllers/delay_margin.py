"""Delay margins: the smallest constant delay tau >= 0 at which a stable loop loses stability.

    margin_bracket(fam, lams)         # MarginBracket over every fault level of a LoopFamily (the certificate's)
    delay_margin(cl)                  # one Loop: the rigorous lower bound of its bracket
    loop_bracket(cl)                  # one Loop: its MarginBracket
    actuator_margin(cl, tau_c)        # two delays: the actuator's, with the controller's own fixed at tau_c
    delay_margin_kronecker(cl)        # Chen-Gu-Nett (1995), the slow algebraic cross-check

The loop ``xbar' = A0 xbar + A1 xbar(t - tau)`` has a root at ``s = jw`` for some tau exactly
when ``A0 + z A1`` has the eigenvalue jw for a ``z = exp(j theta)`` on the unit circle; then
``tau = (-theta mod 2 pi) / w`` (w > 0; the conjugate root covers w < 0 and -theta). The margin is
the smallest such tau.

* Rank-one A1 (no ``Akd``): exact. The crossings ``|L(jw)| = 1`` of ``L(s) = c (sI - A0)^-1 b``
  are the imaginary eigenvalues of one Hamiltonian, and ``tau = (arg L(jw) mod 2 pi) / w``.
* General A1: a rigorous bracket ``lower <= margin <= upper``. ``upper`` is a crossing actually
  located: where the right-half-plane count of ``A0 + e^{j theta} A1`` changes between two
  phases, Brent's method pins it (~1e-15 rad). ``lower`` is proved cell by cell of [0, pi]: on
  a cell of centre m and half-width h, ``|e^{j theta} - e^{j m}| <= r = 2 sin(h / 2)``, so with
  ``A1 = P F`` and ``M = A0 + e^{j m} A1`` a crossing (theta, w) in the cell needs
  ``||r F (jw I - M)^-1 P|| >= 1``, which happens only between the smallest and largest w at
  which that norm equals 1: the imaginary eigenvalues of one Hamiltonian (complex, 2N x 2N).
  None: no crossing in the cell. Else every crossing in it has ``tau >= (2 pi - b) / w_max``
  (w > 0) or ``>= a / |w_min|`` (w < 0). Cells whose bound lies below ``upper (1 - rtol)`` are
  halved (and located again where the count changes) until it does not, so a pair of crossings
  inside one phase cell, invisible to the counts, is refined until it is seen or bounded.

* Two delays (the controller's own ``Akd xk(t - tau_c)`` at a fixed tau_c, the actuator's tau):
  at tau = 0 the loop is the one-delay loop ``(A0 + Aa, A1c)`` in tau_c, whose bracket must lie
  above tau_c (rigorous, as above). The actuator's part ``Aa = A1 - A1c`` is rank one, so the
  crossings in tau are where ``|L(jw)| = 1``, ``L(s) = ku (sI - A0 - A1c e^{-s tau_c})^-1 bu``,
  and ``tau = (arg L(jw) mod 2 pi) / w``; L has a delay inside, so these come from a dense sweep
  (sign changes of ``|L| - 1`` on 4000 log-spaced frequencies, refined by Brent's method): a
  sweep, not a proof (two crossings between two grid points would be missed).

For a family the counts on the coarse phase grid come at every level from one small
eigenproblem per phase: for fixed z, ``A0 + z A1k + lam z bu ku`` has an imaginary eigenvalue jw
exactly when ``lam h(jw) = 1`` with ``h(s) = z ku (sI - A0 - z A1k)^-1 bu``, so the levels at
which the count can change are ``1 / h(jw)`` at the imaginary zeros of ``h(s) - conj h`` (a
2N-state system's transmission zeros). Between two such levels the count is constant; it is
evaluated at both ends of each stretch of levels and, if the ends disagree (a level the zeros
missed), at every level of the stretch. The proof runs on one threshold for all levels
(the smallest located crossing), so levels far from the worst one are proved on coarse cells.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.linalg
import scipy.optimize

from controllers.loop import Loop, LoopFamily

#: the coarse phase grid of the counts (24 cells of 7.5 degrees), on which crossings are first located
PHASES = 25
#: proof cells per level to start with (each a quarter of [0, pi])
CELLS = 4
#: the bracket's relative width: cells are refined until their bound is above upper (1 - RTOL)
RTOL = 1e-4
#: a cell narrower than this (rad) is not halved again: its bound enters the lower end as it is
MIN_WIDTH = 1e-9
#: cells narrower than this (rad) that still bound below the threshold are searched for crossings
LOCATE_WIDTH = 0.02
#: at most this many cell tests; then the bounds of the cells left enter the lower end as they are
MAX_CELLS = 20000
#: cells refined per round (one batched eigenproblem)
BATCH = 64
#: up to this many fault levels the phase counts are one eigenproblem per level and phase
#: (:func:`_direct_counts`); beyond, from the levels at which they can change (:func:`_family_counts`).
#: Measured on thm1's 18-state loop: 3.2 ms against 30 ms at one level (a campaign's draw), 26.5
#: against 34 at 11, 37 against 35 at 16
DIRECT_LEVELS = 10
#: a margin beyond this (s) is not bracketed further: the lower end then only says ">= TAU_CAP"
TAU_CAP = 100.0
#: relative real part below which an eigenvalue of a cell's Hamiltonian counts as imaginary: a
#: false "imaginary" only lowers a bound, a missed one would be unsafe, so this is ten times the
#: sqrt(eps) spread of a double (tangent) imaginary pair; a loop mode as close to the axis makes
#: every cell's bound fall to the delay of that mode's frequency (conservative)
IMAG_TOL = 1e-7


@dataclasses.dataclass(frozen=True)
class MarginBracket:
    """The smallest destabilising constant delay over a set of loops (s): rigorously at least
    ``lower``; ``upper`` is a crossing actually located (inf if none), at level ``at_lambda``
    (nan if none). ``exact``: the rank-one Hamiltonian path (lower == upper). ``cells``: proof
    cells tested."""

    lower: float
    upper: float
    at_lambda: float
    exact: bool
    cells: int


def delay_margin(cl: Loop) -> float:
    """Smallest destabilising delay of one loop (s; inf if none): exact for a rank-one delayed
    part, else the rigorous lower end of its bracket (within RTOL of a located crossing). The
    delay-free loop must be stable."""
    return loop_bracket(cl).lower


def loop_bracket(cl: Loop) -> MarginBracket:
    """:class:`MarginBracket` of one loop (``at_lambda`` nan); the delay-free loop must be stable."""
    A0, A1 = cl.A0, cl.A1
    if not np.any(A1):
        return MarginBracket(np.inf, np.inf, np.nan, True, 0)
    U, s, Vt = np.linalg.svd(A1)
    if s.size < 2 or s[1] <= 1e-12 * s[0]:
        m = _rank_one(A0, U[:, :1] * s[0], Vt[:1])
        return MarginBracket(m, m, np.nan, True, 0)
    theta = np.linspace(0.0, np.pi, PHASES)
    counts = _phase_counts(A0, A1, theta)[None]
    return _bracket([A0], [A1], np.array([np.nan]), theta, counts)


def margin_bracket(fam: LoopFamily, lams) -> MarginBracket:
    """:class:`MarginBracket` of ``fam.at(lam)`` over every level in ``lams`` (each loop stable)."""
    lams = np.asarray(lams, float)
    if lams.size == 0:
        return MarginBracket(np.inf, np.inf, np.nan, True, 0)
    if not np.any(fam.A1k):  # rank one at every level: exact
        margins = np.array([loop_bracket(fam.at(lam)).lower for lam in lams])
        k = int(np.argmin(margins))
        return MarginBracket(float(margins[k]), float(margins[k]), float(lams[k]), True, 0)
    theta = np.linspace(0.0, np.pi, PHASES)
    counts = _direct_counts(fam, lams, theta) if lams.size <= DIRECT_LEVELS else _family_counts(fam, lams, theta)
    A1s = [fam.at(lam).A1 for lam in lams]
    return _bracket([fam.A0] * lams.size, A1s, lams, theta, counts)


def actuator_margin(cl: Loop, tau_c: float) -> tuple[float, bool]:
    """(smallest destabilising actuator delay (s), whether the loop is stable at actuator delay 0)
    of a loop whose controller delays its own state by ``tau_c`` (two delays: see the module
    docstring; ``cl.A1c`` the controller's part). The delay-free loop must be stable. A loop
    unstable (or not shown stable) at actuator delay 0 has margin 0."""
    Ac = np.zeros_like(cl.A0) if cl.A1c is None else cl.A1c
    Aa = cl.A1 - Ac
    inner = dataclasses.replace(cl, A0=cl.A0 + Aa, A1=Ac, A1c=None)
    if np.any(Ac) and not loop_bracket(inner).lower > tau_c:
        return 0.0, False
    if not np.any(Aa):
        return np.inf, True
    U, s, Vt = np.linalg.svd(Aa)
    b, c = U[:, :1] * s[0], Vt[:1]
    n = cl.A0.shape[0]
    fast = max(10.0, float(np.max(np.abs(np.linalg.eigvals(cl.A0)))), float(np.max(np.abs(np.linalg.eigvals(cl.A)))))
    w = np.logspace(-3, np.log10(fast) + 4, 4000)

    def L(x):
        x = np.atleast_1d(x)
        M = 1j * x[:, None, None] * np.eye(n) - cl.A0[None] - np.exp(-1j * x * tau_c)[:, None, None] * Ac[None]
        return (c[None] @ np.linalg.solve(M, np.broadcast_to(b, (x.size, n, 1))))[:, 0, 0]

    g = np.abs(L(w)) - 1.0
    best = np.inf
    for k in np.nonzero(np.sign(g[:-1]) != np.sign(g[1:]))[0]:
        x = scipy.optimize.brentq(lambda v: abs(L(v)[0]) - 1.0, w[k], w[k + 1], xtol=1e-14 * w[k + 1])
        best = min(best, float(np.mod(np.angle(L(x)[0]), 2 * np.pi) / x))
    return best, True


def _rank_one(A0, b, c) -> float:
    n = A0.shape[0]
    H = np.block([[A0, b @ b.T], [-c.T @ c, -A0.T]])
    ev = np.linalg.eigvals(H)
    scale = max(1.0, np.max(np.abs(ev)))
    best = np.inf
    for w in ev.imag[(np.abs(ev.real) < 1e-7 * scale) & (ev.imag > 0)]:
        L = complex((c @ np.linalg.solve(1j * w * np.eye(n) - A0, b))[0, 0])
        if abs(abs(L) - 1) > 1e-5:
            continue
        best = min(best, np.mod(np.angle(L), 2 * np.pi) / w)
    return float(best)


def _rhp_count(M: np.ndarray) -> np.ndarray:
    """Right-half-plane eigenvalues of each matrix of the stack ``M`` (..., n, n)."""
    return np.sum(np.linalg.eigvals(M).real > 0, axis=-1)


def _tau(s: complex, th: float) -> float:
    """The smallest delay at which the root ``s`` of ``A0 + e^{j th} A1`` lies on the axis."""
    w = s.imag
    if abs(w) < 1e-12:
        return np.inf
    # z = exp(j theta) = exp(-j w tau); for w < 0 the conjugate root crosses at -w with phase -theta
    return float(np.mod(-th, 2 * np.pi) / w if w > 0 else np.mod(th, 2 * np.pi) / -w)


def _crossings(A0, A1, a: float, b: float, ca: int, cb: int):
    """(eigenvalue, theta) of each axis crossing in [a, b], where the count goes from ca to cb.

    The i-th largest real part is continuous in theta; for i in [min, max) it changes sign in
    [a, b] (the count passes i), so Brent's method finds where.
    """

    def real_part(th: float, i: int) -> float:
        return float(np.sort(np.linalg.eigvals(A0 + np.exp(1j * th) * A1).real)[::-1][i])

    out = []
    for i in range(min(ca, cb), max(ca, cb)):
        fa, fb = real_part(a, i), real_part(b, i)
        if fa * fb > 0:  # the count and this evaluation round a real part of ~1e-16 differently
            th = a if abs(fa) < abs(fb) else b
        else:
            th = scipy.optimize.brentq(real_part, a, b, args=(i,), xtol=1e-15, rtol=4 * np.finfo(float).eps)
        ev = np.linalg.eigvals(A0 + np.exp(1j * th) * A1)
        out.append((ev[np.argmin(np.abs(ev.real))], th))
    return out


def _located(A0, A1, a: float, b: float, ca: int, cb: int) -> float:
    """The smallest delay of the crossings Brent finds in [a, b] (inf if the count does not change)."""
    return min([_tau(s, th) for s, th in _crossings(A0, A1, a, b, ca, cb)], default=np.inf)


def _first_upper(A0s, A1s, theta, counts) -> tuple[float, int]:
    """(smallest located crossing, its level index) over the coarse grid: the crossing of each
    count change is estimated from the eigenvalue nearest the axis at the cell's ends, and the
    smallest estimates (one per level, the three best levels) are located exactly."""
    est = []
    for i, row in enumerate(counts):
        for k in np.nonzero(np.diff(row))[0]:
            ev = np.linalg.eigvals(np.stack([A0s[i] + np.exp(1j * t) * A1s[i] for t in theta[k : k + 2]]))
            s = ev.ravel()[np.argmin(np.abs(ev.real).ravel())]
            est.append((_tau(s, 0.5 * (theta[k] + theta[k + 1])), i, k))
    best, at = np.inf, -1
    done: set[int] = set()
    for _, i, _k in sorted(est):
        if i in done or len(done) == 3:
            continue
        done.add(i)
        row = counts[i]
        for k in np.nonzero(np.diff(row))[0]:
            tau = _located(A0s[i], A1s[i], theta[k], theta[k + 1], int(row[k]), int(row[k + 1]))
            if tau < best:
                best, at = tau, i
    return best, at


def _factor(A1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``P P^T`` and ``F^T F`` of ``A1 = P F`` (singular values shared evenly)."""
    U, s, Vt = np.linalg.svd(A1)
    P, F = U * np.sqrt(s), np.sqrt(s)[:, None] * Vt
    return P @ P.T, F.T @ F


def _cell_bounds(A0s, A1s, grams, level: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Lower bound of tau over every crossing in each cell [a, b] of ``level`` (inf: none; see the
    module docstring), from one batched eigenproblem of the cells' Hamiltonians."""
    m, r = 0.5 * (a + b), 2.0 * np.sin(0.25 * (b - a))
    A0 = np.stack([A0s[i] for i in level])
    M = A0 + np.exp(1j * m)[:, None, None] * np.stack([A1s[i] for i in level])
    PP = np.stack([grams[i][0] for i in level]).astype(complex)
    FF = (r**2)[:, None, None] * np.stack([grams[i][1] for i in level])
    H = np.block([[M, PP], [-FF + 0j, -np.conj(np.swapaxes(M, 1, 2))]])
    ev = np.linalg.eigvals(H)
    scale = np.maximum(1.0, np.max(np.abs(ev), axis=1))
    imag = np.abs(ev.real) < IMAG_TOL * scale[:, None]
    wpos = np.max(np.where(imag & (ev.imag > 0), ev.imag, 0.0), axis=1)
    wneg = np.max(np.where(imag & (ev.imag < 0), -ev.imag, 0.0), axis=1)
    wzero = np.any(imag & (np.abs(ev.imag) <= 0.0), axis=1)
    with np.errstate(divide="ignore"):
        pos = np.where(wpos > 0, (2 * np.pi - b) / np.where(wpos > 0, wpos, 1.0), np.inf)
        neg = np.where(wneg > 0, a / np.where(wneg > 0, wneg, 1.0), np.inf)
    # a candidate at w = 0 exactly: a crossing there has no finite delay unless theta = 0
    zero = np.where(wzero & (a <= 0.0), 0.0, np.inf)
    return np.minimum(np.minimum(pos, neg), zero)


class _Prover:
    """The state of one bracket: the loops, their factorised delayed parts, the counts known so
    far and the smallest crossing located (``upper`` at loop ``at``)."""

    def __init__(self, A0s, A1s, theta, counts):
        self.A0s, self.A1s = A0s, A1s
        self.grams = [_factor(A1) for A1 in A1s]
        self.counts = {(i, float(t)): int(c) for i, row in enumerate(counts) for t, c in zip(theta, row)}
        self.upper, self.at = _first_upper(A0s, A1s, theta, counts)
        self.located: set[tuple[int, float, float]] = set()

    def threshold(self) -> float:
        return min(self.upper, TAU_CAP) * (1 - RTOL)

    def count(self, i: int, t: float) -> int:
        key = (i, float(t))
        if key not in self.counts:
            self.counts[key] = int(_rhp_count(self.A0s[i] + np.exp(1j * t) * self.A1s[i]))
        return self.counts[key]

    def locate(self, i: int, a: float, b: float) -> None:
        """Where the count changes across [a, b], pin the crossings; keep the smallest delay."""
        ca, cb = self.count(i, a), self.count(i, b)
        if ca == cb or (i, a, b) in self.located:
            return
        self.located.add((i, a, b))
        tau = _located(self.A0s[i], self.A1s[i], a, b, ca, cb)
        if tau < self.upper:
            self.upper, self.at = tau, i

    def bounds(self, level, a, b) -> np.ndarray:
        return _cell_bounds(self.A0s, self.A1s, self.grams, level, a, b)


def _bracket(A0s, A1s, lams, theta, counts) -> MarginBracket:
    """The bracket over the loops (A0s[i], A1s[i]) from their counts on ``theta``: cells are
    refined best first (the BATCH smallest bounds below the threshold at a time), so crossings
    are located, and the threshold set, before cells that cannot matter are refined."""
    pr = _Prover(A0s, A1s, theta, counts)
    edges = np.linspace(0.0, np.pi, CELLS + 1)
    level = np.repeat(np.arange(len(A0s)), CELLS)
    a, b = np.tile(edges[:-1], len(A0s)), np.tile(edges[1:], len(A0s))
    bound = pr.bounds(level, a, b)
    lower, tested = np.inf, level.size
    while level.size:
        done = bound >= pr.threshold()
        if tested >= MAX_CELLS:  # out of budget: the cells left enter as they are
            done[:] = True
        done |= b - a < MIN_WIDTH
        lower = min(lower, float(np.min(bound[done], initial=np.inf)))
        level, a, b, bound = level[~done], a[~done], b[~done], bound[~done]
        pick = np.argsort(bound)[:BATCH]
        for j in pick[b[pick] - a[pick] < LOCATE_WIDTH]:
            pr.locate(int(level[j]), float(a[j]), float(b[j]))
        pick = pick[bound[pick] < pr.threshold()]
        mid = 0.5 * (a[pick] + b[pick])
        kid_level, kid_a, kid_b = (
            np.tile(level[pick], 2),
            np.concatenate([a[pick], mid]),
            np.concatenate([mid, b[pick]]),
        )
        keep = np.ones(level.size, dtype=bool)
        keep[pick] = False
        kid_bound = pr.bounds(kid_level, kid_a, kid_b) if kid_level.size else np.empty(0)
        tested += kid_level.size
        level, a, b = (np.concatenate([v[keep], k]) for v, k in ((level, kid_level), (a, kid_a), (b, kid_b)))
        bound = np.concatenate([bound[keep], kid_bound])
    lower = min(lower, pr.upper)
    at = float(lams[pr.at]) if pr.at >= 0 else np.nan
    return MarginBracket(float(lower), float(pr.upper), at, False, tested)


def _phase_counts(A0: np.ndarray, A1: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """RHP eigenvalue counts of ``A0 + exp(j theta) A1`` at each phase: one batched eigenproblem."""
    return _rhp_count(A0[None] + np.exp(1j * theta)[:, None, None] * A1[None])


def _direct_counts(fam: LoopFamily, lams: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """:func:`_family_counts` by :func:`_phase_counts` at each level."""
    return np.stack([_phase_counts(fam.A0, fam.at(lam).A1, theta) for lam in lams])


def _family_counts(fam: LoopFamily, lams: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """RHP eigenvalue counts of ``A0 + z A1(lam)``, z = exp(j theta): shape (levels, phases)."""
    counts = np.empty((lams.size, theta.size), dtype=int)
    order = np.argsort(lams)
    srt = lams[order]
    for j, th in enumerate(theta):
        z = np.exp(1j * th)
        Nz = fam.A0 + z * fam.A1k
        cuts = np.searchsorted(srt, _switching_levels(Nz, fam.bu, z * fam.ku))
        edges = np.unique(np.concatenate([[0], cuts, [srt.size]]))
        stretches = [(a, b - 1) for a, b in zip(edges[:-1], edges[1:])]
        ends = sorted({i for a, b in stretches for i in (a, b)})
        at = dict(zip(ends, _rhp_count(Nz[None] + (z * srt[ends])[:, None, None] * (fam.bu @ fam.ku)[None])))
        col = np.empty(srt.size, dtype=int)
        for a, b in stretches:
            if at[a] == at[b]:
                col[a : b + 1] = at[a]
            else:  # a change the zeros missed: count every level of the stretch
                col[a : b + 1] = _rhp_count(Nz[None] + (z * srt[a : b + 1])[:, None, None] * (fam.bu @ fam.ku)[None])
        counts[order, j] = col
    return counts


def _switching_levels(Nz: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Real lam > 0 at which ``Nz + lam b c`` has an imaginary eigenvalue (b real, c complex row).

    ``lam = 1 / h(jw)`` where ``h(s) = c (sI - Nz)^-1 b`` is real at w: the imaginary zeros of
    ``g(s) = h(s) + conj(c) (sI + conj(Nz))^-1 b`` (g(jw) = 2j Im h(jw)). Tolerances are loose:
    a spurious level only splits a stretch of levels, it cannot change a count.
    """
    n = Nz.shape[0]
    L = np.zeros((2 * n + 1, 2 * n + 1), dtype=complex)
    L[:n, :n], L[n : 2 * n, n : 2 * n] = Nz, -Nz.conj()
    L[:n, -1], L[n : 2 * n, -1] = b[:, 0], b[:, 0]
    L[-1, :n], L[-1, n : 2 * n] = c[0], c[0].conj()
    R = np.diag(np.r_[np.ones(2 * n), 0.0]).astype(complex)
    s = scipy.linalg.eigvals(L, R, check_finite=False, overwrite_a=True)
    s = s[np.isfinite(s)]
    out = []
    for w in s.imag[np.abs(s.real) < 1e-6 * (1.0 + np.linalg.norm(Nz, 1))]:
        try:
            h = complex((c @ np.linalg.solve(1j * w * np.eye(n) - Nz, b))[0, 0])
        except np.linalg.LinAlgError:
            continue
        if h == 0:
            continue
        lam = 1.0 / h
        if lam.real > 0 and abs(lam.imag) <= 1e-3 * abs(lam):
            out.append(lam.real)
    return np.sort(np.array(out))


def delay_margin_kronecker(cl: Loop) -> float:
    """Chen-Gu-Nett (1995) exact delay margin by a quadratic eigenvalue problem of size 2 n^2."""
    A0, A1 = cl.A0, cl.A1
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
            best = min(best, np.mod(-np.angle(zz), 2 * np.pi) / abs(w))
    return float(best)
