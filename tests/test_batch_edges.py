"""simulate_batch(plant="linear") at its edges: each run against the one-run twin and across batch
sizes 1, 2, 3 and all (bit for bit), on cases tests/test_batch.py does not build: a controller
slower than the step with noise and lift-off, the delayed controller state under a varying delay,
divergence at the first and last step of a run and at chunk boundaries, on the step another run
lifts off, and a state that overflows to inf."""

import dataclasses

import numpy as np
import pytest
from _controllers import lqg, state_feedback

from controllers.law import Controller
from testbed.errors import InputError, SimulationDiverged
from testbed.metrics import series_metrics
from testbed.plant import quarter_car
from testbed.road import Bump, ISORoad
from testbed.sim import ActuatorSpec, simulate
from testbed.sim.batch import Run, lockstep_groups, simulate_batch
from testbed.sim.batch._linear import CHUNK

BUMP = Bump(start=0.5).profile(30.0)
ISO = ISORoad("C", seed=2).profile(80.0)
DT = 1e-3  # the default physics step


def alone(run):
    """The one-run twin's series, or the error it raised."""
    try:
        return simulate(run.vehicle, run.road, plant="linear", **run.options())
    except SimulationDiverged as exc:
        return exc


def rel_diff(a, b):
    """Largest |a - b| relative to the largest |b|, per series, over every column."""
    assert set(a) == set(b)
    return max(float(np.max(np.abs(a[k] - b[k])) / (np.max(np.abs(b[k])) or 1.0)) for k in b)


def assert_as_alone(runs, sizes=None):
    """Every run of ``runs`` as the one-run twin gives it (series to 1e-9, the same error), the same
    bits at every batch size, and its metrics without the series those of its kept series (peaks,
    limits and lift-off exactly, RMS to 1e-12). Returns the worst series difference to the one-run twin."""
    one = [alone(r) for r in runs]
    sizes = sizes or sorted({1, 2, 3, len(runs)})
    kept = {bs: simulate_batch(runs, plant="linear", keep_series=True, batch_size=bs) for bs in sizes}
    light = {bs: simulate_batch(runs, plant="linear", batch_size=bs) for bs in sizes}
    worst = 0.0
    for i, want in enumerate(one):
        first, light0 = kept[sizes[0]][i], light[sizes[0]][i]
        if isinstance(want, SimulationDiverged):
            for res in (*kept.values(), *light.values()):
                err = res[i].error
                assert isinstance(err, SimulationDiverged), (i, err)
                assert (str(err), err.time) == (str(want), want.time), i
            continue
        worst = max(worst, rel_diff(first.series, want))
        assert worst <= 1e-9, i
        for bs in sizes[1:]:
            other = kept[bs][i]
            assert all(np.array_equal(first.series[k], other.series[k]) for k in want), (i, bs)
            assert other.metrics == first.metrics and light[bs][i].metrics == light0.metrics, (i, bs)
        m, got = series_metrics(first.series, runs[i].vehicle), light0.metrics
        assert first.metrics == m
        assert got["peak"] == m["peak"] and got["limits"] == m["limits"] and got["limits_ok"] == m["limits_ok"]
        assert got["lift_off_fraction"] == m["lift_off_fraction"]
        for k, v in m["rms"].items():
            assert got["rms"][k] == pytest.approx(v, rel=1e-12, abs=1e-300), (i, k)
        assert got["body_acc_wk_rms"] == pytest.approx(m["body_acc_wk_rms"], rel=1e-12)
    return worst


def lifts_off(series, vehicle):
    return bool(np.any(series["dynamic_tyre_load"] <= -vehicle.static_tyre_load() * (1 - 1e-9)))


@pytest.mark.parametrize("rate", [250.0, 500.0])
def test_state_feedback_slower_than_the_step_with_noise_lift_off_and_saturation(vehicle, rate):
    runs = []
    for i in range(4):
        car = vehicle.replace(kt=0.6e5 + 1e4 * i, ms=300.0 + 20 * i)  # soft tyres: the bump lifts them
        lin = quarter_car(car)
        runs.append(
            Run(car, BUMP if i % 2 == 0 else ISO, speed=(60 if i % 2 == 0 else 90) / 3.6, duration=0.5,
                linear_plant=lin, controller=state_feedback(lin), controller_rate_hz=rate, seed=i,
                sensor_noise={"susp_defl": 1e-3, "tyre_defl": 1e-4} if i != 2 else None,
                actuator=ActuatorSpec(delay=1e-3 * i, fault=0.6, fault_onset=0.1 * i, umax=800.0))
        )  # fmt: skip
    assert len(lockstep_groups(runs, "linear")) == 1
    assert_as_alone(runs)
    res = simulate_batch(runs, plant="linear", keep_series=True)
    assert sum(lifts_off(r.series, run.vehicle) for r, run in zip(res, runs)) >= 2


@pytest.mark.parametrize("rate", [None, 250.0])
def test_delayed_controller_state_under_varying_and_fractional_delays(vehicle, rate):
    # the delayed state interpolated between samples (2.5 ms at 500 Hz is 1.25 samples), a varying
    # delay crossing sample boundaries from d = 0 (the Ak + Akd discretisation), zero delay with a fault
    # onset, no saturation, a fault table; each run its own car and LQG design, noise on two
    acts = [
        ActuatorSpec.varying_delay(7.3e-3, 0.5, fault=0.5, fault_onset=0.13),
        ActuatorSpec(delay=2.5e-3),
        ActuatorSpec(delay=0.0, fault=0.4, fault_onset=0.05),
        ActuatorSpec.varying_delay(3.1e-3, 0.9),
        ActuatorSpec(delay=1.7e-3, umax=float("inf")),
        ActuatorSpec(delay=5e-3, fault=((0.0, 0.2, 0.4), (1.0, 0.3, 0.9))),
    ]
    runs = []
    for i, act in enumerate(acts):
        car = vehicle.replace(ms=300.0 + 25 * i, kt=1.2e5 + 3e4 * i)
        lin = quarter_car(car)
        runs.append(
            Run(car, BUMP if i % 2 else ISO, speed=(40 if i % 2 else 60) / 3.6, duration=0.4, linear_plant=lin,
                controller=lqg(lin, delayed_fraction=0.5), actuator=act, seed=i, controller_rate_hz=rate,
                sensor_noise={"susp_defl": 2e-4} if i in (0, 3) else None)
        )  # fmt: skip
    assert len(lockstep_groups(runs, "linear")) == 1
    assert_as_alone(runs)


@pytest.mark.parametrize("kw", [{"dva": False}, {"measured": "paper"}, {"dva": False, "measured": "paper"}])
def test_the_iwm_ev_and_the_papers_sensors_with_the_delayed_state(vehicle, kw):
    runs = []
    for i in range(3):
        car = vehicle.replace(ms=300.0 + 30 * i, kt=0.8e5 + 5e4 * i)
        lin = quarter_car(car, **kw)
        runs.append(
            Run(car, BUMP, speed=50 / 3.6, duration=0.3, linear_plant=lin, controller=lqg(lin, 0.5), seed=i,
                actuator=ActuatorSpec.varying_delay(4e-3, 0.4, fault=0.5, fault_onset=0.1 * i),
                sensor_noise={lin.y_names[0]: 1e-4, "body_acc": 0.1} if i == 1 else None)
        )  # fmt: skip
    assert_as_alone(runs)


def _diverging(k, steps, vehicle, controller, noise):
    """A run that diverges in step k (0-based) of ``steps``: a fault gain of 1e9 from t_k on a
    noisy command, no saturation."""
    lin = quarter_car(vehicle)
    act = ActuatorSpec(fault=1e9, fault_onset=k * DT, umax=float("inf"))
    return Run(vehicle, BUMP, speed=25 / 3.6, duration=steps * DT, linear_plant=lin, controller=controller,
               actuator=act, sensor_noise=noise, seed=1)  # fmt: skip


@pytest.mark.parametrize("steps", [CHUNK - 1, CHUNK, CHUNK + 1, 2 * CHUNK, 2 * CHUNK + 1])
def test_divergence_in_the_first_last_and_a_middle_step_across_chunk_boundaries(vehicle, steps):
    lin = quarter_car(vehicle)
    sf, noise = state_feedback(lin), {"body_vel": 0.1}
    good = Run(vehicle, BUMP, speed=25 / 3.6, duration=steps * DT, linear_plant=lin, controller=sf,
               actuator=ActuatorSpec(delay=2e-3))  # fmt: skip
    runs = [
        good,
        _diverging(0, steps, vehicle, sf, noise),
        _diverging(steps - 1, steps, vehicle, sf, noise),
        _diverging(steps // 2, steps, vehicle, sf, noise),
        dataclasses.replace(good, seed=4, sensor_noise={"susp_defl": 1e-3}),
    ]
    errors = [alone(r) for r in runs[1:4]]
    assert [e.time for e in errors] == pytest.approx([DT, steps * DT, (steps // 2 + 1) * DT], rel=1e-12)
    assert_as_alone(runs)


@pytest.mark.parametrize("make", [state_feedback, lqg])
def test_a_run_diverging_on_the_step_another_lifts_off(vehicle, make):
    soft = vehicle.replace(kt=0.7e5)
    lsoft = quarter_car(soft)
    lifter = Run(soft, BUMP, speed=60 / 3.6, duration=0.2, linear_plant=lsoft, controller=make(lsoft),
                 actuator=ActuatorSpec(delay=3e-3))  # fmt: skip
    series = alone(lifter)
    k_lift = int(np.argmax(series["dynamic_tyre_load"] <= -soft.static_tyre_load() * (1 - 1e-9))) - 1
    assert k_lift > 0  # the split step
    noise = {"body_vel": 0.1} if make is state_feedback else {"susp_defl": 0.1}
    bad = _diverging(k_lift, 200, vehicle, make(quarter_car(vehicle)), noise)
    bad_soft = _diverging(k_lift, 200, soft, make(lsoft), noise)  # diverging on its own lift-off step
    bad_soft = dataclasses.replace(bad_soft, speed=60 / 3.6)
    runs = [lifter, bad, dataclasses.replace(lifter, seed=3, sensor_noise=noise), bad_soft]
    assert len(lockstep_groups(runs, "linear")) == 1
    assert alone(bad).time == pytest.approx((k_lift + 1) * DT, rel=1e-12)
    assert_as_alone(runs, sizes=[1, 2, 4])


@pytest.mark.parametrize("delay", [0.0, 5e-3, 40e-3])
def test_a_state_that_overflows_is_reported_once_at_its_first_step(vehicle, delay):
    # a fault gain of 1e300 drives the state to inf and NaN within the chunk; a delay then reads
    # those commands after the run is frozen: it must stay frozen at zero, its error the first
    lin = quarter_car(vehicle)
    sf = state_feedback(lin)
    good = Run(vehicle, BUMP, speed=25 / 3.6, duration=0.1, linear_plant=lin, controller=sf,
               actuator=ActuatorSpec(delay=2e-3))  # fmt: skip
    bad = _diverging(10, 100, vehicle, sf, {"body_vel": 0.1})
    bad = dataclasses.replace(bad, actuator=dataclasses.replace(bad.actuator, fault=1e300, delay=delay))
    err = alone(bad)
    assert err.time == pytest.approx((max(10, round(delay / DT)) + 1) * DT, rel=1e-12)  # the first force on
    assert_as_alone([good, bad, good])


def test_a_run_shorter_than_two_steps_is_refused_on_either_path(vehicle):
    # a time series of one sample has no sample interval: series_metrics could not read it
    one = Run(vehicle, BUMP, speed=25 / 3.6, duration=DT)
    with pytest.raises(InputError) as e:
        simulate(one.vehicle, one.road, plant="linear", **one.options())
    assert e.value.field == "duration"
    for keep in (True, False):
        res = simulate_batch([one, dataclasses.replace(one, duration=2 * DT)], plant="linear", keep_series=keep)
        assert res[0].error.field == "duration" and res[1].ok


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning", "ignore:invalid value:RuntimeWarning")
def test_a_controller_state_that_overflows_under_saturation_is_the_one_run_divergence(vehicle):
    # an open-loop unstable controller behind a saturated actuator: the plant stays bounded while
    # xk grows to inf; the one-run twin's plant sees it only through the (clipped, then NaN) command
    lin = quarter_car(vehicle)
    rng = np.random.default_rng(1)
    nk, m = lin.n, lin.Cy.shape[0]
    wild = Controller(kind="output_feedback", name="wild", states=lin.states, Ak=600.0 * np.eye(nk),
                      Akd=np.zeros((nk, nk)), Bk=1e3 * rng.standard_normal((nk, m)),
                      Ck=rng.standard_normal((1, nk)), Cy=lin.Cy, y_names=lin.y_names)  # fmt: skip
    for delay in (0.0, 5e-3):
        runs = [
            Run(vehicle, BUMP, speed=25 / 3.6, duration=1.3, linear_plant=lin, controller=c,
                actuator=ActuatorSpec(delay=delay))
            for c in (lqg(lin), wild, lqg(lin))
        ]  # fmt: skip
        err = alone(runs[1])
        assert isinstance(err, SimulationDiverged) and 1.2 < err.time < 1.3
        assert_as_alone(runs, sizes=[1, 3])


def test_an_infinite_force_while_the_wheel_is_in_the_air_is_a_divergence_not_a_crash(vehicle):
    # lambda = 1e308 on a noisy command overflows the force to inf in the air: no crossing to find
    # (split_step's root search met NaN and raised ValueError, in the one-run twin and for the batch)
    soft = vehicle.replace(kt=0.7e5)
    lsoft = quarter_car(soft)
    lifter = Run(soft, BUMP, speed=60 / 3.6, duration=0.2, linear_plant=lsoft, controller=state_feedback(lsoft))
    series = alone(lifter)
    k_air = int(np.flatnonzero(series["dynamic_tyre_load"] <= -soft.static_tyre_load() * (1 - 1e-9))[5])
    act = ActuatorSpec(fault=1e308, fault_onset=k_air * DT, umax=float("inf"))
    bad = dataclasses.replace(lifter, actuator=act, sensor_noise={"body_vel": 100.0}, seed=2)
    err = alone(bad)
    assert isinstance(err, SimulationDiverged) and err.time == pytest.approx((k_air + 1) * DT, rel=1e-12)
    assert_as_alone([lifter, bad, lifter])
