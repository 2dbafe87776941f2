"""
A family of cranes: seeded, reproducible random cranes around a base configuration.

Every claim about identification speed is made on a family of cranes, never on one crane
(docs/identification.md): settings tuned on one scenario overfit. A :class:`CraneFamily` holds the
range of each drawn quantity (:data:`FAMILY_PARAMETERS`): trolley and payload mass, cable length,
the disturbance (4.34) (offset, amplitude, frequency, decay), the square wave (4.35) (amplitude,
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

``model: industrial`` in the block (``config/industrial_family.yaml``) draws instead the
industrial cranes of :data:`INDUSTRIAL_PARAMETERS` (D24): every quantity of a real crane
at once, from one scrambled Halton point per crane (:func:`draw_industrial`), on the
structured plant (``config.plant``): hook and rigging, a heavy rope of
:data:`INDUSTRIAL_CABLE_LINKS` links sized for the load (:func:`rope_mass_per_metre`), a
lagging, rate- and force-limited drive, friction with stick-slip, gusts, the sampling and the
loop delay, and moves planned within the drive's speed and acceleration.
"""

from dataclasses import dataclass, field
import math
from typing import Any, Mapping

import numpy as np

from ..core.config import ConfigError, CraneConfig
from ..core.reference import move_time, ReferenceModel, SetpointGenerator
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

# The industrial family (model: industrial): one dimension of the Halton point per entry, in
# this order (initial_estimate_error takes two). ``target`` is informative here: the drawn
# values are turned into parameters by draw_industrial, which also derives the rest.
INDUSTRIAL_PARAMETERS = (
    FamilyParameter('suspended_load', 'plant.hook_mass + crane.payload_mass',
                    (5000.0, 80000.0), True, True, 'hook and payload [kg]'),
    FamilyParameter('hook_fraction', 'plant.hook_mass', (0.1, 0.4), False, True,
                    'hook mass / payload mass'),
    FamilyParameter('trolley_mass', 'crane.trolley_mass', (5000.0, 30000.0), True, True,
                    'M [kg], rank-correlated with the rated load (TROLLEY_LOAD_CORRELATION)'),
    FamilyParameter('rigging_length', 'plant.rigging_length', (0.5, 3.0), False, True,
                    'rigging from hook to payload [m]'),
    FamilyParameter('rope_length', 'plant.cable_length', (3.0, 30.0), True, True,
                    'rope from trolley to hook [m]; crane.cable_length = rope + rigging'),
    FamilyParameter('rated_load_factor', 'adaptation.rated_load', (1.0, 1.5), False, True,
                    'the rated load is the payload times this'),
    FamilyParameter('rope_falls', 'plant.cable_mass', (2.0, 8.0), False, True,
                    'falls of the reeving, an even number'),
    FamilyParameter('rope_safety_factor', 'plant.cable_mass', (3.55, 7.1), False, True,
                    'Z_p of ISO 4308-1 (mechanism groups M3 to M7): the rope breaks at Z_p '
                    'times its tension under the rated load and the hook'),
    FamilyParameter('drive_time_constant', 'plant.drive_time_constant', (0.05, 0.3), False,
                    True, "the drive's first-order lag [s]"),
    FamilyParameter('drive_ramp_time', 'plant.drive_rate_limit', (0.1, 0.5), False, True,
                    "the drive's rate limit is its force limit over this [s]"),
    FamilyParameter('drive_force_fraction', 'faults.actuator_limit', (0.1, 0.3), False, True,
                    "the drive's force limit (and safety.max_effort) over g times the moving "
                    'mass (trolley, rope, hook, payload)'),
    FamilyParameter('sample_period', 'simulation.rate', (0.01, 0.1), True, True,
                    'the loop period [s], rounded to a whole ms; simulation.rate is its '
                    'inverse'),
    FamilyParameter('loop_delay', 'faults.input_delay', (0.0, 0.15), False, False,
                    'dead time [s], rounded to a whole number of periods within the range'),
    FamilyParameter('coulomb_friction', 'plant.coulomb_friction', (0.005, 0.03), True, True,
                    "Coulomb friction over the moving mass's weight"),
    FamilyParameter('static_to_coulomb', 'plant.static_friction', (1.0, 1.5), False, True,
                    'static / Coulomb friction, the static kept within coulomb_friction'),
    FamilyParameter('wind_mean', 'plant.wind_mean', (-0.01, 0.01), False, False,
                    'mean wind force over the weight of hook and payload'),
    FamilyParameter('wind_gust_std', 'plant.wind_gust_std', (0.0, 0.01), False, False,
                    'std of the gusts over the weight of hook and payload'),
    FamilyParameter('wind_gust_time_constant', 'plant.wind_gust_time_constant', (1.0, 5.0),
                    False, True, 'correlation time of the gusts [s]'),
    FamilyParameter('trolley_speed', 'reference.rate_limit', (0.5, 3.5), False, True,
                    'top speed of the moves [m/s]'),
    FamilyParameter('acceleration_fraction', 'reference.acceleration_limit', (0.3, 0.7),
                    False, True, "the moves' acceleration over what the drive's force leaves "
                    'beyond the static friction, (F_max - F_s) / moving mass'),
    FamilyParameter('move_length', 'reference.amplitude', (10.0, 30.0), False, True,
                    'length of the moves [m] (the square wave of amplitude half of it)'),
    FamilyParameter('hold_time', 'reference.period', (15.0, 40.0), False, True,
                    'hold after each move [s]; the period is twice the move and the hold'),
    FamilyParameter('initial_estimate_error', '', (-0.5, 0.5), False, False,
                    'theta_hat(t0) = theta (1 + e), e drawn for M and m independently'),
    FamilyParameter('datasheet_error', 'adaptation.datasheet_trolley_mass', (-0.05, 0.05),
                    False, False, "the data sheet's trolley mass is M (1 + e)"),
)
INDUSTRIAL_NAMES = tuple(parameter.name for parameter in INDUSTRIAL_PARAMETERS)
MODELS = {'paper': FAMILY_PARAMETERS, 'industrial': INDUSTRIAL_PARAMETERS}
INDUSTRIAL_CABLE_LINKS = 19  # HoistingToolbox's heavy rope
# Steel wire rope 6x36 class with a steel core (IWRC), EN 12385-4 / ISO 2408 factors:
# the nominal length mass is W d^2 (W = 0.409 kg per 100 m and mm^2 of the nominal diameter d)
# and the minimum breaking force F_min = K d^2 R_r (K = 0.356, R_r the wire grade).
ROPE_MASS_FACTOR = 0.00409  # W [kg / (m mm^2)]
ROPE_BREAKING_FACTOR = 0.356  # K
ROPE_GRADE = 1960.0  # R_r [N / mm^2]
# the Gaussian-copula correlation of the trolley mass with the rated load (a crane built for a
# heavier load has a heavier trolley): the marginals stay the ranges' log-uniform ones
TROLLEY_LOAD_CORRELATION = 0.6
ASSUMPTION2_LIMIT = 0.05  # "<< 1": the paper's own crane stays near 1e-3
MIN_HOLD = 10.0  # s of square-wave hold after the ramp, to measure the settled hold error
REJECTION_DRAWS = 20  # at most this many draws per crane asked for


@dataclass(frozen=True)
class CraneFamily:
    """
    The ranges of the drawn quantities (name -> (low, high)) and the rejection limits.

    ``model`` says which quantities (:data:`MODELS`): 'paper' (:data:`FAMILY_PARAMETERS`,
    drawn independently) or 'industrial' (:data:`INDUSTRIAL_PARAMETERS`, drawn together).
    """

    ranges: Mapping[str, tuple] = field(default_factory=dict)  # missing: the defaults
    assumption2_limit: float = ASSUMPTION2_LIMIT
    min_hold: float = MIN_HOLD
    model: str = 'paper'

    def __post_init__(self):
        if self.model not in MODELS:
            raise ConfigError(f'family.model = {self.model!r} is not allowed: use one of '
                              f'{list(MODELS)}')
        known = {parameter.name: parameter for parameter in MODELS[self.model]}
        unknown = set(self.ranges) - set(known)
        if unknown:
            raise ConfigError(f'unknown family parameter(s) {sorted(unknown)} of model '
                              f'{self.model}; known: {", ".join(known)}')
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

    @property
    def draws_rate(self) -> bool:
        """Tell whether each crane has its own simulation.rate (the industrial family's)."""
        return self.model == 'industrial'

    @property
    def parameters(self) -> tuple:
        """Return the drawn quantities of the model (:data:`MODELS`)."""
        return MODELS[self.model]

    def to_mapping(self) -> dict:
        """Return the family block: every range as [low, high] and the limits."""
        model = {} if self.model == 'paper' else {'model': self.model}
        return {**model, **{parameter.name: list(self.ranges[parameter.name])
                            for parameter in self.parameters},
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
    model = values.pop('model', 'paper')
    limits = {}
    for name, default in (('assumption2_limit', ASSUMPTION2_LIMIT), ('min_hold', MIN_HOLD)):
        limit = values.pop(name, default)
        if isinstance(limit, bool) or not isinstance(limit, (int, float)):
            raise ConfigError(f'family.{name} must be a number, got {limit!r}')
        limits[name] = float(limit)
    return CraneFamily(ranges=values, model=model, **limits)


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
    if family.model == 'industrial':
        return draw_industrial(family, seed, index)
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


def rope_mass_per_metre(tension: float, falls: int, safety_factor: float) -> float:
    """
    Return the hoist rope's mass per metre of hoisting height [kg/m] (the ``falls`` together).

    Each fall carries ``tension`` / ``falls`` [N]; the rope is the thinnest 6x36 IWRC rope that
    breaks at ``safety_factor`` times that, d^2 = Z_p S / (K R_r) [mm^2], whose own mass is
    W d^2 per metre (ROPE_MASS_FACTOR, ROPE_BREAKING_FACTOR, ROPE_GRADE; D24).
    """
    area = safety_factor * (tension / falls) / (ROPE_BREAKING_FACTOR * ROPE_GRADE)
    return ROPE_MASS_FACTOR * area * falls


def even_falls(bounds: tuple, unit: float) -> int:
    """Return the even number of falls within ``bounds`` that ``unit`` in [0, 1) picks."""
    evens = list(range(2 * math.ceil(bounds[0] / 2.0), int(bounds[1]) + 1, 2))
    if not evens:
        raise ConfigError(f'family.rope_falls = {list(bounds)} holds no even number')
    return evens[min(len(evens) - 1, int(unit * len(evens)))]


def _from_unit(parameter: FamilyParameter, low: float, high: float, unit: float) -> float:
    """Map ``unit`` in [0, 1) to the range: uniformly, or log-uniformly."""
    if parameter.log:
        return math.exp(math.log(low) + unit * (math.log(high) - math.log(low)))
    return low + unit * (high - low)


def industrial_point(seed: int, index: int) -> np.ndarray:
    """Return point ``index`` of family seed ``seed``'s scrambled Halton sequence in [0, 1)^d."""
    from scipy.stats import qmc

    sampler = qmc.Halton(len(INDUSTRIAL_PARAMETERS) + 1, scramble=True,
                         rng=np.random.default_rng([int(seed), 29]))
    if index:
        sampler.fast_forward(int(index))
    return sampler.random(1)[0]


def draw_industrial(family: CraneFamily, seed: int, index: int) -> dict:
    """
    Draw industrial crane ``index`` of seed ``seed`` (D24): dotted parameter names -> values.

    All quantities from one point of a scrambled Halton sequence (so the family covers their
    joint range evenly), each mapped to its range; the rest follows from them: the payload
    and the hook from the suspended load and the hook fraction; the trolley mass correlated
    with the rated load through a Gaussian copula; the rope's mass from its diameter, sized
    for the rated load and the hook with the safety factor, and the reeving; the drive's
    force limit from the moving mass, its rate limit from the ramp time; the friction from the
    weight; the moves within the drive's speed and acceleration, the period from the move's
    time and the hold. The wind's seed comes from numpy.random.default_rng([seed, index]).
    """
    from scipy.special import ndtr, ndtri

    ranges = family.ranges
    point = iter(industrial_point(seed, index))
    drawn: dict[str, Any] = {}
    units: dict[str, list] = {}
    for parameter in INDUSTRIAL_PARAMETERS:
        count = 2 if parameter.name == 'initial_estimate_error' else 1
        unit = [float(next(point)) for _ in range(count)]
        if parameter.name == 'trolley_mass':  # the copula: correlated with the load's unit
            rho = TROLLEY_LOAD_CORRELATION
            unit = [float(ndtr(rho * ndtri(units['suspended_load'][0])
                               + math.sqrt(1.0 - rho * rho) * ndtri(unit[0])))]
        low, high = ranges[parameter.name]
        values = [_from_unit(parameter, low, high, value) for value in unit]
        drawn[parameter.name] = values if count == 2 else values[0]
        units[parameter.name] = unit
    gravity = 9.81
    payload = drawn['suspended_load'] / (1.0 + drawn['hook_fraction'])
    hook = drawn['suspended_load'] - payload
    rated = payload * drawn['rated_load_factor']
    falls = even_falls(ranges['rope_falls'], units['rope_falls'][0])
    per_metre = rope_mass_per_metre((rated + hook) * gravity, falls,
                                    drawn['rope_safety_factor'])
    rope = drawn['rope_length']
    cable_mass = per_metre * rope
    trolley = drawn['trolley_mass']
    moving = trolley + cable_mass + drawn['suspended_load']
    force = drawn['drive_force_fraction'] * gravity * moving
    period = round(drawn['sample_period'], 3)  # a whole ms, within the range
    period = min(max(period, ranges['sample_period'][0]), ranges['sample_period'][1])
    delay_high = ranges['loop_delay'][1]
    periods = math.floor(drawn['loop_delay'] / period + 0.5)
    while periods > 0 and periods * period > delay_high + 1e-12:
        periods -= 1
    coulomb = drawn['coulomb_friction']
    static = min(coulomb * drawn['static_to_coulomb'], ranges['coulomb_friction'][1])
    weight = moving * gravity
    hanging = drawn['suspended_load'] * gravity
    speed = drawn['trolley_speed']
    acceleration = drawn['acceleration_fraction'] * (force - static * weight) / moving
    move = drawn['move_length']
    mass_error, payload_error = drawn['initial_estimate_error']
    wind_seed = int(np.random.default_rng([int(seed), int(index)]).integers(2 ** 31))
    return {
        'crane.trolley_mass': trolley, 'crane.payload_mass': payload,
        'crane.cable_length': rope + drawn['rigging_length'],
        'plant.cable_length': rope, 'plant.cable_mass': cable_mass,
        'plant.cable_links': INDUSTRIAL_CABLE_LINKS, 'plant.hook_mass': hook,
        'plant.rigging_length': drawn['rigging_length'],
        'plant.drive_time_constant': drawn['drive_time_constant'],
        'plant.drive_rate_limit': force / drawn['drive_ramp_time'],
        'faults.actuator_limit': force, 'safety.max_effort': force,
        'simulation.rate': 1.0 / period, 'faults.input_delay': periods * period,
        'plant.coulomb_friction': coulomb * weight, 'plant.static_friction': static * weight,
        'plant.wind_mean': drawn['wind_mean'] * hanging,
        'plant.wind_gust_std': drawn['wind_gust_std'] * hanging,
        'plant.wind_gust_time_constant': drawn['wind_gust_time_constant'],
        'plant.wind_seed': wind_seed,
        'disturbance.amplitude': 0.0, 'disturbance.offset': 0.0,
        'reference.rate_limit': speed, 'reference.acceleration_limit': acceleration,
        'reference.amplitude': 0.5 * move,
        'reference.period': 2.0 * (move_time(move, speed, acceleration)
                                   + drawn['hold_time']),
        'controller.initial_estimate': [trolley * (1.0 + mass_error),
                                        payload * (1.0 + payload_error)],
        'adaptation.datasheet_trolley_mass': trolley * (1.0 + drawn['datasheet_error']),
        'adaptation.rated_load': rated,
    }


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
        hold = 0.5 * reference.period - move_time(2.0 * abs(reference.amplitude),
                                                  reference.rate_limit,
                                                  reference.acceleration_limit,
                                                  reference.jerk_limit)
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


def family_documentation(model: str = 'paper') -> str:
    """Return a Markdown table of the family parameters and their default ranges."""
    rows = ['| parameter | sets | default range | meaning |', '|---|---|---|---|']
    for parameter in MODELS[model]:
        low, high = parameter.default
        target = f'`{parameter.target}`' if parameter.target else \
            '`controller.initial_estimate`'
        rows.append(f'| `{parameter.name}` | {target} | [{low:g}, {high:g}] | '
                    f'{parameter.doc}{", log-uniform" if parameter.log else ""} |')
    return '\n'.join(rows)
