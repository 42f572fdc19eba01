"""simulate_batch(): equal to the one-run path, independent of the batch, errors per run."""

import dataclasses

import numpy as np
import pytest
from _controllers import lqg, state_feedback

from controllers.law import Controller
from mjcf.builder import compile_model
from testbed.errors import InputError, SimulationDiverged
from testbed.metrics import series_metrics
from testbed.plant import quarter_car
from testbed.road import Bump, ISORoad
from testbed.sim import ActuatorSpec, PhysicsOptions, simulate
from testbed.sim.batch import Run, lockstep_groups, simulate_batch
from testbed.sim.batch._inputs import ChunkInputs
from testbed.sim.batch._linear import _Product
from testbed.sim.batch._physics import PhysicsGroup
from testbed.sim.batch._sinks import _peak, _peak_of_squares, _sum_of_squares
from testbed.sim.prepare import prepare

BUMP = Bump(start=0.5).profile(30.0)
ISO = ISORoad("B", seed=5).profile(60.0)
# fields of a compiled model that follow the road or the drawing, not the car: the force tyre
# without constraints never collides, so they do not enter the dynamics
ROAD_GEOMETRY = {
    "bvh_aabb",
    "cam_poscom0",
    "cam_pos0",
    "geom_aabb",
    "geom_pos",
    "geom_rbound",
    "geom_size",
    "key_act",
    "key_qpos",
    "key_qvel",
    "light_pos",
    "light_pos0",
    "light_poscom0",
}


def mixed_runs(vehicle, delayed=False, n=6, duration=0.8):
    """Runs that lift off, saturate, have constant and varying delays and faults with onsets,
    on bump and ISO roads, with their own ms and kt (and noise on one)."""
    actuators = [
        ActuatorSpec(),
        ActuatorSpec(delay=3e-3, fault=0.5, fault_onset=0.2),
        ActuatorSpec.varying_delay(5e-3, 0.3, fault=0.4),
        ActuatorSpec(delay=2.5e-3, umax=300.0),
        ActuatorSpec(fault=0.7, fault_onset=0.05),
        ActuatorSpec(delay=1e-3, umax=500.0),
    ]
    runs = []
    for i in range(n):
        car = vehicle.replace(ms=300.0 + 30 * i, kt=2.0e5 + 2e4 * i)
        lin = quarter_car(car)
        ctrl = None if i == 0 else lqg(lin, delayed_fraction=0.5 if delayed else 0.0)
        on_bump = i % 2 == 0
        runs.append(
            Run(
                car,
                BUMP if on_bump else ISO,
                speed=(25 if on_bump else 60) / 3.6,
                duration=duration,
                linear_plant=lin,
                controller=ctrl,
                actuator=actuators[i % len(actuators)],
                seed=i,
                sensor_noise={"susp_defl": 1e-4, "body_acc": 0.05} if i == 3 else None,
            )
        )
    return runs


def single(run, plant):
    return simulate(run.vehicle, run.road, plant=plant, **run.options())


def rel_diff(a, b):
    """Largest |a - b| relative to the largest |b|, per series, over every column."""
    assert set(a) == set(b)
    return max(float(np.max(np.abs(a[k] - b[k])) / (np.max(np.abs(b[k])) or 1.0)) for k in b)


def test_the_mixed_batch_exercises_lift_off_saturation_delays_and_onsets(vehicle):
    runs = mixed_runs(vehicle)
    res = simulate_batch(runs, plant="linear", keep_series=True)
    lifted = [
        r.series["dynamic_tyre_load"].min() <= -run.vehicle.static_tyre_load() * (1 - 1e-9) for r, run in zip(res, runs)
    ]
    saturated = [
        run.actuator.umax is not None and np.max(np.abs(r.series["u_applied"])) == run.actuator.umax
        for r, run in zip(res, runs)
    ]
    assert any(lifted) and not all(lifted)
    assert sum(saturated) == 2
    assert len({run.vehicle.ms for run in runs}) == len(runs) and len({run.vehicle.kt for run in runs}) == len(runs)


@pytest.mark.parametrize("delayed", [False, True])
def test_linear_batch_equals_the_one_run_twin_to_1e9(vehicle, delayed):
    runs = mixed_runs(vehicle, delayed=delayed)
    res = simulate_batch(runs, plant="linear", keep_series=True)
    worst = max(rel_diff(r.series, single(run, "linear")) for r, run in zip(res, runs))
    assert worst <= 1e-9  # measured about 1e-14: the same arithmetic summed in another order


@pytest.mark.parametrize("delayed", [False, True])
def test_physics_batch_is_bit_for_bit_the_one_run_physics(vehicle, delayed):
    runs = mixed_runs(vehicle, delayed=delayed, duration=0.5)
    res = simulate_batch(runs, plant="physics", keep_series=True, threads=2)
    for r, run in zip(res, runs):
        one = single(run, "physics")
        assert set(r.series) == set(one)
        for k in one:
            assert np.array_equal(r.series[k], one[k]), k


@pytest.mark.parametrize(
    "physics,duration",
    [
        (PhysicsOptions(bump_stops=True), 0.6),
        (PhysicsOptions(tyre="contact", dt=1e-4), 0.08),
        (PhysicsOptions(tyre="rolling"), 0.08),
        (PhysicsOptions(tyre_radius=0.3), 0.6),
    ],
)
def test_physics_batch_with_a_model_per_run_or_a_tyre_radius_is_bit_for_bit(vehicle, physics, duration):
    # bump stops and the contact tyre run on a model compiled per run (set_models); the radius on one model
    runs = []
    for i in range(3):
        car = vehicle.replace(ms=320.0 + 40 * i, kt=2.4e5 - 2e4 * i)  # contact tyre: omega dt <= 0.1 at 0.1 ms
        lin = quarter_car(car)
        runs.append(
            Run(
                car,
                BUMP,
                speed=25 / 3.6,
                duration=duration,
                linear_plant=lin,
                controller=lqg(lin),
                physics=physics,
                start=0.2 * i,
            )
        )
    res = simulate_batch(runs, plant="physics", keep_series=True, threads=2)
    for r, run in zip(res, runs):
        one = single(run, "physics")
        assert all(np.array_equal(r.series[k], one[k]) for k in one)


def test_iwm_variant_paper_sensors_and_state_feedback_are_bit_for_bit(vehicle):
    runs = []
    for i, (kw, kind) in enumerate(
        [({"dva": False}, "of"), ({"measured": "paper"}, "of"), ({"bearing": "physical"}, "sf")]
    ):
        car = vehicle.replace(ms=330.0 + 20 * i)
        lin = quarter_car(car, **kw)
        ctrl = lqg(lin) if kind == "of" else state_feedback(lin)
        runs.append(
            Run(
                car,
                ISO,
                speed=40 / 3.6,
                duration=0.4,
                linear_plant=lin,
                controller=ctrl,
                actuator=ActuatorSpec(delay=2e-3),
            )
        )
    res = simulate_batch(runs, plant="physics", keep_series=True)
    for r, run in zip(res, runs):
        one = single(run, "physics")
        assert all(np.array_equal(r.series[k], one[k]) for k in one)
    lin_res = simulate_batch(runs, plant="linear", keep_series=True)
    assert max(rel_diff(r.series, single(run, "linear")) for r, run in zip(lin_res, runs)) <= 1e-9


@pytest.mark.parametrize("plant", ["linear", "physics"])
def test_a_slower_controller_rate_and_a_finer_step_group_apart_and_match(vehicle, plant):
    lin = quarter_car(vehicle)
    base = Run(
        vehicle,
        BUMP,
        speed=25 / 3.6,
        duration=0.4,
        linear_plant=lin,
        controller=lqg(lin),
        actuator=ActuatorSpec(delay=6e-3),
    )
    runs = [
        base,
        dataclasses.replace(base, controller_rate_hz=250.0),  # a sample every 4 steps
        dataclasses.replace(base, physics=PhysicsOptions(dt=5e-4)),
        dataclasses.replace(base, controller_rate_hz=250.0, seed=3),
    ]
    res = simulate_batch(runs, plant=plant, keep_series=True)
    blocks = res[1].series["u_cmd"].reshape(-1, 4)
    assert np.all(blocks == blocks[:, :1]) and not np.array_equal(res[0].series["u_cmd"], res[1].series["u_cmd"])
    for r, run in zip(res, runs):
        assert rel_diff(r.series, single(run, plant)) <= (0.0 if plant == "physics" else 1e-9)


@pytest.mark.parametrize("plant", ["linear", "physics"])
def test_runs_that_can_share_a_step_are_one_lockstep_group(vehicle, plant):
    """Cars, roads, faults, delays and seeds differ and the rate is left unset (the default, or a
    discrete controller's own): still one group. A rate or step of its own is a group of its own."""
    runs = mixed_runs(vehicle, n=6)[1:]  # the output-feedback runs (run 0 is passive)
    slower = dataclasses.replace(runs[0], controller_rate_hz=250.0)
    finer = dataclasses.replace(runs[0], physics=PhysicsOptions(dt=5e-4))
    assert all(r.controller_rate_hz is None for r in runs)
    assert lockstep_groups(runs, plant) == [list(range(len(runs)))]
    assert lockstep_groups([*runs, slower, finer], plant) == [list(range(len(runs))), [len(runs)], [len(runs) + 1]]


@pytest.mark.parametrize("plant", ["linear", "physics"])
def test_results_do_not_depend_on_batch_size_or_thread_count(vehicle, plant):
    runs = mixed_runs(vehicle, n=8, duration=0.4)
    eight = simulate_batch(runs, plant=plant, keep_series=True, threads=1)
    threes = simulate_batch(runs, plant=plant, keep_series=True, threads=2, batch_size=3)
    alone = simulate_batch(runs, plant=plant, keep_series=True, batch_size=1)
    for a, b, c, run in zip(eight, threes, alone, runs):
        for other in (b, c):
            assert all(np.array_equal(a.series[k], other.series[k]) for k in a.series)  # bit for bit
            assert a.metrics == other.metrics
        one = single(run, plant)
        assert rel_diff(a.series, one) <= (0.0 if plant == "physics" else 1e-9)


@pytest.mark.parametrize("plant", ["linear", "physics"])
def test_metrics_without_the_series_do_not_depend_on_batch_size(vehicle, plant):
    # the campaign path: running sums of squares per run, in time order whatever the batch
    runs = mixed_runs(vehicle, n=8, duration=0.4)
    eight = simulate_batch(runs, plant=plant, threads=1)
    for size in (1, 2, 3):
        other = simulate_batch(runs, plant=plant, threads=2, batch_size=size)
        assert [a.metrics for a in eight] == [b.metrics for b in other], size


def test_a_runs_sum_of_squares_is_in_time_order_whatever_the_batch():
    rng = np.random.default_rng(3)
    X = rng.standard_normal((256, 300)) * 10.0 ** rng.integers(-3, 4, (256, 300))
    want = np.zeros(300)
    for row in X:  # the sequential sum, row by row
        want = want + row * row
    for B in (1, 2, 3, 8, 300):
        got = _sum_of_squares(X[:, :B], np.zeros((256, max(B, 2))))
        assert np.array_equal(got, want[:B]), B


def test_a_peak_read_off_the_squares_is_the_exact_peak():
    rng = np.random.default_rng(4)
    X = rng.standard_normal((256, 40)) * 10.0 ** rng.integers(-150, 150, (256, 40))
    X[:, 0] = 0.0  # nothing yet: the fallback
    X[7, 1] = 1e-160  # a square below the normal range
    X[3, 2] = -1e160  # and above it
    with np.errstate(over="ignore"):  # 1e160 squared
        for chunk in (X, X[:, 3:], X[:, 5:6]):
            sq = np.zeros((256, max(chunk.shape[1], 2)))
            _sum_of_squares(chunk, sq)
            assert np.array_equal(_peak_of_squares(chunk, sq), _peak(chunk))
        X[9, 7] = np.nan
        sq = np.zeros((256, 40))
        _sum_of_squares(X, sq)
        assert np.array_equal(_peak_of_squares(X, sq), _peak(X), equal_nan=True)


@pytest.mark.parametrize("kind", ["constant", "slower rate", "varying"])
def test_chunk_inputs_are_the_runs_arrays_side_by_side(vehicle, kind):
    # the constant gain and lag are not staged: the buffers must still hold every run's values
    runs = mixed_runs(vehicle, n=6)[1:]
    if kind != "varying":
        runs = [
            dataclasses.replace(r, actuator=ActuatorSpec(delay=1e-3 * i, fault=0.5 + 0.1 * i))
            for i, r in enumerate(runs)
        ]
    if kind == "slower rate":
        runs = [dataclasses.replace(r, controller_rate_hz=250.0) for r in runs]
    preps = [prepare(r.vehicle, r.road, plant="linear", **r.options()) for r in runs]
    steps, samples, B = preps[0].steps, preps[0].samples, len(preps)
    for chunk, j_stride, b_stride in ((256, B, 1), (100, 1, samples + 1)):
        inputs = ChunkInputs(preps, chunk, j_stride, b_stride)
        assert (inputs._gain is not None, inputs._lag_col is not None) == (kind != "varying", kind == "constant")
        for k0 in range(0, steps, chunk):
            k1 = min(k0 + chunk, steps)
            inputs.load(k0, k1)
            for b, p in enumerate(preps):
                assert np.array_equal(inputs.h[: k1 - k0 + 1, b], p.road_h[k0 : k1 + 1])
                assert np.array_equal(inputs.dist[: k1 - k0 + 1, b], p.distance[k0 : k1 + 1])
                assert np.array_equal(inputs.w[: k1 - k0, b], np.diff(p.road_h[k0 : k1 + 1]) / p.dt)
                assert np.array_equal(inputs.gain[: k1 - k0, b], p.chain.gain[k0:k1])
                want = (p.chain.source[k0:k1] + 1) * j_stride + b * b_stride
                assert np.array_equal(inputs.idx[: k1 - k0, b], want)


@pytest.mark.parametrize("plant", ["linear", "physics"])
def test_metrics_on_the_fly_equal_series_metrics_of_the_kept_series(vehicle, plant):
    runs = mixed_runs(vehicle, duration=0.5)
    kept = simulate_batch(runs, plant=plant, keep_series=True)
    light = simulate_batch(runs, plant=plant)
    for a, b, run in zip(kept, light, runs):
        assert b.series is None
        want = series_metrics(a.series, run.vehicle)
        assert a.metrics == want
        got = b.metrics
        assert got["peak"] == want["peak"] and got["limits"] == want["limits"]  # maxima: exact
        assert got["lift_off_fraction"] == want["lift_off_fraction"] and got["limits_ok"] == want["limits_ok"]
        for k, v in want["rms"].items():  # sums in another order
            assert got["rms"][k] == pytest.approx(v, rel=1e-12, abs=1e-300)
        assert got["body_acc_wk_rms"] == pytest.approx(want["body_acc_wk_rms"], rel=1e-12)


@pytest.mark.parametrize("plant", ["linear", "physics"])
def test_a_diverging_run_is_reported_with_its_time_and_the_others_finish(vehicle, plant):
    p = quarter_car(vehicle)
    K = np.zeros((1, p.n))
    K[0, p.state_index("body_vel")] = 1e5  # pushes the body the way it moves: unstable
    bad = Controller(kind="state_feedback", name="bad", states=p.states, K=K)
    good = state_feedback(p)
    act = ActuatorSpec(umax=float("inf"))
    runs = [Run(vehicle, BUMP, speed=25 / 3.6, duration=1.0, controller=c, actuator=act) for c in (good, bad, good)]
    res = simulate_batch(runs, plant=plant, keep_series=True)
    with pytest.raises(SimulationDiverged) as alone:
        single(runs[1], plant)
    err = res[1].error
    assert not res[1].ok and isinstance(err, SimulationDiverged) and res[1].series is None
    assert err.time == alone.value.time and str(err) == str(alone.value)
    for r in (res[0], res[2]):
        assert r.ok and rel_diff(r.series, single(runs[0], plant)) <= (0.0 if plant == "physics" else 1e-9)


def test_a_diverging_output_feedback_run_is_reported_as_alone_at_its_first_step(vehicle):
    # the linear batch checks divergence a chunk of steps at a time: the reported step and state
    # must still be the one-run twin's first, here with a delayed controller state, sensor noise,
    # a controller slower than the step and an actuator delay
    ctrl = lqg(quarter_car(vehicle), delayed_fraction=0.5)
    bad = dataclasses.replace(ctrl, Ck=-50 * ctrl.Ck)  # positive feedback
    act = ActuatorSpec(umax=float("inf"), delay=2e-3)
    runs = [
        Run(vehicle, BUMP, speed=25 / 3.6, duration=2.0, controller=c, actuator=act, controller_rate_hz=500.0,
            sensor_noise={"susp_defl": 1e-4}, seed=3)
        for c in (ctrl, bad, ctrl)
    ]  # fmt: skip
    res = simulate_batch(runs, plant="linear", keep_series=True)
    with pytest.raises(SimulationDiverged) as alone:
        single(runs[1], "linear")
    assert str(res[1].error) == str(alone.value) and res[1].error.time == alone.value.time
    assert res[0].ok and rel_diff(res[0].series, single(runs[0], "linear")) <= 1e-9
    assert all(np.array_equal(res[0].series[k], res[2].series[k]) for k in res[0].series)


def test_bad_input_is_the_runs_error_and_a_bad_call_is_refused(vehicle):
    good = Run(vehicle, BUMP, speed=25 / 3.6, duration=0.2)
    coarse = dataclasses.replace(good, controller_rate_hz=300.0)  # not a whole number of steps
    short = dataclasses.replace(good, duration=100.0)  # the road is too short
    res = simulate_batch([good, coarse, short], plant="linear")
    assert res[0].ok and res[1].error.field == "controller_rate_hz" and res[2].error.field == "road.length"
    for kw, field in [
        ({"plant": "nonlinear"}, "plant"),
        ({"threads": 0}, "threads"),
        ({"batch_size": 0}, "batch_size"),
    ]:
        with pytest.raises(InputError) as e:
            simulate_batch([good], **kw)
        assert e.value.field == field
    with pytest.raises(InputError, match=r"runs\[1\]"):
        simulate_batch([good, {"vehicle": vehicle}])
    with pytest.raises(InputError, match=r"runs\[0\]\.road must be a RoadProfile") as e:
        simulate_batch([dataclasses.replace(good, road=Bump())])  # a road, not its profile
    assert e.value.field == "runs.road"


def test_expanded_per_simulation_cars_are_the_compiled_models(vehicle):
    # each simulation's model (one compiled model, car fields expanded per simulation, set_const)
    # against the model compile_model builds for that run: only the road geometry may differ
    runs = [
        Run(
            vehicle.replace(ms=280.0 + 50 * i, kt=1.8e5 + 4e4 * i, ks=4e4 + 1e3 * i, cd=1000.0 + 50 * i),
            ISO,
            speed=15.0,
            duration=0.1,
            start=1.5 * i,
        )
        for i in range(3)
    ]
    preps = [prepare(r.vehicle, r.road, plant="physics", **r.options()) for r in runs]
    group = PhysicsGroup(preps, [None] * 3, threads=1)
    from mujoco import batch as mjbatch

    for i, p in enumerate(preps):
        mine, ref = group.batch.get_model(i), compile_model(p.vehicle, p.hfield, p.dva, p.options, p.start)
        differ = set()
        for name in mjbatch.MODEL_FIELDS:
            a = getattr(mine.opt, name[4:]) if name.startswith("opt.") else getattr(mine, name)
            b = getattr(ref.opt, name[4:]) if name.startswith("opt.") else getattr(ref, name)
            if np.shape(a) != np.shape(b) or not np.array_equal(a, b):
                differ.add(name)
        assert differ <= ROAD_GEOMETRY, differ - ROAD_GEOMETRY


def _rows_of(v, width):
    """``v`` (B, c) as the first c columns of a (B, width) array (a step's vectors in the engine's ring)."""
    w = np.full((v.shape[0], width), np.nan)
    w[:, : v.shape[1]] = v
    return w[:, : v.shape[1]]


@pytest.mark.parametrize("r,c", [(1, 1), (1, 2), (2, 1), (1, 20), (3, 3), (4, 7), (6, 6), (13, 14), (20, 20)])
def test_a_runs_matrix_vector_product_does_not_depend_on_the_batch(r, c):
    # the linear batch's bit-for-bit independence rests on this (one BLAS gemv per run): every run's
    # product, alone, at every position of batches of 2 to 1000, with rows of other strides, and
    # with one matrix broadcast over the runs, is the same to the last bit
    rng = np.random.default_rng(r * 100 + c)
    N = 1000
    M = rng.standard_normal((N, r, c)) * 10.0 ** rng.integers(-4, 5, (N, r, c))
    V = rng.standard_normal((N, c)) * 10.0 ** rng.integers(-4, 5, (N, c))
    alone = np.vstack([_Product([M[b]], False)(V[b : b + 1].copy()) for b in range(N)])
    exact = np.einsum("bij,bj->bi", M.astype(np.longdouble), V.astype(np.longdouble))
    scale = np.einsum("bij,bj->bi", np.abs(M), np.abs(V))
    assert np.all(np.abs(alone - exact) <= 1e-15 * c * scale)  # a dot product's rounding, no more
    for B in (2, 3, 7, 256, 1000):
        for start in sorted({0, 1, 5, N - B} & set(range(N - B + 1))):
            runs = slice(start, start + B)
            for width in (c, c + 3):
                got = _Product(list(M[runs]), False)(_rows_of(V[runs], width))
                assert np.array_equal(got, alone[runs]), (B, start, width)
                out = _rows_of(np.zeros((B, r)), width + 1)
                _Product(list(M[runs]), False)(_rows_of(V[runs], width), out=out)
                assert np.array_equal(out, alone[runs]), (B, start, width)
        shuffled = rng.permutation(N)[:B]
        assert np.array_equal(_Product(list(M[shuffled]), False)(V[shuffled]), alone[shuffled]), B
        one = _Product([M[0]] * B, True)(V[:B])  # one matrix broadcast: stride 0 over the runs
        want = np.vstack([_Product([M[0]], False)(V[b : b + 1].copy()) for b in range(B)])
        assert np.array_equal(one, want), B


def test_a_runs_result_does_not_depend_on_the_runs_beside_it(vehicle):
    """Passive and state-feedback runs mixed: each run's series, bit for bit, whether it is stepped
    alone, with one other run or with all (the campaign's table must not depend on its chunks)."""
    from controllers import reference_gain
    from testbed.plant import quarter_car
    from testbed.road import ISORoad
    from testbed.sim import ActuatorSpec, Run, simulate_batch

    plant = quarter_car(vehicle)
    kc = reference_gain("Kc", plant)
    runs = [
        Run(vehicle, ISORoad("D", seed=s).profile(6.0), speed=10.0, duration=0.4, linear_plant=plant,
            controller=kc if s % 2 else None, actuator=ActuatorSpec(delay=0.001 * (s % 3), fault=0.5))
        for s in range(6)
    ]  # fmt: skip
    together = simulate_batch(runs, plant="linear", threads=1, keep_series=True)
    for size in (1, 2, 3):
        for start in range(0, len(runs), size):
            part = simulate_batch(runs[start : start + size], plant="linear", threads=1, keep_series=True)
            for k, r in enumerate(part):
                for col, values in r.series.items():
                    np.testing.assert_array_equal(values, together[start + k].series[col], err_msg=f"{size} {col}")
