"""The PSO of eqs. (19)-(21): it finds the optimum an independent optimiser finds, is
reproducible by seed, respects the bounds, and refuses bad input."""

import numpy as np
import pytest
from scipy.optimize import differential_evolution

from testbed import paper
from testbed.errors import TestbedError
from testbed.optimize.fitness import PAPER_BOUNDS, PARAMETERS, Fitness, LyapunovRMS
from testbed.optimize.pso import minimize
from testbed.road import ISORoad

LOWER = [PAPER_BOUNDS[n][0] for n in PARAMETERS]
UPPER = [PAPER_BOUNDS[n][1] for n in PARAMETERS]


@pytest.fixture(scope="module")
def fitness(vehicle):
    return Fitness(vehicle, LyapunovRMS(ISORoad(paper.ROAD_CLASS), paper.ROAD_SPEED_KMH / 3.6))


def test_pso_default_run_within_1_percent_of_differential_evolution(fitness):
    pso = minimize(fitness, LOWER, UPPER, seed=0)  # paper settings: 20 iterations; 30 particles
    de = differential_evolution(lambda x: fitness(x[None, :])[0], list(zip(LOWER, UPPER)), seed=0)
    # the acceptance bound: 1 % of the independent optimiser's fitness
    assert pso.fun <= 1.01 * de.fun
    # and the reported optimum is the fitness of the reported position (no stale best)
    assert fitness(pso.x[None, :])[0] == pso.fun


def test_same_seed_gives_identical_result_and_another_seed_a_different_path(fitness):
    a = minimize(fitness, LOWER, UPPER, seed=7, iterations=5, swarm=10)
    b = minimize(fitness, LOWER, UPPER, seed=7, iterations=5, swarm=10)
    c = minimize(fitness, LOWER, UPPER, seed=8, iterations=5, swarm=10)
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.best, b.best)
    np.testing.assert_array_equal(a.mean, b.mean)
    assert not np.array_equal(a.mean, c.mean)


def test_pso_finds_shifted_quadratic_minimum_inside_and_on_the_bound():
    centre = np.array([0.3, -0.2, 2.0])  # the last coordinate's minimum lies beyond upper = 1

    def f(X):
        return np.sum((X - centre) ** 2, axis=1)

    res = minimize(f, [-1, -1, -1], [1, 1, 1], swarm=20, iterations=60, seed=1)
    # 60 iterations of 20 particles on a 3-D bowl: well below 1e-3 of the unit box
    np.testing.assert_allclose(res.x, [0.3, -0.2, 1.0], atol=1e-3)


def test_every_evaluated_particle_lies_in_the_box_and_best_never_rises():
    seen = []

    def f(X):
        seen.append(X.copy())
        return np.sum(X**2, axis=1) + np.sin(7 * X[:, 0])

    res = minimize(f, [0.5, -2.0], [3.0, 4.0], swarm=15, iterations=20, seed=3)
    X = np.vstack(seen)
    assert X.shape == (15 * 21, 2) and res.nfev == X.shape[0]
    assert np.all(X >= [0.5, -2.0]) and np.all(X <= [3.0, 4.0])
    assert np.all(np.diff(res.best) <= 0)


def test_inertia_falls_linearly_from_w_in_to_w_fn_as_eq_21():
    res = minimize(lambda X: X[:, 0], [0.0], [1.0], swarm=2, iterations=20, seed=0)
    np.testing.assert_allclose(res.inertia[1:], 0.9 - 0.8 * np.arange(1, 21) / 20)
    assert res.inertia[-1] == pytest.approx(paper.PSO_SETTINGS["w_fn"])


def test_nan_fitness_never_becomes_the_best():
    def f(X):
        out = X[:, 0].copy()
        out[X[:, 0] < 0.5] = np.nan  # e.g. a diverging simulation
        return out

    res = minimize(f, [0.0], [1.0], swarm=10, iterations=10, seed=0)
    assert res.x[0] >= 0.5 and np.isfinite(res.fun)


@pytest.mark.parametrize("lower, upper", [([0.0, 1.0], [1.0, 1.0]), ([0.0, 2.0], [1.0, 1.0]), ([], [])])
def test_empty_or_inverted_bounds_are_refused(lower, upper):
    with pytest.raises(TestbedError, match="bound"):
        minimize(lambda X: X[:, 0], lower, upper)


@pytest.mark.parametrize("swarm", [0, -3, 2.5])
def test_non_positive_swarm_size_is_refused(swarm):
    with pytest.raises(TestbedError, match="swarm") as err:
        minimize(lambda X: X[:, 0], [0.0], [1.0], swarm=swarm)
    assert err.value.field == "swarm"


def test_fitness_of_wrong_shape_is_refused():
    with pytest.raises(TestbedError, match="one value per particle"):
        minimize(lambda X: X, [0.0, 0.0], [1.0, 1.0], swarm=4)
