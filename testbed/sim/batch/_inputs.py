"""The per-step inputs of a lockstep group, laid out ``(steps, B)`` one chunk of steps at a time.

Each prepared run holds its own 1-D arrays (road height, actuator source sample and fault gain);
the engines read them a chunk at a time into reused buffers, stacked from the runs' arrays
:data:`STAGE` steps at a time, so a group never allocates ``(steps, B)`` arrays (for 256 runs of
10 s, each would be 20 MB of fresh pages, whose page faults cost more than the whole chunked
copy), and stacks 256 slices once per stage, not once per chunk. Two common patterns are not
staged at all: a fault gain constant over each run (its row is broadcast) and a constant command lag
(``source_k = max(k - L, -1)``, a constant delay at one physics step per controller sample: ``idx``
is then a sum of a step's term and a run's). Each is detected by comparing every value.
"""

from __future__ import annotations

import numpy as np

from testbed.sim.prepare import Prepared

STAGE = 2048  # steps of every run's inputs stacked at once (4 MB per input for 256 runs)


class ChunkInputs:
    """Buffers of chunk ``[k0, k1)``, row ``k - k0`` for step k, one column per run:

    ``h`` (k1 - k0 + 1 rows): road height under the wheel at t_k, m; ``w``: its ZOH rate
    ``(h_k+1 - h_k) / dt`` over step k, m/s (the one-run plants' ``np.diff(h) / dt``);
    ``dist`` (k1 - k0 + 1 rows): distance along the road, m; ``gain``: lambda(t_k);
    ``idx``: flat index of the command in force at step k into the engine's command array,
    ``(source_k + 1) * j_stride + b * b_stride`` (source -1, before any command, lands on the
    array's zero sample 0).
    """

    def __init__(self, preps: list[Prepared], chunk: int, j_stride: int, b_stride: int):
        self.preps, B = preps, len(preps)
        self.dt = preps[0].dt
        self.h, self.dist = np.empty((chunk + 1, B)), np.empty((chunk + 1, B))
        self.w, self.gain = np.empty((chunk, B)), np.empty((chunk, B))
        self.idx = np.empty((chunk, B), dtype=np.int64)
        self.j_stride, self.offset = j_stride, np.arange(B, dtype=np.int64) * b_stride
        self._staged: dict[str, tuple[int, np.ndarray]] = {}  # name: (first step, (B, steps) rows)
        self.need_dist = True  # False: ``dist`` is not loaded
        self._gain = _constant_gains(preps)  # (B,) or None
        lags = _command_lags(preps)
        # source_k = max(k - L, -1): idx = max((k + 1) j_stride + (b b_stride - L j_stride), b b_stride)
        self._lag_col = None if lags is None else self.offset - lags * j_stride
        self._lag_max = 0 if lags is None else int(lags.max(initial=0))

    def load(self, k0: int, k1: int) -> None:
        c = k1 - k0
        self.h[: c + 1] = self._gather("road_h", k0, k1 + 1)
        if self.need_dist:
            self.dist[: c + 1] = self._gather("distance", k0, k1 + 1)
        np.subtract(self.h[1 : c + 1], self.h[:c], out=self.w[:c])
        self.w[:c] /= self.dt
        self.gain[:c] = self._gather("gain", k0, k1) if self._gain is None else self._gain
        idx = self.idx[:c]
        if self._lag_col is None:
            np.multiply(self._gather("source", k0, k1) + 1, self.j_stride, out=idx)
            idx += self.offset
        else:
            np.add((np.arange(k0 + 1, k1 + 1) * self.j_stride)[:, None], self._lag_col, out=idx)
            if k0 < self._lag_max:  # a run's first L steps: source -1, the zero sample
                np.maximum(idx, self.offset, out=idx)

    def _gather(self, name: str, a: int, b: int) -> np.ndarray:
        """Every run's ``name`` array over ``[a, b)`` as column r of a (b - a, B) view. The runs' rows
        are stacked :data:`STAGE` steps at a time (one stack per block of chunks, not per chunk)."""
        lo, rows = self._staged.get(name, (0, None))
        if rows is None or a < lo or b > lo + rows.shape[1]:
            arrays = [getattr(p.chain, name) if name in ("gain", "source") else getattr(p, name) for p in self.preps]
            hi = min(a + max(STAGE, b - a), len(arrays[0]))
            lo, rows = a, np.stack([x[a:hi] for x in arrays])
            self._staged[name] = (lo, rows)
        return rows[:, a - lo : b - lo].T


def _constant_gains(preps: list[Prepared]) -> np.ndarray | None:
    """Each run's fault gain (B,) when every run's gain is one value at all its steps, else None."""
    gains = [p.chain.gain for p in preps]
    # a zero stride (build_chain's broadcast of a constant) is one value without looking
    if all(g.strides == (0,) or g.min() == g.max() for g in gains):
        return np.array([g[0] for g in gains])
    return None


def _command_lags(preps: list[Prepared]) -> np.ndarray | None:
    """Each run's L (B,) when every run's command source is ``max(k - L, -1)`` at every step k, else None."""
    lags = []
    k = np.arange(preps[0].steps)
    for p in preps:
        src = p.chain.source
        lag = src.size - 1 - int(src[-1])
        if not (np.all(src[:lag] == -1) and np.array_equal(src[lag:], k[: src.size - lag])):
            return None
        lags.append(lag)
    return np.array(lags, dtype=np.int64)
