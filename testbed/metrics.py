"""Ride and limit metrics, in one place: RMS, peaks, hard-limit ratios, ISO 2631-1 Wk.

Time-series format (shared by the linear twin, the physics model and the runner):
a mapping of column name -> 1-D array, all SI and measured from the static
equilibrium: ``t`` (s), ``road_height`` (m), ``body_acc`` (m/s^2), ``susp_defl``
(xs-xu, m), ``motor_defl`` (xd-xu, m; absent without DVA), ``tyre_defl`` (xu-xg, m),
``dynamic_tyre_load`` (tyre force minus static load, N, + = more compression),
``bearing_force`` (z2 row 3, N), ``u_cmd`` and ``u_applied`` (N, + pushes the body up).

Hard-limit ratios (a value above 1 violates the limit), keyed by the signal each limit bounds:
``susp_defl = max|susp_defl| / zmax`` (stroke), ``dynamic_tyre_load = kt max|tyre_defl| / static
load`` (the unclipped tyre force, so a wheel that lifts off counts as above 1; without
``tyre_defl``, ``max|dynamic_tyre_load| / static load``), ``bearing_force = max|bearing_force| /
Fmax``, ``u_applied = max|u_applied| / umax``. ``lift_off_fraction`` is the share of samples at which
the tyre carries no load.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import scipy.fft
import scipy.signal

from testbed.vehicle import Vehicle

#: signals reported by name, in table order, with their units.
SIGNALS = {
    "body_acc": "m/s^2",
    "susp_defl": "m",
    "motor_defl": "m",
    "dynamic_tyre_load": "N",
    "bearing_force": "N",
    "u_applied": "N",
}

# ISO 2631-1:1997 Annex A, weighting Wk (vertical, seated): corner frequencies (Hz)
# and quality factors of the band limit, a-v transition and upward step.
_WK = dict(f1=0.4, f2=100.0, f3=12.5, f4=12.5, q4=0.63, f5=2.37, q5=0.91, f6=3.35, q6=0.91)


def rms(x: np.ndarray) -> float:
    """Root mean square of the samples."""
    x = np.asarray(x, dtype=float)
    return float(np.sqrt(np.mean(x**2)))


def peak(x: np.ndarray) -> float:
    """Largest magnitude of the samples."""
    return float(np.max(np.abs(x)))


def wk_tf() -> tuple[np.ndarray, np.ndarray]:
    """ISO 2631-1 Wk as a continuous transfer function ``(num, den)`` in s (rad/s)."""
    num, den = _wk_tf()
    return num.copy(), den.copy()


@functools.cache
def _wk_tf() -> tuple[np.ndarray, np.ndarray]:
    w = {k: 2 * np.pi * v for k, v in _WK.items() if k.startswith("f")}
    q4, q5, q6 = _WK["q4"], _WK["q5"], _WK["q6"]
    # band limit: 2nd-order Butterworth high pass at f1 and low pass at f2
    hh = ([1, 0, 0], [1, np.sqrt(2) * w["f1"], w["f1"] ** 2])
    hl = ([w["f2"] ** 2], [1, np.sqrt(2) * w["f2"], w["f2"] ** 2])
    # acceleration-velocity transition
    ht = ([w["f4"] ** 2 / w["f3"], w["f4"] ** 2], [1, w["f4"] / q4, w["f4"] ** 2])
    # upward step; the standard's (w5/w6)^2 factor cancels once both are monic in s
    hs = ([1, w["f5"] / q5, w["f5"] ** 2], [1, w["f6"] / q6, w["f6"] ** 2])
    num, den = np.array([1.0]), np.array([1.0])
    for b, a in (hh, hl, ht, hs):
        num, den = np.polymul(num, b), np.polymul(den, a)
    return num, den


def wk_gain(f: np.ndarray) -> np.ndarray:
    """|Wk| at frequencies ``f`` (Hz)."""
    num, den = wk_tf()
    s = 2j * np.pi * np.asarray(f, dtype=float)
    return np.abs(np.polyval(num, s) / np.polyval(den, s))


def wk_statespace() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Wk as ``(A, B, C, D)``, for exact stationary RMS by a Lyapunov equation."""
    return scipy.signal.tf2ss(*wk_tf())


def wk_weighted_rms(acc: np.ndarray, dt: float) -> float:
    """Wk-weighted RMS (m/s^2) of an acceleration record sampled every ``dt`` s.

    Weighting in the frequency domain (the record taken as one period), which is
    exact at every FFT bin; ISO 2631-1 allows frequency-domain weighting. The RMS of the
    weighted record is read off its spectrum (Parseval): with ``X = rfft(acc)`` of n samples,
    ``sqrt(sum_k m_k |Wk(f_k)|^2 |X_k|^2) / n``, ``m_k`` the bin's count in the full spectrum
    (1 for 0 Hz and, n even, the Nyquist bin; 2 otherwise). That is the RMS of the inverse
    transform of the weighted spectrum, without computing it (equal to rounding, a few 1e-16).
    """
    acc = np.asarray(acc, dtype=float)
    spec = scipy.fft.rfft(acc)  # the pocketfft numpy has (same numbers), about 10 % faster per call
    power = spec.real**2
    power += spec.imag**2
    return float(np.sqrt(np.sum(_wk_power_bins(acc.size, float(dt)) * power))) / acc.size


@functools.lru_cache(maxsize=16)
def _wk_power_bins(n: int, dt: float) -> np.ndarray:
    """``m_k |Wk(f_k)|^2`` at the rfft bins of n samples every dt s (see :func:`wk_weighted_rms`;
    read-only: shared by every record of that length)."""
    power = wk_gain(scipy.fft.rfftfreq(n, dt)) ** 2
    power[1 : (n + 1) // 2] *= 2.0  # bins 1 .. ceil(n/2) - 1 stand for themselves and their conjugates
    power.flags.writeable = False
    return power


def limit_ratios(peaks: Mapping[str, float], vehicle: Vehicle) -> dict[str, float]:
    """Each hard limit's ratio from signal peaks (keys as in :data:`SIGNALS`)."""
    lim = vehicle.limits
    tyre = vehicle.kt * peaks["tyre_defl"] if "tyre_defl" in peaks else peaks["dynamic_tyre_load"]
    out = {
        "susp_defl": peaks["susp_defl"] / lim.zmax,
        "dynamic_tyre_load": tyre / vehicle.static_tyre_load(),
        "bearing_force": peaks["bearing_force"] / lim.Fmax,
    }
    if "u_applied" in peaks:
        out["u_applied"] = peaks["u_applied"] / lim.umax
    return out


def series_metrics(series: Mapping[str, np.ndarray], vehicle: Vehicle) -> dict:
    """RMS and peak of every signal present, limit ratios and the Wk-weighted RMS.

    Returns ``{"rms": {...}, "peak": {...}, "limits": {...}, "limits_ok": bool,
    "lift_off_fraction": float, "body_acc_wk_rms": float}``; signals missing from ``series`` are skipped.
    """
    names = [s for s in SIGNALS if s in series]
    static = vehicle.static_tyre_load()
    t = np.asarray(series["t"])
    return summary(
        vehicle,
        rms_of={s: rms(series[s]) for s in names},
        peak_of={s: peak(series[s]) for s in names},
        tyre_defl_peak=peak(series["tyre_defl"]) if "tyre_defl" in series else None,
        lift_off_fraction=float(np.mean(np.asarray(series["dynamic_tyre_load"]) <= -static * (1 - 1e-9))),
        body_acc_wk_rms=wk_weighted_rms(series["body_acc"], float(t[1] - t[0])),
    )


def summary(
    vehicle: Vehicle,
    rms_of: Mapping[str, float],
    peak_of: Mapping[str, float],
    tyre_defl_peak: float | None,
    lift_off_fraction: float,
    body_acc_wk_rms: float,
) -> dict:
    """The :func:`series_metrics` record from its parts (also computed on the fly by the batch)."""
    out = {"rms": dict(rms_of), "peak": dict(peak_of)}
    tyre_peak = {"tyre_defl": tyre_defl_peak} if tyre_defl_peak is not None else {}
    out["limits"] = limit_ratios(out["peak"] | tyre_peak, vehicle)
    out["limits_ok"] = bool(all(v <= 1.0 for v in out["limits"].values()))
    out["lift_off_fraction"] = float(lift_off_fraction)
    out["body_acc_wk_rms"] = float(body_acc_wk_rms)
    return out


def nrms(a: np.ndarray, b: np.ndarray) -> float:
    """RMS(a - b) / RMS(b); 0 when both are identically zero."""
    den = float(np.sqrt(np.mean(np.asarray(b) ** 2)))
    num = float(np.sqrt(np.mean((np.asarray(a) - np.asarray(b)) ** 2)))
    return num / den if den > 0 else (0.0 if num == 0 else float("inf"))


def write_series(folder: Path, plant: str, series: dict[str, np.ndarray], fmt: str) -> Path:
    cols = list(series)
    if fmt == "npz":
        path = folder / f"series_{plant}.npz"
        np.savez(path, **{c: np.asarray(series[c]) for c in cols})
    else:
        path = folder / f"series_{plant}.csv"
        data = np.column_stack([np.asarray(series[c], dtype=float) for c in cols])
        np.savetxt(path, data, delimiter=",", header=",".join(cols), comments="", fmt="%.17g")
    return path


def read_series(path: str | Path) -> dict[str, np.ndarray]:
    """Read a ``series_<plant>.csv`` or ``.npz`` back into columns."""
    path = Path(path)
    if path.suffix == ".npz":
        with np.load(path) as z:
            return {k: z[k] for k in z.files}
    with open(path) as f:
        cols = f.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {c: data[:, i] for i, c in enumerate(cols)}
