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


def test_each_diagnostic_label_names_its_value():
    from crane_adaptive.core.control import (
        ControllerOutput, DIAGNOSTIC_LABELS, DIAGNOSTICS, diagnostic_vector)

    # every diagnostic a distinct value, so that a label beside the wrong value shows
    output = ControllerOutput(1.0, (2.0, 3.0), 4.0, 5.0, xi=(6.0, 7.0, 8.0, 9.0),
                              xi_ref=(10.0, 11.0, 12.0, 13.0), delta=14.0, mixed=(15.0, 16.0),
                              assumption2_term=17.0, varphi=(18.0, 19.0), z=20.0,
                              x_ref=(21.0, 22.0, 23.0, 24.0))
    entries = dict(zip(DIAGNOSTIC_LABELS, diagnostic_vector(output)))
    assert len(entries) == len(DIAGNOSTICS) == len(diagnostic_vector(output))
    assert [entries[f'xi{i}'] for i in range(1, 5)] == list(output.xi)
    assert [entries[f'xi_ref{i}'] for i in range(1, 5)] == list(output.xi_ref)
    assert (entries['delta'], entries['ycal1'], entries['ycal2']) == (14.0, *output.mixed)
    assert (entries['varphi1'], entries['varphi2'], entries['z']) == (*output.varphi, 20.0)
    assert (entries['x1_ref'], entries['x3_ref']) == (output.x_ref[0], output.x_ref[2])
    assert (entries['assumption2_term'], entries['demanded_force']) == (17.0, 4.0)


def test_the_summary_says_when_and_why_the_safety_layer_took_over(paper_config):
    from crane_adaptive.core.simulator import MODE_CODES
    from crane_adaptive.core.loop import RUNAWAY

    lagged = paper_config.with_parameters(plant={'drive_time_constant': 0.5})
    result = simulate(lagged, duration=40.0)
    (change,) = summarize(result)['safety']
    assert change['mode'] == RUNAWAY and 'grew' in change['reason']
    stopped = np.flatnonzero(result['mode'] == MODE_CODES[RUNAWAY])
    assert change['time'] == result['t'][stopped[0]] and 10.0 < change['time'] < 25.0
    assert summarize(simulate(paper_config, duration=10.0))['safety'] == []


def test_the_summary_swing_is_the_payloads_with_the_ropes_beside_it(paper_config):
    from crane_adaptive.study.evaluate import run_task, RunTask

    hooked = paper_config.with_parameters(plant={'hook_mass': 400.0, 'rigging_length': 2.0})
    result = simulate(hooked, duration=20.0)
    summary = summarize(result)
    payload = math.degrees(np.abs(result.payload_swing).max())
    rope = math.degrees(np.abs(result['q2']).max())
    assert summary['max_swing_deg'] == payload and summary['max_rope_swing_deg'] == rope
    assert abs(payload - rope) > 0.1  # a double pendulum: they differ
    row = run_task(RunTask(('hook',), hooked.to_parameters(), 'adaptive', 20.0, None))
    assert (row['max_swing_deg'], row['max_rope_swing_deg']) == (payload, rope)
