"""The linear twin: the linear plant (testbed.plant.quarter_car) stepped exactly, same contract as MuJoCo.

Per physics step ``[t_k, t_k+1)`` the road velocity ``w_k = (h_k+1 - h_k)/dt`` (so the road
height is linear within the step, the physics tyre's first-order hold) and the actuator
force ``u_k`` are held; the state advances by the exact zero-order-hold matrix exponential
of ``x' = A x + B1 w + B2 u``.

One-sided tyre (``one_sided=True``, the physics tyre's behaviour): the tyre force is
clipped at zero, so the dynamic tyre load ``-kt (xu - xg)`` never goes below minus the
static load. The plant is then piecewise affine: in the air the wheel row loses its kt term
and gains ``-static / m_wheel``. A step during which the wheel leaves or meets the road is
split at the crossing (found by Brent's method on the exact solution, to 1e-13 s) and each
part is integrated exactly in its own mode; a touch-and-go shorter than one step is missed.

Component faults (``phases``, :mod:`testbed.sim.component_faults`): from each onset step on the twin
steps the exact ZOH of the degraded car's plant, in the healthy car's coordinates (deflections from
the healthy equilibrium): the degraded equilibrium's offset ``s`` enters as the constant input
``-A s`` and the lift-off deflection stays the healthy ``static / kt`` (the tyre's free length does
not change). The motor disturbance (``motor_force``, N per step, held) is a fourth input on the
motor's velocity row (the wheel's for the IWM-EV).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.linalg
import scipy.optimize

from testbed.errors import SimulationDiverged
from testbed.plant import LinearPlant, quarter_car
from testbed.sim.component_faults import equilibrium_offset
from testbed.vehicle import Vehicle

DIVERGED_M = 1e3  # m; same limit as the physics plant


@dataclasses.dataclass(frozen=True)
class Modes:
    """The twin's two affine modes for one car, inputs ``[w, u, 1]``.

    ``modes[0]`` in contact, ``modes[1]`` in the air: ``(A, B)`` continuous, and ``disc[i]`` their
    exact ZOH ``(Ad, Bd)`` over ``dt`` (each computed on first use: :meth:`zoh_of`). In the air the
    wheel row loses its kt term and gains ``-static / m_wheel`` (the constant input). ``lift``: the
    tyre deflection at which the tyre force reaches zero (``static / kt``, m); ``it``: the
    ``tyre_defl`` state index.
    """

    modes: tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]
    dt: float
    lift: float
    static: float
    it: int
    offset: np.ndarray | None = None  # the car's equilibrium in the healthy car's coordinates (None: 0)
    _zoh: dict = dataclasses.field(default_factory=dict, compare=False, repr=False)

    def zoh_of(self, mode: int) -> tuple[np.ndarray, np.ndarray]:
        """``(Ad, Bd)`` of mode 0 (contact) or 1 (air) over ``dt``."""
        if mode not in self._zoh:
            self._zoh[mode] = zoh(*self.modes[mode], self.dt)
        return self._zoh[mode]

    @property
    def disc(self) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
        return self.zoh_of(0), self.zoh_of(1)

    @staticmethod
    def of(
        vehicle: Vehicle, plant: LinearPlant, dt: float, healthy: Vehicle | None = None, motor_input: bool = False
    ) -> Modes:
        """The modes of ``vehicle`` (``plant`` its quarter_car), in the coordinates of ``healthy``'s
        equilibrium (None: its own); ``motor_input`` appends the motor-force input column."""
        n = plant.n
        it = plant.state_index("tyre_defl")
        iv = plant.state_index("wheel_vel")
        static = vehicle.static_tyre_load()
        m_wheel = -1.0 / plant.B2[iv, 0]  # the wheel row's mass (mu, or mu + md without DVA)
        A_air = plant.A.copy()
        A_air[iv, it] = 0.0
        c_air = np.zeros((n, 1))
        c_air[iv, 0] = -static / m_wheel
        c_contact = np.zeros((n, 1))
        offset = None
        if healthy is not None and healthy is not vehicle:
            offset = equilibrium_offset(plant.states, healthy, vehicle)
            c_contact, c_air = c_contact - (plant.A @ offset)[:, None], c_air - (A_air @ offset)[:, None]
        # Inputs [w, u, 1] (and the motor force); the constant column is zero in contact on the own car.
        cols = [plant.B1, plant.B2]
        extra = [_motor_column(vehicle, plant)] if motor_input else []
        modes = (
            (plant.A, np.hstack([*cols, c_contact, *extra])),
            (A_air, np.hstack([*cols, c_air, *extra])),
        )
        ref = healthy if healthy is not None else vehicle
        return Modes(modes=modes, dt=dt, lift=static / ref.kt, static=static, it=it, offset=offset)


def _motor_column(vehicle: Vehicle, plant: LinearPlant) -> np.ndarray:
    """The input column of a vertical force on the motor (N): 1/md on the motor's velocity row, or
    1/(mu + md) on the wheel's for the IWM-EV (the motor rigid on the wheel)."""
    col = np.zeros((plant.n, 1))
    if "motor_vel" in plant.states:
        col[plant.state_index("motor_vel"), 0] = 1.0 / vehicle.md
    else:
        iv = plant.state_index("wheel_vel")
        col[iv, 0] = -plant.B2[iv, 0]
    return col


def zoh(A: np.ndarray, B: np.ndarray, tau: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order hold of ``x' = A x + B v`` over ``tau``: ``(Ad, Bd)``."""
    n, m = A.shape[0], B.shape[1]
    blk = np.zeros((n + m, n + m))
    blk[:n, :n], blk[:n, n:] = A, B
    e = scipy.linalg.expm(blk * tau)
    return e[:n, :n].copy(), e[:n, n:].copy()


def split_step(modes: Modes, mode: int, x: np.ndarray, inp: np.ndarray) -> tuple[np.ndarray, int, int]:
    """Integrate one step from ``x`` across a lift-off/touch-down, switching mode at each crossing.

    Returns ``(x at the end of the step, mode there, number of crossings)``; a crossing is found
    by Brent's method on the exact solution, to 1e-13 s.
    """
    tau_left, it, lift, crossings = modes.dt, modes.it, modes.lift, 0
    for _ in range(4):  # at most a few switches within one step
        A, B = modes.modes[mode]

        def gap(tau, A=A, B=B):
            Ad, Bd = zoh(A, B, tau)
            return (Ad @ x + Bd @ inp)[it] - lift  # noqa: B023 (this step's x and inp, used at once)

        end = gap(tau_left)
        if (end > 0) == (mode == 1):
            Ad, Bd = zoh(A, B, tau_left)
            return Ad @ x + Bd @ inp, mode, crossings
        tau = scipy.optimize.brentq(gap, 0.0, tau_left, xtol=1e-13)
        Ad, Bd = zoh(A, B, tau)
        x = Ad @ x + Bd @ inp
        x[it] = lift
        tau_left -= tau
        mode = 1 - mode
        crossings += 1
        if tau_left <= 1e-13:
            return x, mode, crossings
    Ad, Bd = zoh(*modes.modes[mode], tau_left)
    return Ad @ x + Bd @ inp, mode, crossings


def divergence(x: np.ndarray, k: int, dt: float, states: tuple[str, ...]) -> SimulationDiverged:
    """The error of a state ``x`` after step ``k`` that is non-finite or beyond :data:`DIVERGED_M`."""
    bad = int(np.argmax(~np.isfinite(x) | (np.abs(x) > DIVERGED_M)))
    return SimulationDiverged(
        f"the linear simulation diverged at t = {(k + 1) * dt:.6g} s: {states[bad]} = {float(x[bad]):.6g}",
        time=(k + 1) * dt,
    )


class LinearTwin:
    """The linear plant of one run (see the module docstring).

    Args:
        road_h: road height under the wheel at t_k, k = 0..steps, m.
        distance: wheel position along the road at t_k, m.
        phases: ``((first step, car), ...)`` of a run with component faults (None: ``vehicle`` throughout).
        motor_force: the motor disturbance per step (steps,), N, held (None: none).
    """

    def __init__(
        self,
        vehicle: Vehicle,
        plant: LinearPlant,
        dt: float,
        road_h: np.ndarray,
        distance: np.ndarray,
        speed: float,
        one_sided: bool = True,
        phases=None,
        motor_force: np.ndarray | None = None,
    ):
        self.vehicle, self.plant, self.dt = vehicle, plant, dt
        self.states = plant.states
        self.steps = road_h.size - 1
        self.one_sided = one_sided
        self._h = np.asarray(road_h, dtype=float)
        self._w = np.diff(self._h) / dt
        self._distance, self._speed = distance, speed
        self._force = None if motor_force is None else np.asarray(motor_force, dtype=float).tolist()
        self._phases = self._phase_modes(phases or ((0, vehicle),))
        self.modes = self._phases[0][1]
        self._it, self._lift, self.static = self.modes.it, self.modes.lift, self.modes.static
        self._disc = self.modes.disc
        self._switch = {k: i for i, (k, _, _, _) in enumerate(self._phases) if k > 0}
        self.x_log = np.zeros((self.steps, plant.n))
        self.u_log = np.zeros(self.steps)
        self.reset()

    def _phase_modes(self, phases) -> list[tuple[int, Modes, LinearPlant, Vehicle]]:
        """``(first step, modes, plant, car)`` per phase: the nominal plant's own modes for the healthy car."""
        out, motor = [], self._force is not None
        for k, car in phases:
            plant = self.plant if car is self.vehicle else quarter_car(car, **self.plant.options)
            healthy = None if car is self.vehicle else self.vehicle
            out.append((int(k), Modes.of(car, plant, self.dt, healthy, motor), plant, car))
        return out

    def reset(self) -> None:
        self.x = np.zeros(self.plant.n)
        self.mode = 0  # 0 contact, 1 air
        self.crossings = 0

    def bind_sensor(self, sensor: np.ndarray) -> None:
        self._sensor = sensor

    def measure(self, k: int) -> np.ndarray:
        return self._sensor.dot(self.x)

    def step(self, k: int, u: float) -> None:
        if k in self._switch:
            self.modes = self._phases[self._switch[k]][1]
            self._disc = self.modes.disc
        x = self.x
        self.x_log[k] = x
        self.u_log[k] = u
        inp = np.array([self._w[k], u, 1.0] if self._force is None else [self._w[k], u, 1.0, self._force[k]])
        Ad, Bd = self._disc[self.mode]
        nxt = Ad.dot(x) + Bd.dot(inp)
        if self.one_sided and (nxt[self._it] > self._lift) != (self.mode == 1) and np.all(np.isfinite(nxt)):
            # (a non-finite step, from an overflowed force, has no crossing to find: reported below)
            nxt, self.mode, crossed = split_step(self.modes, self.mode, x, inp)
            self.crossings += crossed
        if not np.all(np.isfinite(nxt)) or np.max(np.abs(nxt)) > DIVERGED_M:
            raise divergence(nxt, k, self.dt, self.states)
        self.x = nxt

    def series(self) -> dict[str, np.ndarray]:
        p, X = self.plant, self.x_log
        h = self._h[:-1]
        if len(self._phases) == 1 and self._phases[0][3] is self.vehicle:
            forces = self._forces(X, self.u_log, p, self.vehicle.kt, None)
        else:
            parts = []
            ends = [k for k, *_ in self._phases[1:]] + [self.steps]
            for (k0, modes, plant, car), k1 in zip(self._phases, ends):
                parts.append(self._forces(X[k0:k1], self.u_log[k0:k1], plant, car.kt, modes.offset))
            forces = {name: np.concatenate([part[name] for part in parts]) for name in parts[0]}
        if self._force is not None and "motor_vel" not in p.states:  # IWM-EV: the force is on the wheel
            forces["bearing_force"] = forces["bearing_force"] + np.asarray(self._force)
        out = {
            "road_height": h.copy(),
            "susp_defl": X[:, p.state_index("susp_defl")].copy(),
            "tyre_defl": X[:, self._it].copy(),
            "distance": self._distance[:-1].copy(),
            "speed": np.full(self.steps, float(self._speed)),
            "dynamic_tyre_load": forces["dynamic_tyre_load"],
        }
        if "motor_defl" in p.states:
            out["motor_defl"] = X[:, p.state_index("motor_defl")].copy()
        out["body_acc"] = forces["body_acc"]
        out["bearing_force"] = forces["bearing_force"]
        return out

    def _forces(self, X: np.ndarray, u: np.ndarray, p: LinearPlant, kt: float, offset) -> dict[str, np.ndarray]:
        """The force outputs of rows ``X`` on the car of plant ``p`` (``offset``: its equilibrium in the
        healthy car's coordinates, None: 0): forces minus their static values."""
        Xc = X if offset is None else X - offset
        tyre = -kt * Xc[:, self._it]
        return {
            "dynamic_tyre_load": np.maximum(tyre, -self.static) if self.one_sided else tyre,
            "body_acc": Xc @ p.C1[0] + p.D1[0, 0] * u,
            "bearing_force": Xc @ p.C2[2] + p.D2[2, 0] * u,
        }
