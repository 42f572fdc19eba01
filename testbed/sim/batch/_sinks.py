"""Where a lockstep group's output columns go, one chunk of steps at a time.

Both engines hand over chunks of the :mod:`testbed.metrics` columns for steps ``k0..k1-1`` of
every run as ``(k1 - k0, nrun)`` arrays (time first, run last). :class:`SeriesSink` keeps them whole;
:class:`MetricsSink` keeps only what :func:`testbed.metrics.series_metrics` needs: running sums
of squares, peaks and the lift-off count per signal, and the whole ``body_acc`` (the Wk weighting
is computed in the frequency domain over the record), so memory per run is one column, not twelve.
A peak is read off the squares the sum of squares needs (:func:`_peak_of_squares`), and the lift-off
count is only taken in a chunk where a run's tyre load reaches the threshold: the same numbers for
fewer passes over the chunk.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from testbed.metrics import SIGNALS, summary, wk_weighted_rms
from testbed.sim.prepare import Prepared


class SeriesSink:
    """Keeps every column of every run: ``columns(r)`` is run r's (without the accelerometer noise)."""

    needs = None  # every column

    def __init__(self, nrun: int, steps: int):
        self.nrun, self.steps = nrun, steps
        self.cols: dict[str, np.ndarray] = {}

    def add(self, k0: int, k1: int, cols: Mapping[str, np.ndarray]) -> None:
        for name, chunk in cols.items():
            if name not in self.cols:  # run-major: a run's column is read contiguous
                self.cols[name] = np.empty((self.nrun, self.steps))
            self.cols[name][:, k0:k1] = chunk.T

    def columns(self, r: int) -> dict[str, np.ndarray]:
        """Run r's plant columns and ``u_cmd``, ``u_applied`` (1-D copies)."""
        return {name: col[r].copy() for name, col in self.cols.items()}


class MetricsSink:
    """Running metrics of every run; ``metrics(r, prep)`` equals ``series_metrics`` of its series."""

    needs = frozenset(SIGNALS) | {"tyre_defl"}  # the columns series_metrics reads

    def __init__(self, nrun: int, steps: int):
        self.nrun, self.steps = nrun, steps
        self.sumsq: dict[str, np.ndarray] = {}
        self.peak: dict[str, np.ndarray] = {}
        self.body_acc = np.empty((nrun, steps))  # run-major: metrics() reads a run's record contiguous
        self.tyre_peak = np.zeros(nrun)
        self.lifted = np.zeros(nrun, dtype=np.int64)
        self.static: np.ndarray | None = None
        self._sq: np.ndarray | None = None

    def bind_static(self, static: np.ndarray) -> None:
        """Each run's static tyre load (N), for the lift-off count."""
        self.static = np.asarray(static, dtype=float)

    def add(self, k0: int, k1: int, cols: Mapping[str, np.ndarray]) -> None:
        self.body_acc[:, k0:k1] = cols["body_acc"].T
        sq = self._squares(k1 - k0)
        for name in SIGNALS:
            if name == "body_acc" or name not in cols:
                continue
            chunk = cols[name]
            if name not in self.sumsq:
                self.sumsq[name], self.peak[name] = np.zeros(self.nrun), np.zeros(self.nrun)
            self.sumsq[name] += _sum_of_squares(chunk, sq)
            peak = _peak_of_squares(chunk, sq)  # sq holds this chunk's squares
            np.maximum(self.peak[name], peak, out=self.peak[name])
            if name == "dynamic_tyre_load":
                dyn_peak = peak
        np.maximum(self.tyre_peak, _peak(cols["tyre_defl"]), out=self.tyre_peak)
        # a lifted sample has dyn <= limit < 0, so |dyn| >= -limit: with every run's peak below, none is
        limit = -self.static * (1 - 1e-9)
        if not np.all(dyn_peak < -limit):
            self.lifted += np.count_nonzero(cols["dynamic_tyre_load"] <= limit, axis=0)

    def _squares(self, c: int) -> np.ndarray:
        """A (c, max(nrun, 2)) buffer whose columns past the runs are zero (see :func:`_sum_of_squares`)."""
        if self._sq is None or self._sq.shape[0] != c:
            self._sq = np.zeros((c, max(self.nrun, 2)))
        return self._sq

    def metrics(self, r: int, prep: Prepared) -> dict:
        """Run r's :func:`testbed.metrics.series_metrics`, its accelerometer noise included."""
        acc = self.body_acc[r]
        if prep.acc_noise:
            acc = acc + prep.acc_noise * np.random.default_rng([prep.seed, 1]).standard_normal(prep.steps)
        n = self.steps
        rms_of, peak_of = {}, {}
        for name in SIGNALS:
            if name == "body_acc":
                rms_of[name], peak_of[name] = float(np.sqrt(np.mean(acc**2))), float(np.max(np.abs(acc)))
            elif name in self.sumsq:
                rms_of[name], peak_of[name] = float(np.sqrt(self.sumsq[name][r] / n)), float(self.peak[name][r])
        return summary(
            prep.vehicle,
            rms_of=rms_of,
            peak_of=peak_of,
            tyre_defl_peak=float(self.tyre_peak[r]),
            lift_off_fraction=float(self.lifted[r] / n),
            body_acc_wk_rms=wk_weighted_rms(acc, prep.dt),
        )


def _peak(chunk: np.ndarray) -> np.ndarray:
    """max |x| over the chunk's rows, per run (two reductions, no temporary of the chunk's size)."""
    return np.maximum(chunk.max(axis=0), -chunk.min(axis=0))


def _peak_of_squares(chunk: np.ndarray, sq: np.ndarray) -> np.ndarray:
    """max |x| over the chunk's rows, per run, from ``sq`` holding the chunk's squares (as
    :func:`_sum_of_squares` leaves it): ``sqrt(max x^2)``, which is ``max |x|`` exactly in binary64
    (round to nearest) while ``x^2`` is a normal number; outside that range, or with a NaN,
    :func:`_peak` of the chunk."""
    m = np.maximum.reduce(sq, axis=0)[: chunk.shape[1]]
    if np.all((m >= _TINY) & (m <= _HUGE)):
        return np.sqrt(m)
    return _peak(chunk)


_TINY, _HUGE = 2.0**-1000, 2.0**1000  # x^2 in [_TINY, _HUGE]: normal, far from under- and overflow


def _sum_of_squares(chunk: np.ndarray, sq: np.ndarray) -> np.ndarray:
    """Per run (column) of ``chunk`` (c, nrun): the sum of squares over the rows, added in row (time)
    order whatever the number of runs. ``sq`` (c, >= 2 columns, those past nrun zero) holds the
    squares: numpy reduces axis 0 of a C-contiguous array at least 2 columns wide row by row
    (``out += sq[k]``); one column would be a 1-D sum, pairwise, and ``np.einsum`` changes its loop
    with the sizes, so a run's RMS would change in the last bits with the runs beside it."""
    np.multiply(chunk, chunk, out=sq[:, : chunk.shape[1]])
    return np.add.reduce(sq, axis=0)[: chunk.shape[1]]
