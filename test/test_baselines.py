"""The baseline controllers (LQR + integral, energy regulator) against the paper's laws."""

import math

from crane_adaptive.core.baselines import LqrController
from crane_adaptive.core.controllers import make_controller
from crane_adaptive.core.model import accelerations
from crane_adaptive.core.simulator import simulate
import numpy as np
import pytest
from scipy.linalg import expm

KINDS = ('lqr', 'energy', 'oracle', 'frozen')
HOLD_ENDS = (20.0, 40.0, 60.0)  # square wave of period 40 s: each hold ends at a switch


@pytest.fixture(scope='module')
def undisturbed(paper_config):
    return paper_config.with_parameters(disturbance={'amplitude': 0.0, 'offset': 0.0})


@pytest.fixture(scope='module')
def offset_only(paper_config):
    return paper_config.with_parameters(disturbance={'amplitude': 0.0, 'offset': 500.0})


@pytest.fixture(scope='module')
def runs(undisturbed, offset_only):
    """Simulate 60 s (three hold phases) of a kind, without or with the 500 N offset, once."""
    cache = {}

    def run(kind, offset=False):
        key = (kind, offset)
        if key not in cache:
            cache[key] = simulate(offset_only if offset else undisturbed, duration=60.0,
                                  controller_kind=kind)
        return cache[key]
    return run


def hold_end_index(result, end):
    """Index of the last sample before the square wave switches at ``end``."""
    return int(np.flatnonzero(result['t'] < end - 1e-9)[-1])


def linearisation(trolley_mass, payload_mass, cable_length, gravity):
    """Linearise (2.1) by finite differences: (A, B) for [int e dt, e, q1', q2, q2']."""
    step = 1e-6
    a = np.zeros((5, 5))
    a[0, 1] = 1.0
    a[1, 2] = 1.0
    a[3, 4] = 1.0
    for column in range(4):
        x = np.zeros(4)
        x[column] = step
        plus = np.array(accelerations(x, 0.0, trolley_mass, payload_mass, cable_length, gravity))
        minus = np.array(accelerations(-x, 0.0, trolley_mass, payload_mass, cable_length,
                                       gravity))
        a[[2, 4], column + 1] = (plus - minus) / (2.0 * step)
    b = np.zeros((5, 1))
    b[[2, 4], 0] = accelerations(np.zeros(4), 1.0, trolley_mass, payload_mass, cable_length,
                                 gravity)
    return a, b


@pytest.mark.parametrize('kind', KINDS)
def test_each_controller_stabilises_the_undisturbed_crane(runs, kind):
    run = runs(kind)
    assert np.all(np.isfinite(run.log))
    assert np.abs(run['q1']).max() < 11.0        # 10 m moves, ~1 % overshoot at most
    assert np.abs(run['dq1']).max() < 3.0        # the set-point moves at 2 m/s
    assert np.degrees(np.abs(run['q2']).max()) < 10.0  # measured: 5.2 to 7.1 deg
    for end in HOLD_ENDS:
        i = hold_end_index(run, end)
        assert abs(run['q1'][i] - run['x1d'][i]) < 0.02, end  # measured <= 3.7 mm (frozen)
        assert abs(run['dq1'][i]) < 0.05, end                 # at rest: measured <= 0.019
        assert abs(run['q2'][i]) < 0.01, end                  # <= 0.0026 rad
        assert abs(run['dq2'][i]) < 0.01, end                 # <= 0.001 rad/s


@pytest.mark.parametrize('kind', ('lqr', 'energy'))
def test_baselines_settle_without_overshoot_within_each_hold(runs, kind):
    run = runs(kind)
    t, error, level = run['t'], run['q1'] - run['x1d'], run['square_wave']
    for end in HOLD_ENDS:
        last_two_seconds = (t >= end - 2.0) & (t < end - 1e-9)
        assert np.abs(error[last_two_seconds]).max() < 0.01, end  # measured <= 2.3 mm
    holding = np.abs(run['x1d'] - level) < 1e-6
    overshoot = (error * np.sign(level))[holding].max()
    assert overshoot < 0.05  # measured: 0.9 mm (lqr), 8.8 mm (energy)


@pytest.mark.parametrize('masses', [(2330.0, 80.0), (4660.0, 800.0)])
def test_lqr_gains_make_the_linearised_crane_hurwitz(paper_config, masses):
    """With the nominal masses it was designed for, and with the plant's."""
    crane = paper_config.crane
    controller = make_controller('lqr', paper_config)
    gain = np.array(controller.gain).reshape(1, 5)
    a, b = linearisation(*masses, crane.cable_length, crane.gravity)
    closed = a - b @ gain
    assert np.linalg.eigvals(closed).real.max() < -0.5  # measured: -0.82 / -0.68
    # ...and stays stable under the zero-order hold at the paper's 100 Hz.
    period = 1.0 / paper_config.simulation.rate
    augmented = np.zeros((6, 6))
    augmented[:5, :5] = a * period
    augmented[:5, 5:] = b * period
    discrete = expm(augmented)
    sampled = discrete[:5, :5] - discrete[:5, 5:] @ gain
    assert np.abs(np.linalg.eigvals(sampled)).max() < 1.0


def test_energy_law_linearised_closed_loop_is_hurwitz_with_the_plant_masses(paper_config):
    crane = paper_config.crane
    law = make_controller('energy', paper_config)

    def field(x):
        force = law.update(tuple(x), 0.0, 0.01).demanded_force  # a sample is a 4-tuple
        ddq1, ddq2 = accelerations(x, force, crane.trolley_mass, crane.payload_mass,
                                   crane.cable_length, crane.gravity)
        return np.array([x[1], ddq1, x[3], ddq2])

    step = 1e-6
    jacobian = np.column_stack([(field(step * unit) - field(-step * unit)) / (2.0 * step)
                                for unit in np.eye(4)])
    assert np.linalg.eigvals(jacobian).real.max() < -0.5  # measured: -1.02


def test_energy_law_is_a_pd_law_on_q1_minus_lambda_sin_q2(paper_config):
    """Two states with the same y = q1 - lambda sin q2 and y' get the same force."""
    law = make_controller('energy', paper_config)
    coupling = law.swing_coupling
    q2, dq2, other_q2, other_dq2 = 0.1, -0.3, -0.2, 0.4
    y, rate = 0.3 - coupling * math.sin(q2), 0.2 - coupling * math.cos(q2) * dq2
    same = law.update((0.3, 0.2, q2, dq2), 1.0, 0.01).force
    moved = law.update((y + coupling * math.sin(other_q2),
                        rate + coupling * math.cos(other_q2) * other_dq2,
                        other_q2, other_dq2), 1.0, 0.01).force
    assert math.isclose(same, moved, rel_tol=1e-12)
    assert same != law.update((0.3, 0.2, other_q2, other_dq2), 1.0, 0.01).force
    assert math.isclose(same, -law.position_gain * (y - 1.0) - law.damping_gain * rate)


def test_lqr_integral_action_removes_a_constant_offset(runs, paper_config):
    """The 500 N offset changes the hold error by far less than a P loop would leave."""
    free, offset = runs('lqr'), runs('lqr', offset=True)
    proportional_error = 500.0 / make_controller('lqr', paper_config).position_gain  # 6 mm
    for end in HOLD_ENDS:
        i = hold_end_index(free, end)
        shift = offset['q1'][i] - free['q1'][i]
        assert abs(shift) < 0.05 * proportional_error, end  # measured: < 1e-4 of it
        assert abs(offset['q1'][i] - offset['x1d'][i]) < 1e-3, end


def test_energy_regulator_keeps_the_offset_error_of_a_regulator(runs, paper_config):
    """No integral action: the steady trolley error is tau_d0 / k_p, at both levels."""
    offset = runs('energy', offset=True)
    expected = 500.0 / make_controller('energy', paper_config).position_gain  # 0.083 m
    for end in HOLD_ENDS:
        i = hold_end_index(offset, end)
        assert math.isclose(offset['q1'][i] - offset['x1d'][i], expected, rel_tol=0.02), end


@pytest.mark.parametrize('kind', ('lqr', 'energy'))
def test_baselines_ignore_the_true_masses(paper_config, kind):
    other = paper_config.with_parameters(crane={'trolley_mass': 9000.0, 'payload_mass': 100.0})
    sample = ((0.3, -0.2, 0.05, 0.1), 1.0, 0.01)
    first = make_controller(kind, paper_config).update(*sample)
    second = make_controller(kind, other).update(*sample)
    assert first.demanded_force == second.demanded_force
    assert first.force != 0.0
    assert first.theta_hat == paper_config.controller.initial_estimate
    # The oracle does use them, so the sample above would show it.
    assert make_controller('oracle', paper_config).update(*sample).force \
        != make_controller('oracle', other).update(*sample).force


@pytest.mark.parametrize('kind', ('lqr', 'energy', 'oracle'))
def test_every_force_is_within_a_small_max_effort(undisturbed, kind):
    small = undisturbed.with_parameters(safety={'max_effort': 500.0})
    run = simulate(small, duration=20.0, controller_kind=kind)
    assert np.abs(run['force']).max() <= 500.0
    # The limit was reached (unlimited, the same moves take 4.4 to 5.3 kN). The LQR's
    # integrator stops at the limit, so its demand hardly exceeds it.
    assert np.abs(run['demanded_force']).max() >= 0.999 * 500.0


def test_lqr_integrator_does_not_wind_up_while_saturated(paper_config):
    controller = LqrController(paper_config.crane, paper_config.controller,
                               paper_config.safety)
    limit = paper_config.safety.max_effort
    controller.update((0.0, 0.0, 0.0, 0.0), 0.0, 0.01)
    for _ in range(100):  # 1 s, 10 m short of the set-point: the integrator saturates tau
        output = controller.update((0.0, 0.0, 0.0, 0.0), 10.0, 0.01)
    assert math.isclose(output.force, limit)
    # It stopped where tau reached the limit (0.5 m s) instead of integrating 10 m s.
    assert math.isclose(-controller.integral * controller.integral_gain, limit)
    # So once the error turns, it unwinds at once: the command leaves the limit.
    wound = controller.integral
    output = controller.update((0.0, 0.0, 0.0, 0.0), -10.0, 0.01)
    assert math.isclose(controller.integral, wound + 10.0 * 0.01)
    assert abs(output.force) < limit


def test_lqr_first_sample_does_not_integrate(paper_config):
    controller = make_controller('lqr', paper_config)
    assert controller.time is None
    output = controller.update((0.0, 0.0, 0.0, 0.0), 0.0, 0.01)
    assert controller.time == paper_config.controller.initial_time
    assert controller.integral == 0.0
    assert output.force == 0.0  # at rest on the set-point: bumpless start
    output = controller.update((0.05, 0.0, 0.0, 0.0), 0.0, 0.02)
    assert abs(output.force) < paper_config.safety.max_effort
    assert math.isclose(controller.integral, 0.05 * 0.02)  # with the actual period
