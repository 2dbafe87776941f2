"""The set-point generator (4.35) and the reference model (3.18) with its sign corrected."""

import math

from crane_adaptive.core.config import closed_loop_matrix, ConfigError, ReferenceParameters
from crane_adaptive.core.reference import (
    augmented_exponential, move_time, ReferenceModel, SetpointGenerator, time_optimal_plan)
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

GAINS = (-16.0, -32.0, -24.0, -8.0)


def test_setpoint_follows_the_square_wave_at_the_rate_limit():
    generator = SetpointGenerator(ReferenceParameters())
    dt = 0.01
    values = np.array([generator.advance(dt) for _ in range(8000)])
    t = dt * np.arange(1, 8001)
    assert np.abs(np.diff(values) / dt).max() <= 2.0 + 1e-9
    assert math.isclose(values[t.searchsorted(5.0)], 10.0, abs_tol=0.03)  # 0 -> 10 in 5 s
    assert math.isclose(values[t.searchsorted(19.9)], 10.0, abs_tol=1e-9)
    assert math.isclose(values[t.searchsorted(25.0)], 0.0, abs_tol=0.03)  # r switched at 20 s
    assert math.isclose(values[t.searchsorted(39.9)], -10.0, abs_tol=1e-9)
    assert math.isclose(values[t.searchsorted(50.0)], 10.0, abs_tol=0.03)


def test_setpoint_integration_is_exact_against_a_fine_solver():
    parameters = ReferenceParameters()
    generator = SetpointGenerator(parameters, initial_value=3.0)

    def rhs(t, x):
        target = generator.square_wave(t)
        return [max(-2.0, min(2.0, 100.0 * (target - x[0])))]

    dt = 0.05
    ours = [generator.advance(dt) for _ in range(int(30 / dt))]
    # The square wave switches at 20 s, a sample instant: the solver restarts there.
    first = solve_ivp(rhs, (0, 20), [3.0], method='LSODA', rtol=1e-11, atol=1e-12,
                      dense_output=True)
    second = solve_ivp(rhs, (20, 30), first.y[:, -1], method='LSODA', rtol=1e-11, atol=1e-12,
                       dense_output=True)
    t = dt * np.arange(1, len(ours) + 1)
    exact = np.where(t <= 20, first.sol(np.minimum(t, 20))[0], second.sol(np.maximum(t, 20))[0])
    assert np.abs(np.array(ours) - exact).max() < 1e-6


def test_corrected_reference_model_settles_at_the_setpoint():
    model = ReferenceModel(GAINS, cable_length=1.0, gravity=9.81)
    for _ in range(2000):
        model.advance(7.5, 0.01)
    assert np.allclose(model.state, (7.5, 0.0, 0.0, 0.0), atol=1e-9)


def test_printed_reference_model_would_settle_at_minus_the_setpoint():
    """(3.18) as printed: xi_ref' = A_K xi_ref + b0 e1^T K x1d has xi_ref1 = -x1d at rest."""
    a_k = closed_loop_matrix(GAINS)
    b = np.array([0.0, 0.0, 0.0, GAINS[0]])
    equilibrium = np.linalg.solve(a_k, -b * 7.5)
    assert np.allclose(equilibrium, (-7.5, 0.0, 0.0, 0.0))


def test_reference_model_discretisation_is_exact_for_held_input():
    model = ReferenceModel(GAINS, cable_length=1.0, gravity=9.81)
    model.reset((1.0, -0.5, 0.2, 0.1))
    a_k = closed_loop_matrix(GAINS)
    b = np.array([0.0, 0.0, 0.0, -GAINS[0]])
    state = np.array(model.state)
    for setpoint in (3.0, -2.0, 0.5):
        model.advance(setpoint, 0.2)
        state = solve_ivp(lambda t, s: a_k @ s + b * setpoint, (0, 0.2), state,
                          rtol=1e-12, atol=1e-12).y[:, -1]
        assert np.allclose(model.state, state, atol=1e-9)


@pytest.mark.parametrize('gains', [(-16.0, -32.0, -24.0, -8.0), (-1.0, -4.0, -6.0, -4.0),
                                   (-625.0, -500.0, -150.0, -20.0)])
@pytest.mark.parametrize('dt', [1e-4, 0.001, 0.01, 0.0123456, 0.05, 0.5, 3.0])
def test_the_discretisation_is_the_matrix_exponential(gains, dt):
    augmented = np.zeros((5, 5))
    augmented[:4, :4] = closed_loop_matrix(gains)
    augmented[3, 4] = -gains[0]
    exact = expm(augmented * dt)
    expected = np.concatenate([exact[:4, :4].ravel(), exact[:4, 4]])
    computed = np.array(augmented_exponential(gains, dt))
    assert np.abs(computed - expected).max() <= 1e-12 * max(1.0, np.abs(expected).max())


def _limited(amplitude=10.0, period=60.0, rate=2.0, acceleration=0.5, **more):
    return ReferenceParameters(amplitude=amplitude, period=period, rate_limit=rate,
                               acceleration_limit=acceleration, **more)


@pytest.mark.parametrize('seed', [0, 1, 2, 3])
def test_the_acceleration_limit_is_never_exceeded_and_the_set_point_is_reached(seed):
    """Random limits, periods and sampling, with r switching mid-move (D24)."""
    generator_seed = np.random.default_rng(seed)
    rate = generator_seed.uniform(0.3, 4.0)
    acceleration = generator_seed.uniform(0.05, 3.0)
    dt = generator_seed.uniform(0.003, 0.1)
    period = generator_seed.uniform(4.0, 40.0)  # short ones switch r before x_1d arrives
    where = f'seed {seed}: R {rate:.3f}, A {acceleration:.3f}, dt {dt:.4f}, P {period:.2f}'
    generator = SetpointGenerator(_limited(8.0, period, rate, acceleration), initial_value=1.0)
    values = [generator.value]
    velocities = [generator.velocity]
    for _ in range(int(3.0 * period / dt)):
        values.append(generator.advance(dt))
        velocities.append(generator.velocity)
    values = np.array(values)
    velocities = np.array(velocities)
    assert np.abs(velocities).max() <= rate * (1 + 1e-12), where
    assert np.abs(np.diff(values)).max() <= rate * dt * (1 + 1e-9), where
    # |x(t + h) - 2 x(t) + x(t - h)| <= A h^2 for any |x''| <= A
    assert np.abs(np.diff(values, 2)).max() <= acceleration * dt * dt * (1 + 1e-9), where
    assert np.abs(np.diff(velocities)).max() <= acceleration * dt * (1 + 1e-9), where
    # on a constant set-point it arrives, exactly and at rest, within the planned move's time
    target = SetpointGenerator(_limited(rate=rate, acceleration=acceleration, profile='constant',
                                        setpoint=-5.0), initial_value=1.0)
    steps = math.ceil(move_time(6.0, rate, acceleration) / dt)
    for _ in range(steps):
        target.advance(dt)
    assert (target.value, target.velocity) == (-5.0, 0.0), where
    again = SetpointGenerator(_limited(rate=rate, acceleration=acceleration, profile='constant',
                                       setpoint=-5.0), initial_value=1.0)
    for _ in range(steps - 2):
        again.advance(dt)
    assert again.value != -5.0, where  # not before its time


def test_the_limited_move_cruises_at_the_rate_limit_and_is_the_same_at_any_sampling():
    """The plan is followed exactly: sampled at 50 ms or at 1 ms, the same x_1d(t)."""
    parameters = _limited(10.0, 60.0, 2.0, 0.5)
    coarse, fine = SetpointGenerator(parameters), SetpointGenerator(parameters)
    coarse_values, fine_values = [], []
    for _ in range(1200):  # 60 s
        coarse_values.append(coarse.advance(0.05))
        for _ in range(50):
            fine.advance(0.001)
        fine_values.append(fine.value)
    assert np.abs(np.array(coarse_values) - np.array(fine_values)).max() < 1e-9
    t = 0.05 * np.arange(1, 1201)
    values = np.array(coarse_values)
    # 0 -> 10 m: 4 s (4 m) to 2 m/s, 1 s of cruise, 4 s (4 m) of braking: the trapezoid
    assert move_time(10.0, 2.0, 0.5) == 9.0
    assert values[t.searchsorted(4.0)] == pytest.approx(4.0, abs=1e-9)  # a t^2 / 2 at 4 s
    assert values[t.searchsorted(5.0)] == pytest.approx(6.0, abs=1e-9)  # then 2 m/s
    assert values[t.searchsorted(6.0)] == pytest.approx(7.75, abs=1e-9)  # braking
    arrival = t.searchsorted(9.0)
    assert values[arrival] == pytest.approx(10.0, abs=1e-12)
    assert (values[arrival + 1:t.searchsorted(30.0)] == 10.0).all()  # then at rest on r
    # r switches at 30 s to -10: 20 m, 4 + 6 + 4 s
    assert values[t.searchsorted(43.95)] > -10.0
    assert values[t.searchsorted(44.0)] == pytest.approx(-10.0, abs=1e-12)
    assert (values[t.searchsorted(44.0) + 1:] == -10.0).all()


def test_without_the_acceleration_limit_the_generator_is_4_35_unchanged():
    """acceleration_limit 0 (the default) is the rate-limited (4.35): x_1d' jumps to R."""
    assert ReferenceParameters().acceleration_limit == 0.0
    generator = SetpointGenerator(ReferenceParameters())
    first = generator.advance(0.01)
    assert first == pytest.approx(0.02, abs=1e-12)  # 2 m/s from the first sample on
    assert generator.velocity == 0.0  # not kept without the limit


def test_the_plan_is_the_bang_bang_one():
    # from rest 10 m away at R 2, A 0.5: accelerate 4 s, cruise 1 s, brake 4 s
    assert time_optimal_plan(10.0, 0.0, 2.0, 0.5) == [(0.5, 4.0), (0.0, 1.0), (-0.5, 4.0)]
    # short: a triangle of peak sqrt(A e) = 1 m/s
    assert time_optimal_plan(2.0, 0.0, 2.0, 0.5) == [(0.5, 2.0), (-0.5, 2.0)]
    # moving away at 1 m/s: turn round (2 s to stop, then on), never beyond R
    plan = time_optimal_plan(5.0, -1.0, 2.0, 0.5)
    assert plan[0][0] == 0.5 and all(abs(u) <= 0.5 for u, _ in plan)
    position, velocity = 0.0, -1.0
    for u, duration in plan:
        position += (velocity + 0.5 * u * duration) * duration
        velocity += u * duration
        assert abs(velocity) <= 2.0 + 1e-12
    assert (position, velocity) == (pytest.approx(5.0, abs=1e-12), pytest.approx(0.0, abs=1e-12))
    assert time_optimal_plan(0.0, 0.0, 2.0, 0.5) == []


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_the_jerk_limit_is_never_exceeded_and_the_set_point_is_reached(seed):
    """x_1d averaged over 2 A / J: speed, acceleration and jerk within R, A, J (D24)."""
    draw = np.random.default_rng(100 + seed)
    rate, acceleration = draw.uniform(0.3, 3.0), draw.uniform(0.1, 2.0)
    jerk, dt = draw.uniform(0.1, 4.0), draw.uniform(0.005, 0.05)
    period = draw.uniform(6.0, 40.0)
    where = (f'seed {100 + seed}: R {rate:.3f}, A {acceleration:.3f}, J {jerk:.3f}, '
             f'dt {dt:.4f}, P {period:.2f}')
    parameters = _limited(8.0, period, rate, acceleration, jerk_limit=jerk)
    generator = SetpointGenerator(parameters, initial_value=1.0)
    values = np.array([generator.value] + [generator.advance(dt)
                                           for _ in range(int(3.0 * period / dt))])
    scale = 1e-12 * np.abs(values).max()  # the rounding of the values, amplified below
    assert np.abs(np.diff(values)).max() <= rate * dt * (1 + 1e-9) + 2 * scale, where
    assert np.abs(np.diff(values, 2)).max() <= acceleration * dt ** 2 * (1 + 1e-9) + 4 * scale
    assert np.abs(np.diff(values, 3)).max() <= jerk * dt ** 3 * (1 + 1e-6) + 8 * scale, where
    # arrives on a constant set-point, exactly and at rest, a window after the planned move
    constant = _limited(rate=rate, acceleration=acceleration, profile='constant',
                        setpoint=-5.0, jerk_limit=jerk)
    arrival = move_time(6.0, rate, acceleration, jerk)
    assert arrival == pytest.approx(move_time(6.0, rate, acceleration)
                                    + 2.0 * acceleration / jerk)
    target = SetpointGenerator(constant, initial_value=1.0)
    for _ in range(math.ceil(arrival / dt) + 1):
        target.advance(dt)
    assert (target.value, target.velocity) == (-5.0, 0.0), where
    early = SetpointGenerator(constant, initial_value=1.0)
    for _ in range(math.floor(arrival / dt) - 2):
        early.advance(dt)
    assert early.value > -5.0 + 1e-9, where  # not before its time
    with pytest.raises(ConfigError, match='jerk_limit'):
        ReferenceParameters(jerk_limit=1.0)  # smooths an acceleration limit: none given


def test_the_jerk_limited_move_is_the_same_at_any_sampling():
    parameters = _limited(10.0, 60.0, 2.0, 0.5, jerk_limit=0.8)
    coarse, fine = SetpointGenerator(parameters), SetpointGenerator(parameters)
    difference = 0.0
    for _ in range(1200):  # 60 s
        coarse.advance(0.05)
        for _ in range(50):
            fine.advance(0.001)
        difference = max(difference, abs(coarse.value - fine.value),
                         abs(coarse.velocity - fine.velocity))
    assert difference < 1e-9
    assert coarse.value == -10.0 and coarse.velocity == 0.0  # 30 + 14 + 1.25 s: arrived
