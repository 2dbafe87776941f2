"""Closed-loop behaviour of the ideal law (3.23) and the adaptive law (3.31)+(3.32)."""

import math

from crane_adaptive.core.metrics import hold_phase_cycles, summarize
from crane_adaptive.core.simulator import simulate
import numpy as np
import pytest


@pytest.fixture(scope='module')
def undisturbed(paper_config):
    return paper_config.with_parameters(disturbance={'amplitude': 0.0, 'offset': 0.0})


def test_ideal_law_makes_the_trolley_follow_the_reference_model(undisturbed):
    errors = {}
    for rate in (100.0, 1000.0):
        run = simulate(undisturbed, duration=80.0, rate=rate, controller_kind='ideal')
        errors[rate] = np.abs(run['q1'] - run['x1_ref']).max()
        assert np.abs(run['q1'] - run['x1d']).max() > 3.0  # the model lags the 2 m/s ramps...
    assert errors[100.0] < 0.02                             # ...and the trolley follows it
    # What is left is the zero-order hold of the command: first order in the period.
    assert 5.0 < errors[100.0] / errors[1000.0] < 20.0


def test_ideal_law_final_position_is_the_setpoint(undisturbed):
    run = simulate(undisturbed, duration=20.0, rate=100.0, controller_kind='ideal')
    assert math.isclose(run['q1'][-1], 10.0, abs_tol=1e-3)
    assert abs(run['q2'][-1]) < 1e-4


def test_adaptive_law_keeps_the_swing_below_10_degrees(paper_run_2000s):
    assert np.degrees(np.abs(paper_run_2000s['q2']).max()) < 10.0


def test_hold_phase_error_shrinks_cycle_after_cycle_from_the_second_for_each_polarity(
        paper_run_200s):
    """From cycle 2 on: the first +10 m hold comes before the reference model has settled."""
    cycles = hold_phase_cycles(paper_run_200s)
    assert len(cycles) == 5
    for polarity in ('positive', 'negative'):
        errors = [row[polarity]['max_trolley_error'] for row in cycles[1:]]
        assert all(later < earlier for earlier, later in zip(errors, errors[1:])), errors


@pytest.mark.slow
def test_hold_phase_error_keeps_shrinking_over_2000_s(paper_run_2000s):
    cycles = hold_phase_cycles(paper_run_2000s)
    for polarity in ('positive', 'negative'):
        errors = np.array([row[polarity]['max_trolley_error'] for row in cycles[1:]])
        assert np.all(np.diff(errors) < 0)
        assert errors[-1] < 0.25 * errors[0]  # measured: 1/20 (positive), 1/6 (negative)


def test_summary_reports_the_run(paper_run_200s):
    summary = summarize(paper_run_200s)
    assert summary['theta_hat_final']['M_hat'] == paper_run_200s.theta_hat[-1, 0]
    assert math.isclose(summary['max_swing_deg'],
                        np.degrees(np.abs(paper_run_200s['q2']).max()))
    assert summary['max_force'] == np.abs(paper_run_200s['force']).max()
    assert [row['cycle'] for row in summary['hold_phases']] == [1, 2, 3, 4, 5]


def test_residual_swing_is_small_once_the_reference_has_settled(paper_run_200s):
    summary = summarize(paper_run_200s)
    last = summary['hold_phases'][-1]
    assert summary['residual_swing_deg'] == max(last['positive']['residual_swing_deg'],
                                                last['negative']['residual_swing_deg'])
    assert summary['residual_swing_deg'] < 0.1 * summary['max_swing_deg']


def test_the_command_is_saturated_and_the_filter_takes_the_saturated_value(paper_config):
    limit = 1500.0
    run = simulate(paper_config.with_parameters(safety={'max_effort': limit}), duration=30.0)
    force, demanded = run['force'], run['demanded_force']
    assert np.abs(force).max() <= limit
    assert np.abs(demanded).max() > 2 * limit  # the limit bites
    # z = k/(s+k)[tau] with tau held: z[n] = a z[n-1] + (1 - a) tau[n-1] (filters.py)
    decay = math.exp(-paper_config.controller.filter_gain * 0.01)
    expected = np.zeros_like(force)
    for index in range(1, force.size):
        expected[index] = decay * expected[index - 1] + (1 - decay) * force[index - 1]
    assert np.allclose(run['z'], expected, rtol=1e-9, atol=1e-9)
