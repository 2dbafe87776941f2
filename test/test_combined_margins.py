"""
Combined margins (study/combined.py): the departures from (2.1) drawn together (D24).

The design covers each departure's range evenly (seeded); on a tiny design on the industrial
family (2 cranes x 3 points x 2 laws x 10 s) the report's worst case and maxima are the max
over the runs, and the Dask path gives the serial path's runs; the command writes the JSON
and puts its Markdown section in place of an earlier one.
"""

import json
import math

from crane_adaptive.cli import main
from crane_adaptive.core.config import CraneConfig, load_config
from crane_adaptive.study.combined import (
    combined, DEPARTURES, draw_design, point_overrides, SECTION)
from crane_adaptive.study.evaluate import Runner
from crane_adaptive.study.family import CraneFamily, generate_family
import numpy as np
import pytest

TINY = {'cranes': 2, 'points': 3, 'laws': ('adaptive', 'energy'), 'duration': 10.0, 'seed': 5,
        'family_seed': 3}


def _unit(departure, value: float) -> float:
    """Map a value back to [0, 1) of its range."""
    if departure.log:
        return math.log(value / departure.low) / math.log(departure.high / departure.low)
    return (value - departure.low) / (departure.high - departure.low)


@pytest.mark.parametrize('seed', [1, 29])
def test_the_design_covers_each_departure_range_one_point_per_slice(seed):
    points = 16
    design = draw_design(points, seed)
    assert len(design) == points and draw_design(points, seed) == design  # seeded
    assert draw_design(4, seed) == design[:4]  # the first points whatever the count
    assert draw_design(points, seed + 1) != design
    for departure in DEPARTURES:
        values = np.array([point[departure.name] for point in design])
        assert np.all((values >= departure.low) & (values <= departure.high)), (seed, values)
        slices = sorted(int(_unit(departure, value) * points) for value in values)
        # a power of two of Sobol points: exactly one in each 1/16 of the range
        assert slices == list(range(points)), (seed, departure.name, values)


def test_a_point_replaces_the_drawn_parts_it_sets_on_an_industrial_crane():
    base = load_config('config/crane.yaml')
    (member,), _ = generate_family(CraneFamily(model='industrial'), base, 3, 1)
    config = member.config
    for point in draw_design(8, 2):
        changed = CraneConfig.from_parameters({**config.to_parameters(),
                                               **point_overrides(point, config)})
        period = 1.0 / changed.simulation.rate
        assert changed.plant.drive_time_constant == point['drive_lag']
        assert changed.plant.hook_mass == pytest.approx(
            point['hook_mass'] * config.crane.payload_mass)
        assert changed.plant.cable_length == pytest.approx(
            config.plant.cable_length * (1.0 + point['rope_length'] / 100.0))
        assert period == pytest.approx(round(point['sample_period'], 3))
        delay = changed.faults.input_delay
        assert delay / period == pytest.approx(round(delay / period))  # whole periods
        assert abs(delay - point['loop_delay']) <= 0.5 * period + 1e-12
        assert math.degrees(changed.simulation.initial_state[2]) == pytest.approx(
            point['initial_sway'])
        # what the design does not set stays as drawn
        assert changed.crane == config.crane and changed.reference == config.reference
        assert changed.controller == config.controller


@pytest.fixture(scope='module')
def tiny():
    """Run the tiny design serially."""
    return combined(load_config('config/crane.yaml'), None, TINY['cranes'],
                    TINY['family_seed'], TINY['points'], TINY['seed'], TINY['duration'],
                    TINY['laws'], runner=Runner('serial'))


def test_the_worst_case_and_the_maxima_are_the_max_over_the_runs(tiny):
    for law in TINY['laws']:
        runs = [result for _, _, result in tiny.runs(law)]
        assert len(runs) == TINY['cranes'] * TINY['points']
        found = tiny.statistics(law)
        diverged = [result['outcome'] == 'diverged' for result in runs]
        assert found['diverged_fraction'] == sum(diverged) / len(runs)
        for metric in ('max_swing_deg', 'residual_swing_deg', 'settled_hold_error'):
            values = [result[metric] for result in runs if result[metric] is not None
                      and not math.isnan(result[metric])]  # none: no hold within 10 s
            if metric == 'max_swing_deg':
                assert len(values) == sum(not item for item in diverged)
            if values:
                assert found[metric]['max'] == max(values), (law, metric, values)
                assert found[metric]['median'] <= found[metric]['p90'] <= max(values)
            else:
                assert math.isnan(found[metric]['max']), (law, metric, found[metric])
        worst = tiny.worst(law)
        swings = [result['max_swing_deg'] for result in runs]
        if any(diverged):
            assert worst['outcome'] == 'diverged'
        else:
            assert worst['max_swing_deg'] == max(swings), (law, swings)
        crane = next(crane for crane in tiny.cranes if crane['name'] == worst['crane'])
        assert crane['runs'][(worst['point'], law)]['max_swing_deg'] == pytest.approx(
            worst['max_swing_deg'], nan_ok=True)
        assert worst['departures'] == tiny.points[worst['point']]


def _figures(result) -> dict:
    """Every run's figures but its wall time."""
    return {f'{crane["name"]}, point {point}, {law}': {
        name: value for name, value in run.items() if name != 'wall_time'}
        for crane in result.cranes for (point, law), run in crane['runs'].items()}


def test_the_dask_path_runs_the_same_as_the_serial_one(tiny):
    pytest.importorskip('distributed')
    with Runner('dask', 2) as runner:
        distributed = combined(load_config('config/crane.yaml'), None, TINY['cranes'],
                               TINY['family_seed'], TINY['points'], TINY['seed'],
                               TINY['duration'], TINY['laws'], runner=runner)
    assert distributed.backend.startswith('dask')
    assert distributed.points == tiny.points
    assert json.dumps(_figures(distributed), default=str) == json.dumps(_figures(tiny),
                                                                        default=str)


def test_the_command_writes_the_json_and_replaces_its_section(tmp_path):
    report, data = tmp_path / 'margins.md', tmp_path / 'combined.json'
    report.write_text(f'# Margins\n\nthe sweep\n\n{SECTION}\n\nan old one\n\n## After\n\nkept\n')
    assert main(['margins', '--combined', '2', '--design-seed', '4', '--cranes', '1',
                 '--seed', '3', '--family-duration', '5', '--laws', 'energy', '--workers',
                 '1', '--json', str(data), '--markdown', str(report)]) == 0
    document = json.loads(data.read_text())
    assert document['design_seed'] == 4 and len(document['points']) == 2
    assert len(document['cranes']) == 1 and len(document['cranes'][0]['runs']) == 2
    assert set(document['summary']) == {'energy'}
    text = report.read_text()
    assert text.startswith('# Margins\n\nthe sweep\n') and text.count(SECTION) == 1
    assert 'an old one' not in text and text.rstrip().endswith('## After\n\nkept')
    assert '| energy | 2 |' in text and 'The worst case per law' in text
    with pytest.raises(SystemExit, match='--cranes 1 or more'):
        main(['margins', '--combined', '2', '--cranes', '0'])
