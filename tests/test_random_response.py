"""The exact Lyapunov RMS agrees with a long seeded simulation over a generated road."""

import numpy as np
import pytest

from testbed.linsim import simulate, zoh
from testbed.plant import quarter_car
from testbed.random_response import passive_rms
from testbed.road import ISORoad


def test_lyapunov_rms_matches_long_simulation(vehicle):
    plant = quarter_car(vehicle)
    road = ISORoad("B", seed=11)
    v, dt, duration = 40 / 3.6, 1e-3, 1200.0
    exact = passive_rms(plant, road, v)
    _, _, xg_dot = road.profile(length=v * duration + 1.0).at_speed(v, dt, duration)
    x = simulate(plant.A, plant.B1, xg_dot, dt)[20_000:]  # drop 20 s of start-up transient
    for name in ("body_acc", "susp_defl", "dynamic_tyre_load", "bearing_force"):
        sim = np.sqrt(np.mean((x @ plant.signal(name).C) ** 2))
        # 1180 s holds >1000 correlation times of the slowest (road, 0.8 s) and body (0.6 s)
        # modes: sampling error ~2-3 %; the 1 cm grid and 1 ms hold add < 0.5 %
        assert sim == pytest.approx(exact[name], rel=0.06), name


def test_zoh_is_exact_for_a_scalar_system():
    A, B = np.array([[-2.0]]), np.array([[3.0]])
    Ad, Bd = zoh(A, B, 0.1)
    assert Ad[0, 0] == pytest.approx(np.exp(-0.2))
    assert Bd[0, 0] == pytest.approx(1.5 * (1 - np.exp(-0.2)))


def test_dva_lowers_passive_rms_on_class_b(vehicle):
    road, v = ISORoad("B"), 40 / 3.6
    dva, iwm = passive_rms(quarter_car(vehicle), road, v), passive_rms(quarter_car(vehicle, dva=False), road, v)
    assert dva["body_acc"] < iwm["body_acc"] and dva["dynamic_tyre_load"] < iwm["dynamic_tyre_load"]
