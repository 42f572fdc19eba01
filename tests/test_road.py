"""Roads: ISO 8608 PSD, reproducibility by seed, the bump of eq. (68)."""

import numpy as np
import pytest
import scipy.signal

from testbed.errors import TestbedError
from testbed.road import Bump, ISORoad, parse_road


@pytest.fixture(scope="module")
def long_class_b():
    road = ISORoad("B", seed=7)
    return road, road.profile(length=40_000.0)  # the default 1 cm grid


def _octave_band_power(f, p, lo):
    band = (f >= lo) & (f < 2 * lo)
    return np.trapezoid(p[band], f[band])


def test_profile_psd_matches_filter_psd_in_octave_bands(long_class_b):
    road, prof = long_class_b
    # 800 m segments: 0.00125 cycle/m resolution; 50 segments (99 with overlap)
    f, p = scipy.signal.welch(prof.h, fs=1 / prof.spacing, nperseg=80_000)
    fine = np.geomspace(1e-3, 25, 200_000)
    for lo in 0.01 * 2.0 ** np.arange(10):  # octaves from 0.01 to 10.24 cycle/m
        est = _octave_band_power(f, p, lo)
        band = (fine >= lo) & (fine < 2 * lo)
        target = np.trapezoid(road.psd(fine[band]), fine[band])
        # lowest octave: 8 bins of ~50 independent periodograms, 5 % standard error, so 15 % is
        # 3 sigma; the grid's aliasing adds at most 3.3 % at 10 cycle/m (1 cm spacing)
        assert est / target == pytest.approx(1.0, abs=0.15), f"octave from {lo:g} cycle/m"


def test_filter_psd_is_iso_target_above_the_cutoff():
    road = ISORoad("B")
    n = np.geomspace(0.1, 10, 50)
    # n_c = 0.011: (n_c/n)^2 <= 1.3 % at n >= 0.1 cycle/m
    np.testing.assert_allclose(road.psd(n) / road.iso_target(n), 1.0, atol=0.013)


def test_unit_intensity_convention_doubles_the_psd():
    n = np.array([0.5])
    assert ISORoad("B", noise="unit-intensity").psd(n) == pytest.approx(2 * ISORoad("B").psd(n))


def test_class_b_profile_rms_matches_stationary_variance(long_class_b):
    road, prof = long_class_b
    # 40 km is ~440 correlation lengths (1/(2 pi n_c) = 14.5 m): ~5 % sampling error on the variance
    assert np.std(prof.h) == pytest.approx(np.sqrt(road.variance), rel=0.08)


def test_iso_classes_step_by_a_factor_of_four():
    assert ISORoad("C").gq / ISORoad("B").gq == 4.0
    assert ISORoad("A").gq == 16e-6


def test_same_seed_gives_same_road_and_longer_road_extends_it():
    a = ISORoad("C", seed=3).profile(200.0)
    b = ISORoad("C", seed=3).profile(200.0)
    c = ISORoad("C", seed=3).profile(400.0)
    np.testing.assert_array_equal(a.h, b.h)
    np.testing.assert_array_equal(a.h, c.h[: a.h.size])
    assert not np.array_equal(a.h, ISORoad("C", seed=4).profile(200.0).h)


def test_bump_matches_eq_68():
    bump = Bump(height=0.1, length=2.0, start=1.0)
    prof = bump.profile(5.0)
    assert prof.height(2.0) == pytest.approx(0.1)
    assert prof.height(1.0) == 0.0 and prof.height(3.0) == pytest.approx(0.0, abs=1e-15)
    assert prof.height(1.5) == pytest.approx(0.05)
    assert prof.height(4.0) == 0.0


def test_at_speed_time_samples_and_exact_mean_velocity():
    prof = Bump().profile(10.0)
    v = 25 / 3.6
    t, xg, xg_dot = prof.at_speed(v, dt=1e-3, duration=1.0)
    assert t.size == 1001 and xg_dot.size == 1000
    # bump crossed in l/v = 0.288 s; peak height a at mid-time
    assert xg[int(round(1.0 / v / 1e-3))] == pytest.approx(0.1, abs=1e-4)
    np.testing.assert_allclose(np.cumsum(xg_dot) * 1e-3, xg[1:] - xg[0], atol=1e-12)


def test_road_too_short_is_refused():
    with pytest.raises(TestbedError, match="too short"):
        Bump().profile(3.0).at_speed(10.0, 1e-3, 1.0)


@pytest.mark.parametrize("bad", [dict(road_class="Z"), dict(noise="pink"), dict(cutoff=-1.0), dict(seed=-1)])
def test_bad_iso_parameters_are_refused(bad):
    with pytest.raises(TestbedError):
        ISORoad(**bad)


def test_parse_road_names():
    assert parse_road("iso-b").road_class == "B"
    assert isinstance(parse_road("bump"), Bump)
    with pytest.raises(TestbedError, match="accepted: bump, iso-a"):
        parse_road("gravel")
