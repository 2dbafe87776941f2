"""
One typed configuration for the plant, the simulator and the controller.

The defaults are the paper's Section 4 scenario: (4.33) plant, (4.34) disturbance, (4.35)
reference and (4.36) controller. ``config/paper.yaml`` holds the same values in the ROS 2
params-file format (``/**: ros__parameters: ...``) so that the ROS nodes and the simulator load
one file. Every field is validated on construction; an invalid value raises
:class:`ConfigError` naming the dotted parameter and its allowed range.
"""

from dataclasses import dataclass, field, fields, replace
import functools
import math
from pathlib import Path
import sys
from typing import Any, ClassVar, Mapping, Sequence

import numpy as np

from .units import ASSUMPTION_1_SWING_BOUND, satisfies_assumption_1

PACKAGE_CONFIG_DIR = Path(__file__).resolve().parents[2] / 'config'


def section_of(name: str) -> str:
    """Return the section of a dotted parameter name: 'controller' of 'controller.window'."""
    return name.partition('.')[0]


class ConfigError(ValueError):
    """A configuration value is missing, of the wrong type, or out of its allowed range."""


def unknown_name(name: str, known, what: str = 'parameter') -> str:
    """Return "unknown <what> 'name'", with the nearest of ``known`` if one is close."""
    import difflib

    nearest = difflib.get_close_matches(name, list(known), n=1)
    return f'unknown {what} {name!r}' + (f' (did you mean {nearest[0]!r}?)' if nearest else '')


@dataclass(frozen=True)
class Bound:
    """Allowed range of a scalar parameter, printed in error messages."""

    low: float = -math.inf
    high: float = math.inf
    low_inclusive: bool = True
    high_inclusive: bool = True

    def contains(self, value: float) -> bool:
        above = value >= self.low if self.low_inclusive else value > self.low
        below = value <= self.high if self.high_inclusive else value < self.high
        return math.isfinite(value) and above and below

    def describe(self) -> str:
        left = '[' if self.low_inclusive and math.isfinite(self.low) else '('
        right = ']' if self.high_inclusive and math.isfinite(self.high) else ')'
        return f'{left}{self.low:g}, {self.high:g}{right}'


POSITIVE = Bound(low=0.0, low_inclusive=False)
NON_NEGATIVE = Bound(low=0.0)
FINITE = Bound()


# plant.cable_links at most: beyond, a run gets slow (benchmarks/bench_plant_structure.py)
MAX_CABLE_LINKS = 100
ANY_LENGTH = -1  # a list of one number or more (ROS 2 params files cannot type an empty one)


# What a change of a parameter at run time does: each parameter declares one or more of these
# (ParameterSpec.at_run_time; a section gives its fields' default). The nodes act on them; a
# parameter that restarts the law is set only while the controller is inactive.
RESTART_LAW = 'restart_law'
ESTIMATOR = 'estimator'
RETUNE_PLANT = 'retune_plant'
NEW_REFERENCE = 'new_reference'
LIVE = 'live'
AT_START = 'at_start'
READ_ONLY = 'read_only'
RUN_TIME_EFFECTS = {
    RESTART_LAW: 'the controller restarts its law from theta_hat(t0): set only while the '
                 'controller is inactive (refused while it is active), applied at activation',
    ESTIMATOR: 'it matters to the estimator only, not to a law that does not adapt',
    RETUNE_PLANT: "the plant node's simulated crane is retuned from its next step",
    NEW_REFERENCE: "the reference node's generator restarts from the current set-point",
    LIVE: 'read where it is used: it takes effect at once, nothing restarts',
    AT_START: 'read when a node starts or a run begins: a change applies to the next one',
    READ_ONLY: 'set at start only: refused at run time',
}


# The type of a parameter (ParameterSpec.kind): what it holds, and how ROS declares it
# (nodes/parameters.py: DOUBLE, INTEGER, BOOL, STRING, DOUBLE_ARRAY). A node's own parameters
# may also be STRING (free text) or a list of strings.
FLOAT = 'float'
INTEGER = 'integer'
BOOL = 'bool'
CHOICE = 'choice'  # a string out of ParameterSpec.choices
LIST = 'list'  # of floats
STRING = 'string'
KINDS = (FLOAT, INTEGER, BOOL, CHOICE, LIST, STRING)


@dataclass(frozen=True)
class ParameterSpec:
    """One configuration field as a ROS parameter: name, type, default and what it may take."""

    name: str
    default: Any
    doc: str
    bound: Bound | None = None  # numbers; None for a choice
    length: int = 0  # 0: a scalar; n: a list of n numbers; ANY_LENGTH: one or more
    choices: tuple = ()  # strings: the allowed values
    at_run_time: tuple = ()  # what a change at run time does: RUN_TIME_EFFECTS keys
    kind: str = FLOAT  # one of KINDS

    @property
    def section(self) -> str:
        """Return the section the parameter is in (:func:`section_of` of its name)."""
        return section_of(self.name)

    @property
    def locked_while_active(self) -> bool:
        """Tell whether a change is refused while the controller is active (RESTART_LAW)."""
        return RESTART_LAW in self.at_run_time

    @property
    def read_only(self) -> bool:
        """Tell whether the parameter is set at start only (READ_ONLY)."""
        return READ_ONLY in self.at_run_time

    def coerce(self, name: str, value: Any):
        """
        Check ``value`` against the choices, or convert it to float(s) within the bound.

        An INTEGER takes an int only: 19.0 is refused as rclpy refuses a DOUBLE for a
        parameter declared INTEGER (YAML's 19 is an int).
        """
        if self.choices:
            if not isinstance(value, str) or value not in self.choices:
                raise ConfigError(f'{name} = {value!r} is not allowed: use one of '
                                  f'{list(self.choices)}')
            return value
        bound, length = self.bound or FINITE, self.length
        if self.kind == INTEGER:
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                written = f' (write {int(value)})' if isinstance(value, float) \
                    and value.is_integer() else ''
                raise ConfigError(f'{name} = {value!r} must be an integer in '
                                  f'{bound.describe()}{written}')
            if not bound.contains(float(value)):
                raise ConfigError(f'{name} = {value!r} is out of range: allowed '
                                  f'{bound.describe()}')
            return int(value)

        def scalar(item, label):
            numeric = (int, float, np.floating, np.integer)
            if isinstance(item, bool) or not isinstance(item, numeric):
                raise ConfigError(f'{label} must be a number in {bound.describe()}, '
                                  f'got {item!r}')
            item = float(item)
            if not bound.contains(item):
                raise ConfigError(f'{label} = {item!r} is out of range: allowed '
                                  f'{bound.describe()}')
            return item

        if not length:
            return scalar(value, name)
        count = 'one or more' if length == ANY_LENGTH else length
        if isinstance(value, (str, bytes)) or not hasattr(value, '__len__') \
                or (len(value) == 0 if length == ANY_LENGTH else len(value) != length):
            raise ConfigError(f'{name} must be a list of {count} numbers in '
                              f'{bound.describe()}, got {value!r}')
        return tuple(scalar(item, f'{name}[{index}]') for index, item in enumerate(value))


def _param(default, bound: Bound = FINITE, length: int = 0, doc: str = '',
           at_run_time: tuple = ()):
    """
    Declare a number field (``length`` > 0 or ANY_LENGTH: a list) with its allowed range.

    ``at_run_time``: what a change at run time does (RUN_TIME_EFFECTS); () is the section's
    ``AT_RUN_TIME``.
    """
    # parameter_specs() gives the spec its dotted name and default
    return field(default=tuple(default) if length else default,
                 metadata={'spec': ParameterSpec('', None, doc, bound, length,
                                                 at_run_time=at_run_time,
                                                 kind=LIST if length else FLOAT)})


def _integer(default: int, bound: Bound = FINITE, doc: str = '', at_run_time: tuple = ()):
    """Declare an integer field (a count, a seed) within ``bound`` (the rest as _param's)."""
    return field(default=default,
                 metadata={'spec': ParameterSpec('', None, doc, bound, at_run_time=at_run_time,
                                                 kind=INTEGER)})


def _choice(default: str, choices: tuple, doc: str = '', at_run_time: tuple = ()):
    """Declare a string field that takes one of ``choices`` (``at_run_time`` as _param's)."""
    return field(default=default,
                 metadata={'spec': ParameterSpec('', None, doc, None, choices=choices,
                                                 at_run_time=at_run_time, kind=CHOICE)})


class _Section:
    """Mixin: validate and coerce every field on construction."""

    # what a change of a field at run time does, unless the field declares its own
    AT_RUN_TIME: ClassVar[tuple] = (RESTART_LAW,)

    def __post_init__(self):
        section = _SECTION_NAMES[type(self)]
        for spec in fields(self):
            value = spec.metadata['spec'].coerce(f'{section}.{spec.name}',
                                                 getattr(self, spec.name))
            object.__setattr__(self, spec.name, value)
        self._check_relations()

    def _check_relations(self):
        pass


@dataclass(frozen=True)
class CraneParameters(_Section):
    """Crane model (2.1) and (4.33): cable length and gravity are known, masses are not."""

    AT_RUN_TIME: ClassVar[tuple] = (RESTART_LAW, RETUNE_PLANT)

    cable_length: float = _param(1.0, POSITIVE, doc='l [m]')
    gravity: float = _param(9.81, POSITIVE, doc='g [m/s^2]')
    trolley_mass: float = _param(4660.0, POSITIVE,
                                 doc="M [kg]: the plant's; of the controller's laws, the "
                                     "oracle's only (theta_hat estimates it)")
    payload_mass: float = _param(800.0, POSITIVE,
                                 doc="m [kg]: the plant's; of the controller's laws, the "
                                     "oracle's only")

    @property
    def theta(self) -> tuple:
        """Return the unknown parameter vector theta = [M, m] of (3.6)."""
        return (self.trolley_mass, self.payload_mass)

    @property
    def swing_period(self) -> float:
        """Return the pendulum's period 2 pi sqrt(l / g) [s] of the model (2.1)."""
        return 2.0 * math.pi * math.sqrt(self.cable_length / self.gravity)


@dataclass(frozen=True)
class DisturbanceParameters(_Section):
    """Disturbance (4.34): A exp(-a (t - t0)) sin(2 pi f t) + offset."""

    AT_RUN_TIME: ClassVar[tuple] = (RETUNE_PLANT,)

    amplitude: float = _param(1000.0, doc='[N]')
    decay_rate: float = _param(0.001, NON_NEGATIVE, doc='[1/s]')
    frequency: float = _param(0.1, NON_NEGATIVE, doc='[Hz]')
    offset: float = _param(500.0, doc='[N]')


@dataclass(frozen=True)
class ReferenceParameters(_Section):
    """Reference generator (4.35): rate-limited tracking of a square wave, or of a constant."""

    AT_RUN_TIME: ClassVar[tuple] = (NEW_REFERENCE,)

    profile: str = _choice('square_wave', ('square_wave', 'constant'),
                           doc='square_wave: r of (4.35); constant: r = reference.setpoint')
    setpoint: float = _param(0.0, doc='r of the constant profile [m]')
    amplitude: float = _param(10.0, doc='square-wave amplitude [m]')
    period: float = _param(40.0, POSITIVE, doc='square-wave period [s]')
    gain: float = _param(100.0, POSITIVE, doc='[1/s]')
    rate_limit: float = _param(2.0, POSITIVE, doc='max |dx1d/dt| [m/s]')
    acceleration_limit: float = _param(0.0, NON_NEGATIVE,
                                       doc='max |d2x1d/dt2| [m/s^2]: x_1d moves to r in the '
                                           'least time within it and rate_limit, gain unused '
                                           '(D24); 0: off, (4.35)')
    jerk_limit: float = _param(0.0, NON_NEGATIVE,
                               doc='max |d3x1d/dt3| [m/s^3], with acceleration_limit: x_1d is '
                                   'its motion averaged over 2 acceleration_limit / jerk_limit '
                                   's (D24); 0: off')

    def _check_relations(self):
        if self.jerk_limit > 0.0 and not self.acceleration_limit > 0.0:
            raise ConfigError(f'reference.jerk_limit = {self.jerk_limit!r} needs '
                              f'reference.acceleration_limit > 0 (the jerk limit smooths the '
                              f'acceleration-limited move)')


RESET_SOURCES = ('theta_hat', 'initial_estimate')
_ESTIMATOR_LAW = (RESTART_LAW, ESTIMATOR)  # the estimator's settings: a restart of the law


@dataclass(frozen=True)
class ControllerParameters(_Section):
    """Controller (3.18), (3.22), (3.25)-(3.26), (3.32) with the values of (4.36)."""

    gains: tuple = _param((-16.0, -32.0, -24.0, -8.0), length=4,
                          doc='K of A_K = A0 + b0 K^T (3.18)')
    filter_gain: float = _param(1.0, POSITIVE, doc='k of k/(s+k) (3.21)')
    window: float = _param(10.0, POSITIVE, doc='sliding window width T [s] (3.25)',
                           at_run_time=_ESTIMATOR_LAW)
    averaging_power: float = _param(1.0, Bound(low=1.0), doc='p of F(t) (3.26)',
                                    at_run_time=_ESTIMATOR_LAW)
    averaging_offset: float = _param(1.0, POSITIVE, doc='F0 = F(t0) (3.26)',
                                     at_run_time=_ESTIMATOR_LAW)
    initial_time: float = _param(0.0, NON_NEGATIVE, doc='t0 [s] (3.25)-(3.26)')
    adaptation_gain: float = _param(1.0e4, POSITIVE, doc='gamma (3.32)',
                                    at_run_time=_ESTIMATOR_LAW)
    initial_estimate: tuple = _param((2330.0, 80.0), NON_NEGATIVE, length=2,
                                     doc='theta_hat(t0) = [M_hat, m_hat] [kg], M_hat > 0 (a '
                                         'resume starts from the estimate, which may be '
                                         'm_hat = 0 on the box floor)',
                                     at_run_time=_ESTIMATOR_LAW)
    forgetting: float = _param(0.0, NON_NEGATIVE,
                               doc='lambda [1/s] of F = (F0 + t^p - t0^p) e^{lambda (t - t0)}: '
                                   'bounded-memory averaging (docs/derivation.md, D14); '
                                   "0: the paper's (3.26)", at_run_time=_ESTIMATOR_LAW)
    reset_from: str = _choice('theta_hat', RESET_SOURCES,
                              doc='~/reset_estimate restarts the filters from theta_hat: the '
                                  'current estimate, or initial_estimate (D15); read at each '
                                  'call', at_run_time=(LIVE, ESTIMATOR))
    known_delay: float = _param(0.0, Bound(low=0.0, high=10.0),
                                doc='the dead time [s] from a command to the drive that the '
                                    'law predicts over (docs/derivation.md, D25: the state '
                                    'propagated by (2.1) with theta_hat under the commands in '
                                    'flight), a whole number of sample periods; 0: none')
    known_drive_lag: float = _param(0.0, Bound(low=0.0, high=10.0),
                                    doc="the drive's time constant T [s] of F' = (u - F)/T "
                                        'that the law models and predicts over (D25); 0: none')
    integral_pole: float = _param(0.0, Bound(low=0.0, high=100.0),
                                  doc='a [rad/s]: integral action on the trolley error '
                                      'x1 - x1_ref, the error dynamics (3.18) with the pole '
                                      '-a added (docs/derivation.md, D26: stick-slip friction, '
                                      'a force on the payload); 0: none')
    payload_force_filter: float = _param(0.0, Bound(low=0.0, high=100.0),
                                         doc='k_w [rad/s] of the observer of the force on the '
                                             'payload (wind, D26): the law regulates about the '
                                             "payload's tilt under it, so the trolley holds "
                                             'its set-point; 0: none')

    def _check_relations(self):
        if not self.initial_estimate[0] > 0.0:
            raise ConfigError(f'controller.initial_estimate[0] = {self.initial_estimate[0]!r} '
                              f'is out of range: allowed (0, inf) (M_hat > 0 keeps phi^T '
                              f'theta_hat away from 0)')
        minimum = self.initial_time ** self.averaging_power
        if self.averaging_offset < minimum:
            raise ConfigError(
                f'controller.averaging_offset = {self.averaging_offset!r} is out of range: '
                f'allowed [{minimum:g}, inf) (F0 >= t0^p with controller.initial_time = '
                f'{self.initial_time:g}, controller.averaging_power = '
                f'{self.averaging_power:g})')
        eigenvalues = np.linalg.eigvals(closed_loop_matrix(self.gains))
        if not np.all(eigenvalues.real < 0.0):
            raise ConfigError(
                f'controller.gains = {list(self.gains)} is out of range: allowed are gains '
                f'that make A_K = A0 + b0 K^T Hurwitz (all eigenvalues with negative real '
                f'part); the eigenvalues are {np.round(eigenvalues, 4).tolist()}')


@dataclass(frozen=True)
class SimulationParameters(_Section):
    """Closed-loop simulation: control rate, length, plant integrator step, x(t0)."""

    AT_RUN_TIME: ClassVar[tuple] = (AT_START,)

    rate: float = _param(100.0, POSITIVE,
                         doc="control rate [Hz]: the plant's step, the controller's first "
                             'period and its safe-command rate',
                         at_run_time=(RESTART_LAW, AT_START))
    duration: float = _param(200.0, POSITIVE, doc='[s]')
    plant_max_step: float = _param(0.002, Bound(low=0.0, high=0.1, low_inclusive=False),
                                   doc='largest RK4 substep of the plant [s]')
    initial_state: tuple = _param((0.0, 0.0, 0.0, 0.0), length=4,
                                  doc='x(t0) = [q1, dq1, q2, dq2]')
    estimate_reset: str = _choice(
        'none', ('none', 'payload_steps'),
        doc='payload_steps: the estimator is reset (as by ~/reset_estimate) at every payload '
            'step of faults.*, an operator who knows when the payload changes; none: never '
            '(the library simulator only: a node operator calls ~/reset_estimate)',
        at_run_time=(AT_START, ESTIMATOR))

    def _check_relations(self):
        if not satisfies_assumption_1(self.initial_state[2]):
            raise ConfigError(
                f'simulation.initial_state[2] = {self.initial_state[2]!r} is out of range: '
                f'allowed (-pi/2, pi/2) (Assumption 1)')


@dataclass(frozen=True)
class SafetyParameters(_Section):
    """What the controller refuses, limits and does when it cannot control (docs/robustness.md)."""

    max_effort: float = _param(2.0e4, POSITIVE,
                               doc='|tau| limit [N]; the filters (3.22) take the saturated tau')
    swing_limit: float = _param(1.0, Bound(low=0.0, high=ASSUMPTION_1_SWING_BOUND,
                                           low_inclusive=False, high_inclusive=False),
                                doc='fault threshold: |q2| [rad] beyond which the controller '
                                    'faults (safe command); below the pi/2 of Assumption 1')
    velocity_source: str = _choice(
        'measured', ('measured', 'filtered_derivative'),
        doc='measured: joint_states velocities; filtered_derivative: estimated from positions')
    velocity_cutoff: float = _param(20.0, POSITIVE,
                                    doc='bandwidth of the filtered derivative [rad/s]')
    input_timeout: float = _param(0.5, POSITIVE,
                                  doc='seconds without a valid sample before the safe command')
    safe_command: str = _choice('zero', ('zero', 'brake'),
                                doc='zero: tau = 0; brake: decelerate the trolley to rest')
    brake_deceleration: float = _param(0.5, POSITIVE, doc='brake deceleration [m/s^2]')
    theta_min: tuple = _param((100.0, 0.0), NON_NEGATIVE, length=2,
                              doc='projection lower bounds [M_min, m_min] [kg], M_min > 0')
    theta_max: tuple = _param((1.0e5, 1.0e5), POSITIVE, length=2,
                              doc='projection upper bounds [M_max, m_max] [kg]')
    position_limit: float = _param(1.0e3, POSITIVE,
                                   doc='|q1| [m] beyond which a sample (and |x1d| a set-point) '
                                       'is refused as implausible')
    velocity_limit: float = _param(1.0e2, POSITIVE,
                                   doc='|dq1|, |dq2| beyond which a sample is refused')
    restart_jump: float = _param(1.0, POSITIVE,
                                 doc='a stamp this many s older than the last restarts the '
                                     'controller; a smaller step back is dropped')
    runaway_periods: int = _integer(3, NON_NEGATIVE,
                                    doc='the runaway detector (docs/derivation.md, D23): this '
                                        'many pendulum periods in a row whose peak |q2| grows '
                                        'latch the safe command; 0: off')
    runaway_growth: float = _param(1.15, Bound(low=1.0, low_inclusive=False),
                                   doc="the factor by which each period's peak |q2| must "
                                       'exceed the one before to count as growing')
    runaway_swing: float = _param(0.175, POSITIVE,
                                  doc='the peak |q2| [rad] the last growing period must reach '
                                      'for a runaway (below it a swing is left to the law)')
    runaway_rate: float = _param(2.0, NON_NEGATIVE,
                                 doc='|dq2| this many times the bound on how fast a rigid '
                                     'rope of the model turns within swing_limit, on 3 '
                                     'samples of a period, is a runaway (a whipping rope); '
                                     '0: off')

    def _check_relations(self):
        low, high = self.theta_min, self.theta_max
        if not low[0] > 0.0:
            raise ConfigError(f'safety.theta_min[0] = {low[0]!r} is out of range: allowed '
                              f'(0, inf) (M_min > 0 keeps phi^T theta_hat away from 0)')
        for index in range(2):
            if not low[index] < high[index]:
                raise ConfigError(f'safety.theta_min[{index}] = {low[index]!r} must be below '
                                  f'safety.theta_max[{index}] = {high[index]!r}')


PROJECTIONS = ('box', 'datasheet')
GATES = ('off', 'consistency')


@dataclass(frozen=True)
class AdaptationParameters(_Section):
    """
    The safeguards of adaptation (docs/derivation.md, D16-D19); all off is the paper's estimator.

    - ``projection`` datasheet (D16): theta_hat is projected onto what the crane's data sheet
      says, M within ``trolley_mass_tolerance`` of ``datasheet_trolley_mass`` and m in
      [0, ``rated_load``], instead of safety.theta_min/theta_max;
    - ``gate`` consistency (D17): theta_hat is updated only while the parameter the sample
      implies, Ycal / Delta, lies within the projection box widened by ``gate_margin`` of its
      width on each side (else the disturbance residual dominates the excitation);
    - ``trust_swing_error`` (D18): the law acts on theta_hat only while |x3 - x3_ref| stays
      within it, otherwise on the last theta_hat it trusted;
    - ``fallback_swing`` (D19): beyond this swing the frozen law with the last trusted
      theta_hat takes over and adaptation pauses, until |x3| has stayed below
      ``fallback_settle_swing`` for ``fallback_settle_time``; safety.swing_limit stays the
      hard limit (the safe command).
    """

    AT_RUN_TIME: ClassVar[tuple] = (RESTART_LAW, ESTIMATOR)

    projection: str = _choice('box', PROJECTIONS,
                              doc='box: safety.theta_min/theta_max (D10); datasheet: the data '
                                  "sheet's trolley mass and rated load (D16)")
    datasheet_trolley_mass: float = _param(0.0, NON_NEGATIVE,
                                           doc="M of the crane's data sheet [kg] (projection "
                                               'datasheet; 0: not given)')
    trolley_mass_tolerance: float = _param(
        0.1, Bound(low=0.0, high=1.0, low_inclusive=False, high_inclusive=False),
        doc='M lies within datasheet_trolley_mass (1 -/+ this)')
    rated_load: float = _param(0.0, NON_NEGATIVE,
                               doc='the largest payload [kg] (projection datasheet: m in '
                                   '[0, rated_load]; 0: not given)')
    gate: str = _choice('off', GATES, doc='off: update theta_hat on every sample (3.32); '
                                          'consistency: only on consistent samples (D17)')
    gate_margin: float = _param(0.5, NON_NEGATIVE,
                                doc='how far outside the projection box Ycal / Delta may lie, '
                                    'in box widths, for the gate to stay open')
    trust_swing_error: float = _param(0.0, NON_NEGATIVE,
                                      doc='|x3 - x3_ref| [rad] beyond which the law acts on the '
                                          'last trusted theta_hat (D18); 0: off')
    fallback_swing: float = _param(0.0, NON_NEGATIVE,
                                   doc='|x3| [rad] beyond which the frozen law with the last '
                                       'trusted theta_hat takes over (D19); 0: off')
    fallback_settle_swing: float = _param(0.035, POSITIVE,
                                          doc='|x3| [rad] the swing must stay below to return')
    fallback_settle_time: float = _param(5.0, NON_NEGATIVE,
                                         doc='[s] below fallback_settle_swing before adaptation '
                                             'returns')

    def _check_relations(self):
        if self.projection == 'datasheet':
            for name in ('datasheet_trolley_mass', 'rated_load'):
                if not getattr(self, name) > 0.0:
                    raise ConfigError(f'adaptation.{name} = {getattr(self, name)!r} is out of '
                                      f'range: allowed (0, inf) with adaptation.projection = '
                                      f"datasheet (the crane's data sheet gives it)")
        if self.fallback_swing > 0.0 and not self.fallback_settle_swing < self.fallback_swing:
            raise ConfigError(f'adaptation.fallback_settle_swing = '
                              f'{self.fallback_settle_swing!r} must be below '
                              f'adaptation.fallback_swing = {self.fallback_swing!r}')

    def bounds(self, safety: 'SafetyParameters') -> tuple:
        """Return the projection box (theta_min, theta_max) in force: D10's or D16's."""
        if self.projection == 'box':
            return safety.theta_min, safety.theta_max
        mass, tolerance = self.datasheet_trolley_mass, self.trolley_mass_tolerance
        return (mass * (1.0 - tolerance), 0.0), (mass * (1.0 + tolerance), self.rated_load)


@dataclass(frozen=True)
class FaultParameters(_Section):
    """
    Plant-side faults and realism, in the style of the HoistingToolbox benchmark.

    The library simulator and the plant node apply them the same way; all are off by default.
    """

    AT_RUN_TIME: ClassVar[tuple] = (RETUNE_PLANT,)

    noise_std: tuple = _param((0.0, 0.0), NON_NEGATIVE, length=2,
                              doc='white measurement noise on [q1 [m], q2 [rad]] (std)')
    noise_seed: int = _integer(0, NON_NEGATIVE, doc='noise generator seed')
    dropout_start: float = _param(0.0, NON_NEGATIVE,
                                  doc='time [s] at which the sensor stops publishing')
    dropout_duration: float = _param(0.0, NON_NEGATIVE, doc='[s]; 0: no dropout')
    input_delay: float = _param(0.0, NON_NEGATIVE,
                                doc='actuator dead time [s], a whole number of periods')
    actuator_limit: float = _param(0.0, NON_NEGATIVE,
                                   doc='|force| the drive can apply [N]; 0: unlimited')
    payload_step_time: float = _param(0.0, NON_NEGATIVE,
                                      doc='time [s] of a payload mass step')
    payload_step_factor: float = _param(1.0, POSITIVE,
                                        doc='m after the step / m before; 1: no step')
    payload_step_times: tuple = _param((0.0,), NON_NEGATIVE, length=ANY_LENGTH,
                                       doc='times [s] of more payload changes (lift, set down), '
                                           'beside payload_step_time')
    payload_step_factors: tuple = _param((1.0,), POSITIVE, length=ANY_LENGTH,
                                         doc='m after / m before each change of '
                                             'payload_step_times (parallel); 1: none')

    def _check_relations(self):
        if len(self.payload_step_times) != len(self.payload_step_factors):
            raise ConfigError(
                f'faults.payload_step_times ({len(self.payload_step_times)} entries) and '
                f'faults.payload_step_factors ({len(self.payload_step_factors)}) must be '
                f'parallel lists of the same length')

    @property
    def payload_steps(self) -> tuple:
        """
        Every payload change as (time, factor), in time order; factors of 1 are left out.

        payload_step_time / payload_step_factor first, then the schedule; changes at the same
        time are applied in that order (the factors multiply).
        """
        steps = [(self.payload_step_time, self.payload_step_factor)]
        steps += list(zip(self.payload_step_times, self.payload_step_factors))
        return tuple(sorted(((time, factor) for time, factor in steps if factor != 1.0),
                            key=lambda step: step[0]))


SWING_SENSORS = ('rope_top', 'payload_chord')  # plant.swing_sensor (D22)


@dataclass(frozen=True)
class PlantParameters(_Section):
    """
    The plant's structure beyond (2.1) (docs/derivation.md, D22); the defaults are (2.1).

    The controller's model stays (2.1) with crane.cable_length; these change only the simulated
    crane (the library simulator and the plant node): its rope, a heavy cable of lumped links,
    a hook and rigging, a lagging and rate-limited drive, trolley friction with stick-slip and
    wind on the payload. With every part off the plant is :class:`CranePlant`, unchanged.
    """

    AT_RUN_TIME: ClassVar[tuple] = (RETUNE_PLANT,)

    cable_length: float = _param(0.0, Bound(low=0.0, high=1.0e3),
                                 doc='rope from trolley to hook (or payload) [m]; 0: '
                                     'crane.cable_length')
    cable_mass: float = _param(0.0, Bound(low=0.0, high=1.0e5),
                               doc='mass of the rope [kg], lumped at the ends of its links; '
                                   '0: massless')
    cable_links: int = _integer(1, Bound(low=1.0, high=MAX_CABLE_LINKS),
                                doc='number of rigid links of a heavy rope (HoistingToolbox '
                                    'uses 19); matters with cable_mass > 0')
    rope_joint_damping: float = _param(0.0, Bound(low=0.0, high=1.0e6),
                                       doc='bending damping of a heavy rope: torque on the '
                                           'relative rotation rate of consecutive rope links '
                                           '[N m s/rad] (HoistingToolbox: 11.5 per fall); matters '
                                           'with cable_mass > 0 and cable_links > 1')
    rope_joint_stiffness: float = _param(0.0, Bound(low=0.0, high=1.0e6),
                                         doc='bending stiffness of a heavy rope: torque on the '
                                             'relative rotation of consecutive rope links '
                                             '[N m/rad] (HoistingToolbox: 5.7 per fall); matters '
                                             'with cable_mass > 0 and cable_links > 1')
    hook_mass: float = _param(0.0, Bound(low=0.0, high=1.0e5),
                              doc="hook at the rope's end [kg]; 0: no hook")
    hook_joint_damping: float = _param(0.0, Bound(low=0.0, high=1.0e7),
                                       doc="damping of the rigging's rotation relative to the "
                                           "rope's last link at the hook (the hook block's "
                                           'sheaves and pivot, the slings) [N m s/rad]; matters '
                                           'with hook_mass > 0 and rigging_length > 0; 0: free')
    rigging_length: float = _param(0.0, Bound(low=0.0, high=1.0e3),
                                   doc='rigging from hook to payload [m] (a double pendulum); '
                                       '0: the payload is lumped with the hook')
    drive_time_constant: float = _param(0.0, Bound(low=0.0, high=1.0e2),
                                        doc='first-order lag of the drive force behind the '
                                            'command [s]; 0: none')
    drive_rate_limit: float = _param(0.0, NON_NEGATIVE,
                                     doc='largest |d force/dt| of the drive [N/s]; 0: none')
    viscous_friction: float = _param(0.0, NON_NEGATIVE,
                                     doc='trolley viscous friction [N s/m]')
    coulomb_friction: float = _param(0.0, NON_NEGATIVE,
                                     doc='trolley kinetic (Coulomb) friction [N]')
    static_friction: float = _param(0.0, NON_NEGATIVE,
                                    doc='largest friction force holding a stuck trolley [N]; '
                                        '0: coulomb_friction')
    stick_velocity: float = _param(1.0e-3, Bound(low=0.0, high=1.0, low_inclusive=False),
                                   doc='|dq1| [m/s] below which the trolley sticks (Karnopp)')
    wind_mean: float = _param(0.0, Bound(low=-1.0e6, high=1.0e6),
                              doc='mean horizontal wind force on the payload [N]')
    wind_gust_std: float = _param(0.0, Bound(low=0.0, high=1.0e6),
                                  doc='stationary std of the gusts [N] (low-pass filtered '
                                      'white noise); 0: no gusts')
    wind_gust_time_constant: float = _param(2.0, Bound(low=0.0, high=1.0e4,
                                                       low_inclusive=False),
                                            doc='correlation time of the gusts [s]')
    wind_seed: int = _integer(0, Bound(low=0.0, high=2.0 ** 53), doc='gust generator seed')
    swing_sensor: str = _choice('rope_top', SWING_SENSORS,
                                doc="what the swing sensor measures as q2, q2': rope_top the "
                                    "rope's angle at the trolley (an encoder on the rope), "
                                    'payload_chord the angle of the line from the trolley to '
                                    'the payload (a camera on the trolley looking at the load)')

    def _check_relations(self):
        if 0.0 < self.static_friction < self.coulomb_friction:
            raise ConfigError(f'plant.static_friction = {self.static_friction!r} must be 0 '
                              f'(equal to coulomb_friction) or at least plant.coulomb_friction '
                              f'= {self.coulomb_friction!r}: a stuck trolley holds at least '
                              f'the kinetic friction')

    @property
    def links(self) -> int:
        """Return the number of the rope's links, cable_links."""
        return self.cable_links

    @property
    def breakaway_friction(self) -> float:
        """Return the static friction in force: static_friction, or coulomb_friction if 0."""
        return self.static_friction if self.static_friction > 0.0 else self.coulomb_friction


@dataclass(frozen=True)
class BaselineParameters(_Section):
    """
    The baselines' design (docs/benchmarks.md, D20, D21); the defaults are the paper crane's.

    ``crane-adaptive design`` writes them from the crane's data sheet (docs/derivation.md,
    D27), so that the baselines are designed from the same data as the adaptive law. The
    defaults are the constants of :mod:`.baselines` and :mod:`.industrial` (test_design ties
    them).
    """

    lqr_max_deviations: tuple = _param((0.5, 0.5, 2.0, 0.1, 1.0), POSITIVE, length=5,
                                       doc="LQR (Bryson's rule): the largest accepted "
                                           "[int e dt, e, q1', q2, q2']")
    lqr_max_force: float = _param(2.0e4, POSITIVE, doc='LQR: the force of R = 1 / F^2 [N]')
    pid_bandwidth: float = _param(2.0, POSITIVE,
                                  doc="zv, zvd: the trolley PID's triple pole [rad/s]")
    smc_pole: float = _param(2.0, POSITIVE, doc='smc: the real pole of the zero dynamics '
                                                '[rad/s]')
    smc_damping: float = _param(0.7, Bound(low=0.0, high=1.0, low_inclusive=False,
                                           high_inclusive=False),
                                doc="smc: the damping of the zero dynamics' pendulum pair")
    smc_switching_gain: float = _param(1.0, NON_NEGATIVE, doc='smc: k [m/s^2]')
    smc_boundary_layer: float = _param(0.05, POSITIVE, doc='smc: phi [m/s]')
    smc_reaching_gain: float = _param(2.0, NON_NEGATIVE, doc='smc: eta [1/s]')
    energy_position_gain: float = _param(6000.0, POSITIVE, doc='energy: k_p [N/m]')
    energy_damping_gain: float = _param(1.0e4, POSITIVE, doc='energy: k_d [N s/m]')
    energy_swing_coupling: float = _param(1.0, NON_NEGATIVE, doc='energy: lambda [m]')


@dataclass(frozen=True)
class CraneConfig:
    """The whole configuration; each section is validated on construction."""

    crane: CraneParameters = field(default_factory=CraneParameters)
    disturbance: DisturbanceParameters = field(default_factory=DisturbanceParameters)
    reference: ReferenceParameters = field(default_factory=ReferenceParameters)
    controller: ControllerParameters = field(default_factory=ControllerParameters)
    simulation: SimulationParameters = field(default_factory=SimulationParameters)
    safety: SafetyParameters = field(default_factory=SafetyParameters)
    adaptation: AdaptationParameters = field(default_factory=AdaptationParameters)
    faults: FaultParameters = field(default_factory=FaultParameters)
    plant: PlantParameters = field(default_factory=PlantParameters)
    baselines: BaselineParameters = field(default_factory=BaselineParameters)

    def __post_init__(self):
        adaptation, safety = self.adaptation, self.safety
        if adaptation.fallback_swing > 0.0 and \
                not adaptation.fallback_swing < safety.swing_limit:
            raise ConfigError(f'adaptation.fallback_swing = {adaptation.fallback_swing!r} must '
                              f'be below safety.swing_limit = {safety.swing_limit!r} (the '
                              f'soft limit comes before the hard one)')

    @classmethod
    def from_parameters(cls, parameters: Mapping[str, Any]) -> 'CraneConfig':
        """
        Build from dotted ROS parameter names, e.g. ``{'controller.window': 10.0}``.

        Parameters not given keep their defaults; an unknown name is an error.
        """
        grouped: dict[str, dict[str, Any]] = {section: {} for section in SECTIONS}
        for name, value in parameters.items():
            section, _, key = name.partition('.')
            known = SECTIONS.get(section)
            if known is None or key not in {spec.name for spec in fields(known)}:
                raise ConfigError(unknown_name(name, parameter_names()))
            grouped[section][key] = value
        return cls(**{section: SECTIONS[section](**values)
                      for section, values in grouped.items()})

    def to_parameters(self) -> dict:
        """Dotted ROS parameter names to values (tuples become lists)."""
        return {f'{section}.{spec.name}': _ros_value(getattr(getattr(self, section), spec.name))
                for section, kind in SECTIONS.items() for spec in fields(kind)}

    def with_parameters(self, **sections: Mapping[str, Any]) -> 'CraneConfig':
        """Copy with some fields replaced, e.g. simulation={'rate': 1e3}."""
        changes = {}
        for section, values in sections.items():
            if section not in SECTIONS:
                raise ConfigError(f'unknown configuration section {section!r}')
            changes[section] = replace(getattr(self, section), **values)
        return replace(self, **changes)


SECTIONS: dict[str, Any] = {spec.name: spec.type for spec in fields(CraneConfig)}
_SECTION_NAMES = {kind: name for name, kind in SECTIONS.items()}


def parameter_names() -> list:
    """Every dotted parameter name, in declaration order."""
    return [spec.name for spec in parameter_specs()]


def parameter_specs() -> list:
    """Every configuration field as a :class:`ParameterSpec`, in declaration order."""
    return [replace(spec.metadata['spec'], name=f'{section}.{spec.name}',
                    default=_ros_value(spec.default),
                    at_run_time=spec.metadata['spec'].at_run_time or kind.AT_RUN_TIME)
            for section, kind in SECTIONS.items() for spec in fields(kind)]


def _ros_value(value):
    """Return ``value`` as a ROS parameter value: a tuple becomes a list."""
    return list(value) if isinstance(value, tuple) else value


def closed_loop_matrix(gains) -> np.ndarray:
    """A_K = A0 + b0 K^T of (3.18): the integrator chain A0 closed by the gains K."""
    matrix = np.diag(np.ones(3), k=1)
    matrix[3, :] = gains
    return matrix


def _flatten(prefix: str, tree: Mapping[str, Any], out: dict):
    for key, value in tree.items():
        name = f'{prefix}.{key}' if prefix else str(key)
        if isinstance(value, Mapping):
            _flatten(name, value, out)
        else:
            out[name] = value


def parse_params_document(document: Any, source: str = 'configuration') -> dict:
    """
    Flatten a ROS 2 params-file document (``node: ros__parameters: {...}``).

    Every node section (``/**`` or a node name) is merged in file order.
    """
    if not isinstance(document, Mapping) or not document:
        raise ConfigError(f'{source}: expected a ROS 2 params file '
                          f'("/**: ros__parameters: ..."), got {type(document).__name__}')
    parameters: dict[str, Any] = {}
    for node, section in document.items():
        if not isinstance(section, Mapping) or set(section) != {'ros__parameters'}:
            raise ConfigError(f'{source}: section {node!r} must hold exactly one key, '
                              f'"ros__parameters"')
        if not isinstance(section['ros__parameters'], Mapping):
            raise ConfigError(f'{source}: {node}.ros__parameters must be a mapping')
        _flatten('', section['ros__parameters'], parameters)
    return parameters


# YAML 1.1 (PyYAML) reads 1e4 and 2.0e6 as strings; ROS 2's params parser and YAML 1.2 read
# them as numbers. This is the YAML 1.2 float pattern, so a params file means the same here.
_FLOAT_PATTERN = r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
    |[-+]?\.[0-9_]+(?:[eE][-+]?[0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$"""


@functools.lru_cache(maxsize=1)
def params_loader():
    """Return the YAML loader of params files: a SafeLoader that reads 1e4 as a number."""
    import re

    import yaml

    class ParamsLoader(yaml.SafeLoader):
        pass

    ParamsLoader.add_implicit_resolver('tag:yaml.org,2002:float',
                                       re.compile(_FLOAT_PATTERN, re.X),
                                       list('-+0123456789.'))
    # launch_ros writes a list parameter of a launch file as a tuple; rcl reads it as a list
    ParamsLoader.add_constructor('tag:yaml.org,2002:python/tuple',
                                 lambda loader, node: loader.construct_sequence(node))
    return ParamsLoader


def read_yaml(path, what: str = 'configuration'):
    """Read a YAML file with the params-file loader; ConfigError if unreadable or invalid."""
    import yaml

    try:
        with open(path, encoding='utf-8') as stream:
            return yaml.load(stream, Loader=params_loader())  # a SafeLoader subclass
    except OSError as error:
        raise ConfigError(f'cannot read {what} {path}: {error.strerror}') from error
    except UnicodeDecodeError as error:
        raise ConfigError(f'{path}: not a text file ({error.reason})') from error
    except yaml.YAMLError as error:
        raise ConfigError(f'{path}: invalid YAML: {yaml_problem(error)}') from error


def yaml_problem(error) -> str:
    """One line for a YAML error: the problem and where (PyYAML's message spans lines)."""
    mark = getattr(error, 'problem_mark', None)
    problem = getattr(error, 'problem', None) or ' '.join(str(error).split())
    where = f' at line {mark.line + 1}, column {mark.column + 1}' if mark is not None else ''
    return f'{problem}{where}'


def load_config(path=None) -> CraneConfig:
    """Load and validate a params file; ``None`` loads the paper's ``config/paper.yaml``."""
    path = Path(path) if path is not None else default_config_path()
    parameters = parse_params_document(read_yaml(path), str(path))
    try:
        return CraneConfig.from_parameters(parameters)
    except ConfigError as error:
        raise ConfigError(f'{path}: {error}') from None


def load_configs(paths: Sequence) -> CraneConfig:
    """
    Load params files on top of each other, later ones winning (as ROS's --params-file).

    Each file is validated on its own first, so that an error names the file; no file:
    the paper's ``config/paper.yaml``.
    """
    if not paths:
        return load_config()
    parameters: dict = {}
    for path in paths:
        load_config(path)
        parameters.update(parse_params_document(read_yaml(path), str(path)))
    return CraneConfig.from_parameters(parameters)


def parse_assignment(text: str) -> tuple:
    """Parse ``controller.window=40`` (a YAML value: number, list, string), as ``--set``."""
    import yaml

    name, separator, value = text.partition('=')
    if not separator or not name.strip():
        raise ConfigError(f'--set expects NAME=VALUE, got {text!r}')
    return name.strip(), yaml.load(value, Loader=params_loader())  # a SafeLoader subclass


def default_config_path() -> Path:
    """
    Find ``config/paper.yaml``.

    Looked up in the source tree, then in the package's share folder through the ament index
    (a colcon install, once sourced), then under ``sys.prefix/share`` (a pip install).
    """
    candidate = PACKAGE_CONFIG_DIR / 'paper.yaml'
    if candidate.exists():
        return candidate
    return share_directory('crane_adaptive') / 'config' / 'paper.yaml'


def share_directory(package: str) -> Path:
    """Return a package's share folder: the ament index's, else ``sys.prefix/share``'s."""
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory(package))
    except (ImportError, LookupError, OSError, ValueError):  # no index, or not in it
        return Path(sys.prefix) / 'share' / package
