"""The industrial baselines: ZV / ZVD input shaping around a trolley PID, and sliding mode."""

import math

from crane_adaptive.core.config import CraneConfig
from crane_adaptive.core.controllers import CONTROLLER_KINDS, make_controller, make_loop
from crane_adaptive.core.industrial import (
    InputShaper, pendulum_frequency, residual_vibration, ShapedPidController, sliding_surface,
    zv_impulses, zvd_impulses)
from crane_adaptive.core.metrics import hold_phase_cycles, run_metrics
from crane_adaptive.core.plant import PlantSimulator
from crane_adaptive.core.reference import SetpointGenerator
from crane_adaptive.core.simulator import LOG_COLUMNS, simulate, SimulationResult
from crane_adaptive.study.family import DEFAULT_FAMILY, generate_family
import numpy as np
import pytest
from scipy.linalg import expm

NEW_KINDS = ('zv', 'zvd', 'smc')
OMEGA = math.sqrt(9.81 / 1.0)  # the paper crane's pendulum [rad/s]
RATE = 100.0


def pendulum_residual(impulses, frequency, duration=12.0):
    """
    Residual swing of an undamped pendulum after a unit step of its suspension point, shaped.

    y'' = w^2 (u - y) (the payload's horizontal position y under a trolley at u that follows
    the shaped step exactly), integrated exactly under the zero-order hold at 100 Hz; return
    max |y - 1| after the last impulse (1 for the unshaped step).
    """
    shaper = InputShaper(impulses)
    dt = 1.0 / RATE
    a = np.array([[0.0, 1.0, 0.0], [-frequency ** 2, 0.0, frequency ** 2], [0.0, 0.0, 0.0]])
    transition = expm(a * dt)
    state = np.zeros(3)  # y, y', u
    residual = 0.0
    end = max(impulses[1]) + 2.0 * dt
    for k in range(int(duration * RATE)):
        state[2] = shaper.update(0.0 if k == 0 else 1.0, dt)  # at rest, then the step
        if k * dt > end:
            residual = max(residual, abs(state[0] - 1.0))
        state = transition @ state
    return residual


def test_the_new_kinds_are_registered():
    for kind in NEW_KINDS:
        assert kind in CONTROLLER_KINDS
    assert make_controller('zv', CraneConfig()).shaper_kind == 'zv'
    assert make_controller('zvd', CraneConfig()).shaper_kind == 'zvd'


@pytest.mark.parametrize('damping', [0.0, 0.05, 0.3])
def test_impulse_sequences(damping):
    ratio = math.exp(-damping * math.pi / math.sqrt(1.0 - damping ** 2))
    half = math.pi / (OMEGA * math.sqrt(1.0 - damping ** 2))
    amplitudes, times = zv_impulses(OMEGA, damping)
    assert math.isclose(sum(amplitudes), 1.0)
    assert np.allclose(amplitudes, [1.0 / (1.0 + ratio), ratio / (1.0 + ratio)])
    assert np.allclose(times, [0.0, half])
    amplitudes, times = zvd_impulses(OMEGA, damping)
    assert math.isclose(sum(amplitudes), 1.0)
    assert np.allclose(amplitudes, np.array([1.0, 2.0 * ratio, ratio ** 2]) / (1.0 + ratio) ** 2)
    assert np.allclose(times, [0.0, half, 2.0 * half])
    # Both leave nothing of the (damped) mode they were designed for.
    for impulses in (zv_impulses(OMEGA, damping), zvd_impulses(OMEGA, damping)):
        assert residual_vibration(impulses, OMEGA, damping) < 1e-12


def test_undamped_zv_halves_at_half_the_period():
    assert zv_impulses(OMEGA) == ((0.5, 0.5), (0.0, math.pi / OMEGA))  # T_d / 2 = 1.003 s
    assert zvd_impulses(OMEGA)[0] == (0.25, 0.5, 0.25)


def test_zvd_also_zeroes_the_derivative_with_respect_to_frequency():
    step = 1e-4
    for impulses, order in ((zv_impulses(OMEGA), 1), (zvd_impulses(OMEGA), 2)):
        slopes = [residual_vibration(impulses, OMEGA * (1.0 + sign * step)) / step
                  for sign in (-1.0, 1.0)]
        if order == 1:  # V ~ (pi / 2) |d omega / omega|: a nonzero slope
            assert all(math.isclose(slope, math.pi / 2.0, rel_tol=1e-3) for slope in slopes)
        else:  # V ~ (pi / 2)^2 (d omega / omega)^2: zero slope
            assert all(slope < 1e-3 for slope in slopes)


def test_shaped_step_leaves_no_residual_swing_of_an_undamped_pendulum():
    unshaped = pendulum_residual(((1.0,), (0.0,)), OMEGA)
    assert unshaped > 0.99  # the pendulum swings about the step with amplitude 1
    # At the design frequency: the impulse at T_d / 2 = 1.0035 s falls between samples, and
    # the shaper's interpolation honours it (rounded to 1.00 s the ZV residual would be 0.5 %).
    assert pendulum_residual(zv_impulses(OMEGA), OMEGA) < 2e-3
    assert pendulum_residual(zvd_impulses(OMEGA), OMEGA) < 2e-3
    # 1 % off the frequency, ZV leaves ~ pi / 2 %, ZVD its square.
    for error in (-0.01, 0.01):
        zv = pendulum_residual(zv_impulses(OMEGA), OMEGA * (1.0 + error))
        zvd = pendulum_residual(zvd_impulses(OMEGA), OMEGA * (1.0 + error))
        assert 0.01 < zv < 0.02
        assert zvd < 1e-3


@pytest.mark.parametrize('error', [-0.2, 0.2])
def test_zvd_is_far_more_robust_than_zv_to_a_20_percent_frequency_error(error):
    frequency = OMEGA * (1.0 + error)
    zv = pendulum_residual(zv_impulses(OMEGA), frequency)
    zvd = pendulum_residual(zvd_impulses(OMEGA), frequency)
    assert math.isclose(zv, abs(math.cos(math.pi * (1.0 + error) / 2.0)), abs_tol=5e-3)  # 0.31
    assert math.isclose(zvd, math.cos(math.pi * (1.0 + error) / 2.0) ** 2, abs_tol=5e-3)  # 0.095
    assert zvd < 0.35 * zv


def test_shaper_is_a_delay_line_with_a_jittering_period():
    shaper = InputShaper(((0.5, 0.5), (0.0, 0.1)))
    outputs = [shaper.update(value, dt) for value, dt in
               ((0.0, 0.01), (1.0, 0.03), (1.0, 0.05), (1.0, 0.04), (1.0, 0.01))]
    # u steps to 1 at t = 0.03 (linear between 0 and 0.03); the delayed copy follows 0.1 s on.
    assert outputs[:3] == [0.0, 0.5, 0.5]
    assert math.isclose(outputs[3], 0.5 + 0.5 * (0.02 / 0.03))  # u(0.02), between the samples
    assert outputs[4] == 1.0
    with pytest.raises(ValueError):
        InputShaper(((1.0,), (-0.1,)))


@pytest.mark.parametrize('kind', NEW_KINDS)
def test_new_laws_ignore_the_true_masses_and_report_the_initial_estimate(kind):
    paper = CraneConfig()
    other = paper.with_parameters(crane={'trolley_mass': 9000.0, 'payload_mass': 100.0})
    first, second = make_controller(kind, paper), make_controller(kind, other)
    for _ in range(3):  # a few samples, so the shaper's delay line has a moving input
        sample = ((0.3, -0.2, 0.05, 0.1), 1.0, 0.01)
        one, two = first.update(*sample), second.update(*sample)
        assert one.demanded_force == two.demanded_force
    assert one.force != 0.0
    assert one.theta_hat == paper.controller.initial_estimate


def test_pid_of_the_shaped_laws_is_designed_on_the_nominal_masses():
    paper = CraneConfig()
    law = make_controller('zvd', paper)
    mass = sum(paper.controller.initial_estimate)  # 2410 kg, not the plant's 5460
    bandwidth = 2.0
    assert math.isclose(law.position_gain, 3.0 * mass * bandwidth ** 2)
    assert math.isclose(law.velocity_gain, 3.0 * mass * bandwidth)
    assert math.isclose(law.integral_gain, mass * bandwidth ** 3)
    assert law.frequency == pendulum_frequency(paper.crane.cable_length, paper.crane.gravity)


def test_pid_integrator_does_not_wind_up_while_saturated():
    paper = CraneConfig()
    law = ShapedPidController(paper.crane, paper.controller, paper.safety, 'zv')
    limit = paper.safety.max_effort
    law.update((0.0, 0.0, 0.0, 0.0), 0.0, 0.01)
    for _ in range(300):  # 3 s at 0.5 m behind: K_p e = 14.5 kN, the integrator does the rest
        output = law.update((-0.5, 0.0, 0.0, 0.0), 0.0, 0.01)
    assert math.isclose(output.force, limit)
    # The integrator stopped where the command reached the limit (not at -1.5 m s).
    feedback = law.position_gain * -0.5
    assert math.isclose(-(law.integral_gain * law.integral + feedback), limit)
    assert law.integral > -0.3
    output = law.update((-0.49, 0.0, 0.0, 0.0), 0.0, 0.01)
    assert output.force < limit  # unwinds at once when the error shrinks
    # Feedback alone beyond the limit: the integrator does not move at all.
    wound = law.integral
    law.update((-10.0, 0.0, 0.0, 0.0), 0.0, 0.01)
    assert law.integral == wound


@pytest.mark.parametrize('length', [0.5, 1.0, 3.0, 5.0])
def test_sliding_surface_places_its_zero_dynamics(length):
    """On s = 0: (l - alpha) p^3 + (l lambda - beta) p^2 + g p + lambda g (D21), mass-free."""
    gravity = 9.81
    rate, alpha, beta = sliding_surface(length, gravity, 2.0, 0.7)
    assert 0.0 < alpha < length and beta < alpha * rate  # the Routh conditions of D21
    roots = np.roots([length - alpha, length * rate - beta, gravity, rate * gravity])
    omega = math.sqrt(gravity / length)
    expected = np.roots(np.polymul([1.0, 2.0], [1.0, 1.4 * omega, omega ** 2]))
    assert np.allclose(np.sort_complex(roots), np.sort_complex(expected))
    # The same by the linearised crane: q1'' + l q2'' = -g q2 and s = 0 (any masses).
    a = np.array([[-rate, -beta, -alpha],
                  [0.0, 0.0, 1.0],
                  [0.0, 0.0, 0.0]])
    # e' = -lambda e - beta q2 - alpha q2'; its derivative in e'' + l q2'' = -g q2 gives
    # (l - alpha) q2'' = -lambda^2 e - (lambda beta + g) q2 + (beta - lambda alpha) q2'.
    a[2] = np.array([-rate * rate, -rate * beta - gravity, beta - rate * alpha]) \
        / (length - alpha)
    assert np.allclose(np.sort_complex(np.linalg.eigvals(a)), np.sort_complex(expected))


def test_sliding_mode_does_not_chatter_in_the_boundary_layer():
    paper = CraneConfig()
    run = simulate(paper, duration=40.0, controller_kind='smc')
    t, force = run['t'], run['force']
    holding = (t > 14.0) & (t < 20.0)  # a hold, inside the layer
    assert np.abs(np.diff(force[holding])).max() < 50.0  # N per sample: smooth
    law = make_controller('smc', paper)
    assert law.boundary_layer > 0.0
    gain = law.switching_gain / law.boundary_layer + law.reaching_gain
    assert gain / RATE < 0.5  # the linear gain inside the layer per sample


@pytest.fixture(scope='module')
def paper_runs():
    """Run the paper scenario (config/paper.yaml) for 200 s with each new law and adaptive."""
    return {kind: simulate(CraneConfig(), duration=200.0, controller_kind=kind)
            for kind in (*NEW_KINDS, 'adaptive')}


@pytest.mark.parametrize('kind', NEW_KINDS)
def test_new_laws_stay_bounded_on_the_paper_scenario(paper_runs, kind):
    run = paper_runs[kind]
    metrics = run_metrics(run)
    assert np.all(np.isfinite(run.log))
    assert np.all(run['mode'] == 0.0)  # never a swing fault, never a safe command
    # measured: max swing 19.0 (zv), 9.7 (zvd), 10.4 (smc) deg; swing_limit is 57 deg
    assert metrics['max_swing_deg'] < 25.0
    assert metrics['max_force'] <= CraneConfig().safety.max_effort
    assert np.abs(run['q1']).max() < 11.0


def test_zvd_leaves_under_half_a_degree_after_every_move(paper_runs):
    """Residual swing (metrics: max |q2| over the last quarter of each hold)."""
    for cycle in hold_phase_cycles(paper_runs['zvd']):
        for polarity in ('positive', 'negative'):
            if cycle[polarity]:
                assert cycle[polarity]['residual_swing_deg'] < 0.5, cycle  # measured 0.17
    # ZV, the short shaper, is the one a few % frequency error (D20) costs: measured 1.06 deg.
    assert 0.5 < run_metrics(paper_runs['zv'])['residual_swing_deg'] < 2.0
    assert run_metrics(paper_runs['smc'])['residual_swing_deg'] < 0.1  # measured 0.02


def test_shaped_pid_removes_the_constant_offset():
    offset = CraneConfig().with_parameters(disturbance={'amplitude': 0.0, 'offset': 500.0})
    run = simulate(offset, duration=40.0, controller_kind='zvd')
    for end in (20.0, 40.0):
        i = int(np.flatnonzero(run['t'] < end - 1e-9)[-1])
        assert abs(run['q1'][i] - run['x1d'][i]) < 1e-3  # integral action


def simulate_split(plant: CraneConfig, controller: CraneConfig, kind: str,
                   duration: float) -> SimulationResult:
    """
    Close the loop of ``kind`` designed on ``controller`` around the crane of ``plant``.

    The rope-length error without a plant section in the configuration: the plant integrates
    ``plant.crane.cable_length``, the controller believes ``controller.crane.cable_length``.
    The log has the columns run_metrics reads; the others are zero.
    """
    dt = 1.0 / RATE
    loop = make_loop(controller, kind, RATE)
    simulator = PlantSimulator(plant, RATE)
    setpoint = SetpointGenerator(plant.reference, simulator.initial_time,
                                 plant.simulation.initial_state[0])
    steps = int(round(duration * RATE)) + 1
    log = np.zeros((steps, len(LOG_COLUMNS)))
    columns = [LOG_COLUMNS.index(name) for name in
               ('t', 'q1', 'dq1', 'q2', 'dq2', 'x1d', 'square_wave', 'force')]
    x1d = setpoint.value
    for step in range(steps):
        t = simulator.time
        loop.on_reference(x1d)
        sent = loop.on_measurement(int(round(t * 1e9)), simulator.measurement())
        log[step, columns] = (t, *simulator.state, x1d, setpoint.target(t), sent.force)
        simulator.advance(sent.force)
        x1d = setpoint.advance(dt)
    return SimulationResult(log=log, config=plant, wall_time=0.0)


def test_split_simulation_is_the_simulator_when_the_ropes_agree():
    paper = CraneConfig()
    split = simulate_split(paper, paper, 'zvd', 10.0)
    whole = simulate(paper, duration=10.0, controller_kind='zvd')
    for name in ('q1', 'q2', 'force'):
        assert np.array_equal(split[name], whole[name]), name


@pytest.mark.parametrize('error', [-0.2, 0.2])
def test_rope_length_error(error):
    """
    The plant's rope 20 % shorter / longer than the configured one the laws are tuned on.

    That is a pendulum frequency error of +11.8 % / -8.7 %. Measured residual swing over 200 s
    (deg), rope -20 % / +20 %: zv 1.60 / 0.99, zvd 0.73 / 0.17, smc 0.018 / 0.018, adaptive
    0.21 / 0.23 (nominal rope: zv 1.06, zvd 0.17, smc 0.018, adaptive 0.22). The shaped laws'
    swing mode sits ~5 % above sqrt(g/l) on the nominal rope already (D20), so the shorter
    rope is the worse side for them.
    """
    paper = CraneConfig()
    plant = paper.with_parameters(crane={'cable_length': 1.0 + error})
    residual = {kind: run_metrics(simulate_split(plant, paper, kind, 200.0))['residual_swing_deg']
                for kind in ('zv', 'zvd', 'smc', 'adaptive')}
    assert residual['zvd'] < 0.6 * residual['zv']
    assert residual['zvd'] < 1.0
    assert residual['smc'] < 0.1
    assert residual['adaptive'] < 0.5


@pytest.fixture(scope='module')
def family_cranes():
    accepted, _ = generate_family(DEFAULT_FAMILY, CraneConfig(), 7, 4)
    return [member.config for member in accepted]


@pytest.mark.parametrize('kind', NEW_KINDS)
def test_new_laws_stay_bounded_on_family_cranes(family_cranes, kind):
    for config in family_cranes:
        run = simulate(config, duration=120.0, controller_kind=kind)
        assert np.all(np.isfinite(run.log))
        assert np.all(run['mode'] == 0.0)
        swing = np.abs(run['q2']).max()
        assert swing < 0.5 * config.safety.swing_limit, (config.crane, swing)
        # Settles within a move of the set-point by the end of each hold (the square wave
        # switches every half period).
        half = config.reference.period / 2.0
        ends = [int(np.flatnonzero(run['t'] < k * half - 1e-9)[-1])
                for k in range(1, int(run['t'][-1] / half + 1e-9) + 1)]
        assert len(ends) >= 2, ends
        for end in ends:
            assert abs(run['q1'][end] - run['x1d'][end]) < 0.25 * config.reference.amplitude, \
                (config.crane, run['t'][end])
