"""
Combined margins: the departures from (2.1) drawn together, on the industrial family (D24).

The margins sweep (:mod:`.margins`) moves one departure at a time; a real crane has them all
at once. Here every run takes a point of a scrambled Sobol design (``scipy.stats.qmc``) over
the :data:`DEPARTURES` (the drive lag, the rope-length error, the hook, the rigging, the
cable's mass, Coulomb friction, wind, an initial sway, the loop's delay and its sampling),
each mapped to its range, and puts it on a crane of the industrial family (D24): each
departure *replaces* the drawn part it sets (the drive lag, the hook, the friction, ...), the
rest of the crane (its masses, rope, drive force, moves, theta_hat(t0)) stays as drawn. Every
law runs every point on every crane; the same points on every crane (relative to it, as the
sweep's axes are), so that a crane's runs differ only by the departures.

The design is seeded (``numpy.random.default_rng([seed, 6])`` scrambles it); with a power of
two of points each departure's range is covered evenly, one point in each of its ``points``
equal slices (the Sobol net property). Per law the report gives the distribution over all its
runs (median, 90th percentile and max of the payload's max swing, the residual swing and the
settled position error, over the runs that did not diverge), the fraction of runs that
diverged, that the runaway detector stopped and that the law holds (as in the sweep), and the
worst case: the run of the largest payload swing (a diverged run counts as the worst), with
its crane and departures.
"""

from dataclasses import dataclass, field
import math
import time
from typing import Callable, Mapping, Sequence
import warnings

import numpy as np

from .evaluate import distribution, json_safe, write_json
from .family import CraneFamily, generate_family
from .margins import (
    _gravity_load, CABLE_LINKS, CellTask, GUST_TO_MEAN, LAWS, run_cell, STATIC_TO_COULOMB,
    SWEEP_PLANT_STEP, SWING_MARGIN, WIND_SEED)
from ..core.config import CraneConfig

DESIGN_STREAM = 6  # the design's generator is default_rng([seed, DESIGN_STREAM]) (item 6)
METRICS = (('max_swing_deg', 'max swing [deg]', 3),
           ('residual_swing_deg', 'residual swing [deg]', 2),
           ('settled_hold_error', 'settled position error [m]', 2))
SECTION = '## Departures drawn together'


def _rope(config: CraneConfig) -> float:
    """Return the plant's rope from trolley to hook as drawn (plant.cable_length or l)."""
    return config.plant.cable_length or config.crane.cable_length


def _whole_periods(delay: float, period: float) -> float:
    """Return ``delay`` rounded to a whole number of loop periods (faults.input_delay's rule)."""
    return math.floor(delay / period + 0.5) * period


@dataclass(frozen=True)
class Departure:
    """One coordinate of the design: its range and the parameters that put a value on a crane."""

    name: str
    label: str
    unit: str
    low: float
    high: float
    apply: Callable[[float, CraneConfig, Mapping], dict]  # value, crane, point -> overrides
    log: bool = False  # log-uniform over [low, high]
    description: str = ''

    def value(self, unit: float) -> float:
        """Map ``unit`` in [0, 1) to the range (uniformly, or log-uniformly)."""
        if self.log:
            return math.exp(math.log(self.low) + unit * (math.log(self.high) - math.log(self.low)))
        return self.low + unit * (self.high - self.low)


def _sample_period(point: Mapping) -> float:
    """Return the point's loop period, a whole ms (as the industrial family's)."""
    return round(point['sample_period'], 3)


DEPARTURES: tuple = (
    Departure('drive_lag', 'drive time constant', 's', 0.0, 0.5,
              lambda value, config, point: {'plant.drive_time_constant': value},
              description='the first-order lag of the drive'),
    Departure('rope_length', 'rope-length error', '%', -20.0, 20.0,
              lambda value, config, point: {
                  'plant.cable_length': _rope(config) * (1.0 + value / 100.0)},
              description="the plant's rope against the drawn one (the controller's l stays)"),
    Departure('hook_mass', 'hook mass / payload mass', '', 0.1, 1.0,
              lambda value, config, point: {
                  'plant.hook_mass': value * config.crane.payload_mass},
              description="the hook at the rope's end"),
    Departure('rigging_length', 'rigging length / l', '', 0.0, 0.5,
              lambda value, config, point: {
                  'plant.rigging_length': value * config.crane.cable_length},
              description='the payload that far below the hook (0: lumped with it)'),
    Departure('cable_mass', 'cable mass / payload mass', '', 0.0, 0.25,
              lambda value, config, point: {
                  'plant.cable_mass': value * config.crane.payload_mass,
                  'plant.cable_links': CABLE_LINKS},
              description=f'a heavy rope of {CABLE_LINKS} links'),
    Departure('coulomb_friction', 'Coulomb friction / (M + m) g', '', 0.0, 0.05,
              lambda value, config, point: {
                  'plant.coulomb_friction': value * _gravity_load(config),
                  'plant.static_friction': STATIC_TO_COULOMB * value * _gravity_load(config)},
              description=f'on the trolley, static {STATIC_TO_COULOMB:g} x Coulomb'),
    Departure('wind', 'mean wind force / m g', '', 0.0, 0.05,
              lambda value, config, point: {
                  'plant.wind_mean': value * config.crane.payload_mass * config.crane.gravity,
                  'plant.wind_gust_std': GUST_TO_MEAN * value * config.crane.payload_mass
                  * config.crane.gravity,
                  'plant.wind_seed': config.plant.wind_seed or WIND_SEED},
              description=f'on the payload, gusts of {GUST_TO_MEAN:g} x the mean (std)'),
    Departure('initial_sway', 'initial sway', 'deg', 0.0, 20.0,
              lambda value, config, point: {'simulation.initial_state': [
                  config.simulation.initial_state[0], config.simulation.initial_state[1],
                  math.radians(value), config.simulation.initial_state[3]]},
              description='the load released at rest at this angle'),
    Departure('sample_period', 'loop period', 's', 0.01, 0.1,
              lambda value, config, point: {'simulation.rate': 1.0 / _sample_period(point)},
              log=True, description='a whole ms; simulation.rate is its inverse'),
    Departure('loop_delay', 'loop delay', 's', 0.0, 0.15,
              lambda value, config, point: {
                  'faults.input_delay': _whole_periods(value, _sample_period(point))},
              description='dead time, put on the crane rounded to whole loop periods'),
)
DEPARTURE_NAMES = tuple(departure.name for departure in DEPARTURES)


def draw_design(points: int, seed: int, departures: Sequence[Departure] = DEPARTURES) -> list:
    """
    Return ``points`` design points, {departure name: value}, of the seed's Sobol sequence.

    Scrambled by ``numpy.random.default_rng([seed, DESIGN_STREAM])``: the same seed, the same
    points; the first ``k`` points are the same whatever ``points`` >= ``k``.
    """
    from scipy.stats import qmc

    if points < 1:
        raise ValueError(f'points {points!r} must be >= 1')
    sampler = qmc.Sobol(len(departures), scramble=True,
                        rng=np.random.default_rng([int(seed), DESIGN_STREAM]))
    with warnings.catch_warnings():  # balance needs a power of two: said in the report
        warnings.simplefilter('ignore', UserWarning)
        units = sampler.random(points)
    return [{departure.name: departure.value(float(unit))
             for departure, unit in zip(departures, row)} for row in units]


def point_overrides(point: Mapping, config: CraneConfig,
                    departures: Sequence[Departure] = DEPARTURES) -> dict:
    """Return the dotted parameters that put design ``point`` on ``config``."""
    overrides: dict = {}
    for departure in departures:
        overrides.update(departure.apply(point[departure.name], config, point))
    return overrides


@dataclass
class Combined:
    """The runs of a combined design: per crane and (point, law), :func:`run_cell`'s figures."""

    duration: float
    laws: tuple
    departures: tuple
    seed: int  # the design's
    family_seed: int
    points: list  # of {departure name: value}
    cranes: list = field(default_factory=list)  # {'name', 'changes', 'runs': {(point, law)}}
    wall_time: float = 0.0
    backend: str = 'serial'

    def runs(self, law: str) -> list:
        """Return (crane name, point index, result) of every run of ``law``."""
        return [(crane['name'], point, result) for crane in self.cranes
                for (point, kind), result in crane['runs'].items() if kind == law]

    def statistics(self, law: str) -> dict:
        """Return the distribution of each :data:`METRICS` over ``law``'s runs, the fractions."""
        results = [result for _, _, result in self.runs(law)]
        count = len(results)
        found = {'runs': count}
        for outcome in ('diverged', 'stopped'):
            found[f'{outcome}_fraction'] = sum(result['outcome'] == outcome
                                               for result in results) / count
        found['holds_fraction'] = sum(result['holds'] for result in results) / count
        for metric, _, _ in METRICS:
            found[metric] = distribution([math.nan if result[metric] is None  # no hold
                                          else result[metric] for result in results])
        return found

    def worst(self, law: str) -> dict:
        """Return ``law``'s run of the largest max swing (a diverged run first), with its point."""
        def severity(run) -> float:
            swing = run[2]['max_swing_deg']
            return math.inf if run[2]['outcome'] == 'diverged' or math.isnan(swing) else swing

        name, point, result = max(self.runs(law), key=severity)
        return {'crane': name, 'point': point, 'departures': dict(self.points[point]),
                **result}

    def to_json(self) -> dict:
        return json_safe({
            'duration': self.duration, 'laws': list(self.laws), 'design_seed': self.seed,
            'family_seed': self.family_seed, 'swing_margin_deg': SWING_MARGIN,
            'departures': [{'name': item.name, 'label': item.label, 'unit': item.unit,
                            'low': item.low, 'high': item.high, 'log': item.log,
                            'description': item.description} for item in self.departures],
            'points': self.points,
            'summary': {law: {**self.statistics(law), 'worst': self.worst(law)}
                        for law in self.laws},
            'cranes': [{'name': crane['name'], 'changes': crane['changes'],
                        'runs': [{'point': point, 'law': law, **result}
                                 for (point, law), result in crane['runs'].items()]}
                       for crane in self.cranes],
            'wall_time': self.wall_time, 'backend': self.backend})


def combined(base: CraneConfig, family: CraneFamily | None = None, cranes: int = 1,
             family_seed: int = 1, points: int = 8, seed: int = 1, duration: float = 60.0,
             laws: Sequence[str] = LAWS, departures: Sequence[Departure] = DEPARTURES,
             runner=None, progress: Callable[[int, int], object] | None = None) -> Combined:
    """Run every law at every design point on ``cranes`` of ``family`` (default: industrial)."""
    from .evaluate import Runner

    if cranes < 1:
        raise ValueError(f'cranes {cranes!r} must be >= 1: the design runs on family cranes')
    started = time.perf_counter()
    family = family or CraneFamily(model='industrial')
    design = draw_design(points, seed, departures)
    accepted, _ = generate_family(family, base, family_seed, cranes)
    members = [(f'family {family_seed}/{member.index}', dict(member.changes), member.config)
               for member in accepted]
    tasks = []
    for name, _, config in members:
        parameters = config.to_parameters()
        for index, point in enumerate(design):
            overrides = point_overrides(point, config, departures)
            for law in laws:
                tasks.append(CellTask((name, index, law),
                                      {**parameters, **overrides,
                                       'simulation.plant_max_step': SWEEP_PLANT_STEP},
                                      law, duration, point.get('initial_sway', 0.0)))
    runner = runner or Runner('serial')
    results = runner.run(tasks, progress, run_cell)
    outcome = Combined(duration, tuple(laws), tuple(departures), seed, family_seed, design,
                       backend=runner.describe())
    position = {}
    for name, changes, _ in members:
        position[name] = len(outcome.cranes)
        outcome.cranes.append({'name': name, 'changes': changes, 'runs': {}})
    for task, result in zip(tasks, results):
        name, *key = task.key
        outcome.cranes[position[name]]['runs'][tuple(key)] = result
    outcome.wall_time = time.perf_counter() - started
    return outcome


def _number(value, digits: int) -> str:
    return '–' if value is None or math.isnan(value) else f'{value:.{digits}g}'


def summary_table(result: Combined) -> str:
    """Write a Markdown table: per law the fractions and each metric's median / p90 / max."""
    lines = ['| law | runs | diverged | stopped | holds | '
             + ' | '.join(f'{label}: median / p90 / max' for _, label, _ in METRICS) + ' |',
             '|' + '---|' * (5 + len(METRICS))]
    for law in result.laws:
        found = result.statistics(law)
        cells = [f'{100.0 * found[name]:.0f} %' for name in
                 ('diverged_fraction', 'stopped_fraction', 'holds_fraction')]
        cells += [' / '.join(_number(found[metric][key], digits)
                             for key in ('median', 'p90', 'max'))
                  for metric, _, digits in METRICS]
        lines.append(f'| {law} | {found["runs"]} | ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)


def _departure_value(departure: Departure, value: float) -> str:
    return f'{value:.3g}' + (f' {departure.unit}' if departure.unit else '')


def worst_table(result: Combined) -> str:
    """Write a Markdown table: per law its worst run, its crane, outcome and departures."""
    lines = ['| law | crane | outcome | max swing [deg] | '
             + ' | '.join(departure.label for departure in result.departures) + ' |',
             '|' + '---|' * (4 + len(result.departures))]
    for law in result.laws:
        worst = result.worst(law)
        outcome = worst['outcome']
        if worst['runaway_time'] is not None:
            outcome += f' at {worst["runaway_time"]:.0f} s'
        lines.append(f'| {law} | {worst["crane"]}, point {worst["point"]} | {outcome} | '
                     f'{_number(worst["max_swing_deg"], 3)} | ' + ' | '.join(
                         _departure_value(departure, worst['departures'][departure.name])
                         for departure in result.departures) + ' |')
    return '\n'.join(lines)


def departures_table(departures: Sequence[Departure]) -> str:
    """Write a Markdown table of the design's departures: range and meaning."""
    lines = ['| departure | range | meaning |', '|---|---|---|']
    for departure in departures:
        unit = f' {departure.unit}' if departure.unit else ''
        lines.append(f'| {departure.label} | {departure.low:g} … {departure.high:g}{unit}'
                     f'{", log-uniform" if departure.log else ""} | {departure.description} |')
    return '\n'.join(lines)


def report_section(result: Combined, command: str = '') -> str:
    """Return the Markdown section of a combined design (:data:`SECTION` and its tables)."""
    points = len(result.points)
    balance = ('' if points & (points - 1) == 0 else
               f' ({points} is not a power of two: the ranges are covered less evenly)')
    runs = sum(len(crane['runs']) for crane in result.cranes)
    return '\n'.join([
        SECTION, '',
        f'Generated by `{command or "crane-adaptive margins --combined"}`; do not edit. '
        'What it measures is in `crane_adaptive/study/combined.py`.', '',
        f'The departures drawn together: {points} points of a scrambled Sobol design (seed '
        f'{result.seed}){balance} over the ranges below, each point put on every one of '
        f'{len(result.cranes)} cranes of the industrial family (seed {result.family_seed}, '
        f'D24) in place of the parts the family drew, {result.duration:g} s per run, every '
        f'law. Distributions over the runs that did not diverge; quantiles are samples '
        f'(inverted CDF). A law *holds* a run as in the sweep (bounded, payload below '
        f'{SWING_MARGIN:g} deg or its initial sway). {runs} runs in {result.wall_time:.0f} s '
        f'({result.backend}).', '',
        departures_table(result.departures), '',
        '### Per law', '', summary_table(result), '',
        '### The worst case per law', '',
        'The run of the largest payload swing (a diverged run first) and its design point '
        '(the delay as drawn, before its rounding to whole periods).', '',
        worst_table(result), ''])


def write_section(result: Combined, path, command: str = '') -> None:
    """Put the section into the Markdown file ``path``: in place of an earlier one, or last."""
    from pathlib import Path

    path = Path(path)
    text = path.read_text(encoding='utf-8') if path.exists() else ''
    section = report_section(result, command)
    start = text.find(SECTION + '\n')
    if start < 0:
        text = (text.rstrip('\n') + '\n\n' if text else '') + section
    else:
        end = text.find('\n## ', start + len(SECTION))
        text = text[:start] + section + ('' if end < 0 else text[end:])
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding='utf-8')


def write_combined_json(result: Combined, path) -> None:
    """Write every run of the design, the summary and the worst cases as JSON (NaN as null)."""
    write_json(path, result.to_json())
