"""simulate(): the loop, the linear twin, the time-series format, determinism and bad input."""

import numpy as np
import pytest
from _controllers import lqg, state_feedback

from controllers.law import Controller
from testbed.errors import SimulationDiverged, TestbedError
from testbed.linsim import simulate as lsim
from testbed.plant import quarter_car
from testbed.road import Bump, ISORoad
from testbed.sim import ActuatorSpec, PhysicsOptions, simulate
from testbed.sim.prepare import prepare

SPEED = 25 / 3.6
COLUMNS = {
    "t",
    "road_height",
    "body_acc",
    "susp_defl",
    "motor_defl",
    "tyre_defl",
    "dynamic_tyre_load",
    "bearing_force",
    "u_cmd",
    "u_applied",
    "distance",
    "speed",
}


@pytest.fixture(scope="module")
def bump():
    return Bump(start=1.0).profile(30.0)


def test_series_has_the_metrics_columns_one_row_per_step(vehicle, bump):
    ts = simulate(vehicle, bump, speed=SPEED, duration=0.5, plant="linear")
    assert set(ts) == COLUMNS
    assert all(v.shape == (500,) for v in ts.values())
    assert np.allclose(np.diff(ts["t"]), 1e-3)


def test_iwm_variant_has_no_motor_deflection(vehicle, bump):
    ts = simulate(vehicle, bump, speed=SPEED, duration=0.2, linear_plant=quarter_car(vehicle, dva=False))
    assert "motor_defl" not in ts and set(ts) == COLUMNS - {"motor_defl"}


def test_two_sided_linear_twin_equals_the_exact_lti_simulation(vehicle, bump):
    # the passive two-sided twin is x' = A x + B1 w with w the ZOH road velocity: linsim does the same
    ts = simulate(vehicle, bump, speed=SPEED, duration=2.0, plant="linear", one_sided_tyre=False)
    p = quarter_car(vehicle)
    _, xg, w = bump.at_speed(SPEED, 1e-3, 2.0)
    x = lsim(p.A, p.B1, w, 1e-3)
    # 1e-12 relative: the same matrix exponential, rounding only
    assert np.allclose(ts["susp_defl"], x[:-1, 0], rtol=0, atol=1e-12 * np.abs(x[:, 0]).max())
    assert np.allclose(ts["road_height"], xg[:-1])


def test_one_sided_twin_never_pulls_and_splits_steps_at_lift_off(vehicle, bump):
    ts = simulate(vehicle, bump, speed=SPEED, duration=2.0, plant="linear")
    static = vehicle.static_tyre_load()
    assert ts["dynamic_tyre_load"].min() == pytest.approx(-static)
    two = simulate(vehicle, bump, speed=SPEED, duration=2.0, plant="linear", one_sided_tyre=False)
    assert two["dynamic_tyre_load"].min() < -static * 1.05  # the linear tyre would pull


def test_same_seed_gives_identical_series_and_another_seed_does_not(vehicle, bump):
    p = quarter_car(vehicle)
    c = lqg(p)
    kw = dict(controller=c, sensor_noise={"susp_defl": 1e-4, "tyre_defl": 1e-5})
    a = simulate(vehicle, bump, speed=SPEED, duration=0.5, seed=3, **kw)
    b = simulate(vehicle, bump, speed=SPEED, duration=0.5, seed=3, **kw)
    c2 = simulate(vehicle, bump, speed=SPEED, duration=0.5, seed=4, **kw)
    assert all(np.array_equal(a[k], b[k]) for k in a)
    assert not np.array_equal(a["u_cmd"], c2["u_cmd"])


def test_applied_force_is_the_delayed_faulted_saturated_command(vehicle, bump):
    c = state_feedback(quarter_car(vehicle))
    ts = simulate(
        vehicle,
        bump,
        speed=SPEED,
        duration=1.0,
        controller=c,
        actuator=ActuatorSpec(delay=5e-3, fault=0.4),
        plant="linear",
    )
    want = np.clip(0.4 * np.concatenate([np.zeros(5), ts["u_cmd"][:-5]]), -2000, 2000)
    assert np.array_equal(ts["u_applied"], want)


def test_controller_rate_slower_than_the_step_holds_the_command(vehicle, bump):
    c = lqg(quarter_car(vehicle))
    ts = simulate(vehicle, bump, speed=SPEED, duration=0.2, controller=c, controller_rate_hz=250.0, plant="linear")
    blocks = ts["u_cmd"].reshape(-1, 4)
    assert np.all(blocks == blocks[:, :1])


def test_delayed_controller_state_path_changes_the_run_only_with_a_delay(vehicle, bump):
    p = quarter_car(vehicle)
    plain, split = lqg(p), lqg(p, delayed_fraction=0.5)  # Ak + Akd equal: identical without delay
    a = simulate(vehicle, bump, speed=SPEED, duration=0.5, controller=plain, plant="linear")
    b = simulate(vehicle, bump, speed=SPEED, duration=0.5, controller=split, plant="linear")
    assert np.allclose(a["u_cmd"], b["u_cmd"], rtol=1e-9, atol=1e-6)
    act = ActuatorSpec(delay=5e-3)
    a = simulate(vehicle, bump, speed=SPEED, duration=0.5, controller=plain, actuator=act, plant="linear")
    b = simulate(vehicle, bump, speed=SPEED, duration=0.5, controller=split, actuator=act, plant="linear")
    assert np.max(np.abs(a["u_cmd"] - b["u_cmd"])) > 1.0


def test_tyre_radius_envelope_smooths_the_road_for_both_plants(vehicle):
    step = Bump(height=0.02, length=0.1, start=1.0).profile(10.0)
    opts = PhysicsOptions(tyre_radius=0.3)
    a = simulate(vehicle, step, speed=SPEED, duration=0.5, physics=opts)
    b = simulate(vehicle, step, speed=SPEED, duration=0.5, physics=opts, plant="linear")
    point = simulate(vehicle, step, speed=SPEED, duration=0.5, plant="linear")
    # the rigid wheel of 0.3 m spans the 10 cm bump: it meets it earlier and longer
    assert np.count_nonzero(b["road_height"] > 1e-4) > 1.5 * np.count_nonzero(point["road_height"] > 1e-4)
    assert np.allclose(a["road_height"], b["road_height"], atol=1e-7)  # hfield float32 rounding


def test_bump_stops_limit_the_stroke_to_about_zmax(vehicle, bump):
    free = simulate(vehicle, bump, speed=SPEED, duration=2.0)
    stops = simulate(vehicle, bump, speed=SPEED, duration=2.0, physics=PhysicsOptions(bump_stops=True))
    zmax = vehicle.limits.zmax
    assert np.abs(free["susp_defl"]).max() > 1.5 * zmax  # passive stroke violates the limit
    assert np.abs(stops["susp_defl"]).max() < 1.2 * zmax  # soft stop: a little penetration


def test_unstable_controller_stops_with_the_time_and_quantity(vehicle, bump):
    p = quarter_car(vehicle)
    K = np.zeros((1, p.n))
    K[0, p.state_index("body_vel")] = 1e5  # pushes the body the way it moves: unstable
    bad = Controller(kind="state_feedback", name="bad", states=p.states, K=K)
    for plant in ("linear", "physics"):
        with pytest.raises(TestbedError, match=r"diverged (at|between) t = ") as e:
            simulate(
                vehicle,
                bump,
                speed=SPEED,
                duration=3.0,
                controller=bad,
                plant=plant,
                actuator=ActuatorSpec(umax=float("inf")),
            )
        assert e.value.field == "simulation"
        assert isinstance(e.value, SimulationDiverged) and 0 < e.value.time <= 3.0
        assert f"t = {e.value.time:.6g} s" in str(e.value)


@pytest.mark.parametrize(
    "opts,field,limit",
    [
        (PhysicsOptions(dt=5e-3), "physics.dt", "at most 0.002 s"),
        (PhysicsOptions(tyre="contact", dt=1e-3), "physics.dt", "at most 0.0001 s"),
        (PhysicsOptions(hfield_spacing=0.1), "physics.hfield_spacing", "at most 0.02 m"),
        (PhysicsOptions(tyre="rolling", dt=2e-4), "physics.dt", "at most 0.0001 s"),
        (PhysicsOptions(tyre="slick"), "physics.tyre", "force, contact, rolling"),
    ],
)
def test_too_coarse_step_or_spacing_is_refused_with_the_limit(vehicle, bump, opts, field, limit):
    with pytest.raises(TestbedError, match=limit) as e:
        simulate(vehicle, bump, speed=SPEED, duration=0.1, physics=opts)
    assert e.value.field == field


def test_step_limit_scales_with_the_vehicles_fastest_mode(vehicle, bump):
    from mjcf import MAX_DT, MAX_OMEGA_DT
    from testbed.sim.physics import max_step

    for tyre in ("force", "contact", "rolling"):  # on the shipped car the omega rule is the measured limit
        opts = PhysicsOptions(tyre=tyre, dt=1e-4)
        _, omega = max_step(vehicle, True, opts)
        assert MAX_OMEGA_DT[tyre] / omega == pytest.approx(MAX_DT[tyre], rel=0.01)
    stiff = vehicle.replace(kt=4e6, mu=10.0)  # wheel hop ~600 rad/s: 1 ms is omega dt ~ 0.6
    limit, omega = max_step(stiff, True, PhysicsOptions())
    assert omega > 500 and limit < 3e-4
    with pytest.raises(TestbedError, match=r"too coarse for this vehicle: its fastest mode is .* rad/s") as e:
        simulate(stiff, bump, speed=SPEED, duration=0.1)
    assert e.value.field == "physics.dt"
    simulate(stiff, bump, speed=SPEED, duration=0.1, plant="linear")  # the exact linear twin has no step limit
    simulate(stiff, bump, speed=SPEED, duration=0.1, physics=PhysicsOptions(dt=2e-4))


def test_controller_period_not_a_whole_number_of_steps_is_refused(vehicle, bump):
    with pytest.raises(TestbedError, match="whole number") as e:
        simulate(vehicle, bump, speed=SPEED, duration=0.1, controller_rate_hz=300.0)
    assert e.value.field == "controller_rate_hz"


def test_road_too_short_and_unknown_plant_are_refused(vehicle, bump):
    with pytest.raises(TestbedError, match="too short"):
        simulate(vehicle, bump, speed=SPEED, duration=10.0)
    with pytest.raises(TestbedError, match="physics, linear"):
        simulate(vehicle, bump, speed=SPEED, duration=0.1, plant="nonlinear")


def test_controller_for_other_states_or_sensors_is_refused(vehicle, bump):
    c = lqg(quarter_car(vehicle))
    with pytest.raises(TestbedError) as e:
        simulate(vehicle, bump, speed=SPEED, duration=0.1, controller=c, linear_plant=quarter_car(vehicle, dva=False))
    assert e.value.field == "controller.states"
    with pytest.raises(TestbedError) as e:
        simulate(
            vehicle, bump, speed=SPEED, duration=0.1, controller=c, linear_plant=quarter_car(vehicle, measured="paper")
        )
    assert e.value.field == "controller.Cy"
    with pytest.raises(TestbedError) as e:
        simulate(vehicle, bump, speed=SPEED, duration=0.1, controller=c, sensor_noise={"body_vel": 0.1})
    assert e.value.field == "sensor_noise"


def test_the_twin_is_driven_by_the_road_at_speed_on_shared_read_only_grids(vehicle, bump):
    a, b = (prepare(vehicle, bump, speed=SPEED, duration=0.5, plant="linear", start=0.2, seed=s) for s in (0, 1))
    t, xg, _ = bump.at_speed(SPEED, a.dt, 0.5, start=0.2)
    assert np.array_equal(a.t, t) and np.array_equal(a.road_h, xg)
    assert np.array_equal(a.distance, 0.2 + SPEED * t)
    assert a.t is b.t and a.distance is b.distance  # one grid for the runs at one speed
    assert not (a.t.flags.writeable or a.distance.flags.writeable)


def test_iso_road_runs_on_both_plants_with_identical_road_samples(vehicle):
    road = ISORoad("B", seed=2).profile(30.0)
    a = simulate(vehicle, road, speed=40 / 3.6, duration=2.0)
    b = simulate(vehicle, road, speed=40 / 3.6, duration=2.0, plant="linear")
    assert np.allclose(a["road_height"], b["road_height"], atol=1e-8)  # float32 hfield vs float64 profile


def test_accelerometer_noise_changes_only_the_recorded_body_acc(vehicle, bump):
    c = lqg(quarter_car(vehicle))
    clean = simulate(vehicle, bump, speed=SPEED, duration=0.5, controller=c, plant="linear")
    noisy = simulate(
        vehicle, bump, speed=SPEED, duration=0.5, controller=c, plant="linear", sensor_noise={"body_acc": 0.05}
    )
    assert np.array_equal(clean["u_cmd"], noisy["u_cmd"])  # the controller does not see it
    assert np.std(noisy["body_acc"] - clean["body_acc"]) == pytest.approx(0.05, rel=0.1)  # 500 samples


def test_linear_plant_of_another_car_or_not_a_quarter_car_is_refused(vehicle, bump):
    other = quarter_car(vehicle.replace(ms=400.0))
    with pytest.raises(TestbedError, match="not built for this vehicle") as e:
        simulate(vehicle, bump, speed=SPEED, duration=0.1, linear_plant=other)
    assert e.value.field == "linear_plant"
    with pytest.raises(TestbedError, match="quarter_car") as e:
        simulate(vehicle, bump, speed=SPEED, duration=0.1, linear_plant="deflections")
    assert e.value.field == "linear_plant"
    with pytest.raises(TypeError):  # options are keyword-only
        simulate(vehicle, bump, SPEED, 0.1)
