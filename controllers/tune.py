"""Direct tuning of a fixed-structure output-feedback controller (like MATLAB's systune/hinfstruct).

    from controllers.tune import tune
    ctrl, info = tune(plant, cor1.controller)                 # full order, from a cor1 design
    ctrl, info = tune(plant, r.controller, order=4, delay=0.005, lambda_range=(0.4, 1.0))

Controller ``xk' = Ak xk + Bk y``, ``u_d = Ck xk`` (``Akd = 0``), applied as
``u = lam u_d(t - d)``. The tuner minimises the worst H-infinity norm w -> z1 over the fault
levels ``lam`` in ``lambda_range`` and the input delays ``tau`` in {0, d/2, d} (the three norms
the certificate holds against the claimed gamma), with the exact delay ``e^{-jw tau}`` in the
frequency response, subject to, at every level of the certificate's grid:

* energy-to-peak: ``H2(o) sqrt(rho) / gamma <= limit_o`` for every z2 row and u, at tau = 0
  and d (the certificate's rows and its ``wmax = rho / gamma^2``, gamma the claimed norm);
* damping: every pole of the delay-free loop, every characteristic root of the delay loop at d
  and every pole of the sampled loop (as ``log|z| / dt``) at or left of ``abscissa``
  (-0.2 rad/s, the cor1 design's own), and the controller's poles left of
  ``controller_abscissa``;
* delays: the small-gain bound for time-varying delays at least ``tv_delay`` (default: the
  start's, at least d), the
  exact delay margin above d, the sampled loop at ``rate_hz`` stable.

Method (docs/tuning.md): analytic gradients through the closed-loop response, an epigraph SQP
(SLSQP) over every near-active (level, delay, peak) in trust-region steps, each step checked on
the certificate's 61 levels. A lower order starts from the balanced truncation of the start
controller that keeps the best stable loop (:mod:`controllers._tune_start`). The result is
returned only if :func:`controllers.certificate.verify` passes with the claimed gamma
``(1 + CLAIM_MARGIN)`` times the certified worst norm; otherwise
:class:`testbed.errors.CertificateFailure`.

Deterministic: the same inputs give the same controller, unless the CPU-time cap
``max_seconds`` stops the search first (``info["stop"]`` says so). ``seed`` is accepted for the
registry's common signature and recorded; the method draws no random numbers.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from controllers import _reduce, analysis
from controllers._scaling import scale
from controllers._tune_opt import Limits, Spec, assess, optimise
from controllers._tune_problem import Problem
from controllers._tune_start import start as start_controller
from controllers._tune_start import working_levels
from controllers.blas import one_blas_thread
from controllers.certificate import ANY_VARIATION, MIN_GRID, time_varying_gamma, verify
from controllers.certificate_record import Certificate
from controllers.law import Controller
from testbed.errors import CertificateFailure, DesignInfeasible, InputError
from testbed.plant import LinearPlant

#: the delays a tuned controller's claim may cover (controllers.certificate: the design record's
#: ``delay_coverage``).
COVERAGES = ("constant", ANY_VARIATION)
#: the claimed gamma is the certified worst norm times (1 + CLAIM_MARGIN).
CLAIM_MARGIN = 1e-3
#: the default tv_delay is the start's own small-gain delay bound less this fraction (so that
#: the start itself meets it with the tuner's margin).
TV_SLACK = 0.01


def tune(
    plant: LinearPlant,
    initial: Controller | None = None,
    *,
    lambda_range=(0.4, 1.0),
    delay: float = 0.005,
    order: int | None = None,
    rho: float = 1.0,
    rate_hz: float = 1000.0,
    n_levels: int = 7,
    max_seconds: float = 60.0,
    max_steps: int = 40,
    rtol: float = 1e-3,
    seed: int = 0,
    abscissa: float = -0.2,
    tv_delay: float | None = None,
    controller_abscissa: float | None = None,
    coverage: str = "constant",
    name: str | None = None,
    progress: Callable[[str], None] | None = None,
) -> tuple[Controller, dict[str, Any]]:
    """Tune ``initial`` (e.g. the cor1 design on ``lambda_range``; required) on ``plant``.

    ``delay`` (s, >= 0), ``order`` (controller states, 1 .. the start's order; None = the
    start's), ``rho`` (energy level, wmax = rho / gamma^2), ``rate_hz`` (sampled check),
    ``n_levels`` (2 .. 61 working fault levels to start with; the certificate's 61 are checked
    at every step and the worst join), ``max_steps`` (trust-region steps, each at most 20 SLSQP iterations), ``rtol`` (the
    search stops when three accepted steps together gain less than ``3 rtol`` of the norm), ``max_seconds`` (CPU cap on the search,
    counted from the call, a default cor1 design included), ``abscissa``
    (rad/s, < 0: the damping bound), ``tv_delay`` (s, >= 0): the small-gain delay bound the loop
    must keep, i.e. stability for every time-varying delay in [0, tv_delay] (the certificate's
    ``time_varying_bound_s``); None = 0.99 of the start's own bound over the levels, at least ``delay``
    (as robust to delay variations as the LMI design); 0 = not held (then only the exact margin
    > delay is), ``controller_abscissa`` (rad/s; None = ``abscissa``): the bound on the
    controller's own poles (Ak), so that it is no near-undamped oscillator; ``math.inf`` = not
    held. ``coverage``: the delays the claimed gamma covers, ``"constant"`` (the worst norm at
    constant delays 0, d/2 and d) or ``"any-variation"`` (also every delay tau(t) in [0, d],
    however fast it varies: the smallest gamma the certificate's small-gain check shows,
    :func:`controllers.certificate.time_varying_gamma`, which the certificate then requires).
    ``progress``, if given, gets one line per trust-region step as it finishes (None: silent).
    Returns ``(controller, info)``; the controller carries ``gamma``
    (claimed), ``design`` (every option, the conditioning record) and ``certificate``.
    Raises InputError (bad option, named), DesignInfeasible (no stable start of that order, or a
    start outside a limit that the steps did not bring inside) or CertificateFailure (nothing
    failing is returned).
    """
    clock0, wall0 = time.process_time(), time.perf_counter()
    opts = _options(plant, lambda_range, delay, order, rho, rate_hz, n_levels, max_seconds, abscissa, tv_delay)
    opts |= _more_options(max_steps, rtol, abscissa if controller_abscissa is None else controller_abscissa)
    opts["delay_coverage"] = _check_coverage(coverage)
    _check_initial(plant, initial, order)
    with one_blas_thread():
        spec, fam = _spec(plant, initial, opts, default_tv=tv_delay is None)
        w = analysis.frequency_grid(*[fam.at(lam) for lam in spec.lams])
        levels = working_levels(spec.lams.size, n_levels)
        sp = scale(plant)
        pr, p0, reduction = start_controller(plant, initial, order, spec, w, sp.Ty, sp.Tu, spec.lams[levels])
        opts["order"] = order = reduction["order"]
        start = assess(pr, p0, spec, initial)
        limits = Limits(outer=opts["max_steps"], rtol=opts["rtol"], seconds=max_seconds)
        p, best, history, stop = optimise(pr, p0, start, spec, initial, levels, limits, clock0, progress)
        search = time.process_time() - clock0
        _check_limits(best, spec, info=(start, stop, len(history)))
        ctrl, conditioning = _output(pr, p, initial, name or f"tune{order}")
        ctrl.design = _record(plant, initial, opts | {"seed": seed}, conditioning)
        ctrl.versions = dict(initial.versions)
        checks = _certify(ctrl, plant, opts).checks
    info = {
        "start": {"name": initial.name, "order": initial.order, "norm": start.norm, "violation": start.violation(spec)},
        "reduction": reduction,
        "gamma": ctrl.gamma,
        "certified_norm": checks.get("hinf_delay", checks["hinf"]).worst_norm,
        **_summary(best, spec),
        "history": history,
        "stop": stop,
        "steps": len(history),
        "seconds_cpu_search": search,
        "seconds_cpu": time.process_time() - clock0,
        "seconds_wall": time.perf_counter() - wall0,
        "seed": seed,
    }
    return ctrl, info


def _check_coverage(coverage: str) -> str:
    if coverage not in COVERAGES:
        raise InputError(f"coverage must be one of {', '.join(COVERAGES)}, got {coverage!r}", "coverage")
    return coverage


def _check_limits(best, spec: Spec, info) -> None:
    """Refuse a result that misses a limit the tuner was asked to hold (from an infeasible start
    that the steps did not bring inside)."""
    over = {k: v for k, v in best.excess(spec).items() if v > 0}
    if over:
        start, stop, steps = info
        field = next(iter(over))
        raise DesignInfeasible(
            f"the tuner did not meet its limits after {steps} steps ({stop}): excess {over} "
            f"(start: {start.excess(spec)}); raise max_steps or relax {', '.join(over)}",
            field,
        )


def _spec(plant: LinearPlant, initial: Controller, opts: dict, default_tv: bool):
    """(Spec, the start's LoopFamily); sets ``opts["tv_delay"]`` from the start if ``default_tv``."""
    lo, hi = opts["lambda_range"]
    lams = np.linspace(lo, hi, MIN_GRID) if hi > lo else np.array([lo])
    fam = analysis.loop_family(plant, initial)
    if default_tv:  # as robust to varying delays as the start, and at least up to the delay
        own = min(analysis.time_varying_bound(fam.at(lam)) for lam in lams)
        opts["tv_delay"] = max(opts["delay"], (1 - TV_SLACK) * own if math.isfinite(own) else 0.0)
    bounds = np.append(plant.z2_limits, plant.umax) / math.sqrt(opts["rho"])
    spec = Spec(
        lams, opts["delay"], bounds, opts["abscissa"], opts["rate_hz"], opts["tv_delay"], opts["controller_abscissa"]
    )
    return spec, fam


def _summary(best, spec: Spec) -> dict:
    """The tuned controller's numbers from the tuner's own last assessment."""
    return {
        "norm": best.norm,
        "violation": best.violation(spec),
        "energy_ratio": best.energy.tolist(),
        "abscissa": float(np.max(best.abscissa)),
        "sampled_abscissa": float(np.max(best.sampled)),
        "controller_abscissa": best.controller_abscissa,
        "hard": best.hard,
    }


def _options(plant, lambda_range, delay, order, rho, rate_hz, n_levels, max_seconds, abscissa, tv_delay) -> dict:
    """The validated options (InputError naming the first bad one)."""
    try:
        lo, hi = (float(v) for v in lambda_range)
    except (TypeError, ValueError):
        raise InputError(f"lambda_range must be two numbers lo, hi; got {lambda_range!r}", "lambda_range") from None
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo <= 0 or hi < lo:
        raise InputError(
            f"lambda_range [{lo}, {hi}] is empty, inverted or not positive; accepted: 0 < lo <= hi", "lambda_range"
        )
    tv = 0.0 if tv_delay is None else tv_delay  # None: set from the start controller
    checks = [
        ("delay", delay, _number(delay) and delay >= 0, "a number of seconds >= 0"),
        ("order", order, order is None or (_integer(order) and order >= 1), "None or an integer >= 1"),
        ("rho", rho, _number(rho) and rho > 0, "a positive number"),
        ("rate_hz", rate_hz, _number(rate_hz) and rate_hz > 0, "a positive number (Hz)"),
        ("n_levels", n_levels, _integer(n_levels) and 2 <= n_levels <= MIN_GRID, f"an integer in [2, {MIN_GRID}]"),
        ("max_seconds", max_seconds, _number(max_seconds) and max_seconds > 0, "a positive number of seconds"),
        ("abscissa", abscissa, _number(abscissa) and abscissa < 0, "a negative number (rad/s)"),
        ("tv_delay", tv_delay, _number(tv) and tv >= 0, "None or a number of seconds >= 0 (0: not held)"),
    ]
    for field, value, ok, accepted in checks:
        if not ok:
            raise InputError(f"{field} must be {accepted}; got {value!r}", field)
    if plant.B2.shape[1] != 1 or plant.B1.shape[1] != 1 or plant.C1.shape[0] != 1:
        raise InputError("the tuner needs one disturbance, one actuator and one performance output", "plant")
    return {
        "lambda_range": [lo, hi],
        "delay": float(delay),
        "rho": float(rho),
        "rate_hz": float(rate_hz),
        "n_levels": int(n_levels),
        "max_seconds": float(max_seconds),
        "abscissa": float(abscissa),
        "tv_delay": float(tv),
    }


def _check_initial(plant: LinearPlant, initial: Controller, order) -> None:
    if not isinstance(initial, Controller) or initial.kind != "output_feedback":
        raise InputError("the start controller must be an output-feedback Controller (xk' = Ak xk + Bk y)", "initial")
    initial.check_plant(plant.states)
    if np.any(initial.Akd):
        raise InputError(
            "the tuner tunes Ak, Bk, Ck with Akd = 0; the start controller has a delayed-state term", "initial"
        )
    if order is not None and order > initial.order:
        raise InputError(
            f"order {order} exceeds the start controller's order {initial.order}; accepted: 1 .. {initial.order}",
            "order",
        )


def _more_options(max_steps, rtol, controller_abscissa) -> dict:
    if not (_integer(max_steps) and max_steps >= 1):
        raise InputError(f"max_steps must be an integer >= 1; got {max_steps!r}", "max_steps")
    if not (_number(rtol) and 0 <= rtol < 1):
        raise InputError(f"rtol must be a number in [0, 1); got {rtol!r}", "rtol")
    v = controller_abscissa
    if (
        not (isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool))
        or math.isnan(v)
        or v == -math.inf
    ):
        raise InputError(
            f"controller_abscissa must be None, a number (rad/s) or inf (not held); got {v!r}", "controller_abscissa"
        )
    return {"max_steps": int(max_steps), "rtol": float(rtol), "controller_abscissa": float(v)}


def _number(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) and math.isfinite(v)


def _integer(v) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)


def _output(pr: Problem, p: np.ndarray, template: Controller, name: str):
    """The tuned controller, balanced (in scaled inputs/outputs) when Ak is stable, and its
    conditioning record."""
    Ak, Bk, Ck = pr.unpack(p)
    rec: dict[str, Any] = {"cond_XI": None, "note": "no Lyapunov certificate matrices: a tuned controller"}
    if np.max(np.linalg.eigvals(Ak).real) < 0:
        Ab, Bb, Cb, info = _reduce.balance(Ak, Bk * pr.Ty[None, :], Ck / pr.Tu)
        if Ab.shape[0] == Ak.shape[0]:
            Ak, Bk, Ck = Ab, Bb / pr.Ty[None, :], Cb * pr.Tu
            rec |= {"balanced": True, "cond_balancing": info["cond_T"], "hankel": info["hankel"].tolist()}
    rec.setdefault("balanced", False)
    rec["max_abs_entry"] = float(max(np.max(np.abs(M)) for M in (Ak, Bk, Ck)))
    c = Controller(
        kind="output_feedback",
        name=name,
        states=template.states,
        Ak=Ak,
        Bk=Bk,
        Ck=Ck,
        Cy=template.Cy,
        y_names=template.y_names,
    )
    return c, rec


def _record(plant, initial: Controller, opts: dict, conditioning: dict) -> dict:
    start = {
        "name": initial.name,
        "order": initial.order,
        "gamma": initial.gamma,
        "design": initial.design.get("design"),
    }
    return {
        "design": "tune",
        **opts,
        "constraints": True,
        "start": start,
        "plant": plant.description,
        "plant_options": dict(plant.options),
        "conditioning": conditioning,
    }


def _certify(ctrl: Controller, plant: LinearPlant, opts: dict) -> Certificate:
    """Claim gamma just above the certified worst norm, re-certify; raise unless it passes."""
    kw = {"delay": opts["delay"], "rate_hz": opts["rate_hz"], "rho": opts["rho"]}
    first = verify(ctrl, plant, opts["lambda_range"], **kw).checks
    norms = [first["hinf"].worst_norm]
    if "hinf_delay" in first:
        norms += [first["hinf_delay"].worst_norm, first["hinf_delay"].worst_norm_half_delay]
    if opts["delay_coverage"] == ANY_VARIATION and opts["delay"] > 0:
        norms.append(time_varying_gamma(plant, ctrl, opts["lambda_range"], opts["delay"]))
    worst = max(norms)
    ctrl.gamma = float(worst * (1 + CLAIM_MARGIN)) if math.isfinite(worst) else None
    cert = verify(ctrl, plant, opts["lambda_range"], **kw)
    ctrl.certificate = cert
    if not cert.passed:
        failed = ", ".join(cert.failed())
        raise CertificateFailure(f"the tuned controller failed its certificate ({failed}); not returned", "certificate")
    return cert
