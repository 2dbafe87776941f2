"""Payload changes: forgetting (D14), the reset (D15), the schedule, re-identification."""

import math

from crane_adaptive.core.config import ConfigError, CraneConfig
from crane_adaptive.core.controllers import make_loop
from crane_adaptive.core.estimator import AveragingFilter, gradient_step, mix
from crane_adaptive.core.metrics import true_theta_series
from crane_adaptive.core.plant import PlantSimulator
from crane_adaptive.core.scenarios import scenario
from crane_adaptive.core.simulator import simulate
from crane_adaptive.core.units import NANOSECONDS
from crane_adaptive.study.identification import (
    identification_time, payload_change_times, reidentification_times,
    result_identification_time, result_reidentification_times)
import numpy as np
import pytest
from scipy.integrate import quad


# -- D14: forgetting ---------------------------------------------------------------------------

def _weight(t, offset, power, start, forgetting):
    """F(t) = (F0 + t^p - t0^p) e^{lambda (t - t0)} (D14), computed directly."""
    return (offset + t ** power - start ** power) * math.exp(forgetting * (t - start))


def _weight_rate(t, offset, power, start, forgetting):
    """F'(t) of :func:`_weight`."""
    polynomial = offset + t ** power - start ** power
    return (power * t ** (power - 1.0) + forgetting * polynomial) * \
        math.exp(forgetting * (t - start))


@pytest.mark.parametrize('power', [1.0, 2.5])
def test_averaging_with_forgetting_is_the_exponentially_weighted_integral(power):
    """X(t) = int F' v / F(t) (X(t0) = 0), to O(h^2): the trapezoid in the measure dF."""
    offset, start, forgetting, end = 0.5, 0.0, 0.05, 60.0

    def signal(t):
        return math.sin(0.7 * t) + 0.3 * math.cos(0.13 * t) + 2.0

    def run(h):
        averaging = AveragingFilter(offset, power, start, size=1, forgetting=forgetting)
        for n in range(int(round(end / h)) + 1):
            averaging.update(start + n * h, [signal(start + n * h)])
        return averaging.value[0]

    integral, _ = quad(lambda s: _weight_rate(s, offset, power, start, forgetting) * signal(s),
                       start, end, limit=400, epsabs=1e-13, epsrel=1e-13)
    exact = integral / _weight(end, offset, power, start, forgetting)
    coarse, fine = abs(run(0.02) - exact), abs(run(0.01) - exact)
    assert fine < 2e-5
    assert 3.0 < coarse / fine < 5.0  # second order


def test_forgetting_tends_to_the_papers_averaging_and_zero_is_exactly_it():
    rng = np.random.default_rng(3)
    samples = rng.normal(size=(3000, 6)) + 1.0
    paper = AveragingFilter(1.0, 1.0, 0.0)
    off = AveragingFilter(1.0, 1.0, 0.0, forgetting=0.0)
    faint = AveragingFilter(1.0, 1.0, 0.0, forgetting=1e-10)
    for n, sample in enumerate(samples):
        t = 0.01 * n
        assert off.update(t, sample) == paper.update(t, sample)  # bit for bit
        faint.update(t, sample)
    # p = 1, t0 = 0: the running mean with a one-second prior at 0 (D7)
    increments = 0.5 * 0.01 * (samples[1:] + samples[:-1])
    expected = increments.sum(axis=0) / (1.0 + 0.01 * (len(samples) - 1))
    assert np.allclose(paper.value, expected, rtol=1e-12)
    assert np.allclose(faint.value, paper.value, rtol=1e-8)


def test_forgetting_bounds_the_memory_of_an_old_sample():
    """
    Fade a pulse of v over [0, 10] s at least as e^{-lambda (t - 10)}.

    The paper's average keeps it as 10 / (1 + t).
    """
    h, forgetting = 0.01, 0.02
    paper = AveragingFilter(1.0, 1.0, 0.0, size=1)
    forgetful = AveragingFilter(1.0, 1.0, 0.0, size=1, forgetting=forgetting)
    for n in range(int(round(400.0 / h)) + 1):
        t = n * h
        value = [1.0 if t <= 10.0 else 0.0]
        paper.update(t, value)
        forgetful.update(t, value)
    assert paper.value[0] == pytest.approx(10.0 / 401.0, rel=1e-2)
    assert 0.0 < forgetful.value[0] < math.exp(-forgetting * 390.0)
    assert forgetful.value[0] < 1e-3 * paper.value[0]


def _synthetic_estimate(forgetting, residual, duration=400.0, h=0.01, gain=1e3):
    """
    theta_hat of (3.29) + (3.32) on averaged window signals psi(t), vartheta = psi theta + w.

    Returns (theta, theta_hat, the averaged Phi and W at the end).
    """
    theta = np.array([3.0, -1.5])
    averaging = AveragingFilter(1.0, 1.0, 0.0, forgetting=forgetting)
    residual_average = AveragingFilter(1.0, 1.0, 0.0, size=2, forgetting=forgetting)
    estimate = (0.0, 0.0)
    for n in range(int(round(duration / h)) + 1):
        t = n * h
        psi = np.array([[2.0 + math.sin(0.5 * t), 0.4 * math.cos(0.3 * t)],
                        [0.2 * math.sin(0.2 * t), 1.5 + 0.5 * math.cos(0.9 * t)]])
        w = np.asarray(residual(t))
        vartheta = psi @ theta + w
        averaged = averaging.update(t, [*vartheta, *psi.ravel()])
        residual_average.update(t, list(w))
        delta, mixed, _ = mix(averaged)
        if n:
            estimate = gradient_step(estimate, delta, mixed, gain, h)
    phi = np.array(averaging.value[2:]).reshape(2, 2)
    return theta, np.array(estimate), phi, np.array(residual_average.value)


def test_with_forgetting_theta_hat_converges_to_the_neighbourhood_phi_inverse_w():
    """
    D14: Ycal = Delta theta + Wcal exactly, so theta_hat -> theta + Phi_F^-1 W_F.

    |theta_hat - theta| <= ||Phi_F^-1|| sup |w|; a vanishing residual gives theta exactly.
    """
    def bias(t):
        return (0.05 + 0.02 * math.sin(1.3 * t), -0.03)

    theta, estimate, phi, averaged_w = _synthetic_estimate(0.05, bias)
    predicted = theta + np.linalg.solve(phi, averaged_w)
    assert np.allclose(estimate, predicted, atol=2e-3)
    bound = np.linalg.norm(np.linalg.inv(phi), 2) * math.hypot(0.07, 0.03)
    assert 0.01 < np.linalg.norm(estimate - theta) <= bound  # a neighbourhood, not theta
    theta, estimate, _, _ = _synthetic_estimate(0.05, lambda t: (math.exp(-0.2 * t), 0.0))
    assert np.allclose(estimate, theta, atol=1e-4)


def test_forgetting_keeps_theta_hat_bounded_and_near_theta_on_the_paper_scenario(paper_config):
    config = paper_config.with_parameters(controller={
        'window': 40.0, 'adaptation_gain': 2e4, 'averaging_power': 2.0,
        'averaging_offset': 1.0, 'filter_gain': 5.0, 'forgetting': 0.005})
    result = simulate(config, duration=1500.0, rate=100.0)
    theta = np.array(config.crane.theta)
    error = np.abs(result.theta_hat - theta) / theta
    assert np.all(np.isfinite(result.theta_hat))
    late = result['t'] >= 750.0
    # With the paper's disturbance the residual does not vanish: a neighbourhood of theta.
    assert error[late, 0].max() < 0.02 and error[late, 1].max() < 0.05
    assert result_identification_time(result) < 750.0


# -- the payload schedule ----------------------------------------------------------------------

def test_the_schedule_is_the_single_step_and_the_parallel_lists_in_time_order():
    faults = CraneConfig().faults
    assert faults.payload_steps == ()  # all off by default
    stepped = CraneConfig().with_parameters(faults={
        'payload_step_time': 500.0, 'payload_step_factor': 2.0,
        'payload_step_times': [900.0, 100.0, 300.0], 'payload_step_factors': [0.5, 1.5, 1.0]})
    assert stepped.faults.payload_steps == ((100.0, 1.5), (500.0, 2.0), (900.0, 0.5))
    with pytest.raises(ConfigError, match='parallel'):
        CraneConfig().with_parameters(faults={'payload_step_times': [1.0, 2.0]})
    with pytest.raises(ConfigError, match='one or more'):
        CraneConfig().with_parameters(faults={'payload_step_times': []})
    with pytest.raises(ConfigError, match=r'payload_step_factors\[1\]'):
        CraneConfig().with_parameters(faults={'payload_step_times': [1.0, 2.0],
                                              'payload_step_factors': [1.5, -1.0]})


def test_the_plant_follows_the_schedule_and_the_true_theta_series_too(paper_config):
    config = paper_config.with_parameters(faults={
        'payload_step_times': [0.05, 0.1], 'payload_step_factors': [1.5, 0.5]})
    simulator = PlantSimulator(config, 100.0)
    masses = []
    for _ in range(15):
        simulator.advance(0.0)
        masses.append(simulator.plant.crane.payload_mass)
    assert masses[:5] == [800.0] * 5  # steps 0..4 integrate over [0, 0.05)
    assert masses[5:10] == [1200.0] * 5 and masses[10:] == [600.0] * 5

    result = simulate(config, duration=0.2, rate=100.0)
    truth = true_theta_series(result)
    # the m the plant integrates over the period after each sample
    assert list(truth[:15, 1]) == [800.0] * 5 + [1200.0] * 5 + [600.0] * 5
    assert payload_change_times(result) == pytest.approx([0.05, 0.1])


def test_a_single_step_gives_the_same_run_as_the_same_step_in_the_schedule(paper_config):
    single = paper_config.with_parameters(faults={'payload_step_time': 20.0,
                                                  'payload_step_factor': 1.5})
    listed = paper_config.with_parameters(faults={'payload_step_times': [20.0],
                                                  'payload_step_factors': [1.5]})
    first, second = simulate(single, duration=40.0), simulate(listed, duration=40.0)
    assert np.array_equal(first.log, second.log)


# -- re-identification --------------------------------------------------------------------------

def test_reidentification_times_are_counted_from_each_change_to_the_next():
    t = np.arange(0.0, 30.0, 1.0)
    truth = np.tile([100.0, 10.0], (t.size, 1))
    truth[10:, 1] = 20.0
    truth[20:, 1] = 10.0
    estimate = truth.copy()
    estimate[10:14, 1] = 15.0  # back inside at 14 s: 4 s after the change
    estimate[16, 1] = 25.0  # out again at 16 s: settled from 17 s, 7 s after the change
    estimate[20:, 1] = 20.0  # never follows the last change
    assert reidentification_times(t, estimate, truth) == [7.0, math.inf]
    assert identification_time(t, estimate, truth) == math.inf
    estimate[22:, 1] = 10.2  # within 5 %
    assert reidentification_times(t, estimate, truth) == [7.0, 2.0]
    assert reidentification_times(t, truth, truth) == [0.0, 0.0]
    assert reidentification_times(t[:10], truth[:10], truth[:10]) == []


# -- D15: the reset ------------------------------------------------------------------------------

@pytest.mark.parametrize('source', ['theta_hat', 'initial_estimate'])
def test_a_reset_restarts_the_filters_from_the_chosen_theta_hat_and_keeps_the_loop(
        paper_config, source):
    config = paper_config.with_parameters(controller={'window': 0.5, 'adaptation_gain': 1e6})
    loop = make_loop(config)
    simulator = PlantSimulator(config, 100.0)
    for _ in range(500):
        stamp = int(round(simulator.time * NANOSECONDS))
        loop.on_reference(10.0)
        output = loop.on_measurement(stamp, simulator.measurement())
        simulator.advance(output.force)
    before = output.theta_hat
    assert before != pytest.approx(config.controller.initial_estimate, rel=1e-3)
    old = loop.controller
    assert old.time == pytest.approx(4.99) and len(old.estimator.window._periods) == 50
    started = loop.reset_estimate(source)
    expected = before if source == 'theta_hat' else config.controller.initial_estimate
    assert started == pytest.approx(tuple(expected), rel=1e-12) and loop.resets == 1
    fresh = loop.controller
    assert fresh is not old and fresh.time is None and fresh.estimator.averaging.value == [0.0] * 6
    assert fresh.estimator is not old.estimator and fresh.instrument is not old.instrument
    # The (3.22) filters of the measured state and the applied force go on (D15).
    assert fresh.regressor is old.regressor and fresh.command_filter is old.command_filter
    assert loop.setpoint == 10.0 and loop.mode == 'running' and loop.restarts == 0
    stamp = int(round(simulator.time * NANOSECONDS))
    loop.on_reference(10.0)
    output = loop.on_measurement(stamp, simulator.measurement())
    # The first update after the reset starts at its theta_hat, the averaging at F0, t0.
    assert output.theta_hat == pytest.approx(tuple(expected), rel=1e-12)
    assert fresh.time == config.controller.initial_time
    assert fresh.estimator.averaging._weight == config.controller.averaging_offset
    with pytest.raises(ValueError, match='reset source'):
        loop.reset_estimate('zero')


def test_the_reset_schedule_resets_at_the_payload_changes_only(paper_config):
    base = paper_config.with_parameters(
        controller={'window': 40.0, 'adaptation_gain': 2e4, 'averaging_power': 2.0,
                    'filter_gain': 5.0},
        faults={'payload_step_times': [400.0], 'payload_step_factors': [1.5]})
    reset = base.with_parameters(simulation={'estimate_reset': 'payload_steps'})
    without, with_reset = simulate(base, duration=800.0), simulate(reset, duration=800.0)
    step = int(round(400.0 * 100))
    assert np.array_equal(without.log[:step], with_reset.log[:step])  # the same until then
    assert with_reset.theta_hat[step] == pytest.approx(with_reset.theta_hat[step - 1])
    # The command does not jump at the reset: the same force at the reset sample (the same
    # varphi and z; theta_hat short of one gradient step), and little difference in the
    # second after it, while the held force is about 500 N (a restart of the (3.22) filters
    # too would drop z to 0 there).
    assert with_reset['force'][step] == pytest.approx(without['force'][step], rel=1e-6)
    assert abs(without['force'][step]) > 300.0
    assert np.abs(with_reset['force'][step:step + 100] - without['force'][step:step + 100]).max() \
        < 0.1 * abs(without['force'][step])
    assert not np.array_equal(without.log[step + 1:], with_reset.log[step + 1:])
    # The paper's averaging has all but stopped by 400 s (F'/F = 2/t): without a reset m_hat
    # follows slowly; with fresh filters it settles on the new payload within 300 s.
    reset_time, = result_reidentification_times(with_reset)
    plain_time, = result_reidentification_times(without)
    assert reset_time <= 300.0 and reset_time < plain_time


def test_the_payload_changes_scenario_lifts_sets_down_and_lifts_again():
    config = scenario('payload_changes').config()
    assert config.faults.payload_steps == ((800.0, 1.5), (1600.0, 1.0 / 1.5), (2400.0, 1.5))
    assert config.simulation.duration == 3200.0


def test_the_report_compares_the_tuned_settings_with_the_papers_crane_by_crane():
    from crane_adaptive.study.payload_report import family_targets

    def crane(index, hold, failed=False, versus_oracle=1.0):
        return {'index': index, 'settled_hold_error': hold, 'failed': failed,
                'hold_error_ratio': versus_oracle}

    def setting(name, cranes, median, swing):
        return {'name': name, 'cranes': cranes,
                'summary': {'identification_time': {'median': median},
                            'max_swing_deg': {'max': swing}}}
    document = {'seed': 1001, 'duration': 2000.0, 'settings': [
        setting('paper', [crane(0, 0.10), crane(1, 0.20, versus_oracle=0.8), crane(2, 0.30),
                          crane(3, 0.1, True)],
                None, 9.0),  # None: JSON for never (inf)
        setting('tuned', [crane(0, 0.105), crane(1, 0.25), crane(2, 0.1, True),
                          crane(3, 0.5)], 400.0, 20.0)]}
    targets = family_targets(document, 'paper', 'tuned')
    assert targets['paper_median'] == math.inf and targets['tuned_median'] == 400.0
    assert targets['diverged'] == [2]  # crane 3: the paper's run failed, not compared
    # crane 1: 1.25 x the paper's, 1.0 x its own oracle, where the paper's is 0.8 x its oracle
    assert targets['worse'] == [(1, pytest.approx(1.25), 1.0, 0.8)]
    assert targets['worst_ratio'] == pytest.approx(1.25)


def test_the_report_of_a_run_that_diverged_says_so_with_its_reason():
    """A diverged tuned run (no re-identification times, no figures) is reported, not a crash."""
    from crane_adaptive.core.plant import PHYSICS
    from crane_adaptive.study.evaluate import diverged_row
    from crane_adaptive.study.payload_report import report

    def row(identified, times):
        return {'failed': False, 'identification_time': identified, 'settled_hold_error': 0.02,
                'max_swing_deg': 5.0, 'max_force': 6000.0, 'rms_force': 900.0,
                'settled_force_variation': 3.0, 'reidentification_times': times}

    names = ['paper', 'tuned']
    runs = {(case, name): row(300.0, [100.0, 200.0, 150.0] if case == 'changes' else [100.0])
            for case in ('clean', 'noise', 'step', 'changes') for name in [*names, 'oracle']}
    runs[('step', 'tuned + reset')] = diverged_row('diverged at t = 650 s', PHYSICS, 1.0)
    runs[('changes', 'tuned')] = diverged_row('diverged at t = 900 s', PHYSICS, 1.0)
    runs[('noise', 'tuned')] = diverged_row('diverged at t = 10 s', PHYSICS, 1.0)
    text = '\n'.join(report(runs, None, None, {'controller.window': 5.0}, names))
    with_reset = next(line for line in text.splitlines() if 'with a reset' in line)
    assert '| diverged (diverged at t = 650 s) |' in with_reset and '**not met**' in with_reset
    forgetting = next(line for line in text.splitlines() if 'forgetting alone' in line)
    assert '| 100 s |' in forgetting  # the step without a reset did not diverge
    tuned_changes = next(line for line in text.splitlines() if line.startswith('| tuned | 100'))
    assert '| diverged (diverged at t = 900 s) |' in tuned_changes
    assert any(line.startswith('| noise | tuned | never |') for line in text.splitlines())
