"""
Industrial baselines: input shaping (ZV, ZVD) around a trolley PID loop, and a sliding mode.

What cranes run in practice, as the anchors beside the model-based baselines of
:mod:`.baselines`. Like those, every law here is designed only from what the adaptive controller
knows before it adapts: the cable length l, gravity g and the nominal masses
theta_hat(t0) = ``controller.initial_estimate`` (never the plant's masses in ``crane``); each
reports theta_hat(t0) as its theta and saturates through :meth:`CraneController._finish_plain`.

- :class:`InputShaper`: a pure delay line that convolves a sampled signal with a sequence of
  impulses (:func:`zv_impulses`, :func:`zvd_impulses`); :func:`residual_vibration` is the
  classic measure of what a sequence leaves of a mode.
- :class:`ShapedPidController` (kinds ``zv`` and ``zvd``): x_1d through the shaper, and a PID
  position loop of the trolley on the shaped set-point (docs/derivation.md, D20).
- :class:`SlidingModeController` (kind ``smc``): the first-order sliding mode of the
  underactuated crane, s = e' + lambda e + alpha q2' + beta q2, with a boundary layer
  (docs/derivation.md, D21).

Plain Python, not compiled with mypyc (not in setup.py's MYPYC_MODULES): the work per sample is
a few dozen float operations.
"""

from collections import deque
import math
from typing import Final, Sequence

from .baselines import integrate_clamped
from .config import ControllerParameters, CraneParameters, SafetyParameters
from .control import ControllerOutput, CraneController
from .model import accelerations
from .transforms import State

Impulses = tuple[tuple[float, ...], tuple[float, ...]]  # (amplitudes, times [s])

# The trolley position loop of the shaped laws: the PID is placed for a triple pole at
# -PID_BANDWIDTH on the rigid trolley + payload (M_hat + m_hat) s^2. Picked in simulation of the
# paper scenario (plant's masses), ZVD / ZV residual swing and max force over 120 s: 1.5 rad/s
# 0.44 / 0.99 deg, 14 kN; 2 rad/s 0.17 / 1.06 deg, 17 kN; 3 rad/s 0.49 / 2.27 deg with the
# 20 kN drive saturated by the velocity steps of the shaped ramp. Without the feedforward of
# the shaped rate (derivative on q1' alone) the forces are lower, but the integrator gives
# back the ramp lag as a 0.6-0.8 m overshoot of every move (0.04 m with it, ZVD). The triple
# pole keeps the loop stable for any rigid mass below 9 (M_hat + m_hat) (Routh:
# K_d K_p > (M + m) K_i).
PID_BANDWIDTH: Final[float] = 2.0  # [rad/s]

# The sliding surface's zero dynamics (D21) are placed at a real pole -SMC_POLE and a pair of
# natural frequency sqrt(g/l) (the pendulum's own) and damping SMC_DAMPING; the boundary
# layer phi and the reaching law s' = -eta s - k sat(s / phi). Tuned in simulation of the
# paper scenario with the plant's masses (max swing, largest lag behind x_1d, max force):
# pole 1.5 rad/s 9.1 deg, 3.1 m, 8 kN; 2 rad/s 10.4 deg, 2.75 m, 9.5 kN; 3 rad/s 12.0 deg,
# 2.4 m, 11.7 kN; damping 0.5 / 0.9 at 2 rad/s: 12.4 / 9.0 deg. k = 1 m/s^2 exceeds the
# disturbance's 1500 N / M_hat (0.64 m/s^2); with phi = 0.05 m/s and eta = 2 1/s the linear
# gain inside the layer, k / phi + eta = 22 1/s, is 0.22 per 100 Hz sample (no chattering).
SMC_POLE: Final[float] = 2.0  # [rad/s]
SMC_DAMPING: Final[float] = 0.7
SMC_SWITCHING_GAIN: Final[float] = 1.0  # k [m/s^2]
SMC_BOUNDARY_LAYER: Final[float] = 0.05  # phi [m/s]
SMC_REACHING_GAIN: Final[float] = 2.0  # eta [1/s]


def overshoot_ratio(damping: float) -> float:
    """K = exp(-zeta pi / sqrt(1 - zeta^2)): the decay of a mode over half its damped period."""
    if not 0.0 <= damping < 1.0:
        raise ValueError(f'damping ratio {damping!r} must be in [0, 1)')
    return math.exp(-damping * math.pi / math.sqrt(1.0 - damping * damping))


def damped_half_period(frequency: float, damping: float) -> float:
    """T_d / 2 = pi / (omega sqrt(1 - zeta^2)), for the natural frequency omega [rad/s]."""
    if not frequency > 0.0:
        raise ValueError(f'natural frequency {frequency!r} must be positive')
    overshoot_ratio(damping)  # validates the damping
    return math.pi / (frequency * math.sqrt(1.0 - damping * damping))


def zv_impulses(frequency: float, damping: float = 0.0) -> Impulses:
    """ZV: amplitudes [1, K] / (1 + K) at [0, T_d / 2]."""
    ratio = overshoot_ratio(damping)
    half = damped_half_period(frequency, damping)
    return ((1.0 / (1.0 + ratio), ratio / (1.0 + ratio)), (0.0, half))


def zvd_impulses(frequency: float, damping: float = 0.0) -> Impulses:
    """ZVD: amplitudes [1, 2 K, K^2] / (1 + K)^2 at [0, T_d / 2, T_d]."""
    ratio = overshoot_ratio(damping)
    half = damped_half_period(frequency, damping)
    scale = (1.0 + ratio) ** 2
    return ((1.0 / scale, 2.0 * ratio / scale, ratio * ratio / scale), (0.0, half, 2.0 * half))


SHAPERS = {'zv': zv_impulses, 'zvd': zvd_impulses}


def residual_vibration(impulses: Impulses, frequency: float, damping: float = 0.0) -> float:
    """
    V(omega, zeta): the residual vibration a sequence leaves of a mode, relative to one impulse.

    V = exp(-zeta omega t_n) |sum_i A_i exp(zeta omega t_i) exp(j omega_d t_i)|, with t_n the
    last impulse time (Singer & Seering 1990): 0 at the design frequency for ZV and ZVD, and
    for ZVD its derivative with respect to omega is 0 there as well.
    """
    amplitudes, times = impulses
    damped = frequency * math.sqrt(1.0 - damping * damping)
    real = sum(a * math.exp(damping * frequency * t) * math.cos(damped * t)
               for a, t in zip(amplitudes, times))
    imaginary = sum(a * math.exp(damping * frequency * t) * math.sin(damped * t)
                    for a, t in zip(amplitudes, times))
    return math.exp(-damping * frequency * times[-1]) * math.hypot(real, imaginary)


class InputShaper:
    """
    A delay line: y(t) = sum_i A_i u(t - t_i), for a signal u sampled at the update times.

    u between two samples is interpolated linearly (so an impulse time between samples is
    honoured, to first order, instead of being rounded to the sample grid) and is u(t_first)
    before the first sample: a signal that was at rest. Samples older than the last impulse
    time are dropped. Works with any, even jittering, sample period.
    """

    def __init__(self, impulses: Impulses) -> None:
        amplitudes, times = impulses
        if len(amplitudes) != len(times) or not amplitudes \
                or any(t < 0.0 or not math.isfinite(t) for t in times):
            raise ValueError(f'impulses need as many finite times >= 0 as amplitudes; '
                             f'got {impulses!r}')
        self.amplitudes: tuple[float, ...] = tuple(float(a) for a in amplitudes)
        self.times: tuple[float, ...] = tuple(float(t) for t in times)
        self.length: float = max(self.times)
        self.time: float = 0.0
        self._history: deque[tuple[float, float]] = deque()  # (time, value), oldest first

    @property
    def impulses(self) -> Impulses:
        """Return the (amplitudes, times) the shaper convolves with."""
        return (self.amplitudes, self.times)

    def update(self, value: float, dt: float) -> float:
        """Take the next sample of u, ``dt`` after the previous one (ignored on the first)."""
        history = self._history
        if history:
            self.time += dt
        history.append((self.time, value))
        horizon = self.time - self.length
        while len(history) > 2 and history[1][0] <= horizon:
            history.popleft()
        return sum(a * self.value_at(self.time - t) for a, t in zip(self.amplitudes, self.times))

    def value_at(self, time: float) -> float:
        """Return u(time), interpolated between the kept samples."""
        history = self._history
        if time <= history[0][0]:
            return history[0][1]
        for index in range(len(history) - 1, 0, -1):
            earlier, later = history[index - 1], history[index]
            if earlier[0] < time <= later[0]:
                fraction = (time - earlier[0]) / (later[0] - earlier[0])
                return earlier[1] + fraction * (later[1] - earlier[1])
        return history[-1][1]


def pid_gains(mass: float, bandwidth: float = PID_BANDWIDTH) -> tuple[float, float, float]:
    """
    (K_p, K_d, K_i) placing mass s^3 + K_d s^2 + K_p s + K_i at (s + bandwidth)^3.

    The position loop of a rigid mass under tau = -K_p e - K_d e' - K_i int e dt.
    """
    if not (mass > 0.0 and bandwidth > 0.0):
        raise ValueError(f'PID design needs a positive mass and bandwidth; got {mass!r}, '
                         f'{bandwidth!r}')
    return (3.0 * mass * bandwidth ** 2, 3.0 * mass * bandwidth, mass * bandwidth ** 3)


def pendulum_frequency(cable_length: float, gravity: float) -> float:
    """sqrt(g / l): the swing of a payload under a trolley that follows its set-point."""
    return math.sqrt(gravity / cable_length)


class ShapedPidController(CraneController):
    """
    Input shaping of x_1d (ZV or ZVD) and a PID position loop of the trolley: kinds zv, zvd.

    Law, every sample, with r = shaper[x_1d], r' = shaper[x_1d'] (x_1d' the backward difference
    of the set-point) and e = q1 - r::

        I   <- I + e dt                    (not on the first sample; clamped, see below)
        tau = -K_p e - K_d (q1' - r') - K_i I

    The shaper is tuned on the configured rope: omega = sqrt(g / l), zeta = 0 (the undamped
    pendulum under a trolley that follows its set-point; D20 says why not the mode of the
    closed loop). The PID puts (M_hat + m_hat) s^3 + K_d s^2 + K_p s + K_i at (s + 2)^3 with
    theta_hat(t0) (PID_BANDWIDTH); the integral removes a constant disturbance (the paper's
    500 N offset) from the hold error; the shaped set-point's rate is fed forward in the
    derivative term, so a ramp is followed without a lag for the integrator to give back.

    Anti-windup by clamping, as in :class:`~.baselines.LqrController`: while the command
    saturates and a step of the integrator would push it further, the integrator advances only
    to where the command reaches ``safety.max_effort`` (not at all if the rest already does).
    """

    def __init__(self, crane: CraneParameters, controller: ControllerParameters,
                 safety: SafetyParameters | None = None, shaper: str = 'zvd',
                 bandwidth: float = PID_BANDWIDTH) -> None:
        super().__init__(crane, controller, safety)
        if shaper not in SHAPERS:
            raise ValueError(f'shaper {shaper!r} is not one of {sorted(SHAPERS)}')
        self.shaper_kind: str = shaper
        self.frequency: float = pendulum_frequency(crane.cable_length, crane.gravity)
        impulses = SHAPERS[shaper](self.frequency, 0.0)
        self.shaper = InputShaper(impulses)
        self.rate_shaper = InputShaper(impulses)
        gains = pid_gains(self.theta[0] + self.theta[1], bandwidth)
        self.position_gain: float = gains[0]
        self.velocity_gain: float = gains[1]
        self.integral_gain: float = gains[2]
        self.integral: float = 0.0
        self.previous_setpoint: float = 0.0
        self.shaped: float = 0.0  # r at the last sample

    def update(self, x: State, setpoint: float, dt: float) -> ControllerOutput:
        q1, dq1, _, _ = x
        first = self.time is None
        rate = 0.0 if first else (setpoint - self.previous_setpoint) / dt
        self.previous_setpoint = setpoint
        shaped = self.shaper.update(setpoint, dt)
        shaped_rate = self.rate_shaper.update(rate, dt)
        self.shaped = shaped
        error = q1 - shaped
        feedback = self.position_gain * error + self.velocity_gain * (dq1 - shaped_rate)
        if not first:
            self.integral = integrate_clamped(self.integral, error * dt, feedback,
                                              self.integral_gain, self.max_effort)
        demanded = -(self.integral_gain * self.integral + feedback)
        output = self._finish_plain(setpoint, dt, demanded, self.theta)
        output.x_ref = (shaped, shaped_rate, 0.0, 0.0)
        return output


def sliding_surface(cable_length: float, gravity: float, pole: float = SMC_POLE,
                    damping: float = SMC_DAMPING) -> tuple[float, float, float]:
    """
    (lambda, alpha, beta) of s = e' + lambda e + alpha q2' + beta q2 for the zero dynamics wanted.

    On s = 0 the crane moves with (l - alpha) p^3 + (l lambda - beta) p^2 + g p + lambda g = 0
    (D21), whatever the masses; this places its roots at -pole and at the pendulum's natural
    frequency sqrt(g/l) with ``damping``: alpha = l - g / c1, lambda = c0 / c1,
    beta = l lambda - c2 (l - alpha), for (p + pole)(p^2 + 2 zeta w p + w^2) =
    p^3 + c2 p^2 + c1 p + c0.
    """
    if not (cable_length > 0.0 and gravity > 0.0 and pole > 0.0 and 0.0 < damping < 1.0):
        raise ValueError(f'sliding surface needs l, g, pole > 0 and damping in (0, 1); got '
                         f'{cable_length!r}, {gravity!r}, {pole!r}, {damping!r}')
    omega = pendulum_frequency(cable_length, gravity)
    c2 = pole + 2.0 * damping * omega
    c1 = omega * omega + 2.0 * damping * omega * pole
    c0 = pole * omega * omega
    alpha = cable_length - gravity / c1
    rate = c0 / c1
    beta = cable_length * rate - c2 * (cable_length - alpha)
    return (rate, alpha, beta)


class SlidingModeController(CraneController):
    """
    Sliding-mode control of the underactuated crane with a boundary layer: kind smc.

    Surface and law (the form of Qian & Yi 2016, in the HoistingToolbox of Mojallizadeh et al.
    2023 as control_10_SMC_single_first_explicit, with e' = q1' as for the other regulators
    and sat(s / phi) for sign(s))::

        s   = q1' + lambda (q1 - x_1d) + alpha q2' + beta q2
        tau = -(f1 + alpha f2 + lambda q1' + beta q2' + eta s + k sat(s / phi)) / (b1 + alpha b2)

    with (q1'', q2'') = (f1 + b1 tau, f2 + b2 tau) the model (2.1) with theta_hat(t0) (affine
    in tau; b1 + alpha b2 = (1 - alpha cos q2 / l) / (M_hat + m_hat sin^2 q2) > 0 as alpha < l).
    With the model exact this gives s' = -eta s - k sat(s / phi). (lambda, alpha, beta) come
    from :func:`sliding_surface`, which places the zero dynamics on s = 0; those depend on l
    and g only, so the mass error and the disturbance act only on the reaching phase (matched
    uncertainty), which k dominates outside the layer (D21 derives both).
    """

    def __init__(self, crane: CraneParameters, controller: ControllerParameters,
                 safety: SafetyParameters | None = None, pole: float = SMC_POLE,
                 damping: float = SMC_DAMPING, switching_gain: float = SMC_SWITCHING_GAIN,
                 boundary_layer: float = SMC_BOUNDARY_LAYER,
                 reaching_gain: float = SMC_REACHING_GAIN) -> None:
        super().__init__(crane, controller, safety)
        if not (switching_gain >= 0.0 and boundary_layer > 0.0 and reaching_gain >= 0.0
                and math.isfinite(switching_gain + boundary_layer + reaching_gain)):
            raise ValueError(f'sliding mode needs k >= 0, phi > 0, eta >= 0; got '
                             f'{switching_gain!r}, {boundary_layer!r}, {reaching_gain!r}')
        self.surface: tuple[float, float, float] = sliding_surface(
            crane.cable_length, crane.gravity, pole, damping)
        self.switching_gain: float = switching_gain
        self.boundary_layer: float = boundary_layer
        self.reaching_gain: float = reaching_gain
        self.s: float = 0.0

    def sliding_variable(self, x: Sequence[float], setpoint: float) -> float:
        """Return s = q1' + lambda (q1 - x_1d) + alpha q2' + beta q2."""
        rate, alpha, beta = self.surface
        return x[1] + rate * (x[0] - setpoint) + alpha * x[3] + beta * x[2]

    def update(self, x: State, setpoint: float, dt: float) -> ControllerOutput:
        rate, alpha, beta = self.surface
        mass, payload = self.theta
        length, gravity = self.cable_length, self.gravity
        f1, f2 = accelerations(x, 0.0, mass, payload, length, gravity)
        a1, a2 = accelerations(x, 1.0, mass, payload, length, gravity)
        gain = (a1 - f1) + alpha * (a2 - f2)
        s = self.sliding_variable(x, setpoint)
        self.s = s
        layer = s / self.boundary_layer
        switching = 1.0 if layer > 1.0 else -1.0 if layer < -1.0 else layer
        demanded = -(f1 + alpha * f2 + rate * x[1] + beta * x[3] + self.reaching_gain * s
                     + self.switching_gain * switching) / gain
        return self._finish_plain(setpoint, dt, demanded, self.theta)
