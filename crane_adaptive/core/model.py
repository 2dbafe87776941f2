"""
The crane (2.1), its regressors (3.6), the disturbance (4.34) and the plant integrator.

Equation (2.1) as printed has q1' in its second line; the Lagrangian of a cart-pendulum gives
q1'' (docs/derivation.md, D1):

    (M + m) q1'' + m l q2'' cos q2 - m l q2'^2 sin q2 = tau + tau_d
    m l^2 q2'' + m l q1'' cos q2 + m g l sin q2       = 0
"""

import math
from typing import Sequence

from .config import CraneParameters, DisturbanceParameters
from .transforms import as_state, State
from .units import satisfies_assumption_1


def inertia_regressor(x3: float, cable_length: float) -> tuple[float, float]:
    """phi(x) = [-l, -l sin^2 x3] of (3.6), so that phi^T theta = -l (M + m sin^2 x3)."""
    sine = math.sin(x3)
    return (-cable_length, -cable_length * sine * sine)


def force_regressor(x3: float, x4: float, cable_length: float,
                    gravity: float) -> tuple[float, float]:
    """omega(x) = [g tan x3, l x4^2 sin x3 + g tan x3] of (3.6)."""
    gravity_term = gravity * math.tan(x3)
    return (gravity_term, cable_length * x4 * x4 * math.sin(x3) + gravity_term)


def accelerations(x: Sequence[float], force: float, trolley_mass: float, payload_mass: float,
                  cable_length: float, gravity: float) -> tuple[float, float]:
    """
    (q1'', q2'') of the corrected (2.1) for the total trolley force ``force`` = tau + tau_d.

    Solving the 2x2 mass matrix gives q2'' = cos(q2) [f + omega^T theta] / (phi^T theta), which
    is (3.5)/(3.7), and q1'' = -g tan q2 - l q2'' sec q2, which is (3.3).
    """
    _, _, q2, dq2 = x
    return _rates(float(q2), float(dq2), force, trolley_mass, payload_mass,
                  trolley_mass + payload_mass, cable_length, gravity)


class Disturbance:
    """tau_d(t) = A exp(-a (t - t0)) sin(2 pi f t) + offset, the disturbance (4.34)."""

    def __init__(self, parameters: DisturbanceParameters, initial_time: float = 0.0) -> None:
        self.amplitude: float = parameters.amplitude
        self.decay_rate: float = parameters.decay_rate
        self.angular_frequency: float = 2.0 * math.pi * parameters.frequency
        self.offset: float = parameters.offset
        self.initial_time: float = initial_time

    def __call__(self, t: float) -> float:
        return self.amplitude * math.exp(-self.decay_rate * (t - self.initial_time)) \
            * math.sin(self.angular_frequency * t) + self.offset


class CranePlant:
    """
    The crane (2.1) under a zero-order-held command, integrated by fixed-step RK4.

    Each control period is split into ``ceil(dt / max_step)`` RK4 substeps; the command is held,
    the disturbance is evaluated at every stage time. A fifth state integrates
    w = k/(s+k)[tau_d] alongside, an independent reference for the regression (3.22).
    """

    def __init__(self, crane: CraneParameters, disturbance: Disturbance,
                 initial_state: Sequence[float], max_step: float, filter_gain: float = 1.0,
                 initial_time: float = 0.0) -> None:
        if not satisfies_assumption_1(initial_state[2]):
            raise ValueError(f'initial swing angle {initial_state[2]!r} outside (-pi/2, pi/2)')
        self.crane = crane
        self.disturbance = disturbance
        self.max_step: float = max_step
        self.filter_gain: float = filter_gain
        self.time: float = initial_time
        self.state: State = as_state(initial_state)
        self.filtered_disturbance: float = 0.0

    def step(self, force: float, dt: float) -> State:
        """
        Advance by ``dt`` with the command ``force`` held; return the new state x.

        The right-hand side is :func:`_rates` (what :func:`accelerations` computes), called with
        plain floats in this, the simulator's inner loop; the disturbance is evaluated once per
        stage time.
        """
        substeps = max(1, math.ceil(dt / self.max_step - 1e-9))
        h = dt / substeps
        half = 0.5 * h
        sixth = h / 6.0
        crane = self.crane
        trolley_mass: float = crane.trolley_mass
        payload_mass: float = crane.payload_mass
        total_mass = trolley_mass + payload_mass
        length: float = crane.cable_length
        gravity: float = crane.gravity
        disturbance = self.disturbance
        filter_gain = self.filter_gain

        t = self.time
        q1, dq1, q2, dq2 = self.state
        w = self.filtered_disturbance
        start_push = disturbance(t)
        for _ in range(substeps):
            mid_push = disturbance(t + half)
            end_push = disturbance(t + h)
            a1, a3 = _rates(q2, dq2, force + start_push,
                            trolley_mass, payload_mass, total_mass, length, gravity)
            aw = filter_gain * (start_push - w)
            b0, b2 = dq1 + half * a1, dq2 + half * a3
            b1, b3 = _rates(q2 + half * dq2, b2, force + mid_push,
                            trolley_mass, payload_mass, total_mass, length, gravity)
            bw = filter_gain * (mid_push - w - half * aw)
            c0, c2 = dq1 + half * b1, dq2 + half * b3
            c1, c3 = _rates(q2 + half * b2, c2, force + mid_push,
                            trolley_mass, payload_mass, total_mass, length, gravity)
            cw = filter_gain * (mid_push - w - half * bw)
            d0, d2 = dq1 + h * c1, dq2 + h * c3
            d1, d3 = _rates(q2 + h * c2, d2, force + end_push,
                            trolley_mass, payload_mass, total_mass, length, gravity)
            dw = filter_gain * (end_push - w - h * cw)
            q1 += sixth * (dq1 + 2.0 * (b0 + c0) + d0)
            dq1 += sixth * (a1 + 2.0 * (b1 + c1) + d1)
            q2 += sixth * (dq2 + 2.0 * (b2 + c2) + d2)
            dq2 += sixth * (a3 + 2.0 * (b3 + c3) + d3)
            w += sixth * (aw + 2.0 * (bw + cw) + dw)
            t += h
            start_push = end_push
        self.time = t
        self.state = (q1, dq1, q2, dq2)
        self.filtered_disturbance = w
        return self.state

    @property
    def payload_angle(self) -> float:
        """Return the payload's swing [rad]: q2, a point mass on a rigid rope."""
        return self.state[2]

    @property
    def sensed_state(self) -> State:
        """Return what the sensors see: x (the rope's top and the payload's line are one)."""
        return self.state


def _rates(q2: float, dq2: float, push: float, trolley_mass: float, payload_mass: float,
           total_mass: float, length: float, gravity: float) -> tuple[float, float]:
    """Return (q1'', q2'') of :func:`accelerations`, with plain float arguments (inner loop)."""
    sine = math.sin(q2)
    cosine = math.cos(q2)
    effective_mass = trolley_mass + payload_mass * sine * sine
    pulled = push + payload_mass * length * dq2 * dq2 * sine
    return ((pulled + payload_mass * gravity * sine * cosine) / effective_mass,
            -(total_mass * gravity * sine + cosine * pulled) / (length * effective_mass))
