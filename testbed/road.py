"""Road profiles over distance: the bump of eq. (68) and ISO 8608 random roads.

A road is defined over distance s (m), so one profile can be sampled at any speed
by the linear twin and laid into a MuJoCo heightfield by the physics model.

    road = ISORoad("B", seed=1)
    prof = road.profile(length=500.0)          # RoadProfile on a 1 cm grid
    t, xg, xg_dot = prof.at_speed(40 / 3.6, dt=1e-3, duration=20.0)

ISO 8608 random road (standard filtered-white-noise form, docs/model.md section 1):

    dxg/ds = -2 pi n_c xg + 2 pi n0 sqrt(Gq(n0)) w_s(s)        (over distance)
    xg'    = -2 pi f0 xg  + 2 pi n0 sqrt(Gq(n0) v) w(t),  f0 = n_c v   (in time)

``Gq(n0)`` is the class's geometric-mean displacement PSD (m^3) at ``n0 = 0.1``
cycle/m; ``n_c`` (cycle/m) is the low-frequency cut-off. The intensity ``q`` of the
white noise is an option (``noise``):

* ``"one-sided"`` (default): ``E[w(t) w(t+tau)] = q delta(tau)`` with q = 1/2, i.e. w has a
  one-sided PSD of 1. The profile's one-sided PSD is then
  ``Gq(n0) n0^2 / (n^2 + n_c^2)``, which is ISO 8608's ``Gq(n0) (n/n0)^-2`` for ``n >> n_c``.
* ``"unit-intensity"``: q = 1, the literal reading of the printed form; its PSD is twice
  the ISO target (RMS sqrt(2) larger).

Profiles are the exact sampled process of the filter on the grid (an
Ornstein-Uhlenbeck recursion), started from its stationary distribution, so the
road is stationary from s = 0. Same class, seed, cut-off and spacing give the same
road, and a longer road extends a shorter one with the same seed.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Protocol

import numpy as np

from testbed import paper
from testbed.errors import InputError

#: ISO 8608 geometric-mean displacement PSD Gq(n0) of each class, m^3 (n0 = 0.1 cycle/m).
ISO_CLASSES = {c: 16e-6 * 4**k for k, c in enumerate("ABCDEFGH")}
N0 = 0.1  # ISO 8608 reference spatial frequency, cycle/m
NOISE_INTENSITY = {"one-sided": 0.5, "unit-intensity": 1.0}
DEFAULT_SPACING = 0.01  # m; the hfield default; 2 cm already costs 0.039 % nRMS on the bump (docs/model.md section 4)


@dataclasses.dataclass(frozen=True)
class RoadProfile:
    """Road height ``h`` (m, upward) on a uniform distance grid ``s`` (m), linear in between."""

    s: np.ndarray
    h: np.ndarray

    @property
    def spacing(self) -> float:
        return float(self.s[1] - self.s[0])

    @property
    def length(self) -> float:
        return float(self.s[-1] - self.s[0])

    def height(self, s: np.ndarray | float) -> np.ndarray:
        """Height at distances ``s`` (m), linear between grid points, flat beyond the ends."""
        return np.interp(s, self.s, self.h)

    def at_speed(self, speed: float, dt: float, duration: float, start: float = 0.0):
        """Sample the road under a wheel moving at ``speed`` m/s from distance ``start``.

        Returns ``(t, xg, xg_dot)`` with ``t = k dt`` for ``k = 0..N`` (N = round(duration/dt)),
        ``xg`` the height (m) at each t and ``xg_dot`` (m/s, length N) the mean road
        velocity over each step ``[t_k, t_k+1)``: the zero-order-hold input that makes
        the integral of xg' over every step exact.
        """
        steps = self.reach(speed, dt, duration, start)
        t = np.arange(steps + 1) * dt
        xg = self.height(start + speed * t)
        return t, xg, np.diff(xg) / dt

    def reach(self, speed: float, dt: float, duration: float, start: float = 0.0) -> int:
        """Steps ``N = round(duration/dt)`` of :meth:`at_speed`, checked: InputError (``road.length``) if the
        road ends before the wheel's last position ``start + speed N dt``, (the field) for a speed, dt or
        duration that is not a positive number."""
        _positive("speed", speed, "m/s")
        _positive("dt", dt, "s")
        _positive("duration", duration, "s")
        steps = int(round(duration / dt))
        s_end = start + speed * (steps * dt)
        if s_end > self.s[-1] + 1e-9:
            raise InputError(
                f"road of length {self.length:.2f} m is too short for {duration} s at "
                f"{speed:.3f} m/s from s = {start} m (needs {s_end:.2f} m)",
                "road.length",
            )
        return steps


class Road(Protocol):
    """Anything that lays a :class:`RoadProfile` of a given length."""

    def profile(self, length: float, spacing: float = DEFAULT_SPACING) -> RoadProfile: ...


def _grid(length: float, spacing: float) -> np.ndarray:
    _positive("length", length, "m")
    _positive("spacing", spacing, "m")
    n = int(math.ceil(length / spacing - 1e-9)) + 1
    return np.arange(max(n, 2)) * spacing


def _positive(field: str, value: float, unit: str) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (0 < value < math.inf):
        raise InputError(f"{field} must be a positive number in {unit}, got {value!r}", field)


@dataclasses.dataclass(frozen=True)
class Bump:
    """The single bump of eq. (68): ``h = a/2 (1 - cos(2 pi (s - start)/l))`` on [start, start + l].

    Paper values: a = 0.1 m, l = 2 m, crossed at v0 = 25 km/h.
    """

    height: float = paper.BUMP["height"]
    length: float = paper.BUMP["length"]
    start: float = 0.0

    def __post_init__(self):
        _positive("bump.height", self.height, "m")
        _positive("bump.length", self.length, "m")
        if not (self.start >= 0 and math.isfinite(self.start)):
            raise InputError(f"bump.start must be >= 0 m, got {self.start!r}", "bump.start")

    def height_at(self, s: np.ndarray) -> np.ndarray:
        s = np.asarray(s, dtype=float)
        u = (s - self.start) / self.length
        inside = (u >= 0) & (u <= 1)
        return np.where(inside, 0.5 * self.height * (1 - np.cos(2 * np.pi * u)), 0.0)

    def profile(self, length: float, spacing: float = DEFAULT_SPACING) -> RoadProfile:
        s = _grid(length, spacing)
        return RoadProfile(s, self.height_at(s))


@dataclasses.dataclass(frozen=True)
class ISORoad:
    """ISO 8608 random road of class ``road_class`` (A..H) in filtered-white-noise form.

    Args:
        road_class: "A".."H".
        seed: seed of the white noise (numpy PCG64).
        cutoff: spatial cut-off ``n_c``, cycle/m (f0 = n_c v in time). Default 0.011.
        noise: white-noise convention, ``"one-sided"`` (default) or ``"unit-intensity"``.
    """

    road_class: str = "B"
    seed: int = 0
    cutoff: float = 0.011
    noise: str = "one-sided"

    def __post_init__(self):
        if self.road_class not in ISO_CLASSES:
            raise InputError(
                f"unknown ISO 8608 road class {self.road_class!r}; accepted: {', '.join(ISO_CLASSES)}",
                "road.class",
            )
        _positive("road.cutoff", self.cutoff, "cycle/m")
        if self.noise not in NOISE_INTENSITY:
            raise InputError(
                f"unknown road noise convention {self.noise!r}; accepted: {', '.join(NOISE_INTENSITY)}",
                "road.noise",
            )
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise InputError(f"road.seed must be a non-negative integer, got {self.seed!r}", "road.seed")

    @property
    def gq(self) -> float:
        """Gq(n0) of the class, m^3."""
        return ISO_CLASSES[self.road_class]

    @property
    def intensity(self) -> float:
        """Intensity q of the driving white noise (1/2 or 1)."""
        return NOISE_INTENSITY[self.noise]

    def psd(self, n: np.ndarray) -> np.ndarray:
        """One-sided displacement PSD of the filter's profile at spatial frequency n, m^3."""
        n = np.asarray(n, dtype=float)
        return 2 * self.intensity * self.gq * N0**2 / (n**2 + self.cutoff**2)

    def iso_target(self, n: np.ndarray) -> np.ndarray:
        """ISO 8608's one-sided PSD ``Gq(n0) (n/n0)^-2``, m^3."""
        return self.gq * (np.asarray(n, dtype=float) / N0) ** -2

    @property
    def variance(self) -> float:
        """Stationary height variance, m^2: ``q (2 pi n0)^2 Gq / (2 * 2 pi n_c)``."""
        return self.intensity * (2 * np.pi * N0) ** 2 * self.gq / (4 * np.pi * self.cutoff)

    def time_filter(self, speed: float) -> tuple[float, float, float]:
        """``(a, b, q)`` of the time-domain filter ``xg' = -a xg + b w`` at ``speed`` m/s."""
        _positive("speed", speed, "m/s")
        return 2 * np.pi * self.cutoff * speed, 2 * np.pi * N0 * math.sqrt(self.gq * speed), self.intensity

    def profile(self, length: float, spacing: float = DEFAULT_SPACING) -> RoadProfile:
        s = _grid(length, spacing)
        phi = math.exp(-2 * np.pi * self.cutoff * spacing)
        sigma = math.sqrt(self.variance)
        xi = np.random.default_rng(self.seed).standard_normal(s.size)
        drive = xi * sigma * math.sqrt(1 - phi**2)
        drive[0] = xi[0] * sigma  # stationary start
        import scipy.signal  # deferred: the CLI's parsers read this module's constants (~0.5 s of scipy)

        h = scipy.signal.lfilter([1.0], [1.0, -phi], drive)
        return RoadProfile(s, h)


def parse_road(text: str, seed: int = 0) -> Road:
    """Parse a CLI road name: ``"bump"`` or ``"iso-a"`` .. ``"iso-h"``."""
    key = text.strip().lower()
    if key == "bump":
        return Bump()
    if key.startswith("iso-") and key[4:].upper() in ISO_CLASSES:
        return ISORoad(key[4:].upper(), seed=seed)
    raise InputError(
        f"unknown road {text!r}; accepted: bump, " + ", ".join(f"iso-{c.lower()}" for c in ISO_CLASSES),
        "road",
    )
