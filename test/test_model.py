"""The crane model (2.1) with q1'' in its second line, its regressors (3.6), the integrator."""

import math

from crane_adaptive.core.config import CraneParameters, DisturbanceParameters
from crane_adaptive.core.model import (
    accelerations, CranePlant, Disturbance, force_regressor, inertia_regressor)
import numpy as np
from scipy.integrate import solve_ivp

CRANE = CraneParameters()
M, m, L, G = CRANE.trolley_mass, CRANE.payload_mass, CRANE.cable_length, CRANE.gravity


def random_cases(count=500, seed=4):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        x = tuple(rng.uniform(-1.0, 1.0, 4) * [10.0, 3.0, 1.4, 3.0])
        yield x, float(rng.normal() * 5000.0)


def test_accelerations_solve_the_corrected_equations_2_1():
    for x, force in random_cases():
        _, _, q2, dq2 = x
        ddq1, ddq2 = accelerations(x, force, M, m, L, G)
        trolley = (M + m) * ddq1 + m * L * ddq2 * math.cos(q2) \
            - m * L * dq2 * dq2 * math.sin(q2) - force
        pendulum = m * L * L * ddq2 + m * L * ddq1 * math.cos(q2) + m * G * L * math.sin(q2)
        assert abs(trolley) < 1e-9 * (abs(force) + M * G)
        assert abs(pendulum) < 1e-9 * m * G * L


def test_printed_second_equation_with_q1_dot_is_not_the_pendulum():
    """With q1' (as printed) in place of q1'', a moving trolley would push the pendulum."""
    x = (0.0, 2.0, 0.0, 0.0)  # trolley moving at 2 m/s, pendulum hanging still
    _, ddq2 = accelerations(x, 0.0, M, m, L, G)
    assert ddq2 == 0.0  # the physics: constant velocity does not swing the payload
    printed_ddq2 = -(m * L * x[1] * math.cos(x[2]) + m * G * L * math.sin(x[2])) / (m * L * L)
    assert abs(printed_ddq2) > 1.0


def test_swing_acceleration_is_3_7_and_trolley_acceleration_is_3_3():
    theta = np.array([M, m])
    for x, force in random_cases(seed=5):
        _, _, q2, dq2 = x
        ddq1, ddq2 = accelerations(x, force, M, m, L, G)
        phi = np.array(inertia_regressor(q2, L))
        omega = np.array(force_regressor(q2, dq2, L, G))
        assert math.isclose(ddq2, math.cos(q2) / (phi @ theta) * (force + omega @ theta),
                            rel_tol=1e-10, abs_tol=1e-10)
        assert math.isclose(ddq1, -G * math.tan(q2) - L * ddq2 / math.cos(q2),
                            rel_tol=1e-9, abs_tol=1e-9)


def test_rk4_plant_matches_an_adaptive_reference_solver_under_zero_order_hold():
    disturbance = Disturbance(DisturbanceParameters())
    plant = CranePlant(CRANE, disturbance, (0.0, 0.0, 0.3, 0.0), max_step=0.002)
    rng = np.random.default_rng(6)

    def rhs(t, s, force):
        ddq1, ddq2 = accelerations(s[:4], force + disturbance(t), M, m, L, G)
        return [s[1], ddq1, s[3], ddq2, disturbance(t) - s[4]]

    state = np.array([0.0, 0.0, 0.3, 0.0, 0.0])
    worst = 0.0
    for k in range(300):
        force = float(rng.normal() * 3000.0)
        exact = solve_ivp(rhs, (0.01 * k, 0.01 * (k + 1)), state, args=(force,),
                          method='DOP853', rtol=1e-12, atol=1e-12).y[:, -1]
        plant.step(force, 0.01)
        stepped = np.array([*plant.state, plant.filtered_disturbance])
        worst = max(worst, np.abs(stepped - exact).max())
        state = stepped  # compare one period at a time: local error of 5 RK4 substeps
    assert worst < 1e-9


def test_disturbance_is_4_34():
    disturbance = Disturbance(DisturbanceParameters(), initial_time=0.0)
    for t in (0.0, 1.25, 7.0, 600.0):
        expected = 1000.0 * math.exp(-0.001 * t) * math.sin(0.2 * math.pi * t) + 500.0
        assert math.isclose(disturbance(t), expected, rel_tol=1e-12)
