"""Whether one run lies inside what can be certified for it: computed for that run, never read
from a file.

    cond = RunConditions(lambdas=(0.4,), delay=0.005, rate_hz=1000.0)
    env = run_envelope(controller, plant, cond)          # None for the passive car
    env.inside, env.delay_basis, env.delay_margin_s

For the run's plant (its vehicle), its fault levels (before and after an onset), its delay and its
controller sample rate, every check is computed afresh with the certificate's algorithms:

* ``stable``: the delay-free closed loop is stable at each of the run's fault levels;
* ``delay_covered``: a constant delay lies below the delay margin at each level (exact, or the
  rigorous lower end of its bracket with Akd, :func:`controllers.delay_margin.margin_bracket`); a varying
  delay (any variation within [0, d]) lies within the small-gain bound for any variation
  (:func:`controllers.varying_delay.time_varying_bound`), or, for a Theorem 1 design run on its own
  car and plant with its own delay bound and rate, within what its LMI covers - and then only if
  its whole certificate, recomputed (``design_certificate_passed``), passes;
* ``sampled_stable``: the sampled loop at the run's rate (exact ZOH, the delay as whole samples:
  the constant delay, or every whole number of samples up to a varying delay's bound) is stable.

A discrete controller (``dt`` set) runs at its own rate (``rate_hz`` must be ``1/dt``): the first
two checks are made on its continuous equivalent (:func:`controllers.discrete.continuous_equivalent`),
the sampled loop with its own matrices; without an equivalent the first two fail
(``continuous_equivalent`` False) and the run is not inside.

``inside`` is all three. It is a guarantee that the *linear* loop is stable in that run; it says
nothing about saturation, lift-off or bump stops, and nothing about the gamma or the hard limits
(those claims are the certificate's, :func:`controllers.certificate.verify`).

The actuator's linear force response (``RunConditions.actuator``: a first-order lag or a
second-order response, ``(A, B, C)`` with unit DC gain) is appended to the plant exactly, between the
delayed command and the fault, so the three checks cover it (``actuator_states``: its order); the
Theorem 1 basis for a varying delay is then not available (its LMI has no actuator). Effects no check
models (``RunConditions.unmodelled``: a rate limit, a dead zone, sensor faults that change the loop
nonlinearly or with time) are listed in ``unmodelled``: the checks are then those of the loop without
them, and :attr:`Envelope.covers_run` is False.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from controllers.analysis import sampled_loops
from controllers.blas import one_blas_thread
from controllers.delay_margin import margin_bracket
from controllers.discrete import continuous_equivalent, resolve_rate
from controllers.law import Controller
from controllers.loop import loop_family
from controllers.varying_delay import time_varying_bound
from testbed.plant import LinearPlant


@dataclasses.dataclass(frozen=True)
class RunConditions:
    """What a run applies: fault levels ``lambdas`` (u = lambda u_d), the delay (s; the bound of a
    varying delay), whether it varies and at what rate bound, and the controller's rate (Hz)."""

    lambdas: tuple[float, ...]
    delay: float = 0.0
    rate_hz: float = 1000.0
    delay_varying: bool = False
    delay_rate: float = 0.0
    #: the actuator's linear force response (A, B, C), unit DC gain; None: ideal
    actuator: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    #: the effects of the run that no check models (scenario keys, e.g. "actuator.rate_limit")
    unmodelled: tuple[str, ...] = ()


@dataclasses.dataclass(frozen=True)
class Envelope:
    """The envelope checks of one run (see the module docstring). Times in s."""

    inside: bool
    stable: bool
    delay_covered: bool
    sampled_stable: bool
    delay_basis: str | None
    lambdas: tuple[float, ...]
    delay_s: float
    delay_varying: bool
    delay_rate: float
    rate_hz: float
    delay_margin_s: float
    time_varying_bound_s: float
    max_real_pole: float
    sampled_spectral_radius: float
    design_interval: tuple[float, float] | None
    lambda_in_design_interval: bool | None
    design_certificate_passed: bool | None
    #: for a discrete controller, whether its continuous equivalent exists (None: continuous)
    continuous_equivalent: bool | None = None
    #: states of the actuator response appended to the loop (0: ideal actuator)
    actuator_states: int = 0
    #: the run's effects outside the checks' model (see the module docstring)
    unmodelled: tuple[str, ...] = ()

    @property
    def covers_run(self) -> bool:
        """The checks hold and model every effect of the run."""
        return self.inside and not self.unmodelled

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def run_envelope(
    controller: Controller, plant: LinearPlant, cond: RunConditions, design_certificate_passed: bool | None = None
) -> Envelope | None:
    """The envelope of one run; None for a controller that applies no force (passive).

    ``design_certificate_passed``: whether the controller's certificate, recomputed on this
    plant, passed (None: not computed; only consulted for the Theorem 1 basis of a varying
    delay; see the module docstring).
    """
    if controller.kind == "passive":
        return None
    if cond.actuator is not None:
        plant, controller = with_actuator(plant, controller, cond.actuator)
    with one_blas_thread():  # tiny matrices: BLAS threads only contend (see controllers.certificate)
        env = _envelope(controller, plant, cond, design_certificate_passed)
    states = 0 if cond.actuator is None else cond.actuator[0].shape[0]
    return dataclasses.replace(env, actuator_states=states, unmodelled=tuple(cond.unmodelled))


def with_actuator(plant: LinearPlant, c: Controller, actuator) -> tuple[LinearPlant, Controller]:
    """The plant with the actuator's force response ``(A, B, C)`` in series with its input, and the
    controller reading the same sensors (its ``Cy`` or ``K`` padded with zeros: it does not measure
    the actuator). States ``actuator_0``, ...; the command u_d now drives the actuator."""
    Aa, Ba, Ca = (np.atleast_2d(np.asarray(m, dtype=float)) for m in actuator)
    n, na = plant.n, Aa.shape[0]
    A = np.block([[plant.A, plant.B2 @ Ca], [np.zeros((na, n)), Aa]])
    pad = lambda M: np.hstack([M, np.zeros((M.shape[0], na))])  # noqa: E731
    states = tuple(plant.states) + tuple(f"actuator_{i}" for i in range(na))
    aug = dataclasses.replace(
        plant,
        A=A,
        B1=np.vstack([plant.B1, np.zeros((na, 1))]),
        B2=np.vstack([np.zeros((n, 1)), Ba]),
        C1=np.hstack([plant.C1, plant.D1 @ Ca]),
        D1=np.zeros_like(plant.D1),
        C2=np.hstack([plant.C2, plant.D2 @ Ca]),
        D2=np.zeros_like(plant.D2),
        Cy=pad(plant.Cy),
        states=states,
        description=plant.description + f", actuator response of order {na}",
    )
    if c.kind == "output_feedback":
        return aug, dataclasses.replace(c, states=states, Cy=pad(c.Cy))
    return aug, dataclasses.replace(c, states=states, K=pad(c.K))


def _envelope(c: Controller, plant: LinearPlant, cond: RunConditions, cert_passed: bool | None) -> Envelope:
    lams = np.array(sorted(set(float(v) for v in cond.lambdas)))
    resolve_rate(c, cond.rate_hz, "rate_hz")
    cont = continuous_equivalent(c).controller
    poles, margin, tv, basis = math.nan, 0.0, 0.0, None
    if cont is not None:
        family = loop_family(plant, cont)
        loops = [family.at(lam) for lam in lams]
        poles = max(float(np.max(np.linalg.eigvals(cl.A).real)) for cl in loops)
    stable = bool(poles < 0)
    if stable:
        bracket = margin_bracket(family, lams)
        margin = bracket.lower
        tv = min(time_varying_bound(cl) for cl in loops)
    d = float(cond.delay)
    if not cond.delay_varying:
        if stable and d < margin:
            basis = "exact constant-delay margin" if bracket.exact else "constant-delay margin (rigorous lower bound)"
    elif stable and d <= tv:
        basis = "bound for any variation"
    elif stable and cond.actuator is None and _thm1_claim_covers(c, plant, lams, cond, cert_passed):
        basis = "the design's LMI (delay bound and rate mu)"
    dt = 1.0 / cond.rate_hz
    top = round(d / dt) if not cond.delay_varying else math.ceil(d / dt - 1e-9)
    samples = sorted({top} if not cond.delay_varying else set(range(top + 1)))
    radius = max(
        float(np.max(np.abs(np.linalg.eigvals(T)))) for s in samples for T in sampled_loops(plant, c, lams, dt, s)
    )
    interval = _design_interval(c)
    in_interval = None if interval is None else bool(interval[0] <= lams[0] and lams[-1] <= interval[1])
    return Envelope(
        inside=bool(stable and basis is not None and radius < 1.0),
        stable=bool(stable),
        delay_covered=basis is not None,
        sampled_stable=bool(radius < 1.0),
        delay_basis=basis,
        lambdas=tuple(float(v) for v in lams),
        delay_s=d,
        delay_varying=bool(cond.delay_varying),
        delay_rate=float(cond.delay_rate),
        rate_hz=float(cond.rate_hz),
        delay_margin_s=margin,
        time_varying_bound_s=float(tv),
        max_real_pole=poles,
        sampled_spectral_radius=radius,
        design_interval=interval,
        lambda_in_design_interval=in_interval,
        design_certificate_passed=cert_passed,
        continuous_equivalent=None if not c.discrete else cont is not None,
    )


def _design_interval(c: Controller) -> tuple[float, float] | None:
    lam = (c.design or {}).get("lambda_range")
    return None if lam is None else (float(lam[0]), float(lam[1]))


def _thm1_claim_covers(c: Controller, plant: LinearPlant, lams, cond: RunConditions, cert_passed: bool | None) -> bool:
    """Theorem 1's LMI covers delays d(t) <= d with d'(t) <= mu on its own car, plant and interval."""
    design = c.design or {}
    interval = _design_interval(c)
    same_car = plant.vehicle is not None and (c.vehicle or {}).get("digest") == plant.vehicle.digest()
    return bool(
        design.get("design") == "thm1"
        and same_car
        and design.get("plant_options") == plant.options
        and interval is not None
        and interval[0] * (1 - 1e-9) <= lams[0]
        and lams[-1] <= interval[1] * (1 + 1e-9)
        and cond.delay <= float(design.get("delay", 0.0))
        and cond.delay_rate <= float(design.get("mu", 0.0))
        and cert_passed is True
    )
