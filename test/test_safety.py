"""Library-level safety: saturation, projection, velocity estimation and the loop's rules."""

import math

from crane_adaptive.core.config import ConfigError, CraneConfig, load_config
from crane_adaptive.core.controllers import CONTROLLER_KINDS, make_controller, make_loop
from crane_adaptive.core.filters import HighPassFilter
from crane_adaptive.core.loop import FAULT, InvalidMeasurement, RUNNING, STALE
from crane_adaptive.core.plant import PlantSimulator, SimulationDiverged
from crane_adaptive.core.reference import SetpointGenerator
from crane_adaptive.core.simulator import simulate
from crane_adaptive.core.units import NANOSECONDS
import numpy as np
import pytest

PERIOD_NS = 10_000_000


@pytest.fixture(scope='module')
def paper():
    return load_config()


def stamp(step):
    return step * PERIOD_NS


# -- saturation -------------------------------------------------------------------------
def test_the_command_is_saturated_and_the_filter_takes_the_saturated_value(paper):
    limit = 1500.0
    run = simulate(paper.with_parameters(safety={'max_effort': limit}), duration=30.0)
    force, demanded = run['force'], run['demanded_force']
    assert np.abs(force).max() <= limit
    assert np.abs(demanded).max() > 2 * limit  # the limit bites
    # z = k/(s+k)[tau] with tau held: z[n] = a z[n-1] + (1 - a) tau[n-1] (filters.py)
    decay = math.exp(-paper.controller.filter_gain * 0.01)
    expected = np.zeros_like(force)
    for index in range(1, force.size):
        expected[index] = decay * expected[index - 1] + (1 - decay) * force[index - 1]
    assert np.allclose(run['z'], expected, rtol=1e-9, atol=1e-9)


# -- projection -------------------------------------------------------------------------
def test_the_projection_changes_nothing_on_the_paper_scenario(paper):
    bounded = simulate(paper, duration=200.0)
    loose = simulate(paper.with_parameters(
        safety={'theta_min': (1e-9, 0.0), 'theta_max': (1e12, 1e12)}), duration=200.0)
    assert np.array_equal(bounded.theta_hat, loose.theta_hat)
    assert np.array_equal(bounded['force'], loose['force'])
    low, high = paper.safety.theta_min, paper.safety.theta_max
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


def test_the_projection_prevents_a_blow_up_from_a_bad_initial_estimate(paper):
    # m_hat(t0) 25 times too large and a fast adaptation drive M_hat negative without bounds:
    # phi^T theta_hat changes sign, the law pushes the wrong way and the payload swings over.
    bad = paper.with_parameters(controller={'initial_estimate': (2330.0, 20000.0),
                                            'adaptation_gain': 1.0e6},
                                safety={'max_effort': 1.0e9})
    with pytest.raises(SimulationDiverged):
        closed_loop_without_supervision(bad, unbounded=True)
    lowest_mass, largest_swing = closed_loop_without_supervision(bad, unbounded=False)
    assert lowest_mass >= bad.safety.theta_min[0]
    assert largest_swing < math.radians(60.0)


def test_the_initial_estimate_is_projected_too(paper):
    config = paper.with_parameters(safety={'theta_min': (3000.0, 100.0)})
    assert make_controller('adaptive', config).theta_hat == (3000.0, 100.0)


@pytest.mark.parametrize('safety, message', [
    ({'theta_min': (0.0, 0.0)}, 'M_min > 0'),
    ({'theta_min': (100.0, 10.0), 'theta_max': (1e5, 5.0)}, 'must be below'),
    ({'swing_limit': 1.6}, 'safety.swing_limit'),
    ({'velocity_source': 'kalman'}, 'safety.velocity_source'),
])
def test_invalid_safety_settings_are_refused(safety, message):
    with pytest.raises(ConfigError, match=message):
        CraneConfig().with_parameters(safety=safety)


# -- velocity estimation ----------------------------------------------------------------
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


@pytest.mark.parametrize('noise', [(0.0, 0.0), (0.005, math.radians(0.5))])
def test_the_closed_loop_converges_from_positions_only(paper, noise):
    measured = simulate(paper, duration=200.0)
    positions = simulate(paper.with_parameters(
        safety={'velocity_source': 'filtered_derivative'},
        faults={'noise_std': noise, 'noise_seed': 3.0}), duration=200.0)
    theta = np.array(paper.crane.theta)
    start = np.abs(positions.theta_hat[0] - theta)
    end = np.abs(positions.theta_hat[-1] - theta)
    assert (end < 0.75 * start).all()  # theta_hat moves toward [M, m]
    # ... as far as with measured velocities, within 10 % of the initial error
    assert np.abs(positions.theta_hat[-1] - measured.theta_hat[-1]).max() < 0.1 * start.max()
    assert np.degrees(np.abs(positions['q2']).max()) < 10.0
    late = positions['t'] > 180.0
    assert np.abs(positions['q1'] - positions['x1_ref'])[late].max() < 0.5


# -- the loop's rules -------------------------------------------------------------------
def run_steps(loop, states, first=0, setpoint=0.0):
    outputs = []
    for offset, x in enumerate(states):
        loop.on_reference(setpoint)
        outputs.append(loop.on_measurement(stamp(first + offset), x))
    return outputs


STILL = (0.0, 0.0, 0.0, 0.0)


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
def test_a_refused_sample_changes_nothing(paper, kind):
    reference, probed = make_loop(paper, kind), make_loop(paper, kind)
    expected = run_steps(reference, STATES, setpoint=1.0)
    run_steps(probed, STATES[:3], setpoint=1.0)
    for x, step, message in REFUSED:
        with pytest.raises(InvalidMeasurement, match=message):
            probed.on_measurement(stamp(step), x)
    with pytest.raises(InvalidMeasurement, match='non-finite set-point'):
        probed.on_reference(math.nan)
    assert run_steps(probed, STATES[3:], first=3, setpoint=1.0) == expected[3:]


def test_the_same_stamp_with_the_same_values_replays_the_command(paper):
    loop = make_loop(paper)
    first = loop.on_measurement(0, STILL)
    assert loop.on_measurement(0, STILL) is first
    assert loop.controller.time == paper.controller.initial_time  # no second update


def test_stamps_jumping_back_restart_the_controller(paper):
    loop = make_loop(paper)
    plant = PlantSimulator(paper, 100.0)
    for step in range(2000):
        loop.on_reference(5.0)
        output = loop.on_measurement(stamp(step), plant.state)
        plant.advance(output.force)
    assert output.theta_hat != paper.controller.initial_estimate
    jump = int(paper.safety.restart_jump * NANOSECONDS)
    restarted = loop.on_measurement(stamp(1999) - jump, STILL)
    assert loop.restarts == 1 and 'jumped back' in loop.reason
    assert restarted.theta_hat == paper.controller.initial_estimate
    assert loop.controller.time == paper.controller.initial_time


def test_a_swing_beyond_the_limit_faults_to_the_safe_command_and_recovers(paper):
    for safe_command in ('zero', 'brake'):
        config = paper.with_parameters(safety={'safe_command': safe_command})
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


def test_stale_input_gives_the_safe_command_until_valid_input_returns(paper):
    config = paper.with_parameters(safety={'safe_command': 'brake'})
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


def test_a_non_finite_set_point_is_refused(paper):
    loop = make_loop(paper)
    loop.on_reference(1.0)
    for value in (math.nan, math.inf, -math.inf):
        with pytest.raises(InvalidMeasurement):
            loop.on_reference(value)
    assert loop.setpoint == 1.0


# -- plant faults -----------------------------------------------------------------------
def test_the_drive_delays_and_saturates_the_command(paper):
    config = paper.with_parameters(faults={'input_delay': 0.05, 'actuator_limit': 250.0})
    plant = PlantSimulator(config, 100.0)
    commands = [100.0, 200.0, 300.0, -400.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    applied = []
    for command in commands:
        plant.advance(command)
        applied.append(plant.applied_force)
    assert applied == [0.0] * 5 + [100.0, 200.0, 250.0, -250.0]


def test_the_payload_mass_steps_at_its_time(paper):
    config = paper.with_parameters(faults={'payload_step_time': 0.05,
                                           'payload_step_factor': 1.5})
    plant = PlantSimulator(config, 100.0)
    masses = []
    for _ in range(8):
        plant.advance(0.0)
        masses.append(plant.plant.crane.payload_mass)
    assert masses == [800.0] * 5 + [1200.0] * 3


def test_the_sensors_add_noise_and_drop_out(paper):
    noise = (0.01, 0.002)
    config = paper.with_parameters(faults={'noise_std': noise, 'noise_seed': 7.0,
                                           'dropout_start': 1.0, 'dropout_duration': 0.5})
    plant = PlantSimulator(config, 100.0)
    errors, missing = [], []
    for step in range(3000):
        measured = plant.measurement()
        if measured is None:
            missing.append(step)
        else:
            errors.append(np.subtract(measured, plant.state))
        plant.advance(0.0)
    assert missing == list(range(100, 150))
    errors = np.array(errors)
    assert errors[:, 0].std() == pytest.approx(noise[0], rel=0.1)
    assert errors[:, 2].std() == pytest.approx(noise[1], rel=0.1)
    assert (errors[:, [1, 3]] == 0.0).all()  # velocities are measured clean
    again = PlantSimulator(config, 100.0)
    assert again.measurement() == PlantSimulator(config, 100.0).measurement()  # seeded


def test_a_numerical_failure_of_the_law_gives_the_safe_command_and_a_restart(paper):
    # An absurd set-point, let through by a position limit pushed to the extreme, makes the
    # reference model's x_ref leave the domain of the transforms (a math domain error).
    config = paper.with_parameters(safety={'position_limit': 1e300})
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
