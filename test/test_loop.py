"""The supervised loop (core/loop.py): what it refuses, its faults, stale input and restarts."""

import math

from crane_adaptive.core.controllers import CONTROLLER_KINDS, make_loop
from crane_adaptive.core.loop import FAULT, InvalidMeasurement, RUNNING, STALE
from crane_adaptive.core.plant import PlantSimulator
from crane_adaptive.core.simulator import simulate
from crane_adaptive.core.units import NANOSECONDS
import numpy as np
import pytest

PERIOD_NS = 10_000_000
STILL = (0.0, 0.0, 0.0, 0.0)


def stamp(step):
    return step * PERIOD_NS


def run_steps(loop, states, first=0, setpoint=0.0):
    outputs = []
    for offset, x in enumerate(states):
        loop.on_reference(setpoint)
        outputs.append(loop.on_measurement(stamp(first + offset), x))
    return outputs


STATES = [(0.01 * k, 0.1, 0.001 * k, 0.0) for k in range(5)]
REFUSED = [  # (x, its step, what the refusal says), after the steps 0, 1, 2
    ((math.nan, 0, 0, 0), 3, 'non-finite position'),
    ((1e300, 0, 0, 0), 3, 'implausible trolley position'),
    ((0, math.inf, 0, 0), 3, 'implausible velocity'),
    ((0, 0, 1.58, 0), 3, 'outside'),
    ((0, 0, -math.pi / 2, 0), 3, 'outside'),
    ((0, 0), 3, '4 numbers'),
    (('a', 0, 0, 0), 3, '4 numbers'),
    (STATES[1], 1, 'older than the last'),
    ((9, 9, 0, 0), 2, 'a second, different measurement'),
]


@pytest.mark.parametrize('kind', CONTROLLER_KINDS)
def test_a_refused_sample_changes_nothing(paper_config, kind):
    reference, probed = make_loop(paper_config, kind), make_loop(paper_config, kind)
    expected = run_steps(reference, STATES, setpoint=1.0)
    run_steps(probed, STATES[:3], setpoint=1.0)
    for x, step, message in REFUSED:
        with pytest.raises(InvalidMeasurement, match=message):
            probed.on_measurement(stamp(step), x)
    with pytest.raises(InvalidMeasurement, match='non-finite set-point'):
        probed.on_reference(math.nan)
    assert run_steps(probed, STATES[3:], first=3, setpoint=1.0) == expected[3:]


def test_the_same_stamp_with_the_same_values_replays_the_command(paper_config):
    loop = make_loop(paper_config)
    first = loop.on_measurement(0, STILL)
    assert loop.on_measurement(0, STILL) is first
    assert loop.controller.time == paper_config.controller.initial_time  # no second update


def test_stamps_jumping_back_restart_the_controller(paper_config):
    loop = make_loop(paper_config)
    plant = PlantSimulator(paper_config, 100.0)
    for step in range(2000):
        loop.on_reference(5.0)
        output = loop.on_measurement(stamp(step), plant.state)
        plant.advance(output.force)
    assert output.theta_hat != paper_config.controller.initial_estimate
    jump = int(paper_config.safety.restart_jump * NANOSECONDS)
    restarted = loop.on_measurement(stamp(1999) - jump, STILL)
    assert loop.restarts == 1 and 'jumped back' in loop.reason
    assert restarted.theta_hat == paper_config.controller.initial_estimate
    assert loop.controller.time == paper_config.controller.initial_time


def test_a_swing_beyond_the_limit_faults_to_the_safe_command_and_recovers(paper_config):
    for safe_command in ('zero', 'brake'):
        config = paper_config.with_parameters(safety={'safe_command': safe_command})
        loop = make_loop(config)
        run_steps(loop, [(0.0, 0.8, 0.2, 0.0)] * 3)
        fault = loop.on_measurement(stamp(3), (0.0, 0.8, 1.05, 0.0))
        assert loop.mode == FAULT and 'swing' in loop.reason
        if safe_command == 'zero':
            assert fault.force == 0.0
        else:  # decelerate: opposite to the velocity, (M_hat + m_hat) a
            theta = loop.controller.last_output.theta_hat
            assert fault.force == pytest.approx(
                -(theta[0] + theta[1]) * config.safety.brake_deceleration)
        assert loop.controller.last_force == fault.force  # the filters take what is sent
        loop.on_measurement(stamp(4), (0.0, 0.8, 0.95, 0.0))  # above 0.9 limit: still
        assert loop.mode == FAULT
        loop.on_measurement(stamp(5), (0.0, 0.8, 0.85, 0.0))
        assert loop.mode == RUNNING


def test_stale_input_gives_the_safe_command_until_valid_input_returns(paper_config):
    config = paper_config.with_parameters(safety={'safe_command': 'brake'})
    loop = make_loop(config)
    assert loop.on_silence(stamp(100)) is None  # nothing ever came: nothing to hold
    last = run_steps(loop, [(0.0, 0.3, 0.0, 0.0)] * 10)[-1]
    timeout = int(config.safety.input_timeout * NANOSECONDS)
    assert loop.on_silence(stamp(9) + timeout - 1) is None
    braking = loop.on_silence(stamp(9) + timeout)
    assert loop.mode == STALE and braking.force < 0.0
    assert braking.theta_hat == last.theta_hat
    stopped = 0.3 / config.safety.brake_deceleration
    assert loop.on_silence(stamp(9) + timeout + int(stopped * NANOSECONDS) + 1).force == 0.0
    back = loop.on_measurement(stamp(9) + 2 * timeout + int(stopped * NANOSECONDS),
                               (0.0, 0.0, 0.0, 0.0))
    assert loop.mode == RUNNING and back is loop.last_output


def test_a_non_finite_set_point_is_refused(paper_config):
    loop = make_loop(paper_config)
    loop.on_reference(1.0)
    for value in (math.nan, math.inf, -math.inf):
        with pytest.raises(InvalidMeasurement):
            loop.on_reference(value)
    assert loop.setpoint == 1.0


def test_a_numerical_failure_of_the_law_gives_the_safe_command_and_a_restart(paper_config):
    # An absurd set-point, let through by a position limit pushed to the extreme, makes the
    # reference model's x_ref leave the domain of the transforms (a math domain error).
    config = paper_config.with_parameters(safety={'position_limit': 1e300})
    loop = make_loop(config)
    run_steps(loop, [STILL] * 3)
    outputs = []
    for step in range(3, 40):
        loop.on_reference(1e200)
        outputs.append(loop.on_measurement(stamp(step), STILL))
        if loop.restarts:
            break
    assert loop.restarts == 1 and 'failed numerically' in loop.reason
    assert loop.mode == FAULT and outputs[-1].force == 0.0
    assert all(math.isfinite(output.force) for output in outputs)
    loop.on_reference(0.0)
    assert math.isfinite(loop.on_measurement(stamp(100), STILL).force)
    assert loop.mode == RUNNING


@pytest.mark.parametrize('noise', [(0.0, 0.0), (0.005, math.radians(0.5))])
def test_the_closed_loop_converges_from_positions_only(paper_config, noise):
    measured = simulate(paper_config, duration=200.0)
    positions = simulate(paper_config.with_parameters(
        safety={'velocity_source': 'filtered_derivative'},
        faults={'noise_std': noise, 'noise_seed': 3}), duration=200.0)
    theta = np.array(paper_config.crane.theta)
    start = np.abs(positions.theta_hat[0] - theta)
    end = np.abs(positions.theta_hat[-1] - theta)
    assert (end < 0.75 * start).all()  # theta_hat moves toward [M, m]
    # ... as far as with measured velocities, within 10 % of the initial error
    assert np.abs(positions.theta_hat[-1] - measured.theta_hat[-1]).max() < 0.1 * start.max()
    assert np.degrees(np.abs(positions['q2']).max()) < 10.0
    late = positions['t'] > 180.0
    assert np.abs(positions['q1'] - positions['x1_ref'])[late].max() < 0.5
