"""
A family of cranes: seeded, reproducible random cranes around a base configuration.

Every claim about identification speed is made on a family of cranes, never on one crane
(issue 11): settings tuned on one scenario overfit. A :class:`CraneFamily` holds the range of
each drawn quantity (:data:`FAMILY_PARAMETERS`): trolley and payload mass, cable length, the
disturbance (4.34) (offset, amplitude, frequency, decay), the square wave (4.35) (amplitude,
period) and the relative error of the initial estimate theta_hat(t0). Crane ``i`` of family
seed ``s`` is drawn from its own generator, ``numpy.random.default_rng([s, i])``, so the same
seed gives the same cranes whatever the number of cranes asked for or the number of workers
that run them.

A drawn crane that violates the paper's assumptions is *rejected* with the reason and not run
(:func:`assumption_violations`):

- its configuration is invalid (:class:`ConfigError`, e.g. a nonpositive mass);
- Assumption 1 (|q2| < pi/2, here with the controller's margin ``safety.swing_limit``) and
  Assumption 2 (l q2'^2 / (g cos q2) << 1, here <= ``assumption2_limit``) along the reference
  model (3.18) the controller makes the crane follow, for the first two square-wave periods
  (the initial step and both polarities of the full swings);
- Assumption 3 (tau_d' in L_p for p < inf): a disturbance sinusoid that does not decay;
- the true theta = [M, m] and theta_hat(t0) inside the projection bounds
  ``safety.theta_min``/``theta_max`` (the estimator clips theta_hat to them); with
  ``adaptation.projection`` datasheet, the true theta inside the data sheet's box (theta_hat(t0)
  is projected onto it). The data sheet is drawn too: its trolley mass within a few % of M,
  its rated load above m;
- not an assumption, a measurement: a square-wave hold (after the ramp) shorter than
  ``min_hold`` s leaves no settled hold error to compare with the oracle's.

The ranges come from :data:`DEFAULT_FAMILY` or a YAML file with a top-level ``family`` block
(``config/family.yaml``, :func:`load_family`), each entry ``[low, high]`` (uniform, or
log-uniform for the entries marked so).
"""

from dataclasses import dataclass, field
import math
from typing import Any, Mapping

import numpy as np

from ..core.config import ConfigError, CraneConfig
from ..core.reference import ReferenceModel, SetpointGenerator
from ..core.transforms import state_to_xi, xi_to_state


@dataclass(frozen=True)
class FamilyParameter:
    """One drawn quantity: its dotted configuration name, default range and distribution."""

    name: str  # the key in the family block
    target: str  # dotted configuration parameter it sets ('' for the estimate errors)
    default: tuple  # (low, high)
    log: bool  # log-uniform (True) or uniform
    positive: bool  # the range must be > 0
    doc: str  # meaning [unit]; family_documentation adds ', log-uniform' where it is
    # relative to another drawn quantity: target = that quantity x (offset + the drawn value)
    relative_to: str = ''
    offset: float = 0.0


FAMILY_PARAMETERS = (
    FamilyParameter('trolley_mass', 'crane.trolley_mass', (2000.0, 10000.0), True, True, 'M [kg]'),
    FamilyParameter('payload_mass', 'crane.payload_mass', (200.0, 3000.0), True, True, 'm [kg]'),
    FamilyParameter('cable_length', 'crane.cable_length', (0.5, 5.0), True, True, 'l [m]'),
    FamilyParameter('disturbance_offset', 'disturbance.offset', (-1000.0, 1000.0), False,
                    False, 'constant part of tau_d [N]'),
    FamilyParameter('disturbance_amplitude', 'disturbance.amplitude', (0.0, 2000.0), False,
                    False, 'A of the decaying sinusoid of tau_d [N]'),
    FamilyParameter('disturbance_frequency', 'disturbance.frequency', (0.02, 0.5), True, True,
                    'f [Hz]'),
    FamilyParameter('disturbance_decay_rate', 'disturbance.decay_rate', (0.0005, 0.005), True,
                    True, 'a [1/s]'),
    FamilyParameter('reference_amplitude', 'reference.amplitude', (2.0, 12.0), False, True,
                    'square-wave amplitude [m]'),
    FamilyParameter('reference_period', 'reference.period', (30.0, 120.0), False, True,
                    'square-wave period [s]'),
    FamilyParameter('initial_estimate_error', '', (-0.9, 1.0), False, False,
                    'theta_hat(t0) = theta (1 + e), e drawn for M and m independently'),
    # The crane's data sheet, for adaptation.projection = datasheet (D16); drawn last, so the
    # cranes above are the same as before they were added.
    FamilyParameter('datasheet_error', 'adaptation.datasheet_trolley_mass', (-0.05, 0.05),
                    False, False, "the data sheet's trolley mass is M (1 + e)",
                    'crane.trolley_mass', 1.0),
    FamilyParameter('rated_load_factor', 'adaptation.rated_load', (1.0, 2.0), False, True,
                    'the rated load is m times this', 'crane.payload_mass'),
)
FAMILY_NAMES = tuple(parameter.name for parameter in FAMILY_PARAMETERS)
ASSUMPTION2_LIMIT = 0.05  # "<< 1": the paper's own crane stays near 1e-3
MIN_HOLD = 10.0  # s of square-wave hold after the ramp, to measure the settled hold error
REJECTION_DRAWS = 20  # at most this many draws per crane asked for


@dataclass(frozen=True)
class CraneFamily:
    """The ranges of the drawn quantities (name -> (low, high)) and the rejection limits."""

    ranges: Mapping[str, tuple] = field(default_factory=lambda: {
        parameter.name: parameter.default for parameter in FAMILY_PARAMETERS})
    assumption2_limit: float = ASSUMPTION2_LIMIT
    min_hold: float = MIN_HOLD

    def __post_init__(self):
        known = {parameter.name: parameter for parameter in FAMILY_PARAMETERS}
        unknown = set(self.ranges) - set(known)
        if unknown:
            raise ConfigError(f'unknown family parameter(s) {sorted(unknown)}; known: '
                              f'{", ".join(FAMILY_NAMES)}')
        ranges = {}
        for name, parameter in known.items():
            value = self.ranges.get(name, parameter.default)
            if isinstance(value, (str, bytes)) or not hasattr(value, '__len__') \
                    or len(value) != 2:
                raise ConfigError(f'family.{name} must be [low, high], got {value!r}')
            low, high = (float(item) for item in value)
            if not (math.isfinite(low) and math.isfinite(high) and low <= high):
                raise ConfigError(f'family.{name} = [{low!r}, {high!r}] must be finite with '
                                  f'low <= high')
            if (parameter.positive or parameter.log) and not low > 0.0:
                raise ConfigError(f'family.{name} = [{low!r}, {high!r}] must be positive')
            ranges[name] = (low, high)
        object.__setattr__(self, 'ranges', ranges)
        if not (self.assumption2_limit > 0.0 and math.isfinite(self.assumption2_limit)):
            raise ConfigError(f'family.assumption2_limit = {self.assumption2_limit!r} must be '
                              f'positive and finite')
        if not (self.min_hold >= 0.0 and math.isfinite(self.min_hold)):
            raise ConfigError(f'family.min_hold = {self.min_hold!r} must be >= 0 and finite')

    def to_mapping(self) -> dict:
        """Return the family block: every range as [low, high] and the limits."""
        return {**{name: list(self.ranges[name]) for name in FAMILY_NAMES},
                'assumption2_limit': self.assumption2_limit, 'min_hold': self.min_hold}


DEFAULT_FAMILY = CraneFamily()


def load_family(path=None) -> CraneFamily:
    """Load a YAML file's ``family`` block (missing ranges: defaults); None: DEFAULT_FAMILY."""
    if path is None:
        return DEFAULT_FAMILY
    from ..core.config import read_yaml

    document = read_yaml(path, 'family')
    if not isinstance(document, Mapping) or set(document) != {'family'}:
        raise ConfigError(f'{path}: expected a file with one top-level key, "family"')
    block = document['family']
    if not isinstance(block, Mapping):
        raise ConfigError(f'the family block must be a mapping, got {type(block).__name__}')
    values = dict(block)
    limits = {}
    for name, default in (('assumption2_limit', ASSUMPTION2_LIMIT), ('min_hold', MIN_HOLD)):
        limit = values.pop(name, default)
        if isinstance(limit, bool) or not isinstance(limit, (int, float)):
            raise ConfigError(f'family.{name} must be a number, got {limit!r}')
        limits[name] = float(limit)
    return CraneFamily(ranges=values, **limits)


@dataclass(frozen=True)
class FamilyMember:
    """Crane ``index`` of family seed ``seed``: what was drawn, its configuration or why not."""

    index: int
    seed: int
    changes: Mapping[str, Any]  # dotted configuration names -> drawn values
    config: CraneConfig | None  # None when rejected
    rejection: str | None = None  # why the crane is not run

    @property
    def accepted(self) -> bool:
        return self.rejection is None

    def config_for(self, base: CraneConfig) -> CraneConfig:
        """Return this crane on top of ``base`` (other settings, e.g. tuned estimator values)."""
        return CraneConfig.from_parameters({**base.to_parameters(), **self.changes})


def draw_changes(family: CraneFamily, seed: int, index: int) -> dict:
    """Draw crane ``index`` of family seed ``seed``: dotted parameter names -> values."""
    generator = np.random.default_rng([int(seed), int(index)])
    drawn = {}
    for parameter in FAMILY_PARAMETERS:
        low, high = family.ranges[parameter.name]
        count = 2 if parameter.name == 'initial_estimate_error' else 1
        if parameter.log:
            values = np.exp(generator.uniform(math.log(low), math.log(high), count))
        else:
            values = generator.uniform(low, high, count)
        drawn[parameter.name] = [float(value) for value in values]
    changes: dict[str, Any] = {parameter.target: drawn[parameter.name][0]
                               for parameter in FAMILY_PARAMETERS
                               if parameter.target and not parameter.relative_to}
    for parameter in FAMILY_PARAMETERS:
        if parameter.relative_to:
            changes[parameter.target] = changes[parameter.relative_to] * (
                parameter.offset + drawn[parameter.name][0])
    mass_error, payload_error = drawn['initial_estimate_error']
    changes['controller.initial_estimate'] = [
        changes['crane.trolley_mass'] * (1.0 + mass_error),
        changes['crane.payload_mass'] * (1.0 + payload_error)]
    return changes


def reference_model_extremes(config: CraneConfig, periods: float = 2.0) -> tuple:
    """
    Run the reference model (3.18) on the set-point; return (max |x3|, max Assumption 2 term).

    The Assumption 2 term is l x4^2 / (g cos x3) of (3.15), along x_ref = T^-1(S^-1(xi_ref)),
    over the first ``periods`` square-wave periods (or the run, if shorter).
    """
    crane, reference = config.crane, config.reference
    rate = config.simulation.rate
    length = min(config.simulation.duration, periods * reference.period)
    steps = int(round(length * rate))
    dt = 1.0 / rate
    x0 = config.simulation.initial_state
    model = ReferenceModel(config.controller.gains, crane.cable_length, crane.gravity)
    model.reset(state_to_xi((x0[0], x0[1], x0[2], x0[3]), crane.cable_length, crane.gravity))
    setpoint = SetpointGenerator(reference, config.controller.initial_time, x0[0])
    swing, term = abs(x0[2]), 0.0
    x1d = setpoint.value
    for _ in range(steps):
        model.advance(x1d, dt)
        x1d = setpoint.advance(dt)
        _, _, x3, x4 = xi_to_state(model.state, crane.cable_length, crane.gravity)
        swing = max(swing, abs(x3))
        if abs(x3) < 0.5 * math.pi:
            term = max(term, crane.cable_length * x4 * x4 / (crane.gravity * math.cos(x3)))
        else:
            term = math.inf
    return swing, term


def assumption_violations(config: CraneConfig, assumption2_limit: float = ASSUMPTION2_LIMIT,
                          min_hold: float = 0.0) -> list:
    """
    Return why ``config`` violates the paper's assumptions (an empty list: it does not).

    Also refused: a square wave whose hold, after the ramp at ``reference.rate_limit``, is
    shorter than ``min_hold`` s (no settled hold error to measure).
    """
    reasons = []
    reference = config.reference
    if reference.profile == 'square_wave':
        hold = 0.5 * reference.period - 2.0 * abs(reference.amplitude) / reference.rate_limit
        if hold < min_hold:
            reasons.append(f'the square wave holds {hold:.1f} s after its ramp, less than '
                           f'family.min_hold = {min_hold:g} s')
    disturbance = config.disturbance
    if disturbance.amplitude != 0.0 and disturbance.frequency > 0.0 \
            and disturbance.decay_rate == 0.0:
        reasons.append('Assumption 3: the disturbance sinusoid does not decay '
                       '(disturbance.decay_rate = 0), so its derivative is not in L_p')
    safety = config.safety
    lower, upper = config.adaptation.bounds(safety)
    source = 'safety.theta_min/theta_max'
    checked = [('true theta', config.crane.theta)]
    if config.adaptation.projection == 'box':
        checked.append(('theta_hat(t0)', config.controller.initial_estimate))
    else:  # theta_hat(t0) is projected onto the data sheet's box
        source = "adaptation: the data sheet's box"
    for label, theta in checked:
        for index, name in enumerate(('M', 'm')):
            if not lower[index] <= theta[index] <= upper[index]:
                reasons.append(f'{label}: {name} = {theta[index]:.6g} kg is outside the '
                               f'projection bounds [{lower[index]:g}, {upper[index]:g}] '
                               f'({source})')
    swing, term = reference_model_extremes(config)
    if not swing < safety.swing_limit:
        reasons.append(f'Assumption 1: the reference model swings to |x3| = '
                       f'{math.degrees(swing):.1f} deg, beyond safety.swing_limit = '
                       f'{math.degrees(safety.swing_limit):.1f} deg')
    if not term <= assumption2_limit:
        reasons.append(f'Assumption 2: l x4^2 / (g cos x3) reaches {term:.3g} along the '
                       f'reference model, above the limit {assumption2_limit:g} ("<< 1")')
    return reasons


def family_member(family: CraneFamily, base: CraneConfig, seed: int,
                  index: int) -> FamilyMember:
    """Draw crane ``index`` of seed ``seed`` on top of ``base``; check it (rejected or not)."""
    changes = draw_changes(family, seed, index)
    try:
        config = CraneConfig.from_parameters({**base.to_parameters(), **changes})
    except ConfigError as error:
        return FamilyMember(index, seed, changes, None, f'invalid configuration: {error}')
    reasons = assumption_violations(config, family.assumption2_limit, family.min_hold)
    if reasons:
        return FamilyMember(index, seed, changes, None, '; '.join(reasons))
    return FamilyMember(index, seed, changes, config)


def generate_family(family: CraneFamily, base: CraneConfig, seed: int, count: int) -> tuple:
    """
    Draw cranes 0, 1, 2, ... of seed ``seed`` until ``count`` are accepted.

    Return (accepted, rejected), two lists of :class:`FamilyMember`. The first ``k`` accepted
    cranes are the same whatever ``count`` >= ``k``. Raises ConfigError when fewer than
    ``count`` are accepted within ``REJECTION_DRAWS * count`` draws (ranges too wide).
    """
    if count < 0:
        raise ValueError(f'count {count!r} must be >= 0')
    accepted: list[FamilyMember] = []
    rejected: list[FamilyMember] = []
    index = 0
    while len(accepted) < count:
        if index >= REJECTION_DRAWS * count:
            raise ConfigError(f'only {len(accepted)} of {index} drawn cranes satisfy the '
                              f'assumptions (wanted {count}); narrow the family ranges. '
                              f'First rejection: {rejected[0].rejection}')
        member = family_member(family, base, seed, index)
        (accepted if member.accepted else rejected).append(member)
        index += 1
    return accepted, rejected


def family_documentation() -> str:
    """Return a Markdown table of the family parameters and their default ranges."""
    rows = ['| parameter | sets | default range | meaning |', '|---|---|---|---|']
    for parameter in FAMILY_PARAMETERS:
        low, high = parameter.default
        target = f'`{parameter.target}`' if parameter.target else \
            '`controller.initial_estimate`'
        rows.append(f'| `{parameter.name}` | {target} | [{low:g}, {high:g}] | '
                    f'{parameter.doc}{", log-uniform" if parameter.log else ""} |')
    return '\n'.join(rows)
