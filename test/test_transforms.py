"""The maps T (3.9), S (3.12) and the transformed dynamics (3.11), (3.13)."""

import math

from crane_adaptive.core.model import accelerations, CranePlant, Disturbance
from crane_adaptive.core.transforms import (
    assumption2_term, chi, drift, input_gain, p_derivative, p_to_state, p_to_xi, state_to_p,
    state_to_xi, xi_derivative, xi_to_p, xi_to_state)
import numpy as np
import pytest

L, G = 1.0, 9.81


def random_states(count, seed=1):
    rng = np.random.default_rng(seed)
    states = rng.uniform(-1.0, 1.0, size=(count, 4)) * [20.0, 3.0, 1.4, 3.0]
    return [tuple(row) for row in states]


def test_round_trip_x_to_xi_to_x_is_exact_to_1e_12():
    worst = 0.0
    for x in random_states(20000):
        back = xi_to_state(state_to_xi(x, L, G), L, G)
        worst = max(worst, max(abs(a - b) / max(1.0, abs(a)) for a, b in zip(x, back)))
    assert worst < 1e-12


def test_round_trip_of_each_map():
    for x in random_states(2000, seed=2):
        p = state_to_p(x, L)
        assert np.allclose(p_to_state(p, L), x, rtol=1e-13, atol=1e-13)
        assert np.allclose(xi_to_p(p_to_xi(p, G), G), p, rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize('x3', [-1.4, -0.7, -1e-3, 0.0, 0.3, 1.2, 1.4])
def test_chi_is_the_papers_closed_form_and_its_derivative_is_sec(x3):
    half = math.tan(0.5 * x3)
    paper = L * math.log((1.0 + half) / (1.0 - half))
    assert math.isclose(chi(x3, L), paper, rel_tol=1e-12, abs_tol=1e-15)
    step = 1e-6
    slope = (chi(x3 + step, L) - chi(x3 - step, L)) / (2 * step)
    assert math.isclose(slope, L / math.cos(x3), rel_tol=1e-8)                  # (3.10)


def open_loop_trajectory(rate=1000.0, duration=8.0, force=20000.0):
    """Simulate the crane under a constant push (a smooth trajectory, a large swing)."""
    from crane_adaptive.core.config import CraneParameters, DisturbanceParameters
    crane = CraneParameters()
    disturbance = Disturbance(DisturbanceParameters(amplitude=0.0, offset=0.0))
    plant = CranePlant(crane, disturbance, (0.0, 0.5, 0.2, -0.3), max_step=1e-4)
    dt = 1.0 / rate
    states, swing_accelerations = [], []
    for _ in range(int(duration * rate)):
        x = plant.state
        states.append(x)
        swing_accelerations.append(accelerations(x, force, crane.trolley_mass,
                                                 crane.payload_mass, L, G)[1])
        plant.step(force, dt)
    return np.array(states), np.array(swing_accelerations), dt


def test_finite_differences_along_a_trajectory_match_3_11_and_3_13():
    states, swing_accelerations, dt = open_loop_trajectory()
    assert np.abs(states[:, 2]).max() > 0.5  # a large swing exercises the nonlinear terms
    p = np.array([state_to_p(x, L) for x in states])
    xi = np.array([p_to_xi(row, G) for row in p])
    # Five-point central differences: truncation error dt^4/30 |f^(5)|, about 1e-12 here.

    def rate(values):
        return (values[:-4] - 8 * values[1:-3] + 8 * values[3:-1] - values[4:]) / (12 * dt)

    p_rate, xi_rate = rate(p), rate(xi)
    model_p = np.array([p_derivative(row, u, L, G) for row, u in
                        zip(p[2:-2], swing_accelerations[2:-2])])
    model_xi = np.array([xi_derivative(row, u, L, G) for row, u in
                         zip(xi[2:-2], swing_accelerations[2:-2])])
    assert np.all(np.abs(p_rate - model_p).max(axis=0) < 1e-8 * np.abs(p_rate).max(axis=0))
    assert np.all(np.abs(xi_rate - model_xi).max(axis=0) < 1e-8 * np.abs(xi_rate).max(axis=0))
    # The xi2 rate is not the plain xi3 that (3.16) keeps: the neglected term is visible here.
    neglected = np.array([assumption2_term(row[2], row[3], L, G) for row in xi[2:-2]])
    assert np.abs(neglected).max() > 1e3 * np.abs(xi_rate[:, 1] - model_xi[:, 1]).max()


def test_xi4_dot_is_g_xi_times_u_plus_f_and_the_assumption2_term_is_3_15():
    for x in random_states(500, seed=3):
        xi = state_to_xi(x, L, G)
        _, _, x3, x4 = x
        # (3.14): V = -g (tan^2 p3 + 1) [U + 2 p4^2 tan p3]; take U = 1 and U = 0.
        for u in (0.0, 1.0):
            v = input_gain(xi[2], G) * (u + drift(xi[2], xi[3], G))
            expected = -G * (math.tan(x3) ** 2 + 1.0) * (u + 2.0 * x4 * x4 * math.tan(x3))
            assert math.isclose(v, expected, rel_tol=1e-10, abs_tol=1e-10)
        # (3.15): l xi4^2 / (g^2 + xi3^2)^(3/2) = l x4^2 / (g cos x3), times xi3.
        expected = xi[2] * L * x4 * x4 / (G * math.cos(x3))
        assert math.isclose(assumption2_term(xi[2], xi[3], L, G), expected, rel_tol=1e-10,
                            abs_tol=1e-12)
