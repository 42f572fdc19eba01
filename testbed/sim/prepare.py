"""Everything a closed-loop run needs before its first step, checked, in one record.

:func:`prepare` validates a run's inputs and evaluates them on the physics step grid: the
road under the wheel, the actuator chain, the sensor matrix, the controller's sample
delays and the seeded sensor noise. The one-run loop (:func:`testbed.sim.simulate`) and the
batch (:func:`testbed.sim.simulate_batch`) both start from a :class:`Prepared`, so a run in
a batch sees exactly the numbers it would see alone. :func:`finish_series` turns a plant's
recorded columns into the :mod:`testbed.metrics` time series the same way for both.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping

import numpy as np

from controllers.discrete import resolve_rate, sample_steps
from controllers.law import Controller, passive
from mjcf.builder import HField
from testbed.errors import InputError
from testbed.motor_disturbance import MotorDisturbance
from testbed.plant import LinearPlant, plant_matrices, quarter_car
from testbed.road import RoadProfile
from testbed.sim.actuator import ActuatorChain, ActuatorSpec, build_chain
from testbed.sim.component_faults import ComponentFaults
from testbed.sim.physics import PhysicsOptions, wheel_envelope
from testbed.sim.sensors import SensorFault, SensorModel, build_sensors
from testbed.vehicle import Vehicle

PLANTS = ("physics", "linear")


@dataclasses.dataclass(frozen=True, eq=False)
class Prepared:
    """One run, checked and evaluated on the step grid ``t_k = k dt`` (SI).

    ``road_h``, ``distance`` and ``t`` have ``steps + 1`` values (k = 0..steps; ``t`` and
    ``distance`` are read-only, shared by the runs on the same grid at the same speed): ``road_h`` is
    the height under the wheel that the plant is driven with (the linear twin: the profile, or
    the rigid-wheel envelope with a tyre radius; the physics plant: the heightfield's own
    surface of ``hfield``). ``sensor`` (m, n) maps the plant's deviation state to what the
    controller measures (Cy, or the identity for state feedback). ``noise`` (samples, m) is
    added to the measurement at each controller sample (None: none); ``acc_noise`` (m/s^2) is
    the accelerometer's, added to the recorded ``body_acc`` only. ``phases``: the car in force from
    each step on, ``((0, vehicle), (k_onset, degraded car), ...)`` (:mod:`testbed.sim.component_faults`;
    ``((0, vehicle),)`` without faults). ``motor_force`` (steps,): the motor disturbance held over
    each step, N (:mod:`testbed.motor_disturbance`; None: none). ``sensors``: the sensor faults
    (:mod:`testbed.sim.sensors`; None: none), which then also apply ``noise``.
    """

    vehicle: Vehicle
    lin: LinearPlant
    controller: Controller
    plant: str
    options: PhysicsOptions
    dt: float
    steps: int
    sample_every: int
    sensor: np.ndarray
    meas_names: tuple[str, ...]
    chain: ActuatorChain
    noise: np.ndarray | None
    acc_noise: float
    seed: int
    t: np.ndarray
    distance: np.ndarray
    road_h: np.ndarray
    speed: float
    start: float
    hfield: HField | None
    one_sided: bool
    phases: tuple = ()
    motor_force: np.ndarray | None = None
    sensors: SensorModel | None = None

    @property
    def samples(self) -> int:
        """Number of controller samples."""
        return (self.steps + self.sample_every - 1) // self.sample_every

    @property
    def sample_delays(self) -> np.ndarray:
        """d(t_j) at the controller samples, s (the delayed controller state reads it)."""
        return self.chain.delay[:: self.sample_every]

    @property
    def effects(self) -> bool:
        """Whether a component fault or the motor disturbance acts in this run."""
        return self.motor_force is not None or any(car is not self.vehicle for _, car in self.phases)

    @property
    def dva(self) -> bool:
        return bool(self.lin.options["dva"])

    @property
    def bearing_du(self) -> float:
        """Coefficient of u in z2 row 3 (:data:`testbed.plant.BEARING_CHOICES`)."""
        return float(self.lin.D2[2, 0])


def prepare(
    vehicle: Vehicle,
    road: RoadProfile,
    *,
    speed: float,
    duration: float,
    linear_plant: LinearPlant | None = None,
    controller: Controller | None = None,
    actuator: ActuatorSpec | None = None,
    plant: str = "physics",
    physics: PhysicsOptions | None = None,
    controller_rate_hz: float | None = None,
    sensor_noise: Mapping[str, float] | None = None,
    seed: int = 0,
    start: float = 0.0,
    one_sided_tyre: bool = True,
    faults: ComponentFaults | None = None,
    disturbance: MotorDisturbance | None = None,
    sensor_faults: Mapping[str, SensorFault] | None = None,
) -> Prepared:
    """Check one run's inputs (arguments of :func:`testbed.sim.simulate`) and evaluate them.

    Raises:
        TestbedError: a bad option (the field named), a physics step or hfield spacing too
            coarse for the tyre model, a controller for other states or sensors, a road too short,
            a bad sensor fault (:func:`testbed.sim.sensors.build_sensors`).
    """
    if plant not in PLANTS:
        raise InputError(f"unknown plant {plant!r}; accepted: {', '.join(PLANTS)}", "plant")
    lin = quarter_car(vehicle) if linear_plant is None else _checked_plant(linear_plant, vehicle)
    dva = bool(lin.options["dva"])
    opts = physics or PhysicsOptions()
    opts.validate(vehicle if plant == "physics" else None, dva)
    dt = float(opts.dt)
    steps = _step_count(speed, duration, dt, controller_rate_hz)
    ctrl, sensor, meas_names = _controller_and_sensor(controller, lin)
    sample_every = sample_steps(resolve_rate(ctrl, controller_rate_hz), dt, ctrl)
    chain = build_chain(actuator or ActuatorSpec(), dt, steps, sample_every, vehicle.limits.umax)
    samples = (steps + sample_every - 1) // sample_every
    noise, acc_noise = _noise(sensor_noise, meas_names, samples, seed)
    sensors = build_sensors(sensor_faults, meas_names, lin.y_names, sample_every * dt, samples, duration, seed, noise)
    t, distance, xg, hfield = _road_under_wheel(road, opts, plant, speed, dt, steps, start)
    return Prepared(
        vehicle=vehicle,
        lin=lin,
        controller=ctrl,
        plant=plant,
        options=opts,
        dt=dt,
        steps=steps,
        sample_every=sample_every,
        sensor=np.asarray(sensor, dtype=float),
        meas_names=tuple(meas_names),
        chain=chain,
        noise=noise,
        acc_noise=acc_noise,
        seed=seed,
        t=t,
        distance=distance,
        road_h=np.ascontiguousarray(xg, dtype=float),
        speed=speed,
        start=start,
        hfield=hfield,
        one_sided=bool(one_sided_tyre),
        sensors=sensors,
        **_effects(faults, disturbance, vehicle, opts, plant, dva, speed, duration, t[:-1]),
    )


def _step_count(speed, duration, dt: float, controller_rate_hz) -> int:
    """Physics steps of the run; InputError for a speed, duration or rate that is not a positive
    number, or a duration shorter than two steps (a time series of one sample has no sample
    interval: :func:`testbed.metrics.series_metrics` could not read it)."""
    _positive(speed=(speed, "m/s"), duration=(duration, "s"))
    if controller_rate_hz is not None:
        _positive(controller_rate_hz=(controller_rate_hz, "Hz"))
    steps = int(round(duration / dt))
    if steps < 2:
        raise InputError(
            f"duration {duration} s is shorter than two physics steps of {dt} s (a run needs two samples)", "duration"
        )
    return steps


def _effects(faults, disturbance, vehicle, opts, plant, dva, speed, duration, t):
    """``{"phases", "motor_force"}`` of :class:`Prepared` (the car per step range, the motor force on the
    step grid or None), checked (InputError naming the key)."""
    phases = ((0, vehicle),)
    if faults is not None:
        if not isinstance(faults, ComponentFaults):
            raise InputError("faults must be a testbed.sim.component_faults.ComponentFaults", "faults")
        faults.validate(duration, dva)
        phases = tuple(faults.phases(vehicle, opts.dt, t.size))
        if plant == "physics":
            for _, car in phases[1:]:
                opts.validate(car, dva)
    if disturbance is None:
        return {"phases": phases, "motor_force": None}
    if not isinstance(disturbance, MotorDisturbance):
        raise InputError("disturbance must be a testbed.motor_disturbance.MotorDisturbance", "disturbance")
    disturbance.validate(duration, speed, opts.dt)
    return {"phases": phases, "motor_force": np.ascontiguousarray(disturbance.force(t, speed))}


def _road_under_wheel(road: RoadProfile, opts: PhysicsOptions, plant: str, speed, dt, steps, start):
    """(t, distance, road height under the wheel, hfield or None) at t_k, k = 0..steps: the
    physics plant's from its hfield's own surface, the twin's from the profile (or the envelope
    of a wheel of ``opts.wheel_radius``), as :meth:`testbed.road.RoadProfile.at_speed` samples it."""
    n = road.reach(speed, dt, steps * dt, start)  # refuses a road too short
    t = _times(n, dt)
    distance = _distances(n, dt, speed, start)
    hfield = None
    if plant != "linear":
        hfield, xg = physics_road(road, opts, distance)
    elif opts.wheel_radius:
        xg = wheel_envelope(road.s, road.h, distance, opts.wheel_radius)
    else:
        xg = road.height(distance)
    return t, distance, xg, hfield


@functools.lru_cache(maxsize=8)
def _times(steps: int, dt: float) -> np.ndarray:
    """``t_k = k dt``, k = 0..steps, read-only: the runs of a campaign share it."""
    t = np.arange(steps + 1) * dt
    t.flags.writeable = False
    return t


@functools.lru_cache(maxsize=8)
def _distances(steps: int, dt: float, speed: float, start: float) -> np.ndarray:
    """``start + speed t_k``, k = 0..steps, read-only: shared by the runs at one speed from one start."""
    distance = start + speed * _times(steps, dt)
    distance.flags.writeable = False
    return distance


def steps_per_sample(rate_hz: float, dt: float, controller: Controller | None = None) -> int:
    """Physics steps per controller sample; InputError unless ``1/rate_hz`` is a whole number of
    ``dt`` (:func:`controllers.discrete.sample_steps`)."""
    return sample_steps(rate_hz, dt, controller)


def physics_road(road: RoadProfile, opts: PhysicsOptions, distance: np.ndarray) -> tuple[HField, np.ndarray]:
    """The heightfield laid for a physics run over ``distance`` and the height under the wheel on it.

    The hfield spans the run plus a margin of 1 m (and the wheel radius); the height is its own
    surface as MuJoCo holds it (float32), or the rigid-wheel envelope of that surface for the
    force tyre with a tyre radius (it drives that tyre) and for the rolling tyre (its rim rides
    the surface by engine contact; the envelope is only the road its tyre deflection is measured
    from, as in the twin).
    """
    radius = opts.wheel_radius
    margin = 1.0 + (radius or 0.0)
    hf = HField.from_profile(road, distance[0] - margin, distance[-1] + margin, opts.hfield_spacing)
    surf = hf.surface()
    if radius and opts.tyre in ("force", "rolling"):
        return hf, wheel_envelope(surf.s, surf.h, distance, radius)
    return hf, surf.height(distance)


def finish_series(
    prep: Prepared,
    columns: Mapping[str, np.ndarray],
    u_cmd: np.ndarray,
    u_applied: np.ndarray,
    held: np.ndarray | None = None,
    delivered: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """The run's time series: the plant's recorded ``columns`` with ``t``, ``u_cmd``, ``u_applied``,
    and the accelerometer noise (its own stream, seeded ``[seed, 1]``) added to ``body_acc``.

    ``held`` (actuator dynamics): the force that drove the plant over each step (its mean), when
    ``u_applied`` is the force at t_k; the plants' columns were computed with ``held``, so the
    direct feedthrough of u into ``body_acc`` (D1) and ``bearing_force`` (D2 row 3) is moved to the
    force at t_k. ``delivered`` (samples, r): what the controller received on the faulted sensor
    channels (``prep.sensors.names``), added as ``measured_<channel>`` held between samples.
    """
    out = {"t": prep.t[:-1].copy(), **columns, "u_cmd": u_cmd, "u_applied": u_applied}
    if held is not None:
        du = u_applied - held
        out["body_acc"] = out["body_acc"] + float(prep.lin.D1[0, 0]) * du
        out["bearing_force"] = out["bearing_force"] + prep.bearing_du * du
    if delivered is not None:
        j = np.arange(prep.steps) // prep.sample_every
        for r, name in enumerate(prep.sensors.names):
            out[f"measured_{name}"] = delivered[j, r]
    if prep.acc_noise:
        noise = np.random.default_rng([prep.seed, 1]).standard_normal(prep.steps)
        out["body_acc"] = out["body_acc"] + prep.acc_noise * noise
    return out


def _checked_plant(lin: LinearPlant, vehicle: Vehicle) -> LinearPlant:
    """``lin`` if it is :func:`testbed.plant.quarter_car` of ``vehicle``; else InputError."""
    opts = getattr(lin, "options", None)
    if not isinstance(lin, LinearPlant) or not isinstance(opts, dict) or set(opts) != {"dva", "measured", "bearing"}:
        raise InputError(
            "linear_plant must be a LinearPlant built by testbed.plant.quarter_car(vehicle, dva=, measured=, bearing=)",
            "linear_plant",
        )
    for key, want in plant_matrices(vehicle, **opts).items():
        have = np.asarray(getattr(lin, key))
        if have.shape != want.shape or not bool((have == want).all()):  # np.array_equal, without its overhead
            raise InputError(
                f"linear_plant was not built for this vehicle ({vehicle.name}): its {key} differs from "
                f"quarter_car(vehicle, {', '.join(f'{k}={v!r}' for k, v in opts.items())})",
                "linear_plant",
            )
    return lin


def _controller_and_sensor(controller: Controller | None, lin: LinearPlant):
    ctrl = controller if controller is not None else passive(lin.states)
    ctrl.check_plant(lin.states)
    if ctrl.kind == "output_feedback":
        if ctrl.Cy.shape != lin.Cy.shape or not np.array_equal(ctrl.Cy, lin.Cy):
            raise InputError(
                f"controller {ctrl.name!r} measures Cy = {ctrl.Cy.tolist()}, but the sensors "
                f"give {list(lin.y_names)} (measured={lin.options['measured']!r})",
                "controller.Cy",
            )
        return ctrl, lin.Cy, lin.y_names
    return ctrl, np.eye(lin.n), lin.states


def _positive(**values) -> None:
    """InputError naming the first of ``name=(value, unit)`` that is not a positive finite number."""
    for field, (value, unit) in values.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value < math.inf:
            raise InputError(f"{field} must be a positive number in {unit}, got {value!r}", field)


def _noise(sensor_noise, names, samples, seed) -> tuple[np.ndarray | None, float]:
    """(measurement noise (samples, m) or None, accelerometer standard deviation) of ``sensor_noise``."""
    spec = dict(sensor_noise or {})
    acc_noise = spec.pop("body_acc", 0.0)
    if isinstance(acc_noise, bool) or not (isinstance(acc_noise, (int, float)) and 0 <= acc_noise < math.inf):
        raise InputError("sensor_noise['body_acc'] must be a standard deviation >= 0 in m/s^2", "sensor_noise")
    return _measurement_noise(spec, names, samples, seed), float(acc_noise)


def _measurement_noise(spec, names, samples, seed):
    if not spec:
        return None
    unknown = sorted(set(spec) - set(names))
    if unknown:
        raise InputError(
            f"sensor_noise for {unknown[0]!r}, which the controller does not measure; "
            f"accepted: {', '.join(names)}, body_acc",
            "sensor_noise",
        )
    std = np.array([float(spec.get(n, 0.0)) for n in names])
    if np.any(~np.isfinite(std)) or np.any(std < 0):
        raise InputError("sensor_noise standard deviations must be >= 0 and finite", "sensor_noise")
    return np.random.default_rng(seed).standard_normal((samples, len(names))) * std
