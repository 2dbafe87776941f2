"""The filtered-disturbance regression (3.21)-(3.22) along a simulated closed loop."""

from crane_adaptive.core.model import accelerations
import numpy as np
import pytest


def interpolation_bound(run):
    """
    Bound the first-order-hold error: k h^2/8 [(M+m) max|x2''| + m l max|(x4 cos x3)''|].

    varphi^T theta - z = (M+m) ks/(s+k)[x2] + m l ks/(s+k)[x4 cos x3] - k/(s+k)[tau] exactly in
    continuous time. z is exact (tau is held); each high-pass is k (u - LP[u]) and LP of a
    linearly interpolated u is exact, so its error is that of the interpolation, at most
    h^2/8 max|u''| (LP has a positive kernel of unit area). Within a period the force is held,
    so u'' is smooth there; it is estimated from the accelerations at both ends of the period.
    """
    crane = run.config.crane
    M, m, l, g = crane.trolley_mass, crane.payload_mass, crane.cable_length, crane.gravity
    h = run['t'][1] - run['t'][0]
    states = np.column_stack([run['q1'], run['dq1'], run['q2'], run['dq2']])
    push = run['force'] + run['disturbance']
    push_end = run['force'][:-1] + run['disturbance'][1:]
    start = np.array([accelerations(x, f, M, m, l, g) for x, f in zip(states[:-1], push[:-1])])
    end = np.array([accelerations(x, f, M, m, l, g) for x, f in zip(states[1:], push_end)])
    trolley_jerk = np.abs(end[:, 0] - start[:, 0]).max() / h
    coupling = start[:, 1] * np.cos(states[:-1, 2]) - states[:-1, 3] ** 2 \
        * np.sin(states[:-1, 2])
    coupling_end = end[:, 1] * np.cos(states[1:, 2]) - states[1:, 3] ** 2 * np.sin(states[1:, 2])
    coupling_rate = np.abs(coupling_end - coupling).max() / h
    k = run.config.controller.filter_gain
    return k * h * h / 8 * ((M + m) * trolley_jerk + m * l * coupling_rate)


def regression_error(run):
    M, m = run.config.crane.theta
    return run['varphi1'] * M + run['varphi2'] * m - run['z'] - run['filtered_disturbance']


def test_regression_reproduces_the_filtered_disturbance(paper_run_200s):
    error = np.abs(regression_error(paper_run_200s))
    bound = interpolation_bound(paper_run_200s)
    # varphi_bar chains two filters (the swapping-lemma form), each within the bound: 2x.
    assert error.max() <= 2.0 * bound
    assert bound < 0.1  # N, against a disturbance of 1000 N: the regression is exact in effect
    filtered = paper_run_200s['filtered_disturbance']
    assert np.abs(filtered).max() > 500.0


@pytest.mark.slow
def test_regression_error_shrinks_with_the_square_of_the_period(paper_config):
    from crane_adaptive.core.simulator import simulate
    coarse = np.abs(regression_error(simulate(paper_config, duration=40.0, rate=100.0))).max()
    fine = np.abs(regression_error(simulate(paper_config, duration=40.0, rate=1000.0))).max()
    assert 50.0 < coarse / fine < 200.0
