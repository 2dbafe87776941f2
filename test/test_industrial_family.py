"""
The industrial crane family (D24): every quantity drawn together, within its range.

Each draw is seeded (family seed, crane index) and the failure messages print them.
"""

import json
import math
from pathlib import Path

from crane_adaptive.cli import main
from crane_adaptive.core.config import ConfigError, CraneConfig, load_config
from crane_adaptive.core.reference import move_time
from crane_adaptive.study.family import (
    CraneFamily, draw_changes, family_documentation, generate_family, load_family,
    ROPE_BREAKING_FACTOR, ROPE_GRADE, ROPE_MASS_FACTOR, rope_mass_per_metre)
from crane_adaptive.study.margins import AXES
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
FAMILY_FILE = ROOT / 'config' / 'industrial_family.yaml'
INDUSTRIAL = CraneFamily(model='industrial')
SEED = 3
COUNT = 64
G = 9.81
TOLERANCE = 1e-9  # relative, for the derived quantities


def _within(value, bounds, label):
    low, high = bounds
    assert low * (1 - TOLERANCE) - TOLERANCE <= value <= high * (1 + TOLERANCE) + TOLERANCE, \
        f'{label} = {value!r} outside {bounds}'


def _draws(seed=SEED, count=COUNT):
    return [draw_changes(INDUSTRIAL, seed, index) for index in range(count)]


def test_the_file_is_the_built_in_industrial_family():
    family = load_family(FAMILY_FILE)
    assert family == INDUSTRIAL and family.model == 'industrial' and family.draws_rate
    assert family.to_mapping()['model'] == 'industrial'
    assert 'model' not in CraneFamily().to_mapping()  # the paper's block is unchanged
    assert '| `hook_fraction` |' in family_documentation('industrial')


def test_bad_industrial_blocks_are_refused(tmp_path):
    with pytest.raises(ConfigError, match='model'):
        CraneFamily(model='harbour')
    with pytest.raises(ConfigError, match='unknown family parameter'):
        CraneFamily(ranges={'payload_mass': (1.0, 2.0)}, model='industrial')  # a paper name
    with pytest.raises(ConfigError, match='positive'):
        CraneFamily(ranges={'rope_length': (0.0, 3.0)}, model='industrial')
    path = tmp_path / 'family.yaml'
    path.write_text('family:\n  model: industrial\n  rope_falls: [3.0, 3.5]\n')
    with pytest.raises(ConfigError, match='even'):
        draw_changes(load_family(path), 1, 0)


def test_every_draw_respects_every_range_and_the_joint_relations():
    ranges = INDUSTRIAL.ranges
    for index, changes in enumerate(_draws()):
        where = f'(family seed {SEED}, crane {index})'
        config = CraneConfig.from_parameters(changes)  # a valid configuration
        plant, crane, reference = config.plant, config.crane, config.reference
        payload, hook = crane.payload_mass, plant.hook_mass
        load = payload + hook
        _within(load, ranges['suspended_load'], f'hook and payload {where}')
        _within(hook / payload, ranges['hook_fraction'], f'hook / payload {where}')
        _within(crane.trolley_mass, ranges['trolley_mass'], f'M {where}')
        _within(plant.rigging_length, ranges['rigging_length'], f'rigging {where}')
        _within(plant.cable_length, ranges['rope_length'], f'rope {where}')
        assert crane.cable_length == pytest.approx(plant.cable_length + plant.rigging_length)
        assert plant.links == 19
        rated = config.adaptation.rated_load
        _within(rated / payload, ranges['rated_load_factor'], f'rated / payload {where}')
        # the rope: m' = W d^2 n with d^2 = Z_p (rated + hook) g / (n K R_r)
        per_metre = plant.cable_mass / plant.cable_length
        safety_factor = per_metre * ROPE_BREAKING_FACTOR * ROPE_GRADE / (
            ROPE_MASS_FACTOR * (rated + hook) * G)
        _within(safety_factor, ranges['rope_safety_factor'], f'Z_p {where}')
        moving = crane.trolley_mass + plant.cable_mass + load
        force = config.faults.actuator_limit
        _within(force / (G * moving), ranges['drive_force_fraction'], f'F / (g m) {where}')
        assert config.safety.max_effort == force, where
        _within(plant.drive_time_constant, ranges['drive_time_constant'], f'lag {where}')
        _within(force / plant.drive_rate_limit, ranges['drive_ramp_time'], f'ramp {where}')
        period = 1.0 / config.simulation.rate
        _within(period, ranges['sample_period'], f'period {where}')
        assert abs(period * 1000.0 - round(period * 1000.0)) < 1e-6, f'whole ms {where}'
        delay = config.faults.input_delay
        _within(delay, ranges['loop_delay'], f'delay {where}')
        assert abs(delay / period - round(delay / period)) < 1e-9, f'whole periods {where}'
        weight = moving * G
        coulomb, static = plant.coulomb_friction / weight, plant.static_friction / weight
        _within(coulomb, ranges['coulomb_friction'], f'Coulomb {where}')
        _within(static, ranges['coulomb_friction'], f'static {where}')
        assert static >= coulomb, where
        _within(static / coulomb, ranges['static_to_coulomb'], f'static / Coulomb {where}')
        _within(plant.wind_mean / (load * G), ranges['wind_mean'], f'wind {where}')
        _within(plant.wind_gust_std / (load * G), ranges['wind_gust_std'], f'gusts {where}')
        _within(plant.wind_gust_time_constant, ranges['wind_gust_time_constant'], where)
        _within(reference.rate_limit, ranges['trolley_speed'], f'speed {where}')
        spare = (force - plant.static_friction) / moving
        _within(reference.acceleration_limit / spare, ranges['acceleration_fraction'],
                f'acceleration {where}')
        move = 2.0 * reference.amplitude
        _within(move, ranges['move_length'], f'move {where}')
        hold = 0.5 * reference.period - move_time(move, reference.rate_limit,
                                                  reference.acceleration_limit)
        _within(hold, ranges['hold_time'], f'hold {where}')
        for position, mass in enumerate(crane.theta):
            error = config.controller.initial_estimate[position] / mass - 1.0
            _within(error, ranges['initial_estimate_error'], f'theta_hat(t0) {where}')
        error = config.adaptation.datasheet_trolley_mass / crane.trolley_mass - 1.0
        _within(error, ranges['datasheet_error'], f'data sheet {where}')
        assert config.disturbance.amplitude == 0.0 and config.disturbance.offset == 0.0


def test_the_draw_is_joint_even_and_correlated_where_physics_says_so():
    draws = _draws()
    load = np.array([c['crane.payload_mass'] + c['plant.hook_mass'] for c in draws])
    rated = np.array([c['adaptation.rated_load'] for c in draws])
    trolley = np.array([c['crane.trolley_mass'] for c in draws])

    def ranks(values):
        return np.argsort(np.argsort(values))

    # a heavier crane has a heavier trolley (the copula's rho = 0.6 gives about 0.58)
    rank_correlation = np.corrcoef(ranks(trolley), ranks(rated))[0, 1]
    assert rank_correlation > 0.35, f'seed {SEED}: rank correlation {rank_correlation:.3f}'
    # the joint Halton draw fills every quarter of each (log-)range with about a quarter of
    # the cranes: no quarter holds fewer than 10 or more than 22 of 64
    low, high = INDUSTRIAL.ranges['suspended_load']
    quarters = np.floor(4.0 * np.log(load / low) / np.log(high / low)).clip(0, 3)
    counts = np.bincount(quarters.astype(int), minlength=4)
    assert counts.min() >= 10 and counts.max() <= 22, f'seed {SEED}: {counts}'
    period = np.array([1.0 / c['simulation.rate'] for c in draws])
    # the draws are joint, not copies: a long rope is not always a fast loop
    rope = np.array([c['plant.cable_length'] for c in draws])
    assert abs(np.corrcoef(ranks(rope), ranks(period))[0, 1]) < 0.3, f'seed {SEED}'
    # another seed, other cranes; the same seed and index, the same crane
    assert draw_changes(INDUSTRIAL, SEED + 1, 0) != draws[0]
    assert draw_changes(INDUSTRIAL, SEED, 17) == draws[17]


def test_the_rope_mass_follows_the_diameter_and_the_falls():
    # a 40 t load with Z_p 5 on 4 falls: d = 26.5 mm, 2.9 kg/m per fall, 11.5 kg/m in all
    tension = 40000.0 * G
    per_metre = rope_mass_per_metre(tension, 4, 5.0)
    diameter = math.sqrt(5.0 * tension / 4 / (ROPE_BREAKING_FACTOR * ROPE_GRADE))
    assert diameter == pytest.approx(26.5, abs=0.05)
    assert per_metre == pytest.approx(ROPE_MASS_FACTOR * diameter ** 2 * 4, rel=1e-12)
    assert per_metre == pytest.approx(11.5, abs=0.05)
    # sized for the load, the total is the same on any reeving (thinner ropes on more falls)
    assert rope_mass_per_metre(tension, 8, 5.0) == pytest.approx(per_metre, rel=1e-12)


def test_no_industrial_crane_is_rejected_for_a_short_hold():
    base = load_config(ROOT / 'config' / 'crane.yaml')
    accepted, rejected = generate_family(INDUSTRIAL, base, 1, 8)
    assert not any('holds' in member.rejection for member in rejected), \
        [member.rejection for member in rejected]
    assert len(accepted) == 8


def test_evaluate_runs_the_industrial_family_at_each_cranes_rate(tmp_path, capsys):
    out = tmp_path / 'e.json'
    assert main(['evaluate', '--family', str(FAMILY_FILE), '--config', 'config/crane.yaml',
                 '--cranes', '2', '--duration', '20', '--workers', '1',
                 '--json', str(out)]) == 0
    printed = capsys.readouterr()
    assert "each crane's simulation.rate" in printed.err
    document = json.loads(out.read_text())
    assert document['rate'] is None and document['family']['model'] == 'industrial'
    cranes = document['settings'][0]['cranes']
    assert len(cranes) == 2
    rates = [crane['drawn']['simulation.rate'] for crane in cranes]
    assert rates[0] != rates[1]
    for crane in cranes:  # a row per crane: its figures, or its failure with the reason
        assert f'| {crane["index"]} |' in printed.out
        assert crane['failed'] or crane['max_swing_deg'] >= 0.0
        assert not crane['failed'] or 'diverged' in crane['failure']


def test_margins_take_the_industrial_family(tmp_path, capsys):
    data = tmp_path / 'margins.json'
    assert main(['margins', '--family', str(FAMILY_FILE), '--config', 'config/crane.yaml',
                 '--cranes', '1', '--seed', '2', '--duration', '2', '--family-duration', '3',
                 '--laws', 'energy', '--axes', 'drive_lag', '--workers', '1',
                 '--json', str(data)]) == 0
    document = json.loads(data.read_text())
    accepted, _ = generate_family(INDUSTRIAL, load_config(ROOT / 'config' / 'crane.yaml'),
                                  2, 1)
    family_crane = document['cranes'][1]
    assert family_crane['changes'] == json.loads(json.dumps(accepted[0].changes))
    lag = next(axis for axis in AXES if axis.name == 'drive_lag')
    assert len(family_crane['cells']) == len(lag.values)
    for cell in family_crane['cells']:  # the drawn crane, its lag replaced by the axis's
        assert cell['outcome'] in ('bounded', 'stopped', 'diverged'), cell
    assert 'the worst of the 1 family cranes:' in capsys.readouterr().out
