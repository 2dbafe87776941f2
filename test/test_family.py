"""The crane family: reproducible draws within the ranges, rejections with their reasons."""

import math
from pathlib import Path

from crane_adaptive.core.config import ConfigError, CraneConfig
from crane_adaptive.study.family import (
    assumption_violations, CraneFamily, DEFAULT_FAMILY, draw_changes, family_member,
    FAMILY_PARAMETERS, generate_family, load_family, reference_model_extremes)
import pytest

ROOT = Path(__file__).resolve().parents[1]
PAPER = CraneConfig()


def test_the_same_seed_gives_the_same_cranes_whatever_the_count():
    first, _ = generate_family(DEFAULT_FAMILY, PAPER, 7, 5)
    again, _ = generate_family(DEFAULT_FAMILY, PAPER, 7, 12)
    assert [member.changes for member in first] == [member.changes for member in again[:5]]
    assert [member.config for member in first] == [member.config for member in again[:5]]
    other, _ = generate_family(DEFAULT_FAMILY, PAPER, 8, 5)
    assert [member.changes for member in other] != [member.changes for member in first]
    # A crane depends on (seed, index) only: drawn alone, it is the same.
    assert family_member(DEFAULT_FAMILY, PAPER, 7, first[3].index).changes == \
        first[3].changes


def test_draws_lie_in_their_ranges_and_set_the_configuration():
    family = DEFAULT_FAMILY
    for index in range(50):
        changes = draw_changes(family, 3, index)
        for parameter in FAMILY_PARAMETERS:
            low, high = family.ranges[parameter.name]
            if parameter.relative_to:  # the data sheet: relative to the drawn masses
                ratio = changes[parameter.target] / changes[parameter.relative_to]
                assert low - 1e-12 <= ratio - parameter.offset <= high + 1e-12
            elif parameter.target:
                assert low <= changes[parameter.target] <= high
        low, high = family.ranges['initial_estimate_error']
        for position, name in enumerate(('crane.trolley_mass', 'crane.payload_mass')):
            error = changes['controller.initial_estimate'][position] / changes[name] - 1.0
            assert low - 1e-12 <= error <= high + 1e-12
    member = family_member(family, PAPER, 3, 0)
    assert member.accepted
    assert member.config.crane.trolley_mass == member.changes['crane.trolley_mass']
    assert member.config.controller.window == PAPER.controller.window  # not drawn
    tuned = member.config_for(PAPER.with_parameters(controller={'window': 40.0}))
    assert tuned.controller.window == 40.0
    assert tuned.crane == member.config.crane


def test_the_papers_crane_satisfies_the_assumptions():
    assert assumption_violations(PAPER, min_hold=10.0) == []
    swing, term = reference_model_extremes(PAPER)
    assert math.degrees(swing) == pytest.approx(5.2, abs=0.2)  # the measured max |x3|
    assert 1e-4 < term < 5e-3


def test_a_disturbance_that_does_not_decay_breaks_assumption_3():
    config = PAPER.with_parameters(disturbance={'decay_rate': 0.0})
    reasons = assumption_violations(config)
    assert len(reasons) == 1 and reasons[0].startswith('Assumption 3')
    assert assumption_violations(config.with_parameters(disturbance={'amplitude': 0.0})) == []


def test_rejections_name_their_reason():
    strict = CraneFamily(assumption2_limit=1e-6)
    member = family_member(strict, PAPER, 1, 0)
    assert not member.accepted and member.config is None
    assert 'Assumption 2' in member.rejection
    narrow_swing = PAPER.with_parameters(safety={'swing_limit': math.radians(1.0)})
    assert 'Assumption 1' in family_member(DEFAULT_FAMILY, narrow_swing, 1, 0).rejection
    heavy = CraneFamily(ranges={'trolley_mass': (2.0e5, 3.0e5)})
    rejection = family_member(heavy, PAPER, 1, 0).rejection
    assert 'projection bounds' in rejection and 'M =' in rejection
    short = CraneFamily(ranges={'reference_period': (20.0, 21.0),
                                'reference_amplitude': (9.0, 10.0)})
    assert 'holds' in family_member(short, PAPER, 1, 0).rejection
    with pytest.raises(ConfigError, match='narrow the family ranges'):
        generate_family(heavy, PAPER, 1, 2)


def test_rejected_cranes_are_reported_and_skipped_deterministically():
    family = CraneFamily(ranges={'reference_period': (30.0, 40.0)})  # some holds too short
    accepted, rejected = generate_family(family, PAPER, 5, 10)
    assert len(accepted) == 10 and rejected
    assert all(member.accepted for member in accepted)
    assert all('holds' in member.rejection for member in rejected)
    indices = sorted(member.index for member in accepted + rejected)
    assert indices == list(range(len(indices)))  # every draw is one or the other
    again = generate_family(family, PAPER, 5, 10)
    assert [member.index for member in again[1]] == [member.index for member in rejected]


def test_invalid_ranges_are_refused():
    with pytest.raises(ConfigError, match='must be positive'):
        CraneFamily(ranges={'payload_mass': (-1.0, 10.0)})
    with pytest.raises(ConfigError, match='low <= high'):
        CraneFamily(ranges={'cable_length': (2.0, 1.0)})
    with pytest.raises(ConfigError, match='unknown family parameter'):
        CraneFamily(ranges={'rope': (1.0, 2.0)})


def test_the_shipped_family_file_holds_the_defaults(tmp_path):
    assert load_family(ROOT / 'config' / 'family.yaml') == DEFAULT_FAMILY
    path = tmp_path / 'family.yaml'
    path.write_text('family:\n  cable_length: [1.0, 2.0]\n  assumption2_limit: 1e-2\n')
    family = load_family(path)
    assert family.ranges['cable_length'] == (1.0, 2.0)
    assert family.assumption2_limit == 0.01
    assert family.ranges['payload_mass'] == DEFAULT_FAMILY.ranges['payload_mass']
    path.write_text('cable_length: [1.0, 2.0]\n')
    with pytest.raises(ConfigError, match='"family"'):
        load_family(path)
