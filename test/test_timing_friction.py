"""The law's timing (D25: the predictor) and positioning against friction and wind (D26)."""

import random

from crane_adaptive.core.config import load_config
from crane_adaptive.core.control import baseline_input, integral_gains, tracking_input
from crane_adaptive.core.loop import RUNAWAY
from crane_adaptive.core.metrics import benchmark_metrics, hold_phase_cycles
from crane_adaptive.core.simulator import MODE_CODES, simulate
import numpy as np
import pytest

PAPER_GAINS = (-16.0, -32.0, -24.0, -8.0)
# A crane of D25-D26: the paper's with a 0.15 s drive lag, a 200 kg hook, stick-slip friction
# (Coulomb 500 N, static 700 N) and gusts of 150 N on the payload.
STICK_SLIP = {'drive_time_constant': 0.15, 'hook_mass': 200.0, 'coulomb_friction': 500.0,
              'static_friction': 700.0, 'wind_gust_std': 150.0}
HOLD_TOLERANCE = 0.05  # m: a crane is accepted at +-50 mm


def test_the_integral_gains_add_the_pole_and_keep_the_four_of_k():
    for pole, length in ((0.5, 1.0), (1.0, 1.0), (2.0, 7.5)):
        (e1, e2, e3, e4), integral = integral_gains(PAPER_GAINS, pole, length, 9.81)
        # s^5 - K4' s^4 - K3' s^3 - (K2' + k_i l/g) s^2 - K1' s - k_i (D26)
        closed = [1.0, -e4, -e3, -(e2 + integral * length / 9.81), -e1, -integral]
        k1, k2, k3, k4 = PAPER_GAINS
        expected = np.polymul([1.0, -k4, -k3, -k2, -k1], [1.0, pole])
        assert np.allclose(closed, expected, rtol=1e-12, atol=1e-9), (pole, length)


def test_with_no_integral_the_tracking_form_is_the_papers_law():
    seed = 29
    generator = random.Random(seed)
    error_gains, integral = integral_gains(PAPER_GAINS, 0.0, 1.0, 9.81)
    assert error_gains == PAPER_GAINS and integral == 0.0
    for _ in range(100):
        xi = tuple(generator.uniform(-3.0, 3.0) for _ in range(4))
        xi_ref = tuple(generator.uniform(-3.0, 3.0) for _ in range(4))
        setpoint = generator.uniform(-10.0, 10.0)
        assert tracking_input(xi, xi_ref, setpoint, PAPER_GAINS, error_gains, 0.0, 9.81) == \
            pytest.approx(baseline_input(xi, setpoint, PAPER_GAINS, 9.81), rel=1e-9,
                          abs=1e-9), f'seed {seed}'


def _hold_ends(result):
    """Return the trolley's distance to the set-point at the end of every hold, in order."""
    ends = []
    for row in hold_phase_cycles(result, result.payload_swing):
        for polarity in ('positive', 'negative'):
            if row[polarity]:
                ends.append(row[polarity]['residual_setpoint_error'])
    return ends


# The settings measured on that crane (D26): the payload-force observer, the integral and
# the predictor over the drive's lag (D25).
AGAINST_FRICTION = {'payload_force_filter': 8.0, 'integral_pole': 4.0, 'known_drive_lag': 0.15}


@pytest.mark.slow
def test_the_observer_and_the_integral_hold_every_set_point_under_stick_slip():
    # The paper's square wave for its first three holds (each ends on a set-point, 20 m moves).
    config = load_config().with_parameters(plant=STICK_SLIP)
    duration = 60.0
    for kind in ('adaptive', 'oracle'):
        ends = _hold_ends(simulate(config.with_parameters(controller=AGAINST_FRICTION),
                                   duration, controller_kind=kind))
        assert len(ends) == 3, ends
        for hold, error in enumerate(ends):
            assert error <= HOLD_TOLERANCE, (kind, hold, ends)
    off = _hold_ends(simulate(config, duration, controller_kind='oracle'))
    assert max(off) > HOLD_TOLERANCE, off  # the paper's law does not: the case is a real one


def _delayed(delay, controller=None):
    """Return the paper's crane at 20 Hz behind a dead time of ``delay`` s."""
    return load_config().with_parameters(faults={'input_delay': delay},
                                         simulation={'rate': 20.0},
                                         controller=controller or {})


def _behind_200_ms(kind: str) -> tuple:
    """Run ``kind`` 120 s at 20 Hz behind 200 ms, without and with the predictor."""
    off = simulate(_delayed(0.2), 120.0, controller_kind=kind)
    on = simulate(_delayed(0.2, {'known_delay': 0.2}), 120.0, controller_kind=kind)
    return off, benchmark_metrics(off), on, benchmark_metrics(on)


def test_the_predictor_keeps_the_oracle_behind_a_delay_beyond_the_margin():
    # 200 ms at 20 Hz: without the predictor the law swings past 20 deg (a limit cycle); with
    # it the swing stays bounded and decays, and the runaway detector never has to step in.
    _, off_metrics, on, on_metrics = _behind_200_ms('oracle')
    assert off_metrics['max_swing_deg'] > 20.0, off_metrics
    assert on_metrics['max_swing_deg'] < 0.5 * off_metrics['max_swing_deg'], on_metrics
    assert on_metrics['residual_swing_deg'] < 0.5 * off_metrics['residual_swing_deg']
    assert not np.any(on['mode'] == MODE_CODES[RUNAWAY])


def test_the_predictor_halves_the_adaptive_laws_swing_behind_a_delay_beyond_the_margin():
    # The same loop with the adaptive law: theta_hat starts far from theta (M_hat half of M),
    # and the prediction with it is off. Without the predictor the law swings past 20 deg
    # before the runaway detector stops it; with it the swing stays below half of that, where
    # the command chatters at the drive's limit and the detector's chatter rule (D23) may stop
    # it: a stop, not a loss.
    _, off_metrics, _, on_metrics = _behind_200_ms('adaptive')
    assert off_metrics['max_swing_deg'] > 20.0, off_metrics
    assert on_metrics['max_swing_deg'] < 0.5 * off_metrics['max_swing_deg'], on_metrics


def test_theta_hat_converges_with_the_integral_action_on():
    # A known case that identifies within the run: no disturbance, gamma 1e5. The integral and
    # the observer act through tau, which z filters as applied: the regression is unchanged.
    base = load_config().with_parameters(disturbance={'amplitude': 0.0, 'offset': 0.0},
                                         controller={'adaptation_gain': 1.0e5})
    theta = np.array(base.crane.theta)
    final = {}
    for name, switched in (('off', {}), ('on', {'integral_pole': 4.0,
                                                'payload_force_filter': 8.0})):
        result = simulate(base.with_parameters(controller=switched), 400.0)
        final[name] = result.theta_hat[-1]
        error = np.abs(final[name] - theta) / theta
        assert np.all(error < 0.02), (name, final[name])  # within 2 % of theta at 400 s
    assert np.all(np.abs(final['on'] - final['off']) / theta < 0.01), final
