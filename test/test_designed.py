"""The design across the industrial family (study/designed.py): each crane's data sheet."""

from pathlib import Path

from crane_adaptive.core.config import CraneConfig
from crane_adaptive.core.design import configure, DataSheet
from crane_adaptive.study.designed import datasheet_of, describe, design_row
from crane_adaptive.study.family import CraneFamily, generate_family
import pytest

ROOT = Path(__file__).resolve().parents[1]
SEED = 3
SHEET_PLANT = ('cable_length', 'cable_mass', 'cable_links', 'hook_mass', 'rigging_length',
               'drive_time_constant', 'drive_rate_limit', 'coulomb_friction',
               'static_friction')


def test_a_family_cranes_data_sheet_sets_up_that_crane():
    """configure(datasheet_of(crane)) is the crane: its plant, timing, drive and moves."""
    accepted, _ = generate_family(CraneFamily(model='industrial'), CraneConfig(), SEED, 6)
    for member in accepted:
        crane = member.config
        sheet = datasheet_of(member.changes, hook_joint_damping=500.0)
        designed = configure(sheet, 1.0)
        for name in SHEET_PLANT:
            assert getattr(designed.plant, name) == pytest.approx(
                getattr(crane.plant, name), rel=1e-12), (member.index, name)
        assert designed.plant.hook_joint_damping == 500.0
        assert designed.crane.trolley_mass == crane.crane.trolley_mass
        assert designed.crane.cable_length == pytest.approx(crane.crane.cable_length)
        assert designed.simulation.rate == crane.simulation.rate
        assert designed.faults.input_delay == pytest.approx(crane.faults.input_delay)
        assert designed.safety.max_effort == crane.safety.max_effort
        assert designed.reference.rate_limit == crane.reference.rate_limit
        assert designed.reference.amplitude == pytest.approx(crane.reference.amplitude)
        assert designed.reference.period == crane.reference.period


def test_a_design_row_gives_the_pole_and_margins_or_the_refusal():
    designed = design_row(DataSheet())  # the paper's crane: the paper's design
    assert designed['designed'] and designed['pole'] == pytest.approx(2.0)
    assert designed['score'] >= 1.0 and designed['phase_deg'] > 45.0
    line = describe({'index': 0, 'rope_length': 1.0, 'suspended': 800.0, 'rate': 100.0,
                     'delay': 0.0, **designed})
    assert 'p = 2.000 rad/s' in line and 'score' in line
    refused = design_row(DataSheet(rope_length=10.0, rope_mass=1500.0, rope_links=19,
                                   trolley_mass=10000.0, rated_load=45000.0,
                                   hook_mass=10000.0, drive_force=1e5, rate=20.0))
    assert not refused['designed'] and 'no reference-model pole' in refused['refusal']
    assert 'refused (best' in describe({'index': 1, 'rope_length': 10.0, 'suspended': 55000.0,
                                        'rate': 20.0, 'delay': 0.0, **refused})
