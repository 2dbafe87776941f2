"""
The law set up from the crane's data sheet: ``crane-adaptive design`` (docs/derivation.md, D27).

From a :class:`DataSheet` (masses, rope, drive, the loop's rate and delay) :func:`design`
chooses the reference model's poles, the filter and estimator settings, the safeguards and the
baselines, and states the stability margins of the linearised loop they give. The loop
(:func:`loop_model`) is the law (3.23) linearised at rest, as the code runs it (the (3.22)
filters with their discretisations, theta_hat = theta), around the structured plant
(:func:`~.rigging.build_chain`: trolley, heavy rope, hook, rigging and payload, linearised)
with the drive's first-order lag, under the zero-order hold at the control rate and the loop's
whole-period delay. The margins (:class:`Margins`) are read from its frequency response at
the plant input and from its closed-loop eigenvalues (gain factors, extra delays).
:func:`check_design` simulates the design on the structured plant before it is written.
Pure: numpy and scipy, no ROS.
"""

from dataclasses import asdict, dataclass, field, fields, replace
import math
from typing import Any, Callable, Mapping, Sequence

import numpy as np
from scipy.signal import cont2discrete

from .baselines import lqr_gains
from .config import ConfigError, CraneConfig, read_yaml, SWING_SENSORS
from .industrial import pid_gains
from .metrics import settled_hold_error
from .modes import Mode
from .plant import SimulationDiverged
from .rigging import build_chain, joint_coefficients, weighted_laplacian
from .simulator import MODE_CODES, simulate

# The paper's choice (4.36): a fourfold pole at -2 rad/s for a 1 m rope, k = 1, T = 10 s,
# gamma = 1e4 (docs/derivation.md, D27 scales each with the pole).
PAPER_POLE = 2.0  # [rad/s]
PAPER_ROPE = 1.0  # [m]
PAPER_FILTER_RATIO = 0.5  # k / p
PAPER_WINDOW_POLES = 20.0  # T p
PAPER_ADAPTATION_GAIN = 1.0e4  # gamma at p = PAPER_POLE
PAPER_MASS = 4660.0 + 800.0  # the paper crane's moving mass [kg] (energy law's gains)
PAPER_DRIVE = 2.0e4  # the paper crane's max_effort [N] (the disturbance's scale)
# The margins a design must have, at the empty hook and at the rated load (D27).
MIN_PHASE_MARGIN = 45.0  # [deg]
MIN_GAIN_MARGIN = 6.0  # [dB], both ways: the loop's gain doubled or halved
POLE_STEPS = 14  # candidate poles, geometric over [1/4, 3/2] of the nominal one
FILTER_RATIOS = (0.5, 0.25)  # candidate k / p: the paper's, and a slower disturbance filter
SCORE_TOLERANCE = 0.05  # candidates this close to the best robustness count as the best
MIN_ROBUSTNESS = 0.4  # refused below: PM < 18 deg, GM < 2.4 dB or DM < 0.4 of its target
SCHEDULE_POINTS = 3  # rope lengths of the gain schedule over the hoist range
MODE_POINTS = 41  # frequencies within 5 % of each plant mode (narrow resonance peaks)
EMPTY_HOOK = 1.0e-3  # the empty hook's payload as a fraction of the rated load


class DesignError(ValueError):
    """No design meets the margins, or its simulated check loses the crane."""


TEXT_ENTRIES = ('swing_sensor',)  # the data sheet's entries that are not numbers


@dataclass(frozen=True)
class DataSheet:
    """The crane's data sheet and the loop's timing: what ``crane-adaptive design`` takes."""

    trolley_mass: float = 4660.0  # [kg], with its drive and the hoist as they move together
    rated_load: float = 800.0  # the largest payload [kg], hook and rigging not included
    hook_mass: float = 0.0  # [kg]
    rope_length: float = 1.0  # trolley to hook [m] (at the design's hoisting height)
    rigging_length: float = 0.0  # hook to payload [m]
    rope_mass: float = 0.0  # [kg]
    rope_links: int = 1  # the heavy rope's lumped links (19 in HoistingToolbox)
    rope_joint_damping: float = 0.0  # bending damping per rope joint [N m s/rad] (D22)
    rope_joint_stiffness: float = 0.0  # bending stiffness per rope joint [N m/rad] (D22)
    hook_joint_damping: float = 0.0  # the rigging's rotation at the hook [N m s/rad] (D22)
    drive_force: float = 2.0e4  # the drive's largest force [N]
    drive_time_constant: float = 0.0  # the drive's first-order lag [s]
    drive_rate_limit: float = 0.0  # the drive's largest force rate [N/s]; 0: none
    rate: float = 100.0  # control rate [Hz]
    delay: float = 0.0  # loop delay, measurement to applied force [s] (whole periods)
    gravity: float = 9.81  # [m/s^2]
    speed: float = 2.0  # the trolley's travel speed [m/s]
    travel: float = 20.0  # the check's moves [m]
    move_period: float = 40.0  # the check's square-wave period [s]
    hoist_min: float = 0.0  # shortest rope of the schedule [m]; 0: rope_length
    hoist_max: float = 0.0  # longest rope of the schedule [m]; 0: rope_length
    swing_limit: float = 0.35  # the hard swing limit [rad] (the check refuses beyond it)
    rail_length: float = 1000.0  # |q1| beyond which a sample is implausible [m]
    viscous_friction: float = 0.0  # trolley friction for the check [N s/m]
    coulomb_friction: float = 0.0  # [N]
    static_friction: float = 0.0  # [N]; 0: coulomb_friction
    swing_sensor: str = 'rope_top'  # plant.swing_sensor: rope_top or payload_chord

    def __post_init__(self):
        if self.swing_sensor not in SWING_SENSORS:
            raise ConfigError(f'datasheet.swing_sensor = {self.swing_sensor!r} must be one of '
                              f'{", ".join(SWING_SENSORS)}')
        for spec in fields(self):
            if spec.name in TEXT_ENTRIES:
                continue
            value = getattr(self, spec.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value):
                raise ConfigError(f'datasheet.{spec.name} must be a finite number, got '
                                  f'{value!r}')
            object.__setattr__(self, spec.name, type(spec.default)(value))
        positive = ('trolley_mass', 'rated_load', 'rope_length', 'drive_force', 'rate',
                    'gravity', 'speed', 'travel', 'move_period', 'swing_limit', 'rail_length',
                    'rope_links')
        for name in positive:
            if not getattr(self, name) > 0.0:
                raise ConfigError(f'datasheet.{name} = {getattr(self, name)!r} must be '
                                  f'positive')
        for spec in fields(self):
            if spec.name not in positive + TEXT_ENTRIES and getattr(self, spec.name) < 0.0:
                raise ConfigError(f'datasheet.{spec.name} = {getattr(self, spec.name)!r} must '
                                  f'not be negative')
        if not self.swing_limit < 0.5 * math.pi:
            raise ConfigError(f'datasheet.swing_limit = {self.swing_limit!r} must be below '
                              f'pi/2 (Assumption 1)')
        periods = self.delay * self.rate
        if abs(periods - round(periods)) > 1e-6:
            raise ConfigError(f'datasheet.delay = {self.delay!r} s is not a whole number of '
                              f'periods at {self.rate:g} Hz')
        low, high = self.hoist_range
        if not low <= self.rope_length <= high:
            raise ConfigError(f'datasheet.rope_length = {self.rope_length!r} must lie within '
                              f'the hoist range [{low:g}, {high:g}] m')

    @property
    def hoist_range(self) -> tuple:
        """Return (shortest, longest) rope of the schedule [m]."""
        return (self.hoist_min or self.rope_length, self.hoist_max or self.rope_length)

    @property
    def model_length(self) -> float:
        """Return the law's l: trolley to payload, rope and rigging [m]."""
        return self.rope_length + self.rigging_length

    @property
    def load_mass(self) -> float:
        """Return what hangs at the rated load: hook, payload and rope [kg]."""
        return self.hook_mass + self.rated_load + self.rope_mass


def load_datasheet(path, overrides: Mapping[str, Any] | None = None) -> DataSheet:
    """Read a data-sheet YAML file (a ``datasheet:`` mapping) with ``overrides`` on top."""
    values: dict = {}
    if path is not None:
        document = read_yaml(path, 'data sheet')
        sheet = document.get('datasheet') if isinstance(document, Mapping) else None
        if not isinstance(sheet, Mapping):
            raise ConfigError(f'{path}: expected a "datasheet:" mapping of the crane\'s data')
        values.update(document['datasheet'])
    values.update({key: value for key, value in (overrides or {}).items()
                   if value is not None})
    known = {spec.name for spec in fields(DataSheet)}
    unknown = sorted(set(values) - known)
    if unknown:
        raise ConfigError(f'unknown data-sheet entries {unknown}; known: {sorted(known)}')
    return DataSheet(**values)


def pole_gains(pole: float) -> tuple:
    """K of (3.18) placing A_K's four eigenvalues at -pole: (s + p)^4 = s^4 - K4 s^3 - ..."""
    return (-pole ** 4, -4.0 * pole ** 3, -6.0 * pole ** 2, -4.0 * pole)


def nominal_pole(length: float) -> float:
    """Return the paper's pole scaled with the pendulum's frequency: 2 sqrt(1 m / l) (D27)."""
    return PAPER_POLE * math.sqrt(PAPER_ROPE / length)


# -- the linearised loop -------------------------------------------------------------------

@dataclass(frozen=True)
class LoopModel:
    """
    The sampled loop broken at the command: plant (with drive lag) and law, discrete.

    Plant: x+ = A x + B u, y = C x (y = [q1, q1', q2, q2'] measured); law:
    c+ = Ac c + Bc y, tau = Cc c + Dc y; the command reaches the drive ``delay`` periods later.
    """

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    ac: np.ndarray
    bc: np.ndarray
    cc: np.ndarray
    dc: np.ndarray
    delay: int
    period: float


def plant_model(config: CraneConfig) -> tuple:
    """
    Return (A, B, C) of the structured plant linearised at rest (continuous; u the command).

    State [q1, phi_1..phi_n, q1', phi_1'..phi_n', F]: M0 [q1'', phi''] = e0 (F - c q1')
    - L_c phi' - (G + L_k) phi (M0, G the chain's mass and gravity matrices at rest, c the
    viscous friction, L_c and L_k the joints' bending damping and stiffness, D22) and the
    drive F' = (u - F) / T (no F state for T = 0: F = u). Coulomb friction and the drive's rate
    limit are left out (not linear); the simulated check has them. C measures [q1, q1', q2,
    q2'], q2 the ``plant.swing_sensor``'s angle (the payload's line: sum l_i phi_i / sum l_i).
    """
    chain = build_chain(config.crane, config.plant)
    lengths, masses = np.array(chain.lengths), np.array(chain.masses)
    links = chain.links
    below = np.cumsum(masses[::-1])[::-1]
    index = np.arange(links)
    mass = np.empty((links + 1, links + 1))
    mass[0, 0] = chain.trolley_mass + masses.sum()
    mass[0, 1:] = mass[1:, 0] = below * lengths
    mass[1:, 1:] = below[np.maximum.outer(index, index)] * np.outer(lengths, lengths)
    stiffness = np.zeros((links + 1, links + 1))
    stiffness[1:, 1:] = np.diag(config.crane.gravity * below * lengths)
    damping = np.zeros((links + 1, links + 1))
    damping[0, 0] = config.plant.viscous_friction
    joint_damping, joint_stiffness = joint_coefficients(chain, config.plant)
    stiffness[1:, 1:] += weighted_laplacian(joint_stiffness)
    damping[1:, 1:] = weighted_laplacian(joint_damping)
    inverse = np.linalg.inv(mass)
    size = links + 1
    lag = config.plant.drive_time_constant
    order = 2 * size + (1 if lag > 0.0 else 0)
    a = np.zeros((order, order))
    b = np.zeros((order, 1))
    a[:size, size:2 * size] = np.eye(size)
    a[size:2 * size, :size] = -inverse @ stiffness
    a[size:2 * size, size:2 * size] = -inverse @ damping
    if lag > 0.0:
        a[size:2 * size, -1] = inverse[:, 0]
        a[-1, -1] = -1.0 / lag
        b[-1, 0] = 1.0 / lag
    else:
        b[size:2 * size, 0] = inverse[:, 0]
    c = np.zeros((4, order))
    c[0, 0], c[1, size] = 1.0, 1.0
    if config.plant.swing_sensor == 'rope_top':
        c[2, 1], c[3, size + 1] = 1.0, 1.0
    else:  # the payload's line: sum_i l_i phi_i / sum_i l_i to first order
        c[2, 1:size] = c[3, size + 1:2 * size] = lengths / lengths.sum()
    return a, b, c


def _foh_weights(gain: float, period: float) -> tuple:
    """Return (a, 1 - beta, beta - a) of k/(s+k) with the first-order hold (core.filters)."""
    decay = math.exp(-gain * period)
    beta = (1.0 - decay) / (gain * period)
    return decay, 1.0 - beta, beta - decay


LAW_STATES = 10  # the linearised law's state (law_step)


def law_step(config: CraneConfig, theta: Sequence[float], period: float) -> Callable:
    """
    One sample of the law (3.23) linearised at rest, with x_1d = 0, as the code runs it.

    Its state is [the (3.22) high-pass filters' low-passes of q1' and q2', the last q1' and
    q2', z, the last command, and the velocity estimator's low-passes of q1 and q2 and the
    last q1 and q2]: the high-passes ks/(s+k) of the sampled velocities with the first-order
    hold, z = k/(s+k)[tau] with the zero-order hold (crane_adaptive.core.filters);
    tau = (l M/g) K^T xi - g (M + m) q2 - (M + m) ks/(s+k)[q1'] - m l ks/(s+k)[q2'] + z,
    xi = [q1 + l q2, q1' + l q2', -g q2, -g q2'] (D27 derives it from (3.23)). With
    ``safety.velocity_source`` filtered_derivative the velocities are w_c s/(s + w_c) of the
    positions (the loop's :class:`~.filters.HighPassFilter`), the measured ones unused.
    """
    gains = config.controller.gains
    k = config.controller.filter_gain
    length, gravity = config.crane.cable_length, config.crane.gravity
    mass, payload = theta
    decay, current, previous = _foh_weights(k, period)
    velocities = _velocity_estimator(config, period)

    def step(state: np.ndarray, measured: np.ndarray) -> tuple:
        low1, low2, last1, last2, z, last_force = state[:6]
        (q1, dq1, q2, dq2), kept = velocities(state[6:], measured)
        low1 = decay * low1 + current * dq1 + previous * last1
        low2 = decay * low2 + current * dq2 + previous * last2
        z = decay * z + (1.0 - decay) * last_force
        xi = (q1 + length * q2, dq1 + length * dq2, -gravity * q2, -gravity * dq2)
        virtual = sum(gain * value for gain, value in zip(gains, xi))
        force = length * mass / gravity * virtual - gravity * (mass + payload) * q2 \
            - (mass + payload) * k * (dq1 - low1) - payload * length * k * (dq2 - low2) + z
        return np.array([low1, low2, dq1, dq2, z, force, *kept]), force
    return step


BASELINE_KINDS = ('lqr', 'zvd', 'energy')  # the baselines whose loops have margins here


def baseline_step(config: CraneConfig, kind: str, period: float) -> Callable:
    """
    One sample of a baseline (``lqr``, ``zvd`` or ``zv``, ``energy``) linearised at rest.

    With x_1d = 0 (the shaper then passes 0): LQR tau = -(k_I I + k_e q1 + k_v q1' + k_q q2
    + k_w q2'), I advanced by h q1 before the command; the shaped PID tau = -(K_p q1 + K_d q1'
    + K_i I); energy tau = -k_p (q1 - lambda q2) - k_d (q1' - lambda q2'), each with the gains
    its class computes from ``config.baselines`` and theta_hat(t0). The state is that of
    :func:`law_step` (the integral first, the velocity estimator's last), for one
    :class:`LoopModel`.
    """
    design = config.baselines
    mass, payload = config.controller.initial_estimate
    if kind == 'lqr':
        gains = lqr_gains(mass, payload, config.crane.cable_length, config.crane.gravity,
                          design.lqr_max_deviations, design.lqr_max_force)
    elif kind in ('zv', 'zvd'):
        position, rate, integral = pid_gains(mass + payload, design.pid_bandwidth)
        gains = (integral, position, rate, 0.0, 0.0)
    elif kind == 'energy':
        coupling = design.energy_swing_coupling
        gains = (0.0, design.energy_position_gain, design.energy_damping_gain,
                 -design.energy_position_gain * coupling,
                 -design.energy_damping_gain * coupling)
    else:
        raise ValueError(f'no linearised loop for the baseline {kind!r}')
    velocities = _velocity_estimator(config, period)

    def step(state: np.ndarray, measured: np.ndarray) -> tuple:
        (q1, dq1, q2, dq2), kept = velocities(state[6:], measured)
        integral = state[0] + period * q1 if gains[0] else 0.0  # energy: no integral
        force = -(gains[0] * integral + gains[1] * q1 + gains[2] * dq1 + gains[3] * q2
                  + gains[4] * dq2)
        return np.array([integral, 0.0, 0.0, 0.0, 0.0, force, *kept]), force
    return step


def _velocity_estimator(config: CraneConfig, period: float) -> Callable:
    """
    Return the loop's velocities: measured, or w_c s/(s + w_c) of the positions.

    ``velocities(state, measured)`` returns the (q1, q1', q2, q2') the law sees and the
    estimator's next state [low-pass of q1, of q2, last q1, last q2] (zeros when unused).
    """
    if config.safety.velocity_source != 'filtered_derivative':
        return lambda state, measured: (tuple(measured), (0.0, 0.0, 0.0, 0.0))
    cutoff = config.safety.velocity_cutoff
    fade, now, before = _foh_weights(cutoff, period)

    def velocities(state, measured):
        slow1, slow2, position1, position2 = state
        q1, _, q2, _ = measured
        slow1 = fade * slow1 + now * q1 + before * position1
        slow2 = fade * slow2 + now * q2 + before * position2
        return (q1, cutoff * (q1 - slow1), q2, cutoff * (q2 - slow2)), (slow1, slow2, q1, q2)
    return velocities


def _linear_map(step: Callable, states: int, inputs: int) -> tuple:
    """(Ac, Bc, Cc, Dc) of a linear step(state, input) -> (state, output), column by column."""
    ac, bc = np.zeros((states, states)), np.zeros((states, inputs))
    cc, dc = np.zeros((1, states)), np.zeros((1, inputs))
    for column in range(states):
        unit = np.zeros(states)
        unit[column] = 1.0
        state, output = step(unit, np.zeros(inputs))
        ac[:, column], cc[0, column] = state, output
    for column in range(inputs):
        unit = np.zeros(inputs)
        unit[column] = 1.0
        state, output = step(np.zeros(states), unit)
        bc[:, column], dc[0, column] = state, output
    return ac, bc, cc, dc


def loop_model(config: CraneConfig, theta: Sequence[float] | None = None,
               rate: float | None = None, kind: str = 'adaptive') -> LoopModel:
    """
    Build the linearised sampled loop of ``config``'s law and plant.

    ``kind`` adaptive (the law (3.23) with theta, the plant's masses by default, as the
    adaptive law once converged, or the oracle) or one of :data:`BASELINE_KINDS`.
    """
    frequency = config.simulation.rate if rate is None else rate
    period = 1.0 / frequency
    if theta is None:
        theta = (config.crane.trolley_mass, config.crane.payload_mass)
    a, b, c = plant_model(config)
    discrete = cont2discrete((a, b, c, np.zeros((4, 1))), period, method='zoh')
    step = law_step(config, theta, period) if kind == 'adaptive' \
        else baseline_step(config, kind, period)
    ac, bc, cc, dc = _linear_map(step, LAW_STATES, 4)
    return LoopModel(discrete[0], discrete[1], discrete[2], ac, bc, cc, dc,
                     int(round(config.faults.input_delay * frequency)), period)


def closed_loop_matrix(loop: LoopModel, gain: float = 1.0, extra_delay: int = 0) -> np.ndarray:
    """Return the closed loop's state matrix, the command scaled by ``gain``, delayed more."""
    a, b, c, ac, bc, cc, dc = loop.a, loop.b, loop.c, loop.ac, loop.bc, loop.cc, loop.dc
    delay = loop.delay + extra_delay
    plant, law = a.shape[0], ac.shape[0]
    size = plant + delay + law
    matrix = np.zeros((size, size))
    law_rows = slice(plant + delay, size)
    matrix[:plant, :plant] = a
    matrix[law_rows, :plant] = bc @ c
    matrix[law_rows, law_rows] = ac
    command_plant, command_law = gain * dc @ c, gain * cc  # tau = Cc c + Dc C x
    if delay == 0:
        matrix[:plant, :plant] += b @ command_plant
        matrix[:plant, law_rows] = b @ command_law
    else:
        matrix[plant, :plant] = command_plant
        matrix[plant, law_rows] = command_law
        for stage in range(1, delay):
            matrix[plant + stage, plant + stage - 1] = 1.0
        matrix[:plant, plant + delay - 1] = b[:, 0]
    return matrix


def spectral_radius(matrix: np.ndarray) -> float:
    """Return max |eigenvalue|: below 1, the sampled loop is stable."""
    return float(np.max(np.abs(np.linalg.eigvals(matrix)))) if matrix.size else 0.0


def frequency_response(loop: LoopModel, omegas: np.ndarray) -> np.ndarray:
    """L(e^{j w h}) = -C_law(z) P(z) z^-d, the loop at the command (closed: 1/(1 + L))."""
    response = np.empty(omegas.size, dtype=complex)
    plant_eye, law_eye = np.eye(loop.a.shape[0]), np.eye(loop.ac.shape[0])
    for index, omega in enumerate(omegas):
        z = np.exp(1j * omega * loop.period)
        plant = loop.c @ np.linalg.solve(z * plant_eye - loop.a, loop.b)
        law = loop.cc @ np.linalg.solve(z * law_eye - loop.ac, loop.bc) + loop.dc
        response[index] = -(law @ plant)[0, 0] * z ** (-loop.delay)
    return response


@dataclass(frozen=True)
class Margins:
    """
    Stability margins of a linearised loop (D27).

    gain_up / gain_down [dB]: the factors on the command at which the closed loop loses
    stability (eigenvalues), above and below 1; phase [deg]: the smallest distance of L from
    -1 in phase at a crossing |L| = 1, with its frequency; delay [s]: the extra delay that
    turns the first crossing onto -1 (phase / frequency, over every crossing), at most
    delay_periods periods; delay_periods: the first extra whole-period delay with which the
    closed loop is unstable (eigenvalues); stable: the loop as designed; radius: its spectral
    radius.
    """

    stable: bool
    radius: float
    gain_up: float
    gain_down: float
    phase: float
    crossover: float
    delay: float
    delay_periods: int

    @property
    def gain(self) -> float:
        """Return the smaller of the two gain margins [dB]."""
        return min(self.gain_up, -self.gain_down)


def crossing_margins(omegas: np.ndarray, response: np.ndarray) -> tuple:
    """
    (phase margin [deg], its frequency, delay margin [s]) from L sampled at ``omegas``.

    At each crossing of |L| = 1 (interpolated linearly in log |L| between the samples) the
    phase margin is 180 deg + arg L wrapped to (-180, 180]; the delay margin is the least
    (phase margin mod 360 deg) / omega over the crossings: the extra delay e^{-j omega tau}
    that puts L on -1. No crossing: inf for all three.
    """
    level = np.log(np.abs(response))
    phase_margin, crossover, delay_margin = math.inf, math.inf, math.inf
    for index in np.flatnonzero(np.sign(level[:-1]) != np.sign(level[1:])):
        fraction = level[index] / (level[index] - level[index + 1])
        omega = omegas[index] + fraction * (omegas[index + 1] - omegas[index])
        angle = np.angle(response[index]) + fraction * np.angle(
            response[index + 1] / response[index])
        margin = math.degrees(math.remainder(angle + math.pi, 2.0 * math.pi))
        if abs(margin) < abs(phase_margin):
            phase_margin, crossover = margin, float(omega)
        delay_margin = min(delay_margin, math.radians(margin % 360.0) / omega)
    return phase_margin, crossover, delay_margin


def _gain_limit(loop: LoopModel, upward: bool, limit: float = 1.0e3) -> float:
    """Return the factor on the command (>1 up, <1 down) at which the loop turns unstable."""
    def stable(gain):
        return spectral_radius(closed_loop_matrix(loop, gain)) < 1.0
    low, high = 1.0, limit if upward else 1.0 / limit
    if stable(high):
        return high
    for _ in range(24):  # bisection in log
        middle = math.sqrt(low * high)
        if stable(middle):
            low = middle
        else:
            high = middle
    return math.sqrt(low * high)


def delay_periods(loop: LoopModel, limit: int = 400) -> int:
    """Return the first extra whole-period delay that makes the loop unstable (eigenvalues)."""
    if spectral_radius(closed_loop_matrix(loop)) >= 1.0:
        return 0
    low, high = 0, 1
    while spectral_radius(closed_loop_matrix(loop, extra_delay=high)) < 1.0:
        low, high = high, 2 * high
        if high > limit:
            return limit
    while high - low > 1:  # the first unstable one; stability is lost at one delay here
        middle = (low + high) // 2
        if spectral_radius(closed_loop_matrix(loop, extra_delay=middle)) < 1.0:
            low = middle
        else:
            high = middle
    return high


def loop_margins(loop: LoopModel, points: int = 1500) -> Margins:
    """Compute the :class:`Margins` of a linearised loop."""
    radius = spectral_radius(closed_loop_matrix(loop))
    stable = radius < 1.0
    nyquist = math.pi / loop.period
    omegas = np.geomspace(1.0e-3, 0.999 * nyquist, points)
    # the plant's lightly damped modes have narrow peaks: sample around each densely
    modes = np.abs(np.angle(np.linalg.eigvals(loop.a))) / loop.period
    modes = modes[(modes > 1.0e-3) & (modes < 0.999 * nyquist)]
    around = np.geomspace(0.95, 1.05, MODE_POINTS)
    omegas = np.unique(np.concatenate([omegas, *(mode * around for mode in modes)]))
    omegas = omegas[omegas < nyquist]
    phase, crossover, delay = crossing_margins(omegas, frequency_response(loop, omegas))
    if not stable:
        return Margins(False, radius, 0.0, 0.0, phase, crossover, 0.0, 0)
    periods = delay_periods(loop)
    # whole-period delays are exact; a crossing the grid still missed cannot hide there
    delay = min(delay, periods * loop.period)
    return Margins(True, radius, 20.0 * math.log10(_gain_limit(loop, True)),
                   20.0 * math.log10(_gain_limit(loop, False)), phase, crossover, delay,
                   periods)


# -- the design ----------------------------------------------------------------------------

@dataclass(frozen=True)
class Candidate:
    """One pole with its settings and the margins at the empty hook and at the rated load."""

    pole: float
    config: CraneConfig
    margins: dict  # 'empty', 'rated' -> Margins

    @property
    def worst(self) -> Margins:
        """Return the margins of the worse load case (the smaller delay margin)."""
        return min(self.margins.values(), key=lambda margins: (margins.delay, margins.phase))


@dataclass(frozen=True)
class Design:
    """What :func:`design` chose: the config, its margins, the schedule, the check."""

    sheet: DataSheet
    candidate: Candidate
    targets: dict
    schedule: list = field(default_factory=list)
    check: dict = field(default_factory=dict)
    baselines: dict = field(default_factory=dict)  # kind -> Margins
    config: CraneConfig | None = None  # the candidate's, with the baselines chosen


def design_targets(sheet: DataSheet) -> dict:
    """
    Return the margins a design aims at (D27): PM, GM both ways, and the delay margin.

    The delay margin aims at the loop's known delay and the drive's lag once more (either
    may be twice what the data sheet says), and at least two periods (a late sample).
    """
    period = 1.0 / sheet.rate
    return {'phase_deg': MIN_PHASE_MARGIN, 'gain_db': MIN_GAIN_MARGIN,
            'delay_s': max(sheet.delay + sheet.drive_time_constant, 2.0 * period)}


def robustness(margins: Margins, targets: Mapping[str, float]) -> float:
    """
    Return the smallest of PM, GM and DM each over its target: 1 meets them all (D27).

    PM counts by its size: in a conditionally stable loop a crossing may lie on either side
    of -1; the delay margin says how far the nearest one is in time.
    """
    if not margins.stable:
        return 0.0
    return max(0.0, min(abs(margins.phase) / targets['phase_deg'],
                        margins.gain / targets['gain_db'], margins.delay / targets['delay_s']))


def configure(sheet: DataSheet, pole: float, base: CraneConfig | None = None,
              filter_ratio: float = PAPER_FILTER_RATIO) -> CraneConfig:
    """
    Build the configuration of the data sheet with the reference model's pole (D27).

    The law: K from (s + p)^4, k = ``filter_ratio`` p (the paper's p/2), T = 20/p,
    gamma = 1e4 p/2 (the paper's at p = 2), theta_hat(t0) the middle of the data sheet's
    box; the safeguards of config/crane.yaml with the data sheet's box; max_effort the drive
    force; the baselines at the same bandwidth with the drive's force; the plant and the
    check's reference from the sheet.
    """
    base = CraneConfig() if base is None else base
    length = sheet.model_length
    scale = pole / PAPER_POLE
    trolley = sheet.trolley_mass + 0.5 * sheet.rope_mass / max(sheet.rope_links, 1)
    load = sheet.load_mass
    moving = trolley + load
    omega = math.sqrt(sheet.gravity / length)
    paper_omega = math.sqrt(base.crane.gravity / PAPER_ROPE)
    drive = sheet.drive_force / PAPER_DRIVE
    brake = min(base.safety.brake_deceleration, 0.25 * sheet.drive_force / moving)
    return base.with_parameters(
        crane={'cable_length': length, 'gravity': sheet.gravity,
               'trolley_mass': sheet.trolley_mass, 'payload_mass': sheet.rated_load},
        controller={'gains': pole_gains(pole), 'filter_gain': filter_ratio * pole,
                    'window': PAPER_WINDOW_POLES / pole,
                    'adaptation_gain': PAPER_ADAPTATION_GAIN * scale,
                    'initial_estimate': (trolley, 0.5 * load)},
        reference={'amplitude': 0.5 * sheet.travel, 'period': sheet.move_period,
                   'rate_limit': sheet.speed},
        disturbance={'amplitude': base.disturbance.amplitude * drive,
                     'offset': base.disturbance.offset * drive},
        simulation={'rate': sheet.rate},
        safety={'max_effort': sheet.drive_force, 'swing_limit': sheet.swing_limit,
                'position_limit': sheet.rail_length, 'brake_deceleration': brake},
        adaptation={'projection': 'datasheet', 'datasheet_trolley_mass': trolley,
                    'trolley_mass_tolerance': 0.1, 'rated_load': load, 'gate': 'consistency',
                    'trust_swing_error': 0.0175,
                    'fallback_swing': min(0.1745, 0.5 * sheet.swing_limit)},
        faults={'input_delay': sheet.delay, 'actuator_limit': sheet.drive_force},
        plant={'cable_length': sheet.rope_length, 'cable_mass': sheet.rope_mass,
               'cable_links': sheet.rope_links, 'hook_mass': sheet.hook_mass,
               'rope_joint_damping': sheet.rope_joint_damping,
               'rope_joint_stiffness': sheet.rope_joint_stiffness,
               'hook_joint_damping': sheet.hook_joint_damping,
               'rigging_length': sheet.rigging_length,
               'drive_time_constant': sheet.drive_time_constant,
               'drive_rate_limit': sheet.drive_rate_limit,
               'viscous_friction': sheet.viscous_friction,
               'coulomb_friction': sheet.coulomb_friction,
               'static_friction': sheet.static_friction, 'swing_sensor': sheet.swing_sensor},
        baselines={'lqr_max_force': sheet.drive_force,
                   'lqr_max_deviations': (0.5, 0.5, sheet.speed, 0.1, 1.0 * omega / paper_omega),
                   'pid_bandwidth': pole, 'smc_pole': pole, 'smc_reaching_gain': pole,
                   'energy_position_gain': base.baselines.energy_position_gain
                   * moving / PAPER_MASS * scale ** 2,
                   'energy_damping_gain': base.baselines.energy_damping_gain
                   * moving / PAPER_MASS * scale,
                   'energy_swing_coupling': length})


def load_cases(config: CraneConfig, sheet: DataSheet) -> dict:
    """Return the configs of the empty hook and of the rated load."""
    empty = config.with_parameters(crane={'payload_mass': EMPTY_HOOK * sheet.rated_load})
    return {'empty': empty, 'rated': config}


def law_theta(config: CraneConfig, sheet: DataSheet) -> tuple:
    """Return the law's converged theta on a load case: trolley (and top half-link), rest."""
    trolley = sheet.trolley_mass + 0.5 * sheet.rope_mass / max(sheet.rope_links, 1)
    return (trolley, config.crane.payload_mass + sheet.hook_mass + sheet.rope_mass
            - 0.5 * sheet.rope_mass / max(sheet.rope_links, 1))


def evaluate_pole(sheet: DataSheet, pole: float, base: CraneConfig | None = None,
                  filter_ratio: float = PAPER_FILTER_RATIO) -> Candidate:
    """Configure ``pole`` and ``filter_ratio`` and compute the margins at both loads."""
    config = configure(sheet, pole, base, filter_ratio)
    margins = {name: loop_margins(loop_model(case, law_theta(case, sheet)))
               for name, case in load_cases(config, sheet).items()}
    return Candidate(pole, config, margins)


def choose_pole(sheet: DataSheet, base: CraneConfig | None = None) -> Candidate:
    """
    Choose the nominal pole if it meets the targets, else the most robust candidate (D27).

    :func:`nominal_pole` with the paper's k = p/2 is taken if it meets every target at both
    loads (the paper's design on the paper's crane). Otherwise the candidates are p geometric
    over [p0/4, 3/2 p0] (:data:`POLE_STEPS`) with k / p in :data:`FILTER_RATIOS`, scored by the
    worse load case's :func:`robustness`; of those within :data:`SCORE_TOLERANCE` of the best
    score the fastest p is taken, then the larger k. A best score below
    :data:`MIN_ROBUSTNESS` is refused (:class:`DesignError`).
    """
    targets = design_targets(sheet)
    nominal = nominal_pole(sheet.model_length)

    def score(candidate):
        return min(robustness(margins, targets) for margins in candidate.margins.values())
    first = evaluate_pole(sheet, nominal, base)
    if score(first) >= 1.0:
        return first
    scored = [(score(first), first)]
    for pole in np.geomspace(1.5 * nominal, 0.25 * nominal, POLE_STEPS):
        for ratio in FILTER_RATIOS:
            candidate = evaluate_pole(sheet, float(pole), base, ratio)
            scored.append((score(candidate), candidate))
    best = max(value for value, _ in scored)
    if best < MIN_ROBUSTNESS:
        raise DesignError(f'no reference-model pole in [{nominal / 4.0:.3g}, '
                          f'{1.5 * nominal:.3g}] rad/s reaches {MIN_ROBUSTNESS:g} of the margins '
                          f'{targets} on this crane (best {best:.2f})')
    chosen = [candidate for value, candidate in scored
              if value >= best * (1.0 - SCORE_TOLERANCE)]
    return max(chosen, key=lambda candidate: (candidate.pole,
                                              candidate.config.controller.filter_gain))


BASELINE_SCALES = 12  # candidate bandwidth factors of a baseline, geometric over [0.1, 1.5]


def _scaled_baselines(config: CraneConfig, kind: str, factor: float) -> CraneConfig:
    """Return ``config`` with the baseline ``kind``'s bandwidth scaled by ``factor``."""
    design = config.baselines
    if kind == 'lqr':  # R = 1 / F^2: the gains grow about as F
        values = {'lqr_max_force': design.lqr_max_force * factor}
    elif kind in ('zv', 'zvd'):
        values = {'pid_bandwidth': design.pid_bandwidth * factor}
    else:
        values = {'energy_position_gain': design.energy_position_gain * factor ** 2,
                  'energy_damping_gain': design.energy_damping_gain * factor}
    return config.with_parameters(baselines=values)


def baseline_margins(config: CraneConfig, sheet: DataSheet, kind: str) -> Margins:
    """Return the worse load case's margins of the baseline ``kind`` on ``config``."""
    margins = [loop_margins(loop_model(case, kind=kind))
               for case in load_cases(config, sheet).values()]
    return min(margins, key=lambda value: (value.delay, value.phase))


def design_baselines(config: CraneConfig, sheet: DataSheet) -> tuple:
    """
    Choose each baseline's bandwidth by the adaptive law's rule (D27); return (config, margins).

    Starting from :func:`configure`'s (the adaptive law's p, the drive's force), the factor 1
    is kept if it meets the targets, else the fastest factor over [0.1, 1.5] within
    :data:`SCORE_TOLERANCE` of the best score (of 1 if one meets them); the baselines' margins
    are stated either way.
    SMC has no linear loop here (its switching term): its pole stays the law's p.
    """
    targets = design_targets(sheet)
    stated = {}
    for kind in BASELINE_KINDS:
        first = baseline_margins(config, sheet, kind)
        chosen, margins = 1.0, first
        if robustness(first, targets) < 1.0:
            scored = [(robustness(first, targets), 1.0, first)]
            for factor in np.geomspace(1.5, 0.1, BASELINE_SCALES):
                value = baseline_margins(_scaled_baselines(config, kind, factor), sheet, kind)
                scored.append((robustness(value, targets), float(factor), value))
            best = min(1.0, max(score for score, _, _ in scored))  # meeting them is enough
            if best > 0.0:  # else no factor is stable: the starting point, stated unstable
                _, chosen, margins = max(
                    (entry for entry in scored if entry[0] >= best * (1.0 - SCORE_TOLERANCE)),
                    key=lambda entry: entry[1])
        config = _scaled_baselines(config, kind, chosen)
        stated[kind] = margins
    return config, stated


def schedule(sheet: DataSheet, base: CraneConfig | None = None) -> list:
    """Tabulate the gains over the hoist range's rope lengths (D27): one row each."""
    low, high = sheet.hoist_range
    lengths = [low] if low == high else np.geomspace(low, high, SCHEDULE_POINTS).tolist()
    rows = []
    for length in lengths:
        candidate = choose_pole(replace(sheet, rope_length=float(length)), base)
        worst = candidate.worst
        rows.append({'rope_length': float(length),
                     'model_length': float(length) + sheet.rigging_length,
                     'pole': candidate.pole, 'gains': list(pole_gains(candidate.pole)),
                     'filter_gain': candidate.config.controller.filter_gain,
                     'window': candidate.config.controller.window,
                     'phase_deg': worst.phase, 'gain_db': worst.gain,
                     'delay_margin_s': worst.delay})
    return rows


def check_design(config: CraneConfig, duration: float, kinds: Sequence[str] = ('adaptive',),
                 simulate_run: Callable | None = None) -> dict:
    """
    Simulate the design on its structured plant; the result per law (D27).

    Each law's max payload swing [deg], its settled hold error [m] (max |x1 - x1d| 5 s into
    the holds), whether the loop faulted or detected a runaway, and whether the plant
    diverged (the exception's text).
    """
    run = simulate if simulate_run is None else simulate_run
    results = {}
    for kind in kinds:
        try:
            result = run(config, duration=duration, controller_kind=kind)
        except (SimulationDiverged, OverflowError) as error:
            results[kind] = {'diverged': str(error)}
            continue
        modes = set(np.unique(result['mode']).tolist())
        results[kind] = {
            'diverged': '',
            'max_swing_deg': math.degrees(float(np.max(np.abs(result.payload_swing)))),
            'residual_swing_deg': math.degrees(float(np.max(np.abs(
                result.payload_swing[result['t'] >= duration - 20.0])))),
            'settled_error_m': settled_hold_error(result),
            'runaway': MODE_CODES[Mode.RUNAWAY] in modes, 'fault': MODE_CODES[Mode.FAULT] in modes}
    return results


def check_failure(check: Mapping[str, Any], limit: float) -> str:
    """Return why the adaptive law's check refuses the design ('' if it passes)."""
    adaptive = check['adaptive']
    if adaptive['diverged']:
        return f'the simulated check diverged: {adaptive["diverged"]}'
    if adaptive['runaway'] or adaptive['fault']:
        return 'the simulated check lost the crane (the loop faulted or stopped a runaway)'
    if adaptive['max_swing_deg'] > math.degrees(limit):
        return (f'the simulated check swung {adaptive["max_swing_deg"]:.1f} deg, past the '
                f'limit of {math.degrees(limit):.1f} deg')
    return ''


def design(sheet: DataSheet, base: CraneConfig | None = None, check_duration: float = 300.0,
           check_laws: Sequence[str] = ('adaptive',)) -> Design:
    """Design from the data sheet, schedule over the hoist range, check in simulation."""
    candidate = choose_pole(sheet, base)
    config, stated = design_baselines(candidate.config, sheet)
    laws = ('adaptive', *[kind for kind in check_laws if kind != 'adaptive'])
    check = check_design(config, check_duration, laws) if check_duration > 0.0 else {}
    result = Design(sheet, candidate, design_targets(sheet), schedule(sheet, base), check,
                    stated, config)
    if check:
        failure = check_failure(check, sheet.swing_limit)
        if failure:
            raise DesignError(f'design at p = {candidate.pole:.3g} rad/s refused: {failure}')
    return result


def design_report(result: Design) -> dict:
    """Return the design as plain data (JSON): sheet, pole, margins, schedule, check."""
    return {'datasheet': asdict(result.sheet), 'pole': result.candidate.pole,
            'gains': list(result.config.controller.gains), 'targets': result.targets,
            'margins': {name: asdict(margins) | {'gain': margins.gain}
                        for name, margins in result.candidate.margins.items()},
            'baseline_margins': {name: asdict(margins) | {'gain': margins.gain}
                                 for name, margins in result.baselines.items()},
            'schedule': result.schedule, 'check': result.check}
