"""
Margins: how far from the controller's model (2.1) each law keeps the crane (docs/margins.md).

Each :class:`Axis` is one departure of the plant from (2.1), swept on its own from "none" (the
plant is (2.1)) outwards: the drive's time constant, the rope-length error, the hook's mass and
the rigging's length, the cable's mass, Coulomb friction, wind on the payload, an initial
sway. The departures that scale with the crane (masses, forces, lengths) are given relative to
it, so that the same sweep means the same on every crane of the family. Every law of
:data:`LAWS` runs every cell on the paper's crane and on cranes of the family.

A run's *outcome* is ``bounded`` (it ran to the end), ``stopped`` (the supervisor's runaway
detector latched the safe command, D23) or ``diverged`` (the plant left its domain: the
payload past 90 deg, or the finite numbers), with the ``verdict`` of the re-run at a finer
plant step (:func:`~crane_adaptive.core.simulator.divergence_verdict`): reported as
'diverged (physics)' or 'numerical blow-up'. A law *holds* a cell when the
run is bounded and the payload's max swing stays below :data:`SWING_MARGIN` (or at the
initial sway, on that axis: the law must not swing the load more than it found it). Its
*margin* on an axis is the largest departure up to which it holds every cell of the sweep, on
each side of "none" (a departure it fails at ends its margin, whatever follows).
"""

from dataclasses import dataclass, field
import math
import time
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from .evaluate import json_safe, SAFE_MODES, write_json
from .family import CraneFamily, generate_family
from ..core.config import CraneConfig, SafetyParameters
from ..core.loop import rigid_rope_rate
from ..core.metrics import (
    hold_phase_cycles, last_residual_swing, settled_hold_error, theta_final_relative_error)
from ..core.modes import Mode
from ..core.plant import NUMERICS, PHYSICS, SimulationDiverged
from ..core.simulator import MODE_CODES, simulate

LAWS = ('adaptive', 'oracle', 'frozen', 'lqr', 'energy', 'zv', 'zvd', 'smc')
SWING_MARGIN = 15.0  # deg: a law holds a cell if the payload swings less than this
FLOOR_TOLERANCE = 0.05  # deg: on the initial-sway axis, never more than it started at
HOLD_SETTLE = 5.0  # s into a hold phase before its error counts (as evaluate)
SETTLED_FRACTION = 0.8  # the hold error over the last 20 % of the run
CABLE_LINKS = 19  # HoistingToolbox's heavy cable
RIGGING_FOR_HOOK = 0.25  # rigging length / rope length on the hook-mass axis
HOOK_FOR_RIGGING = 0.25  # hook mass / payload mass on the rigging axis
STATIC_TO_COULOMB = 1.25  # static friction / Coulomb friction (a rail's stick-slip)
GUST_TO_MEAN = 0.5  # the gusts' standard deviation / the mean wind
WIND_SEED = 7
# The plant's RK4 step in the sweep (the structured plant takes 1/omega_max if smaller):
# 10 ms is 4x faster than simulation.plant_max_step's 2 ms on a double pendulum, and
# changes the max swing of the paper's run by less than 0.001 deg
SWEEP_PLANT_STEP = 0.01
# how a divergence is reported, by the verdict of the re-run at a finer step (simulate)
DIVERGENCE_LABELS = {PHYSICS: 'diverged (physics)', NUMERICS: 'numerical blow-up'}


def _gravity_load(config: CraneConfig) -> float:
    crane = config.crane
    return (crane.trolley_mass + crane.payload_mass) * crane.gravity


@dataclass(frozen=True)
class Axis:
    """One departure from (2.1): its values (``none`` first among them) and how to apply one."""

    name: str
    label: str
    unit: str
    values: tuple
    none: float
    apply: Callable[[float, CraneConfig], dict]  # value, the crane -> dotted overrides
    description: str = ''

    def overrides(self, value: float, config: CraneConfig) -> dict:
        """Return the dotted parameters that put ``value`` of this departure on ``config``."""
        return {} if value == self.none else self.apply(value, config)


AXES: tuple = (
    Axis('drive_lag', 'drive time constant', 's', (0.0, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.7),
         0.0, lambda value, config: {'plant.drive_time_constant': value},
         'a first-order lag from the command to the force on the trolley'),
    Axis('rope_length', 'rope-length error', '%', (-30.0, -20.0, -10.0, 0.0, 10.0, 20.0,
                                                   30.0, 50.0), 0.0,
         lambda value, config: {'plant.cable_length':
                                config.crane.cable_length * (1.0 + value / 100.0)},
         "the plant's rope against the controller's crane.cable_length"),
    Axis('hook_mass', 'hook mass / payload mass', '', (0.0, 0.1, 0.25, 0.5, 1.0, 2.0), 0.0,
         lambda value, config: {'plant.hook_mass': value * config.crane.payload_mass,
                                'plant.rigging_length':
                                    RIGGING_FOR_HOOK * config.crane.cable_length},
         f'a hook on the rope, the payload {RIGGING_FOR_HOOK:g} rope lengths below it'),
    Axis('rigging_length', 'rigging length / rope length', '', (0.0, 0.1, 0.25, 0.5, 1.0),
         0.0, lambda value, config: {'plant.hook_mass':
                                     HOOK_FOR_RIGGING * config.crane.payload_mass,
                                     'plant.rigging_length': value * config.crane.cable_length},
         f'a hook of {HOOK_FOR_RIGGING:g} payload masses, the payload that far below it'),
    Axis('cable_mass', 'cable mass / payload mass', '', (0.0, 0.05, 0.1, 0.25, 0.5), 0.0,
         lambda value, config: {'plant.cable_mass': value * config.crane.payload_mass,
                                'plant.cable_links': CABLE_LINKS},
         f'a heavy cable of {CABLE_LINKS} links'),
    Axis('coulomb_friction', 'Coulomb friction / (M + m) g', '',
         (0.0, 0.005, 0.01, 0.02, 0.05, 0.1), 0.0,
         lambda value, config: {'plant.coulomb_friction': value * _gravity_load(config),
                                'plant.static_friction':
                                    STATIC_TO_COULOMB * value * _gravity_load(config)},
         f'on the trolley, static friction {STATIC_TO_COULOMB:g} x Coulomb (stick-slip)'),
    Axis('wind', 'mean wind force / m g', '', (0.0, 0.01, 0.02, 0.05, 0.1, 0.2), 0.0,
         lambda value, config: {
             'plant.wind_mean': value * config.crane.payload_mass * config.crane.gravity,
             'plant.wind_gust_std':
                 GUST_TO_MEAN * value * config.crane.payload_mass * config.crane.gravity,
             'plant.wind_seed': WIND_SEED},
         f'on the payload, gusts of {GUST_TO_MEAN:g} x the mean (standard deviation)'),
    Axis('initial_sway', 'initial sway', 'deg', (0.0, 5.0, 10.0, 20.0, 30.0, 45.0), 0.0,
         lambda value, config: {'simulation.initial_state': [
             config.simulation.initial_state[0], config.simulation.initial_state[1],
             math.radians(value), config.simulation.initial_state[3]]},
         'the load released at rest at this angle, every link at it'),
)
AXIS_NAMES = tuple(axis.name for axis in AXES)


@dataclass(frozen=True)
class CellTask:
    """One run of the sweep: picklable, run by :func:`run_cell` in any process."""

    key: tuple  # (crane, axis, value, law)
    parameters: Mapping[str, Any]
    law: str
    duration: float
    margin_floor: float = 0.0  # deg: the initial sway, which a law need not beat


def run_cell(task: CellTask) -> dict:
    """Run one cell; return its figures (a divergence is a result, not an exception)."""
    config = CraneConfig.from_parameters(task.parameters)
    started = time.perf_counter()
    try:
        result = simulate(config, duration=task.duration, controller_kind=task.law)
    except SimulationDiverged as error:
        return {'outcome': 'diverged', 'failure': str(error), 'verdict': error.verdict,
                'holds': False,
                'max_swing_deg': math.nan, 'residual_swing_deg': math.nan,
                'settled_hold_error': math.nan, 'max_force': math.nan,
                'theta_bias': [math.nan, math.nan], 'swing_fault_seconds': math.nan,
                'safe_command_seconds': math.nan, 'runaway_time': None,
                'rope_rate_ratio': math.nan, 'wall_time': time.perf_counter() - started}
    t = result['t']
    period = float(t[1] - t[0])
    mode = result['mode']
    payload = result.payload_swing
    runaway = np.flatnonzero(mode == MODE_CODES[Mode.RUNAWAY])
    max_swing = float(np.degrees(np.abs(payload).max()))
    outcome = 'stopped' if runaway.size else 'bounded'
    return {
        'outcome': outcome, 'failure': None, 'verdict': None,
        'holds': outcome == 'bounded' and (max_swing < SWING_MARGIN or
                                           max_swing <= task.margin_floor + FLOOR_TOLERANCE),
        'max_swing_deg': max_swing,
        'residual_swing_deg': last_residual_swing(hold_phase_cycles(result, payload)),
        'settled_hold_error': settled_hold_error(
            result, HOLD_SETTLE, t[0] + SETTLED_FRACTION * (t[-1] - t[0])),
        'max_force': float(np.abs(result['force']).max()),
        'theta_bias': [float(value) for value in theta_final_relative_error(result)],
        'swing_fault_seconds': float((mode == MODE_CODES[Mode.FAULT]).sum() * period),
        'safe_command_seconds': float(np.isin(mode, SAFE_MODES).sum() * period),
        'runaway_time': float(t[runaway[0]]) if runaway.size else None,
        'rope_rate_ratio': rope_rate_ratio(config, result['dq2']),
        'wall_time': time.perf_counter() - started,
    }


def rope_rate_ratio(config: CraneConfig, rate: np.ndarray) -> float:
    """Return max |dq2| over the bound on a rigid rope's rate (the rope-rate rule, D23)."""
    bound = rigid_rope_rate(config.crane.swing_period, config.safety.swing_limit)
    return float(np.abs(rate).max()) / bound


def margin(axis: Axis, holds: Mapping[float, bool]) -> tuple:
    """
    Return the (low, high) margin of ``axis`` from the cells a law holds.

    The largest departure on each side of ``none`` up to which every cell holds: ``none``
    itself if the first one out fails; NaN if the law fails even at ``none``. An axis with
    no value below ``none`` has low = ``none``.
    """
    if not holds.get(axis.none, False):
        return (math.nan, math.nan)
    sides = []
    for outward in (sorted((value for value in axis.values if value < axis.none),
                           reverse=True),
                    sorted(value for value in axis.values if value > axis.none)):
        reached = axis.none
        for value in outward:
            if not holds.get(value, False):
                break
            reached = value
        sides.append(reached)
    return (sides[0], sides[1])


@dataclass
class Sweep:
    """The sweep's results: per crane (``paper``, then the family's indexes), the cells."""

    duration: float
    family_duration: float
    laws: tuple
    axes: tuple
    cranes: list = field(default_factory=list)  # {'name', 'changes', 'cells': {key: result}}
    wall_time: float = 0.0
    backend: str = 'serial'

    def cell(self, crane: int, axis: str, value: float, law: str) -> dict:
        return self.cranes[crane]['cells'][(axis, value, law)]

    def margins(self, crane: int) -> dict:
        """{(law, axis): (low, high)} on one crane."""
        found = {}
        for axis in self.axes:
            for law in self.laws:
                found[(law, axis.name)] = margin(axis, {
                    value: self.cell(crane, axis.name, value, law)['holds']
                    for value in axis.values})
        return found

    def family_margins(self) -> dict:
        """{(law, axis): (low, high)} of the worst family crane (the paper's crane aside)."""
        found = {}
        family = range(1, len(self.cranes))
        for key in self.margins(0):
            per_crane = [self.margins(index)[key] for index in family]
            low = [value[0] for value in per_crane]
            high = [value[1] for value in per_crane]
            found[key] = (max(low) if not any(map(math.isnan, low)) else math.nan,
                          min(high) if not any(map(math.isnan, high)) else math.nan) \
                if per_crane else (math.nan, math.nan)
        return found

    def diverged_while_commanding(self) -> list:
        """Every cell that diverged (crane, axis, value, law, verdict): the target is none."""
        return [(crane['name'], *key, DIVERGENCE_LABELS.get(result['verdict'], 'diverged'))
                for crane in self.cranes for key, result in crane['cells'].items()
                if result['outcome'] == 'diverged']

    def to_json(self) -> dict:
        return {'duration': self.duration, 'family_duration': self.family_duration,
                'laws': list(self.laws), 'swing_margin_deg': SWING_MARGIN,
                'axes': [{'name': axis.name, 'label': axis.label, 'unit': axis.unit,
                          'values': list(axis.values), 'none': axis.none,
                          'description': axis.description} for axis in self.axes],
                'cranes': [{'name': crane['name'], 'changes': crane['changes'],
                            'cells': [{'axis': key[0], 'value': key[1], 'law': key[2],
                                       **result} for key, result in crane['cells'].items()]}
                           for crane in self.cranes],
                'wall_time': self.wall_time, 'backend': self.backend}


def sweep(base: CraneConfig, family: CraneFamily | None = None, cranes: int = 0,
          seed: int = 1, duration: float = 400.0, family_duration: float = 200.0,
          laws: Sequence[str] = LAWS, axes: Sequence[Axis] = AXES, runner=None,
          progress: Callable[[int, int], object] | None = None) -> Sweep:
    """Run every law on every cell of ``axes``: on ``base`` and on ``cranes`` of ``family``."""
    from .evaluate import Runner

    started = time.perf_counter()
    members = [('paper', {}, base, duration)]
    if cranes:
        accepted, _ = generate_family(family or CraneFamily(), base, seed, cranes)
        members += [(f'family {seed}/{member.index}', dict(member.changes), member.config,
                     family_duration) for member in accepted]
    tasks = []
    for name, _, config, length in members:
        parameters = config.to_parameters()
        for axis in axes:
            for value in axis.values:
                overrides = axis.overrides(value, config)
                floor = value if axis.name == 'initial_sway' else 0.0
                for law in laws:
                    tasks.append(CellTask((name, axis.name, value, law),
                                          {**parameters, **overrides,
                                           'simulation.plant_max_step': SWEEP_PLANT_STEP},
                                          law, length, floor))
    runner = runner or Runner('serial')
    results = runner.run(tasks, progress, run_cell)
    outcome = Sweep(duration, family_duration, tuple(laws), tuple(axes),
                    backend=runner.describe())
    for name, changes, _, _ in members:
        outcome.cranes.append({'name': name, 'changes': changes, 'cells': {}})
    index = {name: position for position, (name, *_) in enumerate(members)}
    for task, result in zip(tasks, results):
        name, *key = task.key
        outcome.cranes[index[name]]['cells'][tuple(key)] = result
    outcome.wall_time = time.perf_counter() - started
    return outcome


def format_margin(axis: Axis, bounds: tuple) -> str:
    """Write a (low, high) margin for a table: 'fails' if even (2.1) fails."""
    low, high = bounds
    if math.isnan(low) or math.isnan(high):
        return 'fails'
    unit = f' {axis.unit}' if axis.unit and axis.unit != '%' else axis.unit
    top = '' if high < max(axis.values) else '≥ '
    if any(value < axis.none for value in axis.values):
        bottom = '' if low > min(axis.values) else '≤ '
        return f'{bottom}{low:+g}{unit} … {top}{high:+g}{unit}'
    return f'{top}{high:g}{unit}'


def margins_table(sweep_result: Sweep, margins: Mapping) -> str:
    """Write a Markdown table: a row per law, a column per axis, the margin in each."""
    header = '| law | ' + ' | '.join(axis.label for axis in sweep_result.axes) + ' |'
    lines = [header, '|' + '---|' * (len(sweep_result.axes) + 1)]
    for law in sweep_result.laws:
        lines.append(f'| {law} | ' + ' | '.join(
            format_margin(axis, margins[(law, axis.name)]) for axis in sweep_result.axes)
            + ' |')
    return '\n'.join(lines)


def _number(value, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return '–'
    return f'{value:.{digits}g}'


def axis_table(sweep_result: Sweep, axis: Axis, crane: int = 0) -> str:
    """Write a Markdown table of every cell of ``axis`` on one crane: per value and law."""
    lines = ['| value | law | outcome | max swing [deg] | residual swing [deg] | '
             'settled hold error [m] | max abs(tau) [N] | theta bias M, m [%] | '
             'swing fault [s] | safe command [s] |', '|' + '---|' * 10]
    for value in axis.values:
        for law in sweep_result.laws:
            cell = sweep_result.cell(crane, axis.name, value, law)
            outcome = cell['outcome'] + ('' if cell['holds'] or cell['outcome'] != 'bounded'
                                         else ', > margin')
            if cell['runaway_time'] is not None:
                outcome += f' at {cell["runaway_time"]:.0f} s'
            bias = ', '.join(_number(100.0 * value, 2) for value in cell['theta_bias']) \
                if law == 'adaptive' else '–'
            lines.append(
                f'| {value:g} | {law} | {outcome} | {_number(cell["max_swing_deg"])} | '
                f'{_number(cell["residual_swing_deg"], 2)} | '
                f'{_number(cell["settled_hold_error"], 2)} | {_number(cell["max_force"])} | '
                f'{bias} | {_number(cell["swing_fault_seconds"], 2)} | '
                f'{_number(cell["safe_command_seconds"], 2)} |')
    return '\n'.join(lines)


def family_holds_table(sweep_result: Sweep, axis: Axis) -> str:
    """Write a Markdown table: per value and law, how many family cranes the law holds."""
    family = range(1, len(sweep_result.cranes))
    lines = ['| value | ' + ' | '.join(sweep_result.laws) + ' |',
             '|' + '---|' * (len(sweep_result.laws) + 1)]
    for value in axis.values:
        counts = []
        for law in sweep_result.laws:
            cells = [sweep_result.cell(crane, axis.name, value, law) for crane in family]
            held = sum(cell['holds'] for cell in cells)
            stopped = sum(cell['outcome'] == 'stopped' for cell in cells)
            counts.append(f'{held}/{len(cells)}' + (f' ({stopped} stopped)' if stopped else ''))
        lines.append(f'| {value:g} | ' + ' | '.join(counts) + ' |')
    return '\n'.join(lines)


def plot_axis(sweep_result: Sweep, axis: Axis, path) -> None:
    """Plot an axis on the paper's crane: the max payload swing per law and value."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    figure, panel = plt.subplots(figsize=(7.0, 4.0))
    for law in sweep_result.laws:
        cells = [sweep_result.cell(0, axis.name, value, law) for value in axis.values]
        swings = [cell['max_swing_deg'] if cell['outcome'] != 'diverged' else 90.0
                  for cell in cells]
        line, = panel.plot(axis.values, swings, marker='o', label=law)
        for value, cell, swing in zip(axis.values, cells, swings):
            if cell['outcome'] != 'bounded':
                panel.plot(value, swing, marker='x', markersize=11, color=line.get_color())
    panel.axhline(SWING_MARGIN, color='grey', linestyle='--', linewidth=1.0)
    panel.set_yscale('log')
    panel.set_xlabel(f'{axis.label} [{axis.unit}]' if axis.unit else axis.label)
    panel.set_ylabel('max payload swing [deg]')
    panel.set_title(f"{axis.label}: the paper's crane (x: stopped by the supervisor)")
    panel.legend(ncol=4, fontsize='small')
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)


def write_report(sweep_result: Sweep, path, plots=None, command: str = '') -> None:
    """Write docs/margins.md: the margins, then per axis its plot and tables."""
    from pathlib import Path

    path = Path(path)
    families = len(sweep_result.cranes) - 1
    diverged = sweep_result.diverged_while_commanding()
    stopped = sum(cell['outcome'] == 'stopped' for crane in sweep_result.cranes
                  for cell in crane['cells'].values())
    runs = sum(len(crane['cells']) for crane in sweep_result.cranes)
    lines = [
        '# Margins: how far from (2.1) each law keeps the crane', '',
        f'Generated by `make margins` (`{command}`); do not edit. '
        'What it measures is in `crane_adaptive/study/margins.py`; the plant parts are '
        'derived in [derivation.md](derivation.md).', '',
        f"Every departure of the plant from the controller's model (2.1) is swept on its "
        f"own, for every law, on the paper's crane ({sweep_result.duration:g} s) and on "
        f'{families} cranes of the family ({sweep_result.family_duration:g} s each). A law '
        f'*holds* a cell when the run stays bounded (not stopped by the supervisor, not '
        f'diverged) and the payload swings less than {SWING_MARGIN:g} deg (on the initial-sway '
        f'axis: no more than the initial sway, if that is larger). Its *margin* is the largest '
        f'departure up to which it holds every cell; "fails": it does not hold even on (2.1). '
        f'{runs} runs in {sweep_result.wall_time:.0f} s ({sweep_result.backend}); '
        f'{len(diverged)} diverged, {stopped} stopped by the runaway detector (D23). '
        f'{_rope_rates(sweep_result)}', '',
        "## Margins on the paper's crane", '',
        margins_table(sweep_result, sweep_result.margins(0)), '']
    if families:
        lines += [f'## Margins on the family (the worst of {families} cranes)', '',
                  margins_table(sweep_result, sweep_result.family_margins()), '']
    if diverged:
        lines += ['## Runs that diverged', ''] + [f'- {item}' for item in diverged] + ['']
    for axis in sweep_result.axes:
        lines += [f'## {axis.label}', '', f'{axis.description}.', '']
        if plots is not None:
            image = Path(plots) / f'{axis.name}.png'
            image.parent.mkdir(parents=True, exist_ok=True)
            plot_axis(sweep_result, axis, image)
            try:
                relative = image.resolve().relative_to(path.resolve().parent)
            except ValueError:
                relative = image
            lines += [f'![{axis.label}]({relative.as_posix()})', '']
        lines += ["The paper's crane:", '', axis_table(sweep_result, axis), '']
        if families:
            lines += ['Family cranes held (of those run):', '',
                      family_holds_table(sweep_result, axis), '']
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text('\n'.join(lines), encoding='utf-8')


def _rope_rates(sweep_result: Sweep) -> str:
    """Say how near the rope-rate rule the bounded runs came, and how far the stopped ones went."""
    def largest(outcome: str) -> str:
        found = [(cell['rope_rate_ratio'], crane['name'], key) for crane in sweep_result.cranes
                 for key, cell in crane['cells'].items() if cell['outcome'] == outcome]
        if not found:
            return f'no {outcome} run'
        ratio, name, (axis, value, law) = max(found)
        return f'{ratio:.2f} on a {outcome} run ({name}, {axis} {value:g}, {law})'

    factor = SafetyParameters().runaway_rate
    return ('The rope rate |dq2| over the bound on how fast a rigid rope of the model turns '
            f'within the swing limit (the rope-rate rule fires at {factor:g}): at most '
            f"{largest('bounded')}; {largest('stopped')}.")


def write_sweep_json(sweep_result: Sweep, path) -> None:
    """Write the sweep's every cell as JSON (NaN as null)."""
    write_json(path, json_safe(sweep_result.to_json()))
