"""
Baseline controllers the adaptive law is compared against: LQR + integral, and an energy law.

Both use only what the adaptive controller knows before it adapts: the cable length l, gravity
g and the nominal masses theta_hat(t0) = ``controller.initial_estimate`` (the true masses in
``crane`` are the plant's, never read here). Both report theta_hat(t0) as their theta, and
both saturate through :meth:`CraneController._finish_plain`. All numpy/scipy work is done
once, in ``__init__``; ``update`` is plain float arithmetic (the compute floor of a sample).

Linearised at the origin (q2 = 0, at rest), the crane (2.1) is

    M q1'' = tau + m g q2,        M l q2'' = -tau - (M + m) g q2,

which :func:`linearised_crane` writes for the design state [int e dt, e, q1', q2, q2'],
e = q1 - x_1d (x_1d held constant for the design).
"""

import math
from typing import Final, Sequence

import numpy as np
from scipy.linalg import solve_continuous_are

from .config import ControllerParameters, CraneParameters, SafetyParameters
from .control import ControllerOutput, CraneController
from .transforms import State

Gains5 = tuple[float, float, float, float, float]

# Bryson's rule: Q = diag(1 / z_max^2), R = 1 / tau_max^2, with z_max the largest deviation
# one would accept of [int e dt [m s], e [m], q1' [m/s], q2 [rad], q2' [rad/s]].
LQR_MAX_DEVIATIONS: Final[Gains5] = (0.5, 0.5, 2.0, 0.1, 1.0)
LQR_MAX_FORCE: Final[float] = 2.0e4  # [N], the paper's actuator limit (safety.max_effort)

# Energy regulator gains, tuned in simulation of the paper scenario (see EnergyController).
ENERGY_POSITION_GAIN: Final[float] = 6000.0  # k_p [N/m]
ENERGY_DAMPING_GAIN: Final[float] = 10000.0  # k_d [N s/m]
ENERGY_SWING_COUPLING: Final[float] = 1.0  # lambda [m]


def linearised_crane(trolley_mass: float, payload_mass: float, cable_length: float,
                     gravity: float) -> tuple[np.ndarray, np.ndarray]:
    """
    Return (A, B) of the crane linearised at rest, for z = [int e dt, e, q1', q2, q2'].

    z' = A z + B tau, with e = q1 - x_1d and x_1d constant.
    """
    a = np.zeros((5, 5))
    b = np.zeros((5, 1))
    a[0, 1] = 1.0
    a[1, 2] = 1.0
    a[2, 3] = payload_mass * gravity / trolley_mass
    a[3, 4] = 1.0
    a[4, 3] = -(trolley_mass + payload_mass) * gravity / (trolley_mass * cable_length)
    b[2, 0] = 1.0 / trolley_mass
    b[4, 0] = -1.0 / (trolley_mass * cable_length)
    return a, b


def integrate_clamped(integral: float, step: float, feedback: float, gain: float,
                      limit: float) -> float:
    """
    Advance the integral of tau = -(gain integral + feedback) by ``step``, without windup.

    Winding up (the command beyond +-``limit`` with the step pushing it further): advance only
    to where the command reaches the limit, if the step passes it, else not at all (the
    feedback alone already saturates). The LQR's integral state and the shapers' PID share it.
    """
    demanded = -(gain * (integral + step) + feedback)
    if (demanded > limit or demanded < -limit) and -gain * step * demanded > 0.0:
        edge = (-math.copysign(limit, demanded) - feedback) / gain
        if min(integral, integral + step) < edge < max(integral, integral + step):
            return edge
        return integral
    return integral + step


def lqr_gains(trolley_mass: float, payload_mass: float, cable_length: float, gravity: float,
              max_deviations: Sequence[float] = LQR_MAX_DEVIATIONS,
              max_force: float = LQR_MAX_FORCE) -> Gains5:
    """
    Solve the continuous-time LQR of :func:`linearised_crane`; return K of tau = -K z.

    Q = diag(1 / max_deviations^2), R = 1 / max_force^2 (Bryson's rule); K = R^-1 B^T P with
    P the stabilising solution of the algebraic Riccati equation.
    """
    if len(max_deviations) != 5 or not all(value > 0.0 for value in max_deviations) \
            or not max_force > 0.0:
        raise ValueError(f'LQR weights must be 5 positive deviations and a positive force; '
                         f'got {list(max_deviations)!r}, {max_force!r}')
    a, b = linearised_crane(trolley_mass, payload_mass, cable_length, gravity)
    q = np.diag([1.0 / (value * value) for value in max_deviations])
    r = np.array([[1.0 / (max_force * max_force)]])
    p = solve_continuous_are(a, b, q, r)
    gains: list[float] = np.linalg.solve(r, b.T @ p).ravel().tolist()
    return (gains[0], gains[1], gains[2], gains[3], gains[4])


class LqrController(CraneController):
    """
    LQR state feedback with integral action, designed on the nominal linearised crane.

    Law, every sample, with e = q1 - x_1d and the integrator I = int e dt::

        I   <- I + e dt                    (not on the first sample; see anti-windup)
        tau = -(k_I I + k_e (q1 - r) + k_v q1' + k_q q2 + k_w q2'),
        r   = b x_1d + (1 - b) x_1d(t0),   b = setpoint_weight, 0 by default

    K = [k_I, k_e, k_v, k_q, k_w] solves the continuous-time LQR of :func:`linearised_crane`
    (state [int e dt, e, q1', q2, q2']) with the nominal masses theta_hat(t0) = [M_hat, m_hat]
    = [2330, 80] kg, not the plant's [4660, 800] kg, and l, g. q1' is fed back as it is (not
    q1' - x_1d'): a regulator about a set-point that the rate-limited reference moves.

    Set-point weight b = 0 (the textbook LQ servo, in which the reference enters through the
    integrator only; x_1d(t0) makes the start bumpless): the poles, the disturbance rejection
    and the integral action are those of the design for any b, but with b = 1 (proportional
    action on e itself) the loop must give back the integral of its lag on every 2 m/s ramp
    (with tau_d = 0, I ends at 0, so int e dt over a move is 0): the trolley then overshoots
    each 10 m move by about 1.4 m and swings by ~13 deg; b = 0 overshoots by ~1 mm.

    Weights (Bryson's rule, "the acceptable maximum of each state"): int e dt 0.5 m s, e 0.5 m,
    q1' 2 m/s (the reference's rate limit), q2 0.1 rad (about 6 deg), q2' 1 rad/s, and tau
    2e4 N (the actuator limit): Q = diag(4, 4, 0.25, 100, 1), R = 2.5e-9. That gives
    K = [4.00e4, 8.15e4, 6.29e4, -1.99e5, 2.04e4] (N/(m s), N/m, N s/m, N/rad, N s/rad), and
    closed-loop poles at -7.82 +- 5.00j, -0.95, -0.82 +- 1.18j with the nominal masses, and
    at -3.45 +- 6.43j, -0.86, -0.68 +- 1.17j with the plant's. The bandwidth from x_1d to q1
    is 0.89 rad/s (0.95 with the plant's masses), without a resonance peak, against 0.87 rad/s
    for the adaptive design's reference model (fourfold pole at -2). Faster weights swing the
    payload more on the ramps (e.g. ~8 deg for int e dt 0.2 m s, 1.5 rad/s). The weights were
    picked by looking at that trade-off in simulation of the paper scenario (with the plant's
    masses, so the tuning, not the law, has seen them).

    Continuous, not discrete, design: the dominant poles (|s| ~ 1.4) are far below the 100 Hz
    rate and the fast swing-damping pair (|s| ~ 9.3 rad/s) gives |s| h ~ 0.09; under the
    zero-order hold the closed loop stays stable down to about 10 Hz (test_baselines checks
    100 Hz). The gains do not depend on the period, like the other controllers, which take the
    actual dt every sample (the integrator is integrated with it), so a jittering wall-clock
    period needs no redesign. A discrete LQR at 100 Hz (Q h, R h) gives gains ~8 % lower (13 %
    on k_w): a design difference, not a stability one. python-control is not needed.

    Anti-windup by clamping: when the command saturates and a step of the integrator would
    push it further into saturation, the integrator advances only up to the value that puts
    the command at the limit (not at all if the rest of the feedback already saturates it).
    """

    def __init__(self, crane: CraneParameters, controller: ControllerParameters,
                 safety: SafetyParameters | None = None,
                 max_deviations: Sequence[float] = LQR_MAX_DEVIATIONS,
                 max_force: float = LQR_MAX_FORCE, setpoint_weight: float = 0.0) -> None:
        super().__init__(crane, controller, safety)
        if not 0.0 <= setpoint_weight <= 1.0:
            raise ValueError(f'setpoint_weight {setpoint_weight!r} must be in [0, 1]')
        gains = lqr_gains(self.theta[0], self.theta[1], crane.cable_length, crane.gravity,
                          max_deviations, max_force)
        self.gain: Gains5 = gains
        self.integral_gain: float = gains[0]
        self.position_gain: float = gains[1]
        self.velocity_gain: float = gains[2]
        self.swing_gain: float = gains[3]
        self.swing_rate_gain: float = gains[4]
        self.setpoint_weight: float = setpoint_weight
        self.integral: float = 0.0
        self.anchor: float = 0.0  # x_1d(t0), set by the first sample

    def update(self, x: State, setpoint: float, dt: float) -> ControllerOutput:
        q1, dq1, q2, dq2 = x
        first = self.time is None
        if first:
            self.anchor = setpoint
        weight = self.setpoint_weight
        reference = weight * setpoint + (1.0 - weight) * self.anchor
        feedback = self.position_gain * (q1 - reference) + self.velocity_gain * dq1 \
            + self.swing_gain * q2 + self.swing_rate_gain * dq2
        if not first:  # no time has passed before the first sample
            self.integral = integrate_clamped(self.integral, (q1 - setpoint) * dt, feedback,
                                              self.integral_gain, self.max_effort)
        demanded = -(self.integral_gain * self.integral + feedback)
        return self._finish_plain(setpoint, dt, demanded, self.theta)


class EnergyController(CraneController):
    """
    Energy (passivity) based anti-sway regulator in the form of Sun & Fang (2012), ref. [14].

    Law, with e = q1 - x_1d::

        tau = -k_p (e - lambda sin q2) - k_d (q1' - lambda cos q2 q2')

    i.e. a PD law on the output y = q1 - lambda sin q2, whose rate y' is the passive output of
    the crane for the storage function (derived here for the model of :mod:`.model`)

        E_lambda = E + lambda l (M + m sin^2 q2) q2'^2 / 2 + lambda (M + m) g (1 - cos q2),
        E = (M + m) q1'^2 / 2 + m l cos q2 q1' q2' + m l^2 q2'^2 / 2 + m g l (1 - cos q2),

    E_lambda' = tau y'. With tau_d = 0 and x_1d constant, V = E_lambda + k_p (y - x_1d)^2 / 2
    has V' = -k_d y'^2, and LaSalle's invariance principle gives convergence to q1 = x_1d,
    q2 = 0 at rest, for any k_p, k_d > 0 and lambda >= 0 (V is positive definite there; for
    lambda < 0 it needs -lambda < m l / (M + m)). The law uses no mass at all. lambda = 0 is
    the plain energy-based PD regulator tau = -k_p e - k_d q1' (storage E + k_p e^2 / 2, as in
    Fang et al. 2003, IEEE/ASME T-Mech 8(3)); lambda > 0 makes the trolley move towards the
    payload, which damps the swing.

    What this is and is not: the law is the one reproduced, for ref. [14], as the
    "non-collocated PD regulator" of the HoistingToolbox benchmark (Mojallizadeh, Brogliato &
    Prieur 2023): F = -k_p (e_x - k_a sin theta) - k_d (e_v - k_a cos theta theta'), with
    lambda = k_a taken with the sign that moves the trolley towards the payload (the one for
    which E_lambda is positive definite for every lambda >= 0; the toolbox's angle convention
    was not checked), and e_v = q1' - x_1d' replaced by q1' (below). The original paper's
    equation numbers and its exact storage function could not be checked
    here; the storage function above is our derivation for this model, not a quotation. It is
    not a PD law on the payload position q1 + l sin q2 (lambda = -l): that one cannot be
    asymptotically stable (-lambda = l exceeds m l / (M + m), and the linearised closed loop
    loses its s^3 term). Differences from the paper's setting: x_1d moves along the
    rate-limited reference instead of being a fixed target, and q1' (not q1' - x_1d') is fed
    back, as for a regulator. The gains k_p = 6000 N/m, k_d = 1e4 N s/m, lambda = 1 m were
    tuned in simulation of the paper scenario (with the plant's masses) for a 10 m move
    settled well within the 20 s half-period with little swing; the linearised closed loop
    then has its poles at -1.02 +- 2.62j, -1.13 +- 0.57j with the plant's masses (-7.20,
    -0.72, -0.33 +- 2.19j with the nominal ones). There is no integral action: a constant
    disturbance tau_d0 leaves the steady trolley error e = tau_d0 / k_p (0.083 m for the
    paper's 500 N offset), as expected of a regulator.
    """

    def __init__(self, crane: CraneParameters, controller: ControllerParameters,
                 safety: SafetyParameters | None = None,
                 position_gain: float = ENERGY_POSITION_GAIN,
                 damping_gain: float = ENERGY_DAMPING_GAIN,
                 swing_coupling: float = ENERGY_SWING_COUPLING) -> None:
        super().__init__(crane, controller, safety)
        if not (position_gain > 0.0 and damping_gain > 0.0 and swing_coupling >= 0.0
                and math.isfinite(position_gain + damping_gain + swing_coupling)):
            raise ValueError(f'energy regulator needs k_p > 0, k_d > 0, lambda >= 0; got '
                             f'{position_gain!r}, {damping_gain!r}, {swing_coupling!r}')
        self.position_gain: float = position_gain
        self.damping_gain: float = damping_gain
        self.swing_coupling: float = swing_coupling

    def update(self, x: State, setpoint: float, dt: float) -> ControllerOutput:
        q1, dq1, q2, dq2 = x
        coupling = self.swing_coupling
        output_error = q1 - setpoint - coupling * math.sin(q2)
        output_rate = dq1 - coupling * math.cos(q2) * dq2
        demanded = -self.position_gain * output_error - self.damping_gain * output_rate
        return self._finish_plain(setpoint, dt, demanded, self.theta)
