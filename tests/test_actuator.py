"""The actuator chain: delay, fault, saturation, and the checks on their profiles."""

import math

import numpy as np
import pytest

from testbed.errors import TestbedError
from testbed.sim.actuator import ActuatorSpec, build_chain

DT = 1e-3


def _applied(spec, cmd, sample_every=1, umax=1e9):
    chain = build_chain(spec, DT, len(cmd) * sample_every, sample_every, umax)
    return np.array([chain.apply(np.asarray(cmd, float), k) for k in range(len(cmd) * sample_every)])


def test_constant_delay_of_5ms_shifts_the_command_by_5_steps():
    cmd = np.arange(1.0, 21.0)
    u = _applied(ActuatorSpec(delay=5e-3), cmd)
    assert np.all(u[:5] == 0.0)  # nothing commanded before t = 0
    assert np.array_equal(u[5:], cmd[:-5])


def test_delay_between_controller_samples_uses_the_command_held_at_t_minus_d():
    # controller every 4 physics steps, delay 6 steps: at step k the command of sample floor((k-6)/4)
    cmd = np.array([10.0, 20.0, 30.0, 40.0])
    u = _applied(ActuatorSpec(delay=6e-3), cmd, sample_every=4)
    want = [0 if k < 6 else cmd[(k - 6) // 4] for k in range(16)]
    assert np.array_equal(u, want)


def test_fault_step_scales_after_onset_only():
    u = _applied(ActuatorSpec(fault=0.4, fault_onset=3e-3), np.full(6, 100.0))
    assert np.allclose(u, [100, 100, 100, 40, 40, 40])


def test_saturation_clips_at_umax_after_the_fault_gain():
    chain = build_chain(ActuatorSpec(fault=0.5), DT, 2, 1, umax_default=2000.0)
    assert chain.apply(np.array([6000.0, -3000.0]), 0) == 2000.0
    assert chain.apply(np.array([6000.0, -3000.0]), 1) == -1500.0  # 0.5 * -3000 is inside the limit


def test_inf_umax_disables_saturation():
    chain = build_chain(ActuatorSpec(umax=math.inf), DT, 1, 1, umax_default=2000.0)
    assert chain.apply(np.array([1e6]), 0) == 1e6


def test_fault_profile_table_is_linear_between_points():
    chain = build_chain(ActuatorSpec(fault=((0.0, 0.01), (1.0, 0.0))), DT, 11, 1, 1e9)
    assert np.allclose(chain.gain, 1 - np.arange(11) / 10)


@pytest.mark.parametrize("sample_every", [1, 3])
@pytest.mark.parametrize("delay", [0.0, 2e-3, 2.5e-3, ((0.0, 0.02), (0.0, 4e-3))])
def test_source_is_the_sample_in_force_at_t_minus_d(delay, sample_every):
    spec = ActuatorSpec(delay=delay, fault=0.7, delay_bound=5e-3, delay_rate=1.0)
    chain = build_chain(spec, DT, 30, sample_every, 2000.0)
    d = np.interp(np.arange(30) * DT, *delay) if isinstance(delay, tuple) else np.full(30, delay)
    want = np.floor((np.arange(30) - d / DT) / sample_every + 1e-9)
    assert np.array_equal(chain.source, np.where(want < 0, -1, want)) and chain.source.dtype == np.int64
    assert np.array_equal(chain.delay, d) and np.array_equal(chain.gain, np.full(30, 0.7))
    assert not chain.gain.flags.writeable  # a constant: a broadcast of its value


def test_varying_delay_stays_within_its_bound_and_rate():
    spec = ActuatorSpec.varying_delay(5e-3, 0.3)
    chain = build_chain(spec, DT, 5000, 1, 2000.0)
    assert chain.delay.min() >= 0 and chain.delay.max() <= 5e-3 * (1 + 1e-12)
    assert np.max(np.abs(np.diff(chain.delay))) / DT <= 0.3 * (1 + 1e-6)
    assert chain.delay.max() > 0.99 * 5e-3  # the bound is reached, not just respected


def test_delay_profile_above_its_bound_is_refused():
    spec = ActuatorSpec(delay=lambda t: 0.01 + 0 * t, delay_bound=5e-3, delay_rate=0.0)
    with pytest.raises(TestbedError, match="delay_bound") as e:
        build_chain(spec, DT, 10, 1, 2000.0)
    assert e.value.field == "actuator.delay"


def test_delay_profile_faster_than_its_rate_is_refused():
    spec = ActuatorSpec(delay=lambda t: 5e-3 * (t > 0.005), delay_bound=5e-3, delay_rate=0.5)
    with pytest.raises(TestbedError, match="delay_rate"):
        build_chain(spec, DT, 20, 1, 2000.0)


def test_time_varying_delay_without_bounds_is_refused():
    with pytest.raises(TestbedError, match="delay_bound"):
        build_chain(ActuatorSpec(delay=lambda t: 0 * t), DT, 10, 1, 2000.0)


@pytest.mark.parametrize(
    "spec,field",
    [
        (ActuatorSpec(delay=-1e-3), "actuator.delay"),
        (ActuatorSpec(fault=-0.1), "actuator.fault"),
        (ActuatorSpec(umax=0.0), "actuator.umax"),
        (ActuatorSpec(fault="half"), "actuator.fault"),
    ],
)
def test_bad_actuator_values_name_the_field(spec, field):
    with pytest.raises(TestbedError) as e:
        build_chain(spec, DT, 10, 1, 2000.0)
    assert e.value.field == field
