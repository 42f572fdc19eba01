"""The certificate's delay margins against references outside the package's algorithms.

With ``Akd`` the margin is a bracket: a crossing located (the upper end) and a lower end proved
cell by cell. The references are Chen-Gu-Nett's algebraic (Kronecker) test, a closed form, and a
Chebyshev spectral discretisation of the delay equation (tests/_spectral.py), which must put the
rightmost root left of the axis just below the bracket and right of it inside the crossing.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers import analysis, delay_margin
from testbed.plant import quarter_car
from tests._controllers import lqg
from tests._spectral import rightmost_root

# Wide enough that stability and the crossing pattern change inside the range.
LEVELS = np.linspace(0.05, 1.2, 24)


@pytest.fixture(scope="module")
def family(vehicle):
    plant = quarter_car(vehicle)
    fam = analysis.loop_family(plant, lqg(plant, delayed_fraction=0.5))  # Akd != 0: the general path
    assert np.any(fam.A1k)
    return fam


@pytest.fixture(scope="module")
def stable_levels(family):
    lams = np.array([lam for lam in LEVELS if analysis.max_real_pole(family.at(lam).A) < 0])
    assert lams.size >= 10
    return lams


def _loop(A0, A1):
    z = np.zeros((1, A0.shape[0]))
    return analysis.Loop(A0=A0, A1=A1, Bw=np.ones((A0.shape[0], 1)), C0=z, C1d=z, E0=z, E1=z, U1=z)


def _complex_block(a: complex) -> np.ndarray:
    """The real 2 x 2 form of multiplication by a (eigenvalues a, conj a)."""
    return np.array([[a.real, -a.imag], [a.imag, a.real]])


def test_family_bracket_holds_the_smallest_chen_gu_nett_margin(family, stable_levels):
    br = delay_margin.margin_bracket(family, stable_levels)
    exact = np.array([analysis.delay_margin_kronecker(family.at(lam)) for lam in stable_levels])
    k = int(np.argmin(exact))
    assert br.lower <= exact[k] * (1 + 1e-9) and br.upper == pytest.approx(exact[k], rel=1e-8)
    assert br.lower >= br.upper * (1 - delay_margin.RTOL) * (1 - 1e-12)  # the bracket is as tight as stated
    assert br.at_lambda == pytest.approx(stable_levels[k]) and not br.exact
    assert np.ptp(exact) > 0.1 * np.min(exact)  # the levels really differ


def test_family_bracket_agrees_with_the_spectral_discretisation(family, stable_levels):
    # just below the lower end every level is stable; just above the upper end the worst is not
    br = delay_margin.margin_bracket(family, stable_levels)
    worst = family.at(br.at_lambda)
    for lam in stable_levels[[0, stable_levels.size // 2, -1]]:
        cl = family.at(lam)
        assert rightmost_root(cl.A0, [(cl.A1, 0.999 * br.lower)]) < 0
    assert rightmost_root(worst.A0, [(worst.A1, 1.001 * br.upper)]) > 0


def test_two_crossings_inside_one_half_degree_cell_are_found():
    # eigenvalues of J(p) + e^{j th} J(c) are p + c e^{j th} and its conjugate: a circle of radius
    # |c| about p that pokes 2e-6 |c| into the right half-plane for 0.004 rad of phase, inside one
    # cell of a 0.5-degree (361-phase) sweep, which sees no change of the count at all
    cell = math.pi / 360
    centre, eps = 200.5 * cell, 2e-6
    c = 3.0 * np.exp(-1j * centre)
    p = complex(-abs(c) * (1 - eps), 20.0)
    A0, A1 = _complex_block(p), _complex_block(c)
    theta = np.linspace(0.0, np.pi, 361)
    assert not np.any(np.diff(np.sum(np.linalg.eigvals(A0 + np.exp(1j * theta)[:, None, None] * A1).real > 0, -1)))
    half = math.acos(1 - eps)  # Re(p + c e^{j th}) = 0 at th = centre -+ half, both inside the cell
    assert 200 * cell < centre - half < centre + half < 201 * cell
    closed = min(
        (2 * math.pi - th) / (p.imag + abs(c) * math.sin(th - centre)) for th in (centre - half, centre + half)
    )
    br = delay_margin.loop_bracket(_loop(A0, A1))
    assert br.upper == pytest.approx(closed, rel=1e-9)
    assert br.upper == pytest.approx(analysis.delay_margin_kronecker(_loop(A0, A1)), rel=1e-8)
    assert closed * (1 - 1e-2) < br.lower <= closed
    assert rightmost_root(A0, [(A1, 0.999 * br.lower)]) < 0  # stable below it
    inside = 0.5 * (
        closed
        + max((2 * math.pi - th) / (p.imag + abs(c) * math.sin(th - centre)) for th in (centre - half, centre + half))
    )
    assert rightmost_root(A0, [(A1, inside)], M=40) > 0  # and the root is right of the axis between the two


def test_rank_two_loop_of_two_scalar_loops_matches_the_closed_form():
    def scalar(a, k):  # x' = -a x - k x(t - tau): crossing at w = sqrt(k^2 - a^2), tau = arccos(-a/k) / w
        return math.acos(-a / k) / math.sqrt(k * k - a * a)

    cl = _loop(np.diag([-2.0, -1.0]), np.diag([-5.0, -3.0]))
    expected = min(scalar(2.0, 5.0), scalar(1.0, 3.0))
    br = delay_margin.loop_bracket(cl)
    assert br.upper == pytest.approx(expected, rel=1e-9)
    assert expected * (1 - delay_margin.RTOL) <= br.lower * (1 + 1e-12) and br.lower <= expected
    assert analysis.delay_margin(cl) == br.lower


def test_a_loop_without_crossings_is_proved_for_every_delay_up_to_the_cap():
    # |e^{j th} A1| < the distance of A0's eigenvalues from the axis: no crossing for any delay
    cl = _loop(np.diag([-3.0, -2.0]), np.array([[0.5, 0.4], [-0.3, 0.6]]))
    br = delay_margin.loop_bracket(cl)
    assert br.upper == math.inf and br.lower >= delay_margin.TAU_CAP * (1 - delay_margin.RTOL)
    assert rightmost_root(cl.A0, [(cl.A1, 5.0)]) < 0


def test_family_counts_are_right_even_if_every_switching_level_is_missed(family, stable_levels, monkeypatch):
    # the stretch-end check must catch a level the zeros missed and count level by level instead
    theta = np.linspace(0.0, np.pi, 61)
    exact = delay_margin._family_counts(family, stable_levels, theta)
    monkeypatch.setattr(delay_margin, "_switching_levels", lambda *a: np.empty(0))
    blind = delay_margin._family_counts(family, stable_levels, theta)
    direct = np.array(
        [
            [int(np.sum(np.linalg.eigvals(family.A0 + np.exp(1j * t) * family.at(lam).A1).real > 0)) for t in theta]
            for lam in stable_levels
        ]
    )
    np.testing.assert_array_equal(exact, direct)
    np.testing.assert_array_equal(blind, direct)
    assert np.any(np.diff(direct, axis=0))  # the count changes across levels at some phase


def test_a_few_levels_counted_directly_give_the_switching_levels_bracket(family, stable_levels, monkeypatch):
    # a campaign's draw has one or two levels: counted one eigenproblem per level and phase, the
    # bracket must be the one the switching levels give, and hold the exact margin
    picks = [stable_levels[[0]], stable_levels[[-1]], stable_levels[[2, 7]], stable_levels[:5]]
    direct = [delay_margin.margin_bracket(family, lams) for lams in picks]
    monkeypatch.setattr(delay_margin, "DIRECT_LEVELS", 0)
    switching = [delay_margin.margin_bracket(family, lams) for lams in picks]
    assert direct == switching
    for lams, br in zip(picks, direct):
        exact = min(analysis.delay_margin_kronecker(family.at(lam)) for lam in lams)
        assert br.lower <= exact * (1 + 1e-9) and br.upper == pytest.approx(exact, rel=1e-8)


def test_switching_levels_put_an_eigenvalue_on_the_axis():
    rng = np.random.default_rng(7)
    n = 6
    found = 0
    for _ in range(20):
        z = np.exp(1j * rng.uniform(0, np.pi))
        N = rng.standard_normal((n, n)) - 2.0 * np.eye(n) + 1j * rng.standard_normal((n, n))
        b, c = rng.standard_normal((n, 1)), z * rng.standard_normal((1, n))
        for lam in delay_margin._switching_levels(N, b, c):
            ev = np.linalg.eigvals(N + lam * b @ c)
            assert np.min(np.abs(ev.real)) < 1e-8 * (1 + np.max(np.abs(ev)))
            found += 1
    assert found > 5


def test_delay_response_equals_the_direct_solve_at_every_level(family, stable_levels):
    cl0 = family.at(stable_levels[0])
    w = analysis.frequency_grid(cl0)
    resp = analysis.DelayResponse(family, 0.004, w)
    for lam in stable_levels[::4]:
        X, e = resp.at(lam)
        Xd, ed = analysis.state_response(family.at(lam), 0.004, w)
        np.testing.assert_array_equal(e, ed)
        np.testing.assert_allclose(X, Xd, rtol=1e-9, atol=1e-12 * np.max(np.abs(Xd)))


def test_two_delay_response_equals_the_direct_solve(family, stable_levels):
    # the controller's own delay line at 3 ms, the actuator's at 4 ms: one solve of the full loop
    w = analysis.frequency_grid(family.at(stable_levels[0]))
    resp = analysis.DelayResponse(family, 0.004, w, tau_c=0.003)
    lam = stable_levels[-1]
    cl = family.at(lam)
    M = 1j * w[:, None, None] * np.eye(cl.A0.shape[0]) - cl.A0[None]
    M = (
        M
        - np.exp(-4e-3j * w)[:, None, None] * (cl.A1 - cl.A1c)[None]
        - np.exp(-3e-3j * w)[:, None, None] * cl.A1c[None]
    )
    direct = np.linalg.solve(M, np.broadcast_to(cl.Bw, (w.size, *cl.Bw.shape)))[:, :, 0]
    np.testing.assert_allclose(resp.at(lam)[0], direct, rtol=1e-9, atol=1e-12 * np.max(np.abs(direct)))


def test_family_at_matches_closed_loop(vehicle):
    plant = quarter_car(vehicle)
    c = lqg(plant, delayed_fraction=0.3)
    fam = analysis.loop_family(plant, c)
    for lam in (0.4, 1.0):
        a, b = fam.at(lam), analysis.closed_loop(plant, c, lam)
        for field in ("A0", "A1", "Bw", "C0", "C1d", "E0", "E1", "U1", "A1c"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
