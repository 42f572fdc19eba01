"""The linear twin of many runs, stepped in lockstep as array operations.

Each run keeps its own ZOH matrices (its own ms, kt, ...: :class:`testbed.sim.linear_twin.Modes`),
road, actuator chain, noise and controller; the runs of a group share the step, the number of
steps, the controller rate, the state order, the sensor and the controller's structure (kind,
order, delayed state or not). Arrays are batch-first, ``(..., B, ...)``, a run's vector contiguous.

A step's joint vector per run is ``z = [w, 1, u, x, xk, u_cmd, a, f]`` (:class:`_Layout`): the road's
ZOH rate w, the force u applied over the step, the plant state x and the controller state xk at its
start, the command of the current controller sample, and the outputs body acceleration a and
bearing force f of the step before. Per step k, one product per run gives the next step's vector:

    u = max(min(lambda_k u_cmd[src_k], umax), -umax)          (0 before the first command)
    [x'; xk'; u_cmd'; a_k; f_k] = G_mode [w, 1, u, x, xk]       (one BLAS dgemv per run)

with ``u_cmd' = Ck xk'`` (output feedback, the command of the next sample; the noise and delayed
terms of a sample are separate products added after, to ``xk'`` and ``u_cmd'`` alike) or ``K x'``
(state feedback, its noise added when the command is read). The command needs only the state at
the start of the step, so the force can go into the product and a step is one product and a few
operations on ``(B,)`` vectors. Between samples xk and u_cmd are held. The vectors of a chunk of
:data:`CHUNK` steps are rows of one array, so the state is not copied to be logged, and the
outputs and the divergence check (:data:`testbed.sim.linear_twin.DIVERGED_M`) are computed a chunk
at a time.

Every product is one ``dgemv`` per run with arguments that do not depend on the batch
(:class:`_Product`): a run's result is bit-for-bit the same whatever batch it is in, and equal to the
one-run twin's to rounding (its sums are grouped otherwise). Runs whose tyre leaves or meets the
road within a step are integrated by the one-run twin's exact split
(:func:`testbed.sim.linear_twin.split_step`); the rest stay vectorised. A run that diverges is
reported with the one-run twin's error (its first step beyond the limit) and frozen at zero from the
end of that chunk; the others go on. One exception: a state that goes bad in a step whose vector held
a non-finite value besides the state (a controller state or command that overflowed while the
saturated force kept the plant bounded) may be the fused product's own doing, since its zero
coefficients make ``0 * inf = NaN`` where the one-run twin's plant never reads xk. Such a run is
listed in :attr:`LinearGroup.alone` for the one-run path to give its result.
"""

from __future__ import annotations

import numpy as np

from testbed.errors import SimulationDiverged
from testbed.sim.batch._inputs import ChunkInputs
from testbed.sim.linear_twin import DIVERGED_M, Modes, divergence, split_step
from testbed.sim.prepare import Prepared
from testbed.sim.sampled_controller import Discrete, delay_lags

CHUNK = 32  # steps per block of vectors (and of outputs handed to the sink)


class _Product:
    """``out[b] = M_b v[b]`` for every run b: one BLAS ``dgemv`` per run (numpy's stacked matmul).

    ``mats``: the runs' (r, c) matrices, stored (B, max(r, 2), c) with column-major items (one item
    broadcast over the runs when ``same``). ``v`` (B, c) and ``out`` (B, r) are batch-first views
    whose rows (a run's vector) are contiguous. Numpy's matmul then calls ``cblas_dgemv`` for every
    run with the same arguments but the pointers (order, transposition, sizes, lda = max(r, 2),
    incx = incy = 1), and OpenBLAS's gemv kernels choose their blocking and summation order from those
    arguments only (unaligned vector loads, no alignment peeling): a run's result does not depend
    on the runs beside it or on the batch size (tests/test_batch.py checks it for B = 1 to 1000 at
    every position, with strided rows and a broadcast matrix). One row (r = 1) would be numpy's
    ``dot``, another kernel, so it is padded to two; ``c = 1`` is numpy's own loop, one product.
    """

    def __init__(self, mats: list[np.ndarray], same: bool):
        r, c = mats[0].shape
        rows, self.r, self.B = max(r, 2), r, len(mats)
        # items column-major (numpy then calls row-major transposed gemv: OpenBLAS's gemv_n, the faster here)
        if same:
            one = np.zeros((1, c, rows)).transpose(0, 2, 1)
            one[0, :r] = mats[0]
            self.M = np.broadcast_to(one, (self.B, rows, c))
        else:
            self.M = np.zeros((self.B, c, rows)).transpose(0, 2, 1)
            for b, mat in enumerate(mats):
                self.M[b, :r] = mat
        self.buf = np.zeros((self.B, rows))

    def __call__(self, v: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """``M v`` (B, r), into ``out`` or, without it, the product's own buffer (returned)."""
        o = self.buf if out is None or self.r < 2 else out
        np.matmul(self.M, v[:, :, None], out=o[:, :, None])
        if out is None:
            return o[:, : self.r]
        if o is not out:
            out[...] = o[:, : self.r]
        return out


class _Layout:
    """Column indices of the joint vector ``z = [w, 1, u, x (n), xk (nk), u_cmd (with a controller), a, f]``
    and the fused product's shape.

    The product reads ``z[:cin] = [w, 1, u, x, xk]`` of step k and writes ``z[X : X + rows]`` of step
    k + 1. ``cin`` and ``rows`` are padded to multiples of 4 (zero columns over whatever follows,
    zero rows into spare columns at the end): OpenBLAS's gemv kernels work in blocks of 4, and a
    15 x 15 product per run costs about 1.4 times a 16 x 16 one here."""

    W, ONE, U, X = 0, 1, 2, 3

    def __init__(self, n: int, nk: int, has_cmd: bool):
        self.n, self.nk = n, nk
        self.end = self.X + n + nk  # the end of [w, 1, u, x, xk]
        self.cmd = self.end if has_cmd else None
        self.acc = self.end + int(has_cmd)
        self.bear = self.acc + 1
        self.rows = _up4(self.bear + 1 - self.X)
        self.cin = _up4(self.end)
        self.width = max(self.X + self.rows, self.cin)


def _up4(k: int) -> int:
    return -(-k // 4) * 4


def _plant_rows(disc: tuple[np.ndarray, np.ndarray], lay: _Layout) -> np.ndarray:
    """(n, cin): x' of one contact mode over ``[w, 1, u, x, xk, pad]``."""
    Ad, Bd = disc
    rows = np.zeros((lay.n, lay.cin))
    rows[:, lay.W], rows[:, lay.ONE], rows[:, lay.U] = Bd[:, 0], Bd[:, 2], Bd[:, 1]
    rows[:, lay.X : lay.X + lay.n] = Ad
    return rows


def _output_rows(p: Prepared, lay: _Layout) -> np.ndarray:
    """(2, cin): body acceleration ``C1 x + D1 u`` and bearing force ``C2[2] x + D2[2] u`` of the step."""
    rows = np.zeros((2, lay.cin))
    rows[0, lay.U], rows[0, lay.X : lay.X + lay.n] = p.lin.D1[0, 0], p.lin.C1[0]
    rows[1, lay.U], rows[1, lay.X : lay.X + lay.n] = p.lin.D2[2, 0], p.lin.C2[2]
    return rows


def _with_command(G: np.ndarray, Ck: np.ndarray) -> np.ndarray:
    """``[G; Ck G]``: a term of xk' and of the command ``Ck xk'`` it makes."""
    return np.vstack([G, Ck @ G])


class Controllers:
    """The group's sampled controllers: their rows of the fused product (:meth:`rows`), the command
    of a sample (:meth:`command`) and what a sample adds to xk' and u_cmd' (:meth:`after`): the
    noise's term, the delayed state's.

    The noise is a product of its own, added to every run of the group (an exact ``+ 0`` for a run
    without noise): inside the fused product it would change the product's size, and so its
    summation, for the runs beside a noisy one."""

    def __init__(self, preps: list[Prepared], discrete: list[Discrete | None]):
        p0 = preps[0]
        self.kind, self.nk = p0.controller.kind, p0.controller.order
        self.n, same = p0.lin.n, all(p.controller is p0.controller for p in preps)
        self.hold = self.kind == "output_feedback"  # xk and u_cmd held between samples
        self.uses_delay = self.hold and discrete[0].uses_delay
        self.noise = None  # (samples, B, m): noise_j of every run (0 for a run without)
        if any(p.noise is not None for p in preps):
            self.noise = np.zeros((p0.samples, len(preps), p0.sensor.shape[0]))
            for b, p in enumerate(preps):
                if p.noise is not None:
                    self.noise[:, b] = p.noise
        if self.hold:
            S = p0.sensor  # rows of the identity: Gy S places Gy's columns, exactly
            self._of_rows = [_with_command(np.hstack([dz.Gy @ S, dz.Phi]), dz.Ck) for dz in discrete]
            self.Kn = _Product([_with_command(dz.Gy, dz.Ck) for dz in discrete], same)
            if self.uses_delay:
                self.K0 = _Product([_with_command(np.hstack([dz.Gy0 @ S, dz.Phi0]), dz.Ck) for dz in discrete], same)
                self.Kn0 = _Product([_with_command(dz.Gy0, dz.Ck) for dz in discrete], same)
                self.Gd = _Product([_with_command(dz.Gd, dz.Ck) for dz in discrete], same)
                self._delay_setup(preps)
        else:  # state feedback: u_cmd = K (x + noise)
            self.K = [p.controller.K for p in preps]
            self.Kn = _Product(self.K, same)
        self.extras = self.hold and (self.noise is not None or self.uses_delay)
        self.noisy_command = not self.hold and self.noise is not None

    def rows(self, b: int, plant_rows: np.ndarray, lay: _Layout) -> np.ndarray:
        """Run b's rows of the fused product over ``[w, 1, u, x, xk]``: ``[xk'; u_cmd']``, or the
        state feedback's ``u_cmd' = K x'`` (through the run's plant rows of its current mode)."""
        if not self.hold:
            return self.K[b] @ plant_rows
        rows = np.zeros((self.nk + 1, lay.cin))
        rows[:, lay.X : lay.end] = self._of_rows[b]
        return rows

    def command(self, j: int, cmd: np.ndarray) -> np.ndarray:
        """u_cmd of sample j (B,) from ``cmd``, the vector's u_cmd column (the state feedback's noise added)."""
        return cmd + self.Kn(self.noise[j])[:, 0] if self.noisy_command else cmd

    def _delay_setup(self, preps: list[Prepared]) -> None:
        lags = [delay_lags(p.sample_delays, p.sample_every * p.dt) for p in preps]
        # (samples, B), stacked as rows then transposed once (several times faster than along the last axis)
        self.lag_i, self.lag_f, self.zero = (np.stack([lag[q] for lag in lags]).T.copy() for q in range(3))
        self.ring = int(self.lag_i.max(initial=0)) + 3  # xk_i is row i % ring while it can be read
        self.hist = np.zeros((self.ring + 1, len(preps), self.nk))  # and row ring stays 0: xk before t = 0
        self.fractional = np.any(self.lag_f != 0.0, axis=1)  # (samples,): some run interpolates at j
        self.col = np.arange(len(preps))
        self.delayed = np.zeros((len(preps), self.nk))
        self.add = np.zeros((len(preps), self.nk + 1))

    def after(self, j: int, zc: np.ndarray, R: np.ndarray) -> None:
        """Sample j's noise and delayed terms: ``R`` = ``[xk', u_cmd']`` (B, nk + 1), the fused
        product's over ``zc = [x, xk]`` (B, n + nk), completed in place."""
        if self.noise is not None:
            R += self.Kn(self.noise[j])
        if not self.uses_delay:
            return
        self.hist[j % self.ring] = zc[:, self.n :]
        self._delayed(j, out=self.delayed)
        R += self.Gd(self.delayed, out=self.add)
        zero = self.zero[j]
        if zero.any():  # d(t_j) = 0: Ak + Akd discretised together, no delayed term
            alt = self.K0(zc)
            if self.noise is not None:
                alt += self.Kn0(self.noise[j])
            R[zero] = alt[zero]

    def _delayed(self, j: int, out: np.ndarray) -> None:
        """xk(t_j - d(t_j)) of every run (B, nk), as the one-run controller interpolates it."""
        i, ring = j - self.lag_i[j], self.ring
        newer = self.hist[np.where(i >= 0, i % ring, ring), self.col]
        if not self.fractional[j]:
            out[...] = newer
            return
        f = self.lag_f[j][:, None]
        older = self.hist[np.where(i >= 1, (i - 1) % ring, ring), self.col]
        out[...] = np.where(f == 0.0, newer, (1 - f) * newer + f * older)

    def freeze(self, b: int) -> None:
        """Run b diverged: no more noise or history, so its zeroed state stays zero."""
        if self.noise is not None:
            self.noise[:, b] = 0.0
        if self.uses_delay:
            self.hist[:, b] = 0.0


class _Slot:
    """Views of one step's vectors ``z`` (B, width) (:class:`_Layout`): ``inp`` the product's
    vectors, ``out`` where the product writes the next step's."""

    def __init__(self, z: np.ndarray, lay: _Layout, it: int):
        X, n = lay.X, lay.n
        self.z, self.w, self.u, self.x, self.xt = z, z[:, lay.W], z[:, lay.U], z[:, X : X + n], z[:, X + it]
        self.inp = z[:, : lay.cin, None]  # (B, cin, 1)
        self.out = z[:, X : X + lay.rows, None]  # (B, rows, 1)
        self.zc = z[:, X : lay.end]  # [x, xk]
        if lay.cmd is not None:
            self.R, self.cmd = z[:, X + n : lay.cmd + 1], z[:, lay.cmd]  # [xk, u_cmd], u_cmd


class LinearGroup:
    """The lockstep linear twin of a group of prepared runs (see the module docstring)."""

    def __init__(self, preps: list[Prepared], discrete: list[Discrete | None]):
        p0 = preps[0]
        self.preps, B, n = preps, len(preps), p0.lin.n
        self.n, self.steps, self.se, self.dt, self.states = n, p0.steps, p0.sample_every, p0.dt, p0.lin.states
        self.modes = [Modes.of(p.vehicle, p.lin, p.dt) for p in preps]
        self.it = self.modes[0].it
        self.ctrl = None if p0.controller.kind == "passive" else Controllers(preps, discrete)
        self.lay = lay = _Layout(n, p0.controller.order, self.ctrl is not None)
        self.Z = np.zeros((CHUNK + 1, B, lay.width))  # row r: the vectors of step k0 + r of the chunk
        self.Z[:, :, lay.ONE] = 1.0
        self.slots = [_Slot(z, lay, self.it) for z in self.Z]
        self.G = _Product([self._rows(b, 0) for b in range(B)], False)  # per run: its rows change with its mode
        self.one_sided = np.array([p.one_sided for p in preps])
        # the lift-off deflection of a one-sided tyre; a two-sided one never crosses (no split test)
        self.lift = np.where(self.one_sided, [md.lift for md in self.modes], np.inf)
        self.air = np.zeros(B, dtype=bool)
        self.n_air = 0  # runs in the air now
        self.umax = np.array([p.chain.umax for p in preps])
        self.U = np.zeros((p0.samples + 1, B))  # row j + 1: u_cmd of sample j; row 0 the zero before any
        self.inputs = ChunkInputs(preps, CHUNK, j_stride=B, b_stride=1)
        self.inputs.need_dist = False  # set by run() when the sink keeps the distance column
        self.out = _Outputs(preps, self.modes, self.one_sided.copy(), lay)
        self.errors: list[SimulationDiverged | None] = [None] * B
        self.alone: list[int] = []  # runs whose result only the one-run path gives (see _check)

    def _rows(self, b: int, mode: int) -> np.ndarray:
        """Run b's fused rows in contact mode ``mode``: ``[x'; xk'; u_cmd'; a; f]`` over ``[w, 1, u, x, xk]``."""
        plant = _plant_rows(self.modes[b].zoh_of(mode), self.lay)
        ctrl = [] if self.ctrl is None else [self.ctrl.rows(b, plant, self.lay)]
        rows = np.vstack([plant, *ctrl, _output_rows(self.preps[b], self.lay)])
        return np.vstack([rows, np.zeros((self.lay.rows - rows.shape[0], self.lay.cin))])

    def run(self, sink) -> list[SimulationDiverged | None]:
        """Step every run to the end, handing each chunk of outputs to ``sink``; the errors per run."""
        self.inputs.need_dist = sink.needs is None or "distance" in sink.needs
        Z = self.Z
        with np.errstate(over="ignore", invalid="ignore"):
            for k0 in range(0, self.steps, CHUNK):
                k1 = min(k0 + CHUNK, self.steps)
                c = k1 - k0
                self.inputs.load(k0, k1)
                Z[:c, :, self.lay.W] = self.inputs.w[:c]
                self._steps(k0, k1)
                self._check(k0, c)
                sink.add(k0, k1, self.out.columns(k0, k1, Z, self.U, self.inputs, sink.needs))
                Z[0] = Z[c]  # the vectors at the start of the next chunk
        return self.errors

    def _steps(self, k0: int, k1: int) -> None:
        """Steps k0..k1-1 (the chunk loaded in ``self.inputs``): row r + 1 of the block from row r."""
        slots, M, ctrl, U, se = self.slots, self.G.M, self.ctrl, self.U, self.se
        matmul, minimum, maximum, greater, not_equal, count = (
            np.matmul, np.minimum, np.maximum, np.greater, np.not_equal, np.count_nonzero
        )  # fmt: skip
        Uf, umax, neg_umax, u = U.reshape(-1), self.umax, -self.umax, np.empty(len(self.preps))
        idx, gain = self.inputs.idx, self.inputs.gain
        lift, air, split, gt = self.lift, self.air, bool(self.one_sided.any()), np.empty(len(self.preps), dtype=bool)
        extras, hold, noisy = (ctrl.extras, ctrl.hold, ctrl.noisy_command) if ctrl is not None else (False,) * 3
        for r in range(k1 - k0):
            k = k0 + r
            s, t = slots[r], slots[r + 1]
            sample = ctrl is not None and k % se == 0
            if sample:
                U[k // se + 1] = ctrl.command(k // se, s.cmd) if noisy else s.cmd
            if ctrl is not None:
                Uf.take(idx[r], out=u)
                u *= gain[r]
                minimum(u, umax, out=u)
                maximum(u, neg_umax, out=s.u)
            matmul(M, s.inp, out=t.out)
            if sample:
                if extras:
                    ctrl.after(k // se, s.zc, t.R)
            elif hold:
                t.R[...] = s.R  # xk and its command held between samples
            if split:
                greater(t.xt, lift, out=gt)
                if self.n_air:
                    not_equal(gt, air, out=gt)
                if count(gt):
                    self._split(s, t)

    def _split(self, s: _Slot, t: _Slot) -> None:
        """Runs whose tyre crosses the lift-off deflection in this step: the exact one-run split."""
        cross = (t.xt > self.lift) != self.air
        cross &= self.one_sided
        for b in np.flatnonzero(cross):
            if not (np.all(np.abs(s.x[b]) <= DIVERGED_M) and np.all(np.isfinite(t.x[b]))):
                continue  # diverged earlier in the chunk or now (as alone: not split): reported at its end
            inp = np.array([s.w[b], s.u[b], 1.0])
            t.x[b], mode, _ = split_step(self.modes[b], int(self.air[b]), s.x[b].copy(), inp)
            if self.ctrl is not None and not self.ctrl.hold:
                t.cmd[b] = float(self.ctrl.K[b][0] @ t.x[b])  # the next command from the split state
            if mode != self.air[b]:
                self.air[b] = bool(mode)
                self.n_air += 1 if mode else -1
                self.G.M[b, : self.G.r] = self._rows(b, int(mode))

    def _check(self, k0: int, c: int) -> None:
        """Runs whose state after a step of the chunk is non-finite or beyond DIVERGED_M: reported
        at their first such step (as the one-run twin), or listed in :attr:`alone` when that step's
        vector held a non-finite value (see the module docstring), and frozen at zero."""
        X = self.Z[1 : c + 1, :, self.lay.X : self.lay.X + self.n]  # (c, B, n): the state after each step
        if X.max() <= DIVERGED_M and X.min() >= -DIVERGED_M:  # NaN fails both
            return
        bad = ~(np.abs(X) <= DIVERGED_M)
        for b in np.flatnonzero(bad.any(axis=(0, 2))):
            r = int(np.argmax(bad[:, b].any(axis=1)))
            if np.isfinite(self.Z[r, b, : self.lay.cin]).all():
                self.errors[b] = divergence(X[r, b], k0 + r, self.dt, self.states)
            else:  # an inf beside the state in the step's vector: the product's 0 * inf, not the plant's
                self.alone.append(int(b))
            # frozen at zero: the state stays exactly 0 from here on. Its commands too: a delayed
            # chain would read the ones issued before, and 0 * inf (an overflowed one) is NaN
            self.G.M[b] = 0.0
            self.Z[c, b, self.lay.U :] = 0.0
            self.U[:, b] = 0.0
            self.n_air -= int(self.air[b])
            self.one_sided[b] = self.air[b] = False
            if self.ctrl is not None:
                self.ctrl.freeze(b)


class _Outputs:
    """The one-run twin's output columns (:meth:`testbed.sim.linear_twin.LinearTwin.series`) for chunks of a group."""

    def __init__(self, preps: list[Prepared], modes: list[Modes], clip: np.ndarray, lay: _Layout):
        lin0 = preps[0].lin
        self.lay, self.it, self.se = lay, modes[0].it, preps[0].sample_every
        self.isd = lin0.state_index("susp_defl")
        self.imd = lin0.state_index("motor_defl") if "motor_defl" in lin0.states else None
        self.kt = np.array([p.vehicle.kt for p in preps])
        self.static = np.array([md.static for md in modes])
        self.clip = clip  # one-sided tyre: the dynamic tyre load is clipped at minus the static load
        self.all_clip = bool(clip.all())
        self.speed = np.array([float(p.speed) for p in preps])

    def columns(
        self, k0: int, k1: int, Z: np.ndarray, U: np.ndarray, inputs: ChunkInputs, needs
    ) -> dict[str, np.ndarray]:
        """Columns of steps k0..k1-1 as (k1 - k0, B) from the block ``Z`` of the chunk's vectors (row r
        at the start of step k0 + r), the command samples ``U`` (row j + 1: sample j) and the chunk's
        inputs; only the columns in ``needs`` (None: all)."""
        c, lay = k1 - k0, self.lay
        now, after = Z[:c], Z[1 : c + 1]  # the step's vectors; the next step's (the step's outputs)
        tyre_defl = now[:, :, lay.X + self.it]
        out = {"susp_defl": now[:, :, lay.X + self.isd], "tyre_defl": tyre_defl}
        if needs is None:
            out = {"road_height": inputs.h[:c], **out}
            out |= {"distance": inputs.dist[:c], "speed": np.broadcast_to(self.speed, (c, len(self.speed)))}
        tyre = -self.kt * tyre_defl
        clipped = np.maximum(tyre, -self.static)
        out["dynamic_tyre_load"] = clipped if self.all_clip else np.where(self.clip, clipped, tyre)
        if self.imd is not None:
            out["motor_defl"] = now[:, :, lay.X + self.imd]
        out["body_acc"], out["bearing_force"] = after[:, :, lay.acc], after[:, :, lay.bear]
        if needs is None:
            out["u_cmd"] = U[1 + np.arange(k0, k1) // self.se]
        out["u_applied"] = now[:, :, lay.U]
        return out
