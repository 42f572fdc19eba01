"""Controller synthesis (LMI designs), reference controllers and independent certificates.

    from controllers import design, verify, reference_gain
    r = design(plant, "cor1", lambda_range=(0.4, 1.0))           # Corollary 1, constraints on
    r.controller, r.gamma, r.gamma_opt, r.info, r.certificate
    r = design(plant, "thm1", (0.4, 1.0), delay=0.005, mu=0.0)   # Theorem 1 (delay-dependent)
    r = design(plant, "sf", (0.4, 1.0))                          # state-feedback comparator
    cert = verify(controller, plant, (0.4, 1.0), delay=0.005, rate_hz=1000.0)
    K = reference_gain("Kfinite", plant)                          # or "Kc"; sign made stabilising

Plant: any :class:`testbed.plant.LinearPlant` (``x' = A x + B1 w + B2 u(t - d)``,
``z1 = C1 x + D1 u``, ``z2 = C2 x + D2 u`` with ``z2_limits``, ``|u| <= umax``, ``y = Cy x``);
nothing here assumes the quarter car. Actuator faults ``u = lambda u_d``, lambda in
``lambda_range = (lo, hi)``, ``0 < lo <= hi`` (the paper does not state its interval).

Control law (controllers.law, SI, u in N, ``u > 0`` pushes the sprung mass up)::

    xk' = Ak xk + Akd xk(t - d) + Bk y,   u_d = Ck xk,   u = lambda u_d(t - d)     (output feedback)
    u_d = K x                                                                     (state feedback)

``design(plant, design, lambda_range=(0.4, 1.0), delay=0.0, mu=0.0, constraints=True, **options)``
returns a :class:`DesignResult` with ``.controller`` (a :class:`controllers.law.Controller` with
``design`` options, ``certificate`` and ``versions`` filled in), ``.gamma`` (the claimed bound of
the returned, well-conditioned controller), ``.gamma_opt`` (the LMI optimum; 0.0 when the problem
is degenerate), ``.info`` (solver, iterations, eps1 search history, conditioning, seconds) and
``.certificate``. Options: ``rho`` (1.0; energy-to-peak level, wmax = rho / gamma^2),
``gamma`` (a target instead of 1.05 gamma_opt; required without constraints, where the
infimum is 0), ``resolve_factor`` (1.05), ``theta_r`` (1.0, Theorem 1), ``rate_hz`` (1000),
``n_grid`` (61), ``coarse``/``golden`` (eps1 search effort), ``name``. Designs: ``"cor1"``
(delay-free), ``"thm1"`` (needs ``delay > 0``; ``mu`` in [0, 1)), ``"sf"`` (delay-free).
Bad input, an infeasible design, a solver failure or a failed certificate raise
:class:`testbed.errors.TestbedError`: nothing failing is ever returned.

``verify(controller, plant, lambda_range=None, delay=None, rate_hz=None, n_grid=61, rho=None,
gamma=None)`` (None: the design's value, else 1000 Hz) returns the certificate dict (top-level ``passed``; ``checks`` with stability,
hinf, delay_margin, hinf_delay (delay > 0), energy_to_peak, conditioning, sampled), trusting no
solver; see :mod:`controllers.certificate`. The LMIs and their derivation: docs/synthesis.md.
"""

import importlib

# Lazy: importing controllers.law (the contract, used by every simulation) must not pull in cvxpy.
_PUBLIC = {"DesignResult": "controllers.design", "DESIGNS": "controllers.design"}
__all__ = ["DESIGNS", "DesignResult", "design", "reference_gain", "verify"]


def verify(controller, plant, lambda_range=None, delay=None, rate_hz=None, **options):
    """The certificate of a controller on a plant (:func:`controllers.certificate.verify`)."""
    from controllers.certificate import verify as _verify

    return _verify(controller, plant, lambda_range, delay=delay, rate_hz=rate_hz, **options)


def reference_gain(name, plant):
    """The paper's quoted gain "Kfinite" or "Kc" (:func:`controllers.reference.reference_gain`)."""
    from controllers.reference import reference_gain as _reference_gain

    return _reference_gain(name, plant)


def __getattr__(name):
    if name == "design":  # the submodule, callable as the function (see controllers/design.py)
        return importlib.import_module("controllers.design")
    if name in _PUBLIC:
        return getattr(importlib.import_module(_PUBLIC[name]), name)
    raise AttributeError(f"module 'controllers' has no attribute {name!r}")
