"""Many closed-loop runs in one process, stepped in lockstep: the campaign's simulator.

    from testbed.sim.batch import Run, simulate_batch
    runs = [Run(vehicle.replace(ms=ms), road, speed=40 / 3.6, duration=10.0, controller=ctrl,
                actuator=ActuatorSpec(delay=d, fault=lam)) for ms, d, lam in draws]
    results = simulate_batch(runs, plant="linear")            # or plant="physics", threads=2
    results[0].metrics["rms"]["body_acc"], results[0].error    # per run, in the order given

A :class:`Run` holds the arguments of :func:`testbed.sim.simulate` but the plant kind. The runs
are prepared exactly as the one-run path prepares them (:func:`testbed.sim.prepare.prepare`),
grouped by what a lockstep step must share (step, number of steps, controller rate, state order,
sensor, controller structure; physics options for the physics plant), cut into batches of at
most ``batch_size`` and stepped by :mod:`testbed.sim.batch._linear` (array operations over the
batch) or :mod:`testbed.sim.batch._physics` (:class:`mujoco.batch.Batch` on a thread pool).

Guarantees (tests/test_batch.py): the physics plant gives every run bit-for-bit the series of
``simulate(..., plant="physics")``; the linear plant gives it to rounding (the batch fuses the
plant's and the controller's products into one and groups their sums otherwise than the one-run
twin's BLAS calls; measured max relative difference 2e-15 to 1.1e-14 per series). Either way a
run's result does not depend on the batch it is in, on the batch size or on the thread count:
its arithmetic is its own (elementwise, or one BLAS call per run whose arguments do not depend
on the batch), in a fixed order.

Runs with effects the lockstep engines do not implement (component faults:
:mod:`testbed.sim.component_faults`; the motor disturbance: :mod:`testbed.motor_disturbance`;
actuator dynamics: a lag, rate limit or dead zone; sensor faults: :mod:`testbed.sim.sensors`) are
run one at a time through the one-run path (:func:`testbed.sim.single_run.run_prepared`) inside
:func:`simulate_batch`, so their result is that path's, exactly, at the one-run speed; the other
runs of the batch are stepped in lockstep as before.

Errors are per run: a run with bad input (a :class:`testbed.errors.TestbedError` from preparing
it) or one that diverges (:class:`testbed.errors.SimulationDiverged`, with ``time``) gets its
``error`` and no series; the other runs go on.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence

import numpy as np

from controllers.blas import one_blas_thread
from controllers.discrete import resolve_rate
from controllers.law import Controller, passive
from testbed.errors import InputError, TestbedError
from testbed.metrics import series_metrics
from testbed.motor_disturbance import MotorDisturbance
from testbed.plant import LinearPlant, quarter_car
from testbed.road import RoadProfile
from testbed.sim.actuator import ActuatorSpec
from testbed.sim.batch._linear import LinearGroup
from testbed.sim.batch._physics import PhysicsGroup
from testbed.sim.batch._sinks import MetricsSink, SeriesSink
from testbed.sim.component_faults import ComponentFaults
from testbed.sim.physics import PhysicsOptions
from testbed.sim.prepare import PLANTS, Prepared, finish_series, prepare, steps_per_sample
from testbed.sim.sampled_controller import Discrete, discretise
from testbed.sim.sensors import SensorFault
from testbed.sim.single_run import run_prepared
from testbed.vehicle import Vehicle

__all__ = ["Run", "BatchResult", "simulate_batch", "DEFAULT_BATCH_SIZE"]

DEFAULT_BATCH_SIZE = 256


@dataclasses.dataclass(frozen=True, eq=False)
class Run:
    """One draw: the arguments of :func:`testbed.sim.simulate` (same names, units and defaults)
    but ``plant``, which :func:`simulate_batch` takes for the whole batch."""

    vehicle: Vehicle
    road: RoadProfile
    speed: float
    duration: float
    linear_plant: LinearPlant | None = None
    controller: Controller | None = None
    actuator: ActuatorSpec | None = None
    physics: PhysicsOptions | None = None
    controller_rate_hz: float | None = None  # None: a discrete controller's 1/dt, else 1000 Hz
    sensor_noise: Mapping[str, float] | None = None
    seed: int = 0
    start: float = 0.0
    one_sided_tyre: bool = True
    faults: ComponentFaults | None = None
    disturbance: MotorDisturbance | None = None
    sensor_faults: Mapping[str, SensorFault] | None = None

    def options(self) -> dict:
        """The keyword arguments of :func:`testbed.sim.simulate` for this run (without ``plant``)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name not in ("vehicle", "road")}


@dataclasses.dataclass
class BatchResult:
    """What one run gave. ``metrics`` is :func:`testbed.metrics.series_metrics` of its series;
    ``series`` the series itself (only with ``keep_series``); ``error`` why it has neither."""

    index: int
    metrics: dict | None = None
    series: dict[str, np.ndarray] | None = None
    error: TestbedError | None = None

    @property
    def ok(self) -> bool:
        return self.error is None


def simulate_batch(
    runs: Sequence[Run],
    *,
    plant: str = "physics",
    threads: int | None = None,
    keep_series: bool = False,
    batch_size: int = DEFAULT_BATCH_SIZE,
) -> list[BatchResult]:
    """Simulate every run on ``plant`` (``"physics"`` or ``"linear"``); one :class:`BatchResult` per
    run, in the order given.

    Args:
        threads: MuJoCo batch threads (physics only; None: every CPU). The results do not depend on it.
        keep_series: also return each run's time series (the columns of :func:`testbed.sim.simulate`);
            without it a run keeps only its running metrics and its ``body_acc`` column.
        batch_size: most runs stepped in lockstep at once; runs are prepared a batch at a time
            (peak memory at 1 ms steps: about 80 kB per run and simulated second without ``keep_series``,
            230 kB with it; the results themselves: a few kB per run, or 100 kB per simulated second).
    Raises:
        InputError: ``plant``, ``threads`` or ``batch_size`` invalid, or an element of ``runs`` not
            a :class:`Run`. A run's own bad input is its result's ``error``.
    """
    _check_call(runs, plant, threads, batch_size)
    results = [BatchResult(index=i) for i in range(len(runs))]
    # Runs are grouped by a key read off the Run and prepared one batch at a time, so a campaign of
    # 10,000 draws never holds more than batch_size runs' arrays; each batch is then split by the
    # key of its prepared runs (the same, unless the Run's values were not what preparing made of them).
    groups = lockstep_groups(runs, plant)
    cache: dict[tuple[int, float], tuple] = {}
    # BLAS threads only cost here (tiny matrices; MuJoCo's pool does the parallel work): one per call
    with one_blas_thread():
        for members in groups:
            for lo in range(0, len(members), batch_size):
                exact: dict[tuple, list[tuple[int, Prepared]]] = {}
                for i in members[lo : lo + batch_size]:
                    try:
                        prep = prepare(runs[i].vehicle, runs[i].road, plant=plant, **runs[i].options())
                    except TestbedError as exc:
                        results[i].error = exc
                        continue
                    if one_run_only(prep):
                        _run_alone(i, prep, keep_series, results[i])
                        continue
                    exact.setdefault(_group_key(prep), []).append((i, prep))
                for chunk in exact.values():
                    _run_chunk(chunk, plant, threads, keep_series, results, cache)
    return results


def lockstep_groups(runs: Sequence[Run], plant: str) -> list[list[int]]:
    """The indices of ``runs`` in the groups :func:`simulate_batch` prepares together, read off the
    Runs (same step, run length, controller rate, state order, measured outputs, controller kind
    and order; for physics the same options). A run whose inputs cannot be read is a group of its
    own, where preparing it reports why."""
    groups: dict[tuple, list[int]] = {}
    for i, r in enumerate(runs):
        groups.setdefault(_run_key(r, plant, i), []).append(i)
    return list(groups.values())


def one_run_only(p: Prepared) -> bool:
    """Whether a prepared run has effects the lockstep engines do not step (component faults, the
    motor disturbance, actuator dynamics, sensor faults): :func:`simulate_batch` runs it through
    the one-run path."""
    return p.effects or p.chain.dynamics is not None or p.sensors is not None


def _run_alone(i: int, prep: Prepared, keep_series: bool, result: BatchResult) -> None:
    """Run ``prep`` through the one-run path; its result (or its divergence) into ``result``."""
    try:
        series = run_prepared(prep)
    except TestbedError as exc:  # SimulationDiverged, as the lockstep engines report it
        result.error = exc
        return
    result.metrics = series_metrics(series, prep.vehicle)
    result.series = series if keep_series else None


def _check_call(runs, plant: str, threads, batch_size) -> None:
    if plant not in PLANTS:
        raise InputError(f"unknown plant {plant!r}; accepted: {', '.join(PLANTS)}", "plant")
    if threads is not None and (isinstance(threads, bool) or not isinstance(threads, int) or threads < 1):
        raise InputError(f"threads must be a positive integer or None (every CPU), got {threads!r}", "threads")
    if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1:
        raise InputError(f"batch_size must be a positive integer, got {batch_size!r}", "batch_size")
    for i, r in enumerate(runs):
        if not isinstance(r, Run):
            raise InputError(f"runs[{i}] must be a testbed.sim.batch.Run, got {type(r).__name__}", "runs")
        for field, kind, optional in _RUN_TYPES:
            value = getattr(r, field)
            if not (isinstance(value, kind) or (optional and value is None)):
                raise InputError(
                    f"runs[{i}].{field} must be a {kind.__name__}{' or None' if optional else ''}, "
                    f"got {type(value).__name__}",
                    f"runs.{field}",
                )


# Run fields whose type a run's preparation takes for granted: (field, type, None accepted)
_RUN_TYPES = (
    ("vehicle", Vehicle, False),
    ("road", RoadProfile, False),
    ("linear_plant", LinearPlant, True),
    ("controller", Controller, True),
    ("actuator", ActuatorSpec, True),
    ("physics", PhysicsOptions, True),
    ("faults", ComponentFaults, True),
    ("disturbance", MotorDisturbance, True),
)


def _group_key(p: Prepared) -> tuple:
    """What the runs stepped together must share."""
    return _key(p.dt, p.steps, p.sample_every, p.lin, p.controller, p.options if p.plant == "physics" else None)


def _key(dt: float, steps: int, sample_every: int, lin: LinearPlant, c: Controller, options) -> tuple:
    uses_delay = c.kind == "output_feedback" and bool(np.any(c.Akd != 0))
    sensor = lin.Cy if c.kind == "output_feedback" else np.eye(lin.n)
    return (dt, steps, sample_every, lin.states, sensor.tobytes(), c.kind, c.order, uses_delay, options)


def _run_key(r: Run, plant: str, i: int) -> tuple:
    """:func:`_group_key` of the run as it will be prepared, read off the Run without evaluating it
    (a run whose inputs it cannot read gets a group of its own, where preparing it reports why)."""
    try:
        opts = r.physics or PhysicsOptions()
        dt = float(opts.dt)
        lin = r.linear_plant if r.linear_plant is not None else quarter_car(r.vehicle)
        ctrl = r.controller if r.controller is not None else passive(lin.states)
        rate = resolve_rate(ctrl, r.controller_rate_hz)  # None: the controller's own or the default rate
        steps, sample_every = int(round(r.duration / dt)), steps_per_sample(rate, dt, ctrl)
        return _key(dt, steps, sample_every, lin, ctrl, opts if plant == "physics" else None)
    except Exception:  # noqa: BLE001 (any unreadable input: prepare() names it)
        return ("unread", i)


def _discrete(p: Prepared, cache: dict) -> Discrete | None:
    """The controller's discretisation, computed once per controller and period."""
    if p.controller.kind != "output_feedback":
        return None
    key = (id(p.controller), p.sample_every * p.dt)
    if key not in cache:
        cache[key] = (p.controller, discretise(p.controller, p.sample_every * p.dt))
    return cache[key][1]


def _run_chunk(chunk, plant: str, threads, keep_series: bool, results: list[BatchResult], cache: dict) -> None:
    preps = [p for _, p in chunk]
    discrete = [_discrete(p, cache) for p in preps]
    steps = preps[0].steps
    sink = SeriesSink(len(preps), steps) if keep_series else MetricsSink(len(preps), steps)
    if not keep_series:
        sink.bind_static(np.array([p.vehicle.static_tyre_load() for p in preps]))
    alone: list[int] = []  # runs only the one-run path steps exactly (LinearGroup.alone)
    if plant == "linear":
        group = LinearGroup(preps, discrete)
        errors, alone = group.run(sink), group.alone
    else:
        errors = PhysicsGroup(preps, discrete, threads).run(sink)
    for r, ((i, prep), error) in enumerate(zip(chunk, errors)):
        if r in alone:
            _run_alone(i, prep, keep_series, results[i])
        elif error is not None:
            results[i].error = error
        elif keep_series:
            cols = sink.columns(r)
            u_cmd, u_applied = cols.pop("u_cmd"), cols.pop("u_applied")
            results[i].series = finish_series(prep, cols, u_cmd, u_applied)
            results[i].metrics = series_metrics(results[i].series, prep.vehicle)
        else:
            results[i].metrics = sink.metrics(r, prep)
