"""The certificate: an independent check of a controller on a plant, trusting no solver.

    cert = verify(controller, plant, (0.4, 1.0), delay=0.005, rate_hz=1000.0)
    cert.passed, cert.checks["hinf"].worst_norm, cert.rests_on, cert.covers, cert.to_dict()

The result is a :class:`controllers.certificate_record.Certificate`. Checks, over ``n_grid``
(>= 61) fault levels evenly spaced on [lo, hi] (both ends included); each has ``passed``,
``method`` and ``bound`` (what its number is), and ``cert.rests_on`` names the ``bound`` of
every check the top-level ``passed`` requires:

* ``stability`` (exact): largest real part of the delay-free closed-loop poles at every level.
* ``hinf`` (certified upper bound): worst H-infinity norm w -> z1 by Hamiltonian bisection
  (:func:`controllers.norms.hinf_bracket`) against the claimed gamma (``controller.gamma``; no
  claim = nothing to exceed). A level whose upper bound could not be certified fails it.
* ``delay_margin``: the smallest destabilising constant delay over the levels, against the
  design delay (if any). Without ``Akd``: exact (Hamiltonian crossings). With ``Akd``: a
  rigorous bracket (crossings located, every phase cell proved or refined;
  :mod:`controllers.delay_margin`); ``min_margin_s`` is its lower end. With a
  ``controller_delay`` other than the actuator's (two delays): the margin in the actuator's delay
  with the controller's fixed, by a sweep (not a proof). Also reported, not required:
  ``time_varying_bound_s``, a delay bound for any variation of the delay in [0, bound] (small
  gain; sufficient only).
* ``hinf_delay`` (design delay > 0): worst norm of the delay system at the design delay (and at
  half of it) by a refined frequency sweep, a lower bound of the norm, against the claimed gamma;
  and ``time_varying_gamma_shown``, whether the claimed gamma provably holds for every delay
  tau(t) in [0, design delay] however fast it varies (scaled small gain: a certified upper bound,
  for constant delays too). The check's ``bound`` says which of the two its pass rests on. The
  time-varying result is required when the design record claims it (``delay_coverage:
  "any-variation"``, design "smallgain").
* ``energy_to_peak``: for each z2 row and u, the peak per unit sqrt(energy) (H2 norm: Gramian at
  delay 0, exact; quadrature at the design delay) times sqrt(wmax), wmax = rho / gamma^2, against
  the limit. Required unless the design record says ``constraints: false``.
* ``conditioning`` (first-order estimate): the relative precision of the controller's entries
  that keeps every closed-loop pole stable (:func:`controllers.robustness.coefficient_precision`),
  computed from the controller itself, >= 1e-9; and cond([X I; I Y]) < 1e9 where the design
  record states it (read, not recomputed: a hand-written file states nothing).
* ``sampled`` (exact): exact ZOH discretisation of plant and controller at ``rate_hz`` (the
  design delay as whole samples) has spectral radius < 1 at every level.
* ``common_lyapunov``: one P > 0 for the delay-free loop at both ends of the interval, which
  proves stability for every time-varying lambda(t) in it (verified numerically; found by an SDP).
  Required where the design record claims time-varying faults (``fault_coverage:
  "any-variation"``, the LMI designs), reported otherwise. The other checks cover the ``levels``
  fault levels, each constant.

``cert.covers`` states which delays are covered (constant, any variation, the design's own
claim, not checked here) and what the controller must know of the delay.

A discrete controller (``controller.dt`` set) is certified at its own rate ``1/dt`` (another
``rate_hz`` is refused): ``sampled`` uses its own matrices and is the primary check (the loop
that runs); the continuous-time checks above are made on its continuous equivalent, the
controller whose exact ZOH at dt it is (matrix logarithm, :mod:`controllers.discrete`).
Where no equivalent exists (an eigenvalue of Ak on the closed negative real axis) they cannot be
made: the check ``continuous_equivalent`` fails with the reason and only ``sampled`` is computed.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from controllers import analysis
from controllers.blas import one_blas_thread
from controllers.certificate_checks import (
    ANY_VARIATION,
    EXACT,
    MIN_GRID,
    common_lyapunov_check,
    conditioning_check,
    covers_record,
    delay_margin_check,
    discrete_record,
    energy_check,
    hinf_check,
    hinf_delay_check,
    sampled_check,
    stability_check,
    time_varying_result,
)
from controllers.certificate_record import Certificate, ContinuousEquivalentCheck
from controllers.discrete import continuous_equivalent, resolve_rate
from controllers.faults import check_interval
from controllers.law import DEFAULT_RATE_HZ, Controller
from testbed.errors import InputError
from testbed.plant import LinearPlant


def check_delay(delay: float, mu: float = 0.0, field: str = "delay") -> tuple[float, float]:
    if not math.isfinite(delay) or delay < 0:
        raise InputError(f"{field} must be >= 0 s, got {delay}", field)
    if not math.isfinite(mu) or mu < 0 or mu >= 1:
        raise InputError(f"delay rate bound mu must be in [0, 1), got {mu}", "mu")
    return float(delay), float(mu)


def time_varying_gamma(
    plant: LinearPlant, controller: Controller, lambda_range, delay: float, n_grid: int = MIN_GRID, rtol: float = 1e-4
) -> float:
    """The smallest gamma the certificate's small-gain check shows for every delay tau(t) in
    [0, ``delay``] at all ``n_grid`` fault levels (bisection in log gamma to ``rtol``; returned on
    the safe side, inf if none up to 1e6): a claim a design can make for any delay variation."""
    lo, hi = check_interval(lambda_range)
    lams = np.linspace(lo, hi, n_grid) if hi > lo else np.array([lo])
    with one_blas_thread():
        family = analysis.loop_family(plant, controller)
        loops = [family.at(lam) for lam in lams]

        def shown(gamma: float) -> bool:
            return time_varying_result(loops, delay, gamma)["time_varying_gamma_shown"]

        low = max(analysis.hinf_norm(cl.A, cl.Bw, cl.C0 + cl.C1d)[0] for cl in loops)
        high = 2.0 * low
        while not shown(high):
            high *= 2.0
            if high > 1e6:
                return math.inf
        while high / low > 1 + rtol:
            mid = math.sqrt(low * high)
            low, high = (low, mid) if shown(mid) else (mid, high)
        return high


def verify(
    controller: Controller,
    plant: LinearPlant,
    lambda_range=None,
    delay: float | None = None,
    rate_hz: float | None = None,
    n_grid: int = MIN_GRID,
    rho: float | None = None,
    gamma: float | None = None,
    controller_delay: float | None = None,
    progress: Callable[[str], None] | None = None,
) -> Certificate:
    """Certificate of ``controller`` on ``plant`` (see module docstring). Never raises on a failing check.

    Defaults come from ``controller.design`` (lambda_range, delay, rho, rate_hz; else
    :data:`controllers.law.DEFAULT_RATE_HZ`) and ``controller.gamma``. ``controller_delay``
    (s): the delay the controller's own ``Akd xk(t - d)`` term runs with, when it differs from
    the actuator's ``delay`` (None: the same; irrelevant, and recorded as such, where Akd = 0).
    ``progress``, if given, is called with one line per check as it finishes (its name, verdict
    and seconds); None: silent.
    """
    # The matrices are 12 x 12 to 42 x 42: a second BLAS thread only adds contention (measured
    # on 2 cores: 0.71 s against 1.04 s for thm1; threads over the fault levels were slower too).
    with one_blas_thread():
        done = _reporter(progress)
        return _verify(controller, plant, lambda_range, delay, rate_hz, n_grid, rho, gamma, controller_delay, done)


def _reporter(progress: Callable[[str], None] | None) -> Callable[[dict, str], None]:
    """``done(checks, name)``: says check ``name`` finished (verdict, seconds since the previous one)."""
    clock = [time.perf_counter()]

    def done(checks: dict, name: str) -> None:
        now = time.perf_counter()
        if progress is not None:
            verdict = "passed" if checks[name].passed else "FAILED"
            progress(f"  certificate: {name} {verdict} ({now - clock[0]:.2f} s)")
        clock[0] = now

    return done


def _inputs(controller, lambda_range, delay, rate_hz, n_grid, rho, controller_delay):
    design = controller.design or {}
    lo, hi = check_interval(lambda_range if lambda_range is not None else design.get("lambda_range", (1.0, 1.0)))
    delay, _ = check_delay(float(delay if delay is not None else design.get("delay", 0.0)))
    if controller_delay is not None:
        controller_delay, _ = check_delay(float(controller_delay), field="controller_delay")
    if n_grid < MIN_GRID:
        raise InputError(f"n_grid must be >= {MIN_GRID}, got {n_grid}", "n_grid")
    if controller.discrete:
        rate_hz = resolve_rate(controller, rate_hz, "rate_hz")
    else:
        rate_hz = float(rate_hz if rate_hz is not None else design.get("rate_hz", DEFAULT_RATE_HZ))
    if not rate_hz > 0:
        raise InputError(f"rate_hz must be positive, got {rate_hz}", "rate_hz")
    rho = float(rho if rho is not None else design.get("rho", 1.0))
    return design, (lo, hi), delay, rate_hz, rho, controller_delay


def _verify(controller, plant, lambda_range, delay, rate_hz, n_grid, rho, gamma, controller_delay, done) -> Certificate:
    design, (lo, hi), delay, rate_hz, rho, cdelay = _inputs(
        controller, lambda_range, delay, rate_hz, n_grid, rho, controller_delay
    )
    claimed = gamma if gamma is not None else controller.gamma
    controller.check_plant(plant.states)
    lams = np.linspace(lo, hi, n_grid) if hi > lo else np.array([lo])
    uses_own_delay = controller.kind == "output_feedback" and bool(np.any(controller.Akd))
    tau_c = cdelay if uses_own_delay and cdelay is not None and cdelay != delay else None
    head = dict(lambda_range=(lo, hi), levels=int(lams.size), delay_s=delay, rate_hz=rate_hz)
    head |= dict(delay_coverage=str(design.get("delay_coverage", "constant")) if delay > 0 else None)
    head |= dict(gamma_claimed=claimed, discrete=None, controller_delay_s=cdelay)
    sampled_controller = controller
    if controller.discrete:
        eq = continuous_equivalent(controller)
        head["discrete"] = discrete_record(controller, eq)
        if eq.controller is None:
            checks = {"continuous_equivalent": ContinuousEquivalentCheck(passed=False, reason=eq.reason)}
            done(checks, "continuous_equivalent")
            checks["sampled"] = sampled_check(plant, controller, None, lams, delay, rate_hz, tau_c)
            done(checks, "sampled")
            rests = {"continuous_equivalent": EXACT, "sampled": EXACT}
            return Certificate(passed=False, **head, covers=None, rests_on=rests, checks=checks)
        controller = eq.controller
    family = analysis.loop_family(plant, controller)
    loops = [family.at(lam) for lam in lams]
    poles = np.array([analysis.max_real_pole(cl.A) for cl in loops])
    checks: dict = {"stability": stability_check(poles, lams)}
    done(checks, "stability")
    stable = checks["stability"].passed
    checks["hinf"] = hinf_check(loops, lams, stable, claimed)
    done(checks, "hinf")
    checks["delay_margin"] = delay_margin_check(family, loops, lams, poles, delay, tau_c)
    done(checks, "delay_margin")
    responses = None
    if delay > 0:
        coverage = str(design.get("delay_coverage", "constant"))
        checks["hinf_delay"], responses = hinf_delay_check(
            family, loops, lams, delay, checks["delay_margin"], claimed, coverage, tau_c
        )
        done(checks, "hinf_delay")
    g_energy = claimed
    if g_energy is None:
        g_energy = max(checks["hinf"].worst_norm, checks["hinf_delay"].worst_norm if delay > 0 else 0.0)
    required = bool(design.get("constraints", True))  # a design without the constraint LMIs claims no limits
    checks["energy_to_peak"] = energy_check(plant, loops, delay, responses, checks, g_energy, rho, required, tau_c)
    done(checks, "energy_to_peak")
    checks["conditioning"] = conditioning_check(design, plant, controller, loops, lams, stable)
    done(checks, "conditioning")
    checks["sampled"] = sampled_check(plant, sampled_controller, loops, lams, delay, rate_hz, tau_c)
    done(checks, "sampled")
    faults_vary = design.get("fault_coverage") == ANY_VARIATION and hi > lo  # one level: nothing varies
    checks["common_lyapunov"] = common_lyapunov_check(loops, stable, faults_vary)
    done(checks, "common_lyapunov")
    rests = _rests_on(checks)
    covers = covers_record(design, checks, delay, uses_own_delay, cdelay)
    passed = all(checks[name].passed for name in rests)
    return Certificate(passed=passed, **head, covers=covers, rests_on=rests, checks=checks)


def _rests_on(checks: dict) -> dict[str, str]:
    """What the top-level pass rests on: the ``bound`` of every required check."""
    out = {}
    for name, c in checks.items():
        if getattr(c, "required", True):
            out[name] = getattr(c, "bound", EXACT)
    return out


def certificate_summary(cert: Certificate) -> dict:
    """The scalar entries of a certificate and of each of its checks (lists left out) and what
    its pass rests on, for reports (metrics.json)."""
    return cert.summary() | {"rests_on": dict(cert.rests_on)}
