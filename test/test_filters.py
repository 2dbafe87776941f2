"""Exact discretisation of k/(s+k) and ks/(s+k) (first-order hold) and of the held command."""

import math

from crane_adaptive.core.filters import (
    FilteredRegressor, HeldInputLowPassFilter, HighPassFilter, LowPassFilter)
import numpy as np
import pytest


def exact_low_pass_of_ramp(k, t, y0, u0, slope):
    """Solve y' = k (u - y), u = u0 + slope t, y(0) = y0 in closed form."""
    steady = u0 + slope * t - slope / k
    return steady + (y0 - u0 + slope / k) * math.exp(-k * t)


@pytest.mark.parametrize('k, dt', [(1.0, 0.01), (1.0, 0.5), (25.0, 0.01), (0.1, 1.0)])
def test_low_pass_is_exact_for_piecewise_linear_inputs(k, dt):
    low_pass = LowPassFilter(k, dt)
    low_pass.reset(value=2.0, output=-1.0)
    slope = 3.0
    for n in range(1, 200):
        output = low_pass.update(2.0 + slope * n * dt, dt)
        expected = exact_low_pass_of_ramp(k, n * dt, -1.0, 2.0, slope)
        assert math.isclose(output, expected, rel_tol=1e-11, abs_tol=1e-11)


def test_low_pass_error_on_a_smooth_signal_is_below_the_interpolation_bound():
    k, omega = 1.0, 3.0
    for dt in (0.01, 0.001):
        low_pass = LowPassFilter(k, dt)
        low_pass.reset(0.0, output=0.0)
        worst = 0.0
        for n in range(1, int(20 / dt)):
            t = n * dt
            output = low_pass.update(math.sin(omega * t), dt)
            # Exact response to sin(omega t) from rest.
            gain = k / (k * k + omega * omega)
            exact = gain * (k * math.sin(omega * t) - omega * math.cos(omega * t)
                            + omega * math.exp(-k * t))
            worst = max(worst, abs(output - exact))
        assert worst <= dt * dt / 8 * omega * omega
        assert worst > 0.01 * dt * dt / 8 * omega * omega  # the bound is the right order


def test_high_pass_is_k_times_input_minus_low_pass_and_has_the_right_gain():
    k, omega, dt = 1.0, 0.7, 0.001
    high_pass = HighPassFilter(k, dt)
    high_pass.reset(0.0, output=0.0)
    outputs = np.array([high_pass.update(math.sin(omega * n * dt), dt) for n in range(60000)])
    steady = outputs[-int(2 * math.pi / omega / dt):]
    assert math.isclose(steady.max(), k * omega / math.hypot(k, omega), rel_tol=1e-4)


def test_held_command_filter_is_exact_for_a_zero_order_hold():
    k, dt = 2.0, 0.05
    z = HeldInputLowPassFilter(k, dt)
    levels = [1.0, -3.0, 0.5, 7.0]
    expected = 0.0
    for level in levels:
        z.update(level, dt)
        expected = level + (expected - level) * math.exp(-k * dt)
        assert math.isclose(z.output, expected, rel_tol=1e-13)


def test_a_filter_follows_the_period_of_each_sample_and_no_other_filter_does():
    low_pass, other = LowPassFilter(1.0, 0.01), LowPassFilter(1.0, 0.01)
    low_pass.reset(0.0, output=0.0)
    assert math.isclose(low_pass.update(1.0, 0.5),
                        exact_low_pass_of_ramp(1.0, 0.5, 0.0, 0.0, 2.0), rel_tol=1e-12)
    assert other.coefficients.dt == 0.01
    with pytest.raises(ValueError):
        low_pass.update(2.0, 0.0)


@pytest.mark.parametrize('k', [0.5, 1.0, 2.0])
def test_varphi_bar_equals_high_pass_of_x4_cos_x3_by_the_swapping_lemma(k):
    """(3.22): varphi_bar = ks/(s+k)[x4 cos x3], computed by the (corrected) swapping lemma."""
    dt = 0.001
    regressor = FilteredRegressor(k, dt, cable_length=1.0)
    direct = HighPassFilter(k, dt)
    worst, scale = 0.0, 0.0
    for n in range(20000):
        t = n * dt
        x3 = 0.4 * math.sin(1.1 * t) * (1 - math.exp(-t))
        x4 = 0.4 * (1.1 * math.cos(1.1 * t) * (1 - math.exp(-t))
                    + math.sin(1.1 * t) * math.exp(-t))
        regressor.update(0.0, x3, x4, dt)
        reference = direct.update(x4 * math.cos(x3), dt)
        worst = max(worst, abs(regressor.varphi_bar - reference))
        scale = max(scale, abs(reference))
    assert scale > 0.1
    assert worst < 1e-5 * scale  # both O(dt^2) approximations of the same continuous signal


def test_the_filtered_derivative_is_exact_on_a_ramp_and_matches_its_frequency_response():
    estimator = HighPassFilter(20.0, 0.01)
    for step in range(200):
        velocity = estimator.update(0.3 * step * 0.01, 0.01)
    assert velocity == pytest.approx(0.3, rel=1e-12)

    cutoff, frequency, dt = 20.0, 3.0, 0.001
    estimator = HighPassFilter(cutoff, dt)
    t = np.arange(0.0, 10.0, dt)
    estimates = np.array([estimator.update(math.sin(frequency * time), dt) for time in t])
    response = cutoff * 1j * frequency / (1j * frequency + cutoff)
    expected = np.abs(response) * np.sin(frequency * t + np.angle(response))
    settled = t > 2.0
    assert np.abs(estimates[settled] - expected[settled]).max() < 0.01 * abs(response)
