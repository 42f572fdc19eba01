"""Metrics: ISO 2631-1 Wk against the standard's table, RMS and limit ratios."""

import numpy as np
import pytest

from testbed.metrics import limit_ratios, series_metrics, wk_gain, wk_weighted_rms

# ISO 2631-1:1997 Table 3, Wk (x 1000) at one-third-octave band centres
ISO_WK_TABLE = {
    0.1: 31.2,
    0.2: 121,
    0.5: 418,
    1.0: 482,
    2.0: 531,
    4.0: 967,
    5.0: 1039,
    6.3: 1054,
    8.0: 1036,
    10.0: 988,
    12.5: 902,
    16.0: 768,
    20.0: 636,
    31.5: 405,
    50.0: 246,
    80.0: 132,
}


@pytest.mark.parametrize("f, expected", ISO_WK_TABLE.items())
def test_wk_gain_matches_iso_table(f, expected):
    exact_f = 10 ** (round(10 * np.log10(f)) / 10)  # the standard's exact band centre
    # the table is rounded to 3 digits; it departs from the standard's own Annex A formula
    # by up to 1.4 % (0.125 Hz, 80 Hz), so 2 % is the tightest bound both satisfy
    assert wk_gain(exact_f) * 1000 == pytest.approx(expected, rel=0.02)


def test_wk_weighted_rms_of_a_sine_is_gain_times_rms():
    dt, f = 1e-3, 5.0
    t = np.arange(0, 20, dt)
    acc = 2.0 * np.sin(2 * np.pi * f * t)
    assert wk_weighted_rms(acc, dt) == pytest.approx(2.0 / np.sqrt(2) * wk_gain(f), rel=1e-6)


@pytest.mark.parametrize("n", [1, 2, 7, 1000, 1001])
def test_wk_weighted_rms_is_the_rms_of_the_weighted_record(n):
    # read off the spectrum (Parseval): the RMS of the record weighted bin by bin and transformed back
    acc = np.random.default_rng(n).standard_normal(n) + np.sin(np.arange(n) * 0.3)
    dt = 1e-3
    weighted = np.fft.irfft(np.fft.rfft(acc) * wk_gain(np.fft.rfftfreq(n, dt)), n=n)
    assert wk_weighted_rms(acc, dt) == pytest.approx(np.sqrt(np.mean(weighted**2)), rel=1e-14, abs=1e-300)


def test_limit_ratios(vehicle):
    peaks = {
        "susp_defl": 0.025,
        "dynamic_tyre_load": vehicle.static_tyre_load(),
        "bearing_force": 600.0,
        "u_applied": 3000.0,
    }
    r = limit_ratios(peaks, vehicle)
    assert r == pytest.approx({"susp_defl": 0.5, "dynamic_tyre_load": 1.0, "bearing_force": 0.2, "u_applied": 1.5})


def test_series_metrics_flags_a_violated_limit(vehicle):
    t = np.arange(0, 1, 1e-3)
    s = {
        "t": t,
        "body_acc": np.sin(t),
        "susp_defl": 0.06 * np.sin(t),
        "dynamic_tyre_load": 0 * t,
        "bearing_force": 0 * t,
        "u_applied": 0 * t,
    }
    m = series_metrics(s, vehicle)
    assert m["limits"]["susp_defl"] > 1 and m["limits_ok"] is False
    assert m["rms"]["susp_defl"] == pytest.approx(0.06 * np.sqrt(np.mean(np.sin(t) ** 2)))


def test_a_wheel_lift_off_violates_the_tyre_load_limit(vehicle):
    """The clipped tyre force bottoms out at minus the static load (ratio exactly 1), but the
    wheel has left the road: the unclipped kt |xu - xg| says so, and the limit fails."""
    static = vehicle.static_tyre_load()
    t = np.arange(0, 1, 1e-3)
    # compression up to 0.5 static; extension to 1.5 static/kt, 0.5 static/kt clear of the road
    tyre_defl = static / vehicle.kt * (0.5 + np.sin(2 * np.pi * t))
    dyn = np.maximum(-vehicle.kt * tyre_defl, -static)
    s = {
        "t": t,
        "body_acc": 0 * t,
        "susp_defl": 0 * t,
        "tyre_defl": tyre_defl,
        "dynamic_tyre_load": dyn,
        "bearing_force": 0 * t,
        "u_applied": 0 * t,
    }
    m = series_metrics(s, vehicle)
    assert m["peak"]["dynamic_tyre_load"] == pytest.approx(static)  # clipped: looks like ratio 1
    assert m["limits"]["dynamic_tyre_load"] == pytest.approx(1.5, rel=1e-4) and m["limits_ok"] is False
    assert 0.1 < m["lift_off_fraction"] < 0.5
    s_low = s | {"tyre_defl": 0.6 * tyre_defl, "dynamic_tyre_load": -vehicle.kt * 0.6 * tyre_defl}
    low = series_metrics(s_low, vehicle)
    assert low["limits_ok"] is True and low["lift_off_fraction"] == 0.0
