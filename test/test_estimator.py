"""IV-DREM pieces (3.25)-(3.32) and the convergence of theta_hat."""

import math

from crane_adaptive.core.controllers import make_controller
from crane_adaptive.core.estimator import (
    AveragingFilter, gradient_step, IvDremEstimator, mix, SlidingWindowIntegral)
from crane_adaptive.core.plant import PlantSimulator, SimulationDiverged
from crane_adaptive.core.reference import SetpointGenerator
from crane_adaptive.core.simulator import simulate
import numpy as np
import pytest
from scipy.linalg import expm


def test_sliding_window_is_the_trapezoidal_integral_over_the_last_T():
    rng = np.random.default_rng(7)
    dt, width = 0.01, 1.5
    window = SlidingWindowIntegral(width)
    samples = rng.normal(size=(2000, 6))
    for n, sample in enumerate(samples):
        value = window.update(n * dt, dt, tuple(sample))
        first = max(0, n - int(round(width / dt)))
        expected = np.trapezoid(samples[first:n + 1], dx=dt, axis=0) if n else np.zeros(6)
        assert np.allclose(value, expected, rtol=1e-12, atol=1e-12)


def test_sliding_window_sum_does_not_drift_over_long_runs():
    """Large, varying integrands for 2e5 samples: the window still equals a fresh sum."""
    rng = np.random.default_rng(10)
    dt, width = 0.01, 0.5
    window = SlidingWindowIntegral(width)
    scales = np.array([1e6, 1e3, 3.0, 1e-3, 7.0, 1e8])
    samples = rng.normal(size=(200000, 6)) * scales + 3 * scales
    for n, sample in enumerate(samples):
        window.update(n * dt, dt, tuple(sample))
    increments = 0.5 * dt * (samples[-50:] + samples[-51:-1])
    expected = np.array([math.fsum(column) for column in increments.T])
    # A plain running sum drifts to ~5e-14 of the scale here; the restarted sum stays ~1e-15.
    assert np.all(np.abs(np.array(window.value) - expected) < 1e-14 * scales * width)


def test_sliding_window_follows_a_changing_sample_period():
    """Periods of 10 ms, then 30 ms, then 5 ms: the window still holds the last T seconds."""
    rng = np.random.default_rng(11)
    width = 0.6
    window = SlidingWindowIntegral(width)
    times, samples = [0.0], [tuple(rng.normal(size=6))]
    window.update(0.0, 0.0, samples[0])
    for dt, count in ((0.01, 100), (0.03, 40), (0.005, 300), (0.03, 40)):
        for _ in range(count):
            times.append(times[-1] + dt)
            samples.append(tuple(rng.normal(size=6)))
            value = window.update(times[-1], dt, samples[-1])
            t = np.array(times)
            # Periods that start no earlier than t - T - dt/2 are in the window.
            inside = np.flatnonzero(t[:-1] >= t[-1] - width - 0.5 * dt)
            data = np.array(samples)
            expected = sum(0.5 * (t[i + 1] - t[i]) * (data[i] + data[i + 1]) for i in inside)
            assert np.allclose(value, expected, rtol=1e-12, atol=1e-12)


def test_averaging_with_p_1_is_the_running_mean():
    averaging = AveragingFilter(offset=1.0, power=1.0, initial_time=0.0, size=6)
    dt = 0.01
    signal = [tuple(math.sin(0.3 * n * dt + j) for j in range(6)) for n in range(3000)]
    for n, sample in enumerate(signal):
        value = averaging.update(n * dt, sample)
    t = (len(signal) - 1) * dt
    integral = np.trapezoid(np.array(signal), dx=dt, axis=0)
    assert np.allclose(value, integral / (1.0 + t), rtol=1e-12, atol=1e-12)


def test_averaging_of_a_constant_is_exact_for_any_power():
    averaging = AveragingFilter(offset=9.0, power=2.5, initial_time=3.0, size=6)
    constant = (2.0, -1.0, 0.5, 4.0, 0.0, 1.0)
    for n in range(500):
        value = averaging.update(3.0 + 0.02 * n, constant)
    weight = averaging.weight(3.0 + 0.02 * 499)
    assert averaging.weight(3.0) == 9.0
    assert np.allclose(value, np.array(constant) * (weight - 9.0) / weight, rtol=1e-12)


def test_mixing_with_normalised_y_gives_delta_theta_exactly():
    rng = np.random.default_rng(8)
    theta = np.array([4660.0, 800.0])
    for _ in range(200):
        phi = rng.normal(size=(2, 2)) * 10 ** rng.uniform(-3, 3)
        y = phi @ theta
        delta, mixed, scale = mix((*y, *phi.ravel()))
        assert math.isclose(delta, np.linalg.det(phi) / scale ** 2, rel_tol=1e-9,
                            abs_tol=1e-300)
        assert np.allclose(mixed, delta * theta, rtol=1e-8, atol=1e-12 * abs(delta) * 4660)
        # The printed definition, adj(Phi / c) Y, is off by the factor c = 1 + ||Phi||.
        printed = (np.array([[phi[1, 1], -phi[0, 1]], [-phi[1, 0], phi[0, 0]]]) / scale) @ y
        assert np.allclose(printed, scale * delta * theta, rtol=1e-8)


def test_gradient_step_is_the_exact_solution_and_stable_for_any_gain():
    theta_hat = (1.0, -2.0)
    delta, mixed = 0.3, (0.6, 0.9)
    for gain, dt in ((10.0, 0.01), (1e4, 0.01), (1e12, 0.01)):
        stepped = gradient_step(theta_hat, delta, mixed, gain, dt)
        # theta' = -gain delta^2 theta + gain delta Ycal, with Delta, Ycal held.
        augmented = np.zeros((3, 3))
        augmented[:2, :2] = -gain * delta * delta * np.eye(2)
        augmented[:2, 2] = gain * delta * np.array(mixed)
        exact = (expm(augmented * dt) @ np.array([*theta_hat, 1.0]))[:2]
        assert np.allclose(stepped, exact, rtol=1e-9, atol=1e-12)
        target = np.array(mixed) / delta
        assert np.all(np.abs(np.array(stepped) - target) <= np.abs(np.array(theta_hat) - target))
    assert gradient_step(theta_hat, 0.0, (0.0, 0.0), 1e4, 0.01) == theta_hat


def test_estimator_recovers_theta_from_a_noise_free_regression():
    rng = np.random.default_rng(9)
    theta = np.array([4660.0, 800.0])
    estimator = IvDremEstimator(window=2.0, averaging_offset=1.0, averaging_power=1.0,
                                initial_time=0.0, adaptation_gain=1e3,
                                initial_estimate=(100.0, 100.0))
    dt = 0.01
    for n in range(6000):
        t = n * dt
        varphi = (math.sin(t) + 0.1 * rng.normal(), math.cos(0.7 * t))
        zeta = (math.sin(t), math.cos(0.7 * t) + 0.2 * math.sin(3 * t))
        z = float(np.dot(varphi, theta))
        estimator.update(t, dt if n else 0.0, zeta, z, varphi)
    assert np.allclose(estimator.theta_hat, theta, rtol=1e-3)


@pytest.mark.slow
def test_theta_hat_converges_within_1_percent_without_disturbance(paper_config):
    from crane_adaptive.core.simulator import simulate
    config = paper_config.with_parameters(disturbance={'amplitude': 0.0, 'offset': 0.0})
    run = simulate(config, duration=1600.0, rate=100.0)
    error = np.abs(run.theta_hat - config.crane.theta) / config.crane.theta
    within = np.all(error < 0.01, axis=1)
    assert within[-1]
    settle = run['t'][np.flatnonzero(~within)[-1] + 1]
    # With the paper's gamma the excitation is weak: hundreds of seconds (measured: ~1410 s).
    assert 200.0 < settle < 1600.0
    assert np.all(error[-1] < 0.01)


@pytest.mark.slow
def test_theta_hat_converges_under_the_papers_disturbance(paper_run_2000s):
    theta = np.array(paper_run_2000s.config.crane.theta)
    final = paper_run_2000s.theta_hat[-1]
    relative = np.abs(final - theta) / theta
    assert relative[0] < 0.02 and relative[1] < 0.05
    # The error shrinks: each 500 s it is smaller than the one before.
    samples = paper_run_2000s.theta_hat[::50000]
    errors = np.abs(samples - theta) / theta
    assert np.all(np.diff(errors, axis=0) < 0)


@pytest.mark.slow
def test_theta_hat_does_not_depend_on_the_sample_rate(paper_config, paper_run_200s):
    from crane_adaptive.core.simulator import simulate
    fine = simulate(paper_config, duration=200.0, rate=1000.0).theta_hat[-1]
    coarse = paper_run_200s.theta_hat[-1]
    assert np.all(np.abs(fine - coarse) / np.abs(fine) < 0.01)


# -- the projection (D10) ----------------------------------------------------------------
def test_the_projection_changes_nothing_on_the_paper_scenario(paper_config):
    bounded = simulate(paper_config, duration=200.0)
    loose = simulate(paper_config.with_parameters(
        safety={'theta_min': (1e-9, 0.0), 'theta_max': (1e12, 1e12)}), duration=200.0)
    assert np.array_equal(bounded.theta_hat, loose.theta_hat)
    assert np.array_equal(bounded['force'], loose['force'])
    low, high = paper_config.safety.theta_min, paper_config.safety.theta_max
    assert (bounded['M_hat'] > low[0]).all() and (bounded['M_hat'] < high[0]).all()
    assert (bounded['m_hat'] > low[1]).all() and (bounded['m_hat'] < high[1]).all()


def closed_loop_without_supervision(config, unbounded, seconds=60.0):
    """Run controller and plant directly (no swing fault), the estimator unbounded or not."""
    controller = make_controller('adaptive', config)
    if unbounded:
        controller.estimator.lower_bound = (-math.inf, -math.inf)
        controller.estimator.upper_bound = (math.inf, math.inf)
    plant = PlantSimulator(config, 100.0)
    setpoint = SetpointGenerator(config.reference, 0.0, 0.0)
    x, x1d, lowest_mass, largest_swing = plant.state, setpoint.value, math.inf, 0.0
    for _ in range(int(seconds * 100)):
        output = controller.update(x, x1d, 0.01)
        lowest_mass = min(lowest_mass, output.theta_hat[0])
        x = plant.advance(output.force)
        largest_swing = max(largest_swing, abs(x[2]))
        x1d = setpoint.advance(0.01)
    return lowest_mass, largest_swing


def test_the_projection_prevents_a_blow_up_from_a_bad_initial_estimate(paper_config):
    # m_hat(t0) 25 times too large and a fast adaptation drive M_hat negative without bounds:
    # phi^T theta_hat changes sign, the law pushes the wrong way and the payload swings over.
    bad = paper_config.with_parameters(controller={'initial_estimate': (2330.0, 20000.0),
                                                   'adaptation_gain': 1.0e6},
                                       safety={'max_effort': 1.0e9})
    with pytest.raises(SimulationDiverged):
        closed_loop_without_supervision(bad, unbounded=True)
    lowest_mass, largest_swing = closed_loop_without_supervision(bad, unbounded=False)
    assert lowest_mass >= bad.safety.theta_min[0]
    assert largest_swing < math.radians(60.0)


def test_the_initial_estimate_is_projected_too(paper_config):
    config = paper_config.with_parameters(safety={'theta_min': (3000.0, 100.0)})
    assert make_controller('adaptive', config).theta_hat == (3000.0, 100.0)
