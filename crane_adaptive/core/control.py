"""
Control laws (3.20)/(3.23) and (3.31), and the controllers that run them once per sample.

Both controllers take the measured state x = [q1, q1', q2, q2'], the set-point x_1d and the
sample period, and return the trolley force tau, which the plant holds until the next sample.
"""

from collections import deque
from dataclasses import dataclass, replace
import math
from typing import Callable

from .config import AdaptationParameters, ControllerParameters, CraneParameters, SafetyParameters
from .estimator import IvDremEstimator
from .filters import FilteredRegressor, HeldInputLowPassFilter, HighPassFilter, LowPassFilter
from .model import accelerations, force_regressor, inertia_regressor
from .reference import ReferenceModel
from .transforms import as_state, assumption2_term, drift, input_gain, State, state_to_xi

NO_VECTOR: tuple[float, float] = (0.0, 0.0)
NO_STATE: State = (0.0, 0.0, 0.0, 0.0)
# What the adaptive law's safeguards (D17-D19) did at a sample, as logged and reported.
ADAPTING, GATED, UNTRUSTED, FALLBACK = 'adapting', 'gated', 'untrusted', 'fallback'
SAFEGUARD_CODES = {ADAPTING: 0.0, GATED: 1.0, UNTRUSTED: 2.0, FALLBACK: 3.0}
PREDICTION_STEP = 0.01  # s: the largest RK4 step of the predictor (D25)


def baseline_input(xi: State, setpoint: float, gains: State, gravity: float) -> float:
    """
    tau_b = (K^T xi - K1 x_1d) / g(xi) - F(xi): (3.20) with the sign of x_1d corrected.

    Substituted for U it makes xi4' = K^T (xi - e1 x_1d), the last row of the corrected (3.18).
    """
    xi1, xi2, xi3, xi4 = xi
    k1, k2, k3, k4 = gains
    virtual = k1 * (xi1 - setpoint) + k2 * xi2 + k3 * xi3 + k4 * xi4
    return virtual / input_gain(xi3, gravity) - drift(xi3, xi4, gravity)


def integral_gains(gains: State, pole: float, cable_length: float,
                   gravity: float) -> tuple[State, float]:
    """
    Return (K', k_i): the error gains and the integral gain of D26 for the added pole -a.

    With eta' = x1 - x1_ref ~ xi_tilde1 + (l/g) xi_tilde3 and V = K^T (xi_ref - e1 x_1d) +
    K'^T (xi - xi_ref) + k_i eta, the linearised error dynamics have the characteristic
    polynomial det(sI - A_K) (s + a): the four poles of K kept, -a added.
    """
    k1, k2, k3, k4 = gains
    integral = pole * k1
    return ((k1 + pole * k2, k2 + pole * k3 - integral * cable_length / gravity,
             k3 + pole * k4, k4 - pole), integral)


def tracking_input(xi: State, xi_ref: State, setpoint: float, gains: State,
                   error_gains: State, integral_term: float, gravity: float) -> float:
    """
    tau_b of D26: V = K^T (xi_ref - e1 x_1d) + K'^T (xi - xi_ref) + k_i eta, U = tau_b.

    ``integral_term`` is k_i eta. With K' = K and k_i eta = 0 it is :func:`baseline_input`.
    """
    r1, r2, r3, r4 = xi_ref
    k1, k2, k3, k4 = gains
    e1, e2, e3, e4 = error_gains
    xi1, xi2, xi3, xi4 = xi
    virtual = k1 * (r1 - setpoint) + k2 * r2 + k3 * r3 + k4 * r4 \
        + e1 * (xi1 - r1) + e2 * (xi2 - r2) + e3 * (xi3 - r3) + e4 * (xi4 - r4) \
        + integral_term
    return virtual / input_gain(xi3, gravity) - drift(xi3, xi4, gravity)


def predict_state(x: State, theta: tuple[float, float], drive_force: float,
                  commands: list[float], period: float, lag: float, lag_horizon: float,
                  disturbance: float, cable_length: float, gravity: float) -> State:
    """
    Propagate x by (2.1) with theta over the commands in flight and the drive lag (D25).

    The drive's force starts at ``drive_force`` and follows F' = (u - F)/T (``lag``; 0: F = u)
    with u each of ``commands`` for one ``period``, then the last of them (or F itself if
    none is in flight) for ``lag_horizon`` more; the trolley feels F + ``disturbance`` (the
    disturbance now, held over the horizon). RK4 with substeps of at most 10 ms.
    """
    mass, payload = theta
    segments: list[tuple[float, float]] = [(command, period) for command in commands]
    if lag_horizon > 0.0:
        segments.append((commands[-1] if commands else drive_force, lag_horizon))
    q1, dq1, q2, dq2 = x
    force = drive_force
    for command, length in segments:
        substeps = max(1, math.ceil(length / PREDICTION_STEP - 1e-9))
        h = length / substeps
        decay = math.exp(-0.5 * h / lag) if lag > 0.0 else 0.0
        if not lag > 0.0:
            force = command
        for _ in range(substeps):
            middle = command + (force - command) * decay
            end = command + (middle - command) * decay
            a1, a3 = accelerations((q1, dq1, q2, dq2), force + disturbance, mass, payload,
                                   cable_length, gravity)
            b1, b3 = accelerations((q1, dq1 + 0.5 * h * a1, q2 + 0.5 * h * dq2,
                                    dq2 + 0.5 * h * a3), middle + disturbance, mass, payload,
                                   cable_length, gravity)
            c1, c3 = accelerations((q1, dq1 + 0.5 * h * b1, q2 + 0.5 * h * (dq2 + 0.5 * h * a3),
                                    dq2 + 0.5 * h * b3), middle + disturbance, mass, payload,
                                   cable_length, gravity)
            d1, d3 = accelerations((q1, dq1 + h * c1, q2 + h * (dq2 + 0.5 * h * b3),
                                    dq2 + h * c3), end + disturbance, mass, payload,
                                   cable_length, gravity)
            q1 += h * (dq1 + h * (a1 + b1 + c1) / 6.0)
            q2 += h * (dq2 + h * (a3 + b3 + c3) / 6.0)
            dq1 += h * (a1 + 2.0 * (b1 + c1) + d1) / 6.0
            dq2 += h * (a3 + 2.0 * (b3 + c3) + d3) / 6.0
            force = end
    return (q1, dq1, q2, dq2)


def control_force(theta: tuple[float, float], x3: float, x4: float, tau_b: float,
                  varphi: tuple[float, float], z: float, cable_length: float,
                  gravity: float) -> float:
    """
    Compute tau = phi^T theta / cos(x3) tau_b - Omega^T theta + z, Omega = omega + varphi.

    With the true theta this is the ideal law (3.23); with theta_hat the adaptive law (3.31).
    """
    phi1, phi2 = inertia_regressor(x3, cable_length)
    omega1, omega2 = force_regressor(x3, x4, cable_length, gravity)
    theta1, theta2 = theta
    return (phi1 * theta1 + phi2 * theta2) / math.cos(x3) * tau_b \
        - (omega1 + varphi[0]) * theta1 - (omega2 + varphi[1]) * theta2 + z


@dataclass(slots=True)
class ControllerOutput:
    """
    What one update produced, for the command and the diagnostics topics.

    The diagnostics default to zero, for the laws that do not compute them (the baselines)
    and for a safe command sent before any update.
    """

    force: float
    theta_hat: tuple[float, float]
    demanded_force: float
    disturbance_estimate: float = 0.0
    xi: State = NO_STATE
    xi_ref: State = NO_STATE
    delta: float = 0.0
    mixed: tuple[float, float] = NO_VECTOR
    assumption2_term: float = 0.0
    varphi: tuple[float, float] = NO_VECTOR
    z: float = 0.0
    x_ref: State = NO_STATE
    safeguard: str = ADAPTING

    def commanding(self, force: float, theta_hat: tuple[float, float]) -> 'ControllerOutput':
        """Return these diagnostics with another command (a safe one, sent as demanded)."""
        return replace(self, force=force, theta_hat=theta_hat, demanded_force=force)


# The entries of /controller/state, in order: each label beside where its value is in a
# ControllerOutput. The one table that DIAGNOSTIC_LABELS (the topic's layout, the log's
# columns) and diagnostic_vector (its data) both read.
DIAGNOSTICS: tuple[tuple[str, Callable[[ControllerOutput], float]], ...] = (
    ('xi1', lambda output: output.xi[0]),
    ('xi2', lambda output: output.xi[1]),
    ('xi3', lambda output: output.xi[2]),
    ('xi4', lambda output: output.xi[3]),
    ('xi_ref1', lambda output: output.xi_ref[0]),
    ('xi_ref2', lambda output: output.xi_ref[1]),
    ('xi_ref3', lambda output: output.xi_ref[2]),
    ('xi_ref4', lambda output: output.xi_ref[3]),
    ('delta', lambda output: output.delta),
    ('ycal1', lambda output: output.mixed[0]),
    ('ycal2', lambda output: output.mixed[1]),
    ('assumption2_term', lambda output: output.assumption2_term),
    ('varphi1', lambda output: output.varphi[0]),
    ('varphi2', lambda output: output.varphi[1]),
    ('z', lambda output: output.z),
    ('x1_ref', lambda output: output.x_ref[0]),
    ('x3_ref', lambda output: output.x_ref[2]),
    ('demanded_force', lambda output: output.demanded_force),
)
DIAGNOSTIC_LABELS: tuple[str, ...] = tuple(label for label, _ in DIAGNOSTICS)


def diagnostic_vector(output: ControllerOutput) -> tuple[float, ...]:
    """Return the entries of /controller/state: the values of :data:`DIAGNOSTICS`."""
    return tuple([value(output) for _, value in DIAGNOSTICS])


class CraneController:
    """
    Shared per-sample machinery: xi, the regression (3.22), the reference model.

    ``update(x, x1d, dt)`` trusts its sample: x four finite floats with |q2| < pi/2
    (Assumption 1), x_1d finite, dt > 0. :meth:`ControlLoop.on_measurement` is the one place
    that validates a sample, and refuses a bad one before any state changes.
    The command is saturated to ``safety.max_effort``, and the saturated value is the one the
    command filter z = k/(s+k)[tau] of (3.22) takes, so the regression stays that of the
    force actually applied.
    """

    def __init__(self, crane: CraneParameters, controller: ControllerParameters,
                 safety: SafetyParameters | None = None) -> None:
        limits = safety if safety is not None else SafetyParameters()
        self.max_effort: float = limits.max_effort
        self.cable_length: float = crane.cable_length
        self.gravity: float = crane.gravity
        self.gains: State = as_state(controller.gains)
        self.initial_time: float = controller.initial_time
        # Each filter is given the actual period with every sample; 1 s is a placeholder.
        self.regressor = FilteredRegressor(controller.filter_gain, 1.0, crane.cable_length)
        self.command_filter = HeldInputLowPassFilter(controller.filter_gain, 1.0)
        self.reference_model = ReferenceModel(controller.gains, crane.cable_length,
                                              crane.gravity)
        self.time: float | None = None
        self.last_force: float = 0.0
        self.last_output: ControllerOutput | None = None
        # The (3.22) filters were taken over from a running controller (continue_regression).
        self.continuing: bool = False
        mass, payload = controller.initial_estimate
        # The theta of a law without adaptation (theta_hat(t0) unless a subclass sets another).
        self.theta: tuple[float, float] = (float(mass), float(payload))
        # D26: integral action on x1 - x1_ref (off: integral_pole 0, the paper's law).
        self.integrating: bool = controller.integral_pole > 0.0
        self.error_gains, self.integral_gain = integral_gains(
            self.gains, controller.integral_pole, crane.cable_length, crane.gravity)
        self.integral: float = 0.0  # eta = int (x1 - x1_ref) dt
        self.saturated: bool = False  # the last command was clipped (anti-windup)
        # D26: the observer of the force per payload mass w = F_w/m on the payload.
        observer = controller.payload_force_filter
        self.observing: bool = observer > 0.0
        gain = observer if self.observing else 1.0
        self.wind_trolley = HighPassFilter(gain, 1.0)
        self.wind_swing = HighPassFilter(gain, 1.0)
        self.wind_coupling = LowPassFilter(gain, 1.0)
        self.wind_tilt = LowPassFilter(gain, 1.0)
        self.payload_force: float = 0.0  # w_hat [N/kg = m/s^2]
        # D25: the predictor over the known delay and drive lag (off: both 0).
        self.delay: float = controller.known_delay
        self.drive_lag: float = controller.known_drive_lag
        self.predicting: bool = self.delay > 0.0 or self.drive_lag > 0.0
        self.drive_force: float = 0.0  # the drive's force F as the model has it
        self.in_flight: deque[float] = deque()  # sent, not yet at the drive, oldest first
        self.delay_steps: int = -1  # commands in flight; set at the first update
        self.last_estimate: float = math.nan  # d_hat at the last update (none yet)
        self.filter_gain: float = controller.filter_gain

    @property
    def theta_hat(self) -> tuple[float, float]:
        """Return the [M_hat, m_hat] the law uses now (before its first update too)."""
        return self.theta

    def _advance_clock(self, x: State,
                       dt: float) -> tuple[State, tuple[float, float], float]:
        """Advance the time, filter; return (xi, varphi, z)."""
        xi = state_to_xi(x, self.cable_length, self.gravity)
        time = self.time
        if self.predicting and self.delay_steps < 0:  # nothing was sent before t0
            self.delay_steps = int(round(self.delay / dt))
            self.in_flight.extend([0.0] * self.delay_steps)
        if time is None:
            self.time = self.initial_time
            self.reference_model.reset(xi)
            z = self.command_filter.update(self._applied_force(dt), dt) if self.continuing \
                else self.command_filter.output
        else:
            self.time = time + dt
            z = self.command_filter.update(self._applied_force(dt), dt)
        varphi = self.regressor.update(x[1], x[2], x[3], dt)
        return xi, varphi, z

    def update(self, x: State, setpoint: float, dt: float) -> ControllerOutput:
        """Take one (valid) sample: measured x, set-point x_1d, sample period; return tau."""
        raise NotImplementedError

    def continue_regression(self, other: 'CraneController') -> None:
        """
        Take over the filters of (3.22) (varphi, z) and the force held from ``other``.

        They filter the measured state and the applied force and do not depend on theta, so
        an estimator reset (docs/derivation.md, D15) keeps them: the law's disturbance
        estimate phi^T theta_hat - z, and so the command, does not jump at the reset.
        """
        self.regressor = other.regressor
        self.command_filter = other.command_filter
        self.last_force = other.last_force
        self.continuing = True
        # The law's own states (D25, D26) go on too, so that the command does not jump.
        self.integral = other.integral
        self.saturated = other.saturated
        self.drive_force = other.drive_force
        self.in_flight = other.in_flight
        self.delay_steps = other.delay_steps
        self.last_estimate = other.last_estimate

    def saturate(self, force: float) -> float:
        """Clip ``force`` to [-max_effort, max_effort]."""
        limit = self.max_effort
        return limit if force > limit else -limit if force < -limit else force

    def hold_applied(self, force: float) -> None:
        """Tell the controller that ``force``, not its own command, is applied from now on."""
        self.last_force = force

    def _finish(self, x: State, xi: State, varphi: tuple[float, float], z: float,
                setpoint: float, dt: float, theta: tuple[float, float], delta: float,
                mixed: tuple[float, float], x_ref: State) -> ControllerOutput:
        xi_ref = self.reference_model.state
        estimate = varphi[0] * theta[0] + varphi[1] * theta[1] - z
        if self.predicting or self.integrating or self.observing:
            demanded = self._extended_command(x, xi, xi_ref, varphi, z, setpoint, dt, theta,
                                              estimate, x_ref)
        else:
            tau_b = baseline_input(xi, setpoint, self.gains, self.gravity)
            demanded = control_force(theta, x[2], x[3], tau_b, varphi, z, self.cable_length,
                                     self.gravity)
        force = self.saturate(demanded)
        self.reference_model.advance(setpoint, dt)
        self.last_force = force
        self.last_output = ControllerOutput(
            force, theta, demanded,
            disturbance_estimate=estimate, xi=xi, xi_ref=xi_ref, delta=delta, mixed=mixed,
            assumption2_term=assumption2_term(xi[2], xi[3], self.cable_length, self.gravity),
            varphi=varphi, z=z, x_ref=x_ref)
        return self.last_output

    def _extended_command(self, x: State, xi: State, xi_ref: State,
                          varphi: tuple[float, float], z: float, setpoint: float, dt: float,
                          theta: tuple[float, float], estimate: float, x_ref: State) -> float:
        """
        Return the demanded tau of (3.31) with the predictor (D25) and the integral (D26).

        The regression's filters (varphi, z) stay those of the measured state and the applied
        force; the feedback (tau_b, phi, omega) is evaluated at the predicted state.
        """
        law_x, law_xi = x, xi
        if self.predicting:
            law_x = self._predict(x, theta, estimate, dt)
            law_xi = state_to_xi(law_x, self.cable_length, self.gravity)
        offset = (0.0, 0.0)
        if self.observing:
            offset = self._payload_offset(x, dt)
        if self.integrating:
            if not self.saturated:
                self.integral += dt * (x[0] - x_ref[0])
            e1, _, e3, _ = self.error_gains
            tau_b = tracking_input(law_xi, xi_ref, setpoint, self.gains, self.error_gains,
                                   self.integral_gain * self.integral
                                   - offset[0] * e1 - offset[1] * e3, self.gravity)
        else:
            k1, _, k3, _ = self.gains
            tau_b = baseline_input(law_xi, setpoint, self.gains, self.gravity) \
                - (offset[0] * k1 + offset[1] * k3) / input_gain(law_xi[2], self.gravity)
        demanded = control_force(theta, law_x[2], law_x[3], tau_b, varphi, z,
                                 self.cable_length, self.gravity)
        if self.observing:  # the force on the payload in (3.7): -M w, where d_hat has +m w
            demanded += (theta[0] + theta[1]) * self.payload_force
        self.saturated = abs(demanded) > self.max_effort
        return demanded

    def _payload_offset(self, x: State, dt: float) -> tuple[float, float]:
        """
        Update w_hat = LP[F_w/m]; return the shift (xi1, xi3) of the equilibrium under it (D26).

        From the pendulum's line of (2.1) with F_w on the payload, F_w/m = x2' + l x4'/cos x3
        + g tan x3, and x4'/cos x3 = (x4/cos x3)' - x4^2 tan x3/cos x3, so
        LP[F_w/m] = HP[x2] + l HP[x4/cos x3] - l LP[x4^2 tan x3/cos x3] + g LP[tan x3]
        (k_w/(s+k_w), exactly). Under a constant F_w the payload hangs at tan x3 = w/g: the
        equilibrium is xi = [x_1d + l asinh(w/g), 0, -w, 0], the trolley at x_1d.
        """
        _, x2, x3, x4 = x
        secant = 1.0 / math.cos(x3)
        tangent = math.tan(x3)
        length = self.cable_length
        estimate = self.wind_trolley.update(x2, dt) \
            + length * self.wind_swing.update(x4 * secant, dt) \
            - length * self.wind_coupling.update(x4 * x4 * tangent * secant, dt) \
            + self.gravity * self.wind_tilt.update(tangent, dt)
        self.payload_force = estimate
        return (length * math.asinh(estimate / self.gravity), -estimate)

    def _predict(self, x: State, theta: tuple[float, float], estimate: float,
                 dt: float) -> State:
        """
        Return x predicted over the commands in flight and the drive lag (D25).

        The trolley feels the modelled drive force and the disturbance now, d_hat + d_hat'/k
        (d_hat = varphi^T theta - z = k/(s+k)[tau_d] inverted; d_hat' by the last difference).
        """
        # d_hat = LP[tau_d], so tau_d = d_hat + d_hat'/k: the disturbance now, not its lag
        previous = self.last_estimate
        self.last_estimate = estimate
        current = estimate if math.isnan(previous) \
            else estimate + (estimate - previous) / (dt * self.filter_gain)
        lag = self.drive_lag
        return predict_state(x, theta, self.drive_force, list(self.in_flight), dt, lag, lag,
                             current, self.cable_length, self.gravity)

    def _applied_force(self, dt: float) -> float:
        """
        Return the force applied over the last period, as z of (3.22) must take it (D12, D25).

        Without the predictor the command held (``last_force``). With it, the command sent at
        the last update (or the safe one, :meth:`hold_applied`) joins those in flight, and the
        one sent ``delay_steps`` periods before reaches the drive, whose modelled force
        F' = (u - F)/T is advanced exactly; its mean over the period is returned.
        """
        if not self.predicting:
            return self.last_force
        in_flight = self.in_flight
        in_flight.append(self.last_force)
        arrived = in_flight.popleft()
        lag = self.drive_lag
        if not lag > 0.0:
            self.drive_force = arrived
            return arrived
        start = self.drive_force
        decay = math.exp(-dt / lag)
        self.drive_force = arrived + (start - arrived) * decay
        return arrived + (start - arrived) * lag * (1.0 - decay) / dt

    def _finish_plain(self, setpoint: float, dt: float, demanded: float,
                      theta: tuple[float, float]) -> ControllerOutput:
        """
        Saturate and record the command of a law that does not use (3.18) or (3.22).

        For the baselines: only the time advances; the diagnostics are zero and the reference
        trolley position is the set-point.
        """
        time = self.time
        self.time = self.initial_time if time is None else time + dt
        force = self.saturate(demanded)
        self.last_force = force
        self.last_output = ControllerOutput(force, theta, demanded,
                                            x_ref=(setpoint, 0.0, 0.0, 0.0))
        return self.last_output


class IdealController(CraneController):
    """
    The ideal law (3.23) with a fixed theta.

    By default the true theta = [M, m] (``oracle``); with ``theta = theta_hat(t0)`` it is the
    ``frozen`` baseline, the law without adaptation.
    """

    def __init__(self, crane: CraneParameters, controller: ControllerParameters,
                 safety: SafetyParameters | None = None,
                 theta: tuple[float, float] | None = None) -> None:
        super().__init__(crane, controller, safety)
        mass, payload = crane.theta if theta is None else theta
        self.theta: tuple[float, float] = (float(mass), float(payload))

    def update(self, x: State, setpoint: float, dt: float) -> ControllerOutput:
        xi, varphi, z = self._advance_clock(x, dt)
        return self._finish(x, xi, varphi, z, setpoint, dt, self.theta, 0.0, NO_VECTOR,
                            self.reference_model.state_estimate())


class AdaptiveController(CraneController):
    """
    The adaptive law (3.31) + (3.32): certainty equivalence with the IV-DREM theta_hat.

    ``update(x, x1d, dt)`` runs, in order: (3.22) varphi and z; the instrument (3.24) from the
    reference model (3.18); (3.25)-(3.32) theta_hat; (3.31) tau; then advances (3.18).
    The reference model starts at xi(t0), so xi_tilde(t0) = 0.

    The safeguards of ``adaptation`` (all off by default: the paper's law): the projection
    box (D16) and the consistency gate (D17) act in the estimator; here, the law acts on the
    last *trusted* theta_hat while |x3 - x3_ref| is beyond ``trust_swing_error`` (D18) and
    while the fallback holds (D19: |x3| passed ``fallback_swing``; adaptation pauses until
    |x3| has stayed below ``fallback_settle_swing`` for ``fallback_settle_time``). The trusted
    theta_hat starts at theta_hat(t0) and becomes the current one once |x3 - x3_ref| has
    stayed within ``trust_swing_error`` for ``TRUST_TIME`` s while theta_hat moved less than
    ``TRUST_DRIFT`` (relative) in that time: a drifting estimate is never trusted.
    """

    TRUST_TIME = 10.0  # s of consistent tracking before theta_hat is trusted
    TRUST_DRIFT = 0.05  # largest relative change of theta_hat over TRUST_TIME to trust it

    def __init__(self, crane: CraneParameters, controller: ControllerParameters,
                 safety: SafetyParameters | None = None,
                 adaptation: AdaptationParameters | None = None) -> None:
        super().__init__(crane, controller, safety)
        limits = safety if safety is not None else SafetyParameters()
        guards = adaptation if adaptation is not None else AdaptationParameters()
        lower, upper = guards.bounds(limits)
        self.instrument = FilteredRegressor(controller.filter_gain, 1.0, crane.cable_length)
        self.estimator = IvDremEstimator(
            window=controller.window, averaging_offset=controller.averaging_offset,
            averaging_power=controller.averaging_power, initial_time=controller.initial_time,
            adaptation_gain=controller.adaptation_gain,
            initial_estimate=controller.initial_estimate, lower_bound=lower, upper_bound=upper,
            forgetting=controller.forgetting,
            gate_margin=guards.gate_margin if guards.gate == 'consistency' else None)
        self.trust_swing_error: float = guards.trust_swing_error
        self.fallback_swing: float = guards.fallback_swing
        self.settle_swing: float = guards.fallback_settle_swing
        self.settle_time: float = guards.fallback_settle_time
        self.trusted: tuple[float, float] = self.estimator.theta_hat
        self.consistent_since: float | None = None  # |x3 - x3_ref| within trust since then
        self._history: deque[tuple[float, float, float]] = deque()  # (t, M_hat, m_hat)
        self.in_fallback: bool = False
        self.settled_for: float = 0.0
        self.handovers: int = 0
        self.safeguard_reason: str = ''

    @property
    def theta_hat(self) -> tuple[float, float]:
        """Return the current IV-DREM estimate (the initial one before the first update)."""
        return self.estimator.theta_hat

    def update(self, x: State, setpoint: float, dt: float) -> ControllerOutput:
        first = self.time is None
        xi, varphi, z = self._advance_clock(x, dt)
        time = self.time
        assert time is not None  # set by _advance_clock
        x_ref = self.reference_model.state_estimate()
        zeta = self.instrument.update(x_ref[1], x_ref[2], x_ref[3], dt)
        estimator = self.estimator
        if self.fallback_swing > 0.0:
            self._follow_fallback(abs(x[2]), dt)
            estimator.paused = self.in_fallback
        theta_hat = estimator.update(time, 0.0 if first else dt, zeta, z, varphi)
        theta = theta_hat
        safeguard = ADAPTING if estimator.gate_open else GATED
        if self.in_fallback:
            theta, safeguard = self.trusted, FALLBACK
        elif self.trust_swing_error > 0.0 and not self._trust(time, x[2] - x_ref[2], theta_hat):
            theta, safeguard = self.trusted, UNTRUSTED
        output = self._finish(x, xi, varphi, z, setpoint, dt, theta, estimator.delta,
                              estimator.mixed, x_ref)
        if safeguard != ADAPTING:
            output.safeguard = safeguard
        return output

    def _trust(self, time: float, swing_error: float, theta_hat: tuple[float, float]) -> bool:
        """
        Tell whether the law may act on ``theta_hat`` (D18); update the trusted theta_hat.

        Inconsistent (|x3 - x3_ref| beyond trust_swing_error): no, and the wait for trust
        starts again. Consistent: yes; once for TRUST_TIME s, with theta_hat within
        TRUST_DRIFT of where it was then, theta_hat becomes the trusted one.
        """
        history = self._history
        if abs(swing_error) > self.trust_swing_error:
            self.consistent_since = None
            history.clear()
            self.safeguard_reason = (f'|x3 - x3_ref| = {abs(swing_error):.4f} rad beyond '
                                     f'adaptation.trust_swing_error: the law acts on the '
                                     f'trusted theta_hat {list(self.trusted)}')
            return False
        if self.consistent_since is None:
            self.consistent_since = time
        history.append((time, theta_hat[0], theta_hat[1]))
        while history[0][0] < time - self.TRUST_TIME:
            history.popleft()
        if time - self.consistent_since >= self.TRUST_TIME:
            _, mass, payload = history[0]
            scale = abs(mass) + abs(payload)
            if abs(theta_hat[0] - mass) + abs(theta_hat[1] - payload) \
                    <= self.TRUST_DRIFT * scale:
                self.trusted = theta_hat
        return True

    def _follow_fallback(self, swing: float, dt: float) -> None:
        """Hand over to the frozen law beyond fallback_swing; return once settled (D19)."""
        if not self.in_fallback:
            if swing > self.fallback_swing:
                self.in_fallback = True
                self.settled_for = 0.0
                self.handovers += 1
                self.safeguard_reason = (
                    f'|x3| = {swing:.3f} rad beyond adaptation.fallback_swing = '
                    f'{self.fallback_swing:g} rad: the frozen law with the trusted theta_hat '
                    f'{list(self.trusted)} damps the swing, adaptation paused')
            return
        self.settled_for = self.settled_for + dt if swing < self.settle_swing else 0.0
        if self.settled_for >= self.settle_time:
            self.in_fallback = False
            self.safeguard_reason = (f'the swing settled below '
                                     f'adaptation.fallback_settle_swing for '
                                     f'{self.settle_time:g} s: adapting again')
