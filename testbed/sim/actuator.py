"""The actuator chain, one implementation for the physics loop and the linear twin.

    command u_cmd(t) -> delay d(t) -> dynamics -> fault lambda(t) -> saturation at umax -> u_applied(t)

    u_applied(t) = clip(lambda(t) * y(t), -umax, umax),   y = dynamics(u_cmd(t - d(t)))   (paper eq. 9 with faults)

``u_cmd`` is the sampled controller's output, held between controller samples (zero
before t = 0). Without dynamics (the default, ``y = u_cmd(t - d)``) ``u_applied`` is evaluated at
the start of every physics step and held over it; it is the force between sprung and unsprung
mass (N, + pushes the body up). The dynamics (dead zone, first- or second-order response, rate
limit: :mod:`testbed.sim.actuator_dynamics`) make the force vary within a step: the plants are
then driven over each step by its exact mean, and ``u_applied`` records its value at t_k.

Delay ``d(t)`` (s): a constant, a ``(times, values)`` table (linear in between, flat
beyond the ends) or a vectorised callable ``t -> d``. A time-varying delay must state its
bounds ``delay_bound`` (the paper's d: 0 <= d(t) <= d) and ``delay_rate`` (mu: |d'(t)| <= mu);
the profile is checked against both on the physics step grid.
:meth:`ActuatorSpec.varying_delay` gives a sinusoid that uses both bounds fully.

Fault ``lambda(t)`` (-): a constant, a step (``fault_onset``: 1 before, ``fault`` after),
a ``(times, values)`` table or a callable. "60 % thrust loss" is lambda = 0.4.

Saturation: ``umax`` (N); None takes the vehicle's limit, ``math.inf`` disables it.

Dynamics: ``lag_time_constant`` (s, 0: none) or ``natural_frequency_hz`` (Hz) with ``damping_ratio``
(None: 1/sqrt(2)), ``rate_limit`` (N/s, None: none), ``dead_zone`` (N, on the delayed command).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable

import numpy as np

from testbed.errors import InputError
from testbed.sim.actuator_dynamics import Dynamics

Profile = float | tuple | Callable[[np.ndarray], np.ndarray]


@dataclasses.dataclass(frozen=True)
class ActuatorSpec:
    """Delay, dynamics, fault and saturation of the actuator (see the module docstring)."""

    delay: Profile = 0.0
    delay_bound: float | None = None
    delay_rate: float | None = None
    fault: Profile = 1.0
    fault_onset: float | None = None
    umax: float | None = None
    lag_time_constant: float = 0.0
    natural_frequency_hz: float | None = None
    damping_ratio: float | None = None
    rate_limit: float | None = None
    dead_zone: float = 0.0

    @property
    def has_dynamics(self) -> bool:
        """Whether the force has dynamics of its own (a lag, a rate limit or a dead zone)."""
        return bool(self.lag_time_constant or self.natural_frequency_hz or self.rate_limit or self.dead_zone)

    @staticmethod
    def varying_delay(bound: float, rate: float, **kwargs) -> ActuatorSpec:
        """``d(t) = bound/2 (1 - cos(2 rate t / bound))``: spans [0, bound], |d'| peaks at ``rate``."""
        _nonneg("actuator.delay_bound", bound, "s")
        _nonneg("actuator.delay_rate", rate, "-")
        if bound == 0 or rate == 0:
            return ActuatorSpec(delay=0.0, **kwargs)
        omega = 2.0 * rate / bound
        return ActuatorSpec(
            delay=lambda t: 0.5 * bound * (1 - np.cos(omega * np.asarray(t))),
            delay_bound=bound,
            delay_rate=rate,
            **kwargs,
        )


def _nonneg(field: str, value, unit: str) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (0 <= value < math.inf):
        raise InputError(f"{field} must be a non-negative finite number in {unit}, got {value!r}", field)


def _evaluate(profile: Profile, steps: int, dt: float, field: str) -> float | np.ndarray:
    """A constant profile's value (a float), or a (times, values) table's / callable's values on the
    grid ``t_k = k dt``, k < steps."""
    if isinstance(profile, bool):
        raise InputError(f"{field} must be a number, a (times, values) table or a callable", field)
    if isinstance(profile, (int, float)):
        if not math.isfinite(profile):
            raise InputError(f"{field}: the profile has non-finite values", field)
        return float(profile)
    t = _times(steps, dt)
    if isinstance(profile, tuple) and len(profile) == 2:
        times, values = (np.asarray(a, dtype=float) for a in profile)
        if times.ndim != 1 or times.shape != values.shape or times.size < 1 or np.any(np.diff(times) <= 0):
            raise InputError(
                f"{field}: a (times, values) table needs two equal-length 1-D arrays with strictly increasing times",
                field,
            )
        out = np.interp(t, times, values)
    elif callable(profile):
        try:
            out = np.asarray(profile(t), dtype=float) * np.ones(t.shape)
        except Exception as exc:  # a user callable: report it as bad input
            raise InputError(f"{field}: the profile callable failed on the time grid: {exc}", field) from exc
    else:
        raise InputError(f"{field} must be a number, a (times, values) table or a callable, got {profile!r}", field)
    if not np.all(np.isfinite(out)):
        raise InputError(f"{field}: the profile has non-finite values", field)
    return out


def _times(steps: int, dt: float) -> np.ndarray:
    """The step grid ``t_k = k dt``, k < steps."""
    return np.arange(steps) * dt


@dataclasses.dataclass(frozen=True)
class ActuatorChain:
    """The chain of one scenario, evaluated on the physics step grid.

    ``source[k]`` is the controller sample whose command reaches the actuator at step k
    (-1: none yet, command 0); ``gain[k] = lambda(t_k)``; ``delay[k] = d(t_k)`` (each (steps,);
    a constant gain or delay is a read-only broadcast of its value); ``dynamics`` the
    actuator's own (None: ideal). A run steps the chain through :meth:`start`.
    """

    source: np.ndarray
    gain: np.ndarray
    delay: np.ndarray
    umax: float
    dynamics: Dynamics | None = None

    # plain lists, made on first use: indexing them per step is several times cheaper than numpy scalars
    @functools.cached_property
    def _src(self) -> list[int]:
        return self.source.tolist()

    @functools.cached_property
    def _gain(self) -> list[float]:
        return self.gain.tolist()

    def apply(self, u_cmd_samples: np.ndarray, k: int) -> float:
        """``u_applied`` at step k from the controller commands issued so far (an ideal actuator;
        with dynamics, step a :meth:`start` instead)."""
        j = self._src[k]
        if j < 0:
            return 0.0
        u = self._gain[k] * float(u_cmd_samples[j])
        umax = self.umax
        return umax if u > umax else (-umax if u < -umax else u)

    def start(self) -> ChainRun:
        """One run through the chain: ``run.apply(u_cmd_samples, k)`` for k = 0, 1, ... in order."""
        return ChainRun(self)


class ChainRun:
    """One run's pass through an :class:`ActuatorChain`.

    ``apply(u_cmd_samples, k)`` (called once per step, in order) returns the force that drives the
    plant over step k: the held force, or with dynamics its mean over the step. ``instant`` (None
    without dynamics) records the force at each t_k, the run's ``u_applied``.
    """

    def __init__(self, chain: ActuatorChain):
        self.chain = chain
        self.instant: np.ndarray | None = None
        if chain.dynamics is None:
            self.apply = chain.apply
            return
        self.instant = np.zeros(chain.source.size)
        self._dyn = chain.dynamics.state()
        self._src, self._gain = chain.source.tolist(), chain.gain.tolist()

    def apply(self, u_cmd_samples: np.ndarray, k: int) -> float:
        j = self._src[k]
        mean = self._dyn.step(0.0 if j < 0 else float(u_cmd_samples[j]))
        g, umax = self._gain[k], self.chain.umax
        now = g * self._dyn.instant
        self.instant[k] = umax if now > umax else (-umax if now < -umax else now)
        u = g * mean
        return umax if u > umax else (-umax if u < -umax else u)


def build_chain(spec: ActuatorSpec, dt: float, steps: int, sample_every: int, umax_default: float) -> ActuatorChain:
    """Evaluate ``spec`` on ``t_k = k dt`` (k < steps) for a controller sampled every ``sample_every`` steps.

    Raises:
        TestbedError: a negative delay, a profile outside ``delay_bound`` / ``delay_rate``,
            a time-varying delay without both bounds, a negative fault gain, umax <= 0, or bad
            dynamics (:meth:`testbed.sim.actuator_dynamics.Dynamics.of`).
    """
    d = _evaluate(spec.delay, steps, dt, "actuator.delay")  # a float for a constant delay
    if np.any(d < 0):
        raise InputError(f"actuator.delay must be >= 0 s; min is {np.min(d):.3g} s", "actuator.delay")
    if not isinstance(spec.delay, (int, float)):
        _check_varying_delay(spec, d, dt)
    lam = _evaluate(spec.fault, steps, dt, "actuator.fault")
    if spec.fault_onset is not None:
        _nonneg("actuator.fault_onset", spec.fault_onset, "s")
        lam = np.where(_times(steps, dt) >= spec.fault_onset - 1e-12, lam, 1.0)
    if np.any(lam < 0):
        raise InputError("actuator.fault (lambda) must be >= 0", "actuator.fault")
    umax = umax_default if spec.umax is None else spec.umax
    if isinstance(umax, bool) or not isinstance(umax, (int, float)) or not umax > 0:
        raise InputError(f"actuator.umax must be a positive force in N (inf disables), got {umax!r}", "actuator.umax")
    src = _sources(d / dt, steps, sample_every)
    dyn = Dynamics.of(
        dt, spec.lag_time_constant, spec.natural_frequency_hz, spec.damping_ratio, spec.rate_limit, spec.dead_zone
    )
    return ActuatorChain(
        source=src, gain=_on_grid(lam, steps), delay=_on_grid(d, steps), umax=float(umax), dynamics=dyn
    )


def _check_varying_delay(spec: ActuatorSpec, d: np.ndarray, dt: float) -> None:
    """InputError unless a time-varying delay states both bounds and its profile ``d`` keeps them."""
    for field, value in (("actuator.delay_bound", spec.delay_bound), ("actuator.delay_rate", spec.delay_rate)):
        if value is None:
            raise InputError(f"a time-varying delay needs {field} (the paper's d and mu)", field)
        _nonneg(field, value, "s" if field.endswith("bound") else "-")
    if d.max() > spec.delay_bound * (1 + 1e-9) + 1e-15:
        raise InputError(
            f"actuator.delay reaches {d.max():.6g} s, above delay_bound = {spec.delay_bound:.6g} s",
            "actuator.delay",
        )
    rate = np.max(np.abs(np.diff(d))) / dt if d.size > 1 else 0.0
    if rate > spec.delay_rate * (1 + 1e-6) + 1e-12:
        raise InputError(
            f"actuator.delay changes at up to {rate:.4g} s/s, above delay_rate = {spec.delay_rate:.4g}",
            "actuator.delay",
        )


def _sources(lag: float | np.ndarray, steps: int, sample_every: int) -> np.ndarray:
    """``source[k]``: the controller sample whose command is in force at step k, -1 before the first,
    for a delay of ``lag`` steps (a float or one per step).

    The command held from controller sample j covers [j Tc, (j+1) Tc); the one in force at
    t - d(t) is j = floor((t - d) / Tc). The small slack absorbs rounding when d is a whole
    number of physics steps (k - d/dt must land on an integer, not just below it). Computed in
    place: ``floor((k - lag) / sample_every + 1e-9)``, the division skipped when it is by 1 (exact).
    """
    x = np.arange(steps, dtype=float)
    x -= lag
    if sample_every != 1:
        x /= sample_every
    x += 1e-9
    src = np.floor(x, out=x).astype(np.int64)
    return np.maximum(src, -1, out=src)


def _on_grid(value: float | np.ndarray, steps: int) -> np.ndarray:
    """``value`` on the step grid: a constant as a read-only broadcast of it (no memory per step),
    else the array itself."""
    return np.broadcast_to(np.float64(value), (steps,)) if np.ndim(value) == 0 else value
