"""
The margins sweep (study/margins.py) and the runaway detector on the runaways it finds.

The margin of a law on an axis, from the cells it holds; a small sweep end to end (its JSON
and Markdown); the measured runaway of a drive lag beyond the law's margin, stopped by the
supervisor with the reason (D23), where without the detector the same run loses the crane;
and the detector silent on bounded runs of the sweep and the family.
"""

from dataclasses import replace
import json
import math

from crane_adaptive.cli import main
from crane_adaptive.core.config import CraneConfig, load_config
from crane_adaptive.core.loop import RUNAWAY
from crane_adaptive.core.simulator import MODE_CODES, simulate
from crane_adaptive.study.margins import AXES, Axis, AXIS_NAMES, margin
import numpy as np
import pytest

TWO_SIDED = Axis('error', 'error', '%', (-20.0, -10.0, 0.0, 10.0, 20.0, 30.0), 0.0,
                 lambda value, config: {})
ONE_SIDED = Axis('lag', 'lag', 's', (0.0, 0.1, 0.2, 0.5), 0.0, lambda value, config: {})


def test_the_margin_is_the_last_departure_held_without_a_gap_on_each_side():
    held = {-20.0: True, -10.0: True, 0.0: True, 10.0: True, 20.0: False, 30.0: True}
    assert margin(TWO_SIDED, held) == (-20.0, 10.0)  # 30 % held again does not count
    assert margin(TWO_SIDED, {**held, -10.0: False}) == (0.0, 10.0)
    assert margin(ONE_SIDED, {0.0: True, 0.1: True, 0.2: True, 0.5: True}) == (0.0, 0.5)
    low, high = margin(ONE_SIDED, {0.0: False, 0.1: True})
    assert math.isnan(low) and math.isnan(high)  # fails on (2.1) itself


def test_every_axis_starts_from_none_and_none_is_the_plain_plant():
    config = load_config('config/crane.yaml')
    for axis in AXES:
        assert axis.none in axis.values and axis.overrides(axis.none, config) == {}
        for value in axis.values:
            if value != axis.none:  # each departure changes the plant only
                changed = axis.overrides(value, config)
                assert changed and all(name.startswith(('plant.', 'simulation.initial_state'))
                                       for name in changed), (axis.name, changed)


def test_a_small_sweep_end_to_end_writes_the_margins_json_and_report(tmp_path):
    report, data = tmp_path / 'margins.md', tmp_path / 'margins.json'
    assert main(['margins', '--config', 'config/crane.yaml', '--cranes', '1',
                 '--duration', '60', '--family-duration', '40', '--laws', 'adaptive', 'lqr',
                 '--axes', 'initial_sway', '--workers', '1', '--json', str(data),
                 '--markdown', str(report), '--plots', str(tmp_path / 'plots')]) == 0
    document = json.loads(data.read_text())
    cells = document['cranes'][0]['cells']
    sway = next(axis for axis in AXES if axis.name == 'initial_sway')
    assert len(document['cranes']) == 2 and len(cells) == 2 * len(sway.values)
    for cell in cells:  # the load starts at the sway: the max swing is at least that
        assert cell['max_swing_deg'] >= cell['value'] - 1e-6
        assert cell['outcome'] == 'bounded' and cell['runaway_time'] is None
    text = report.read_text()
    assert "## Margins on the paper's crane" in text and '| adaptive |' in text
    assert (tmp_path / 'plots' / 'initial_sway.png').stat().st_size > 1000


def _lagged(lag: float, **safety) -> object:
    config = load_config('config/crane.yaml')
    config = config.with_parameters(plant={'drive_time_constant': lag}, safety=safety,
                                    simulation={'plant_max_step': 0.01})
    return config


def test_the_detector_stops_the_measured_runaway_of_a_drive_lag_with_its_reason():
    """Behind a 0.5 s drive lag the law loses the crane (margins.md); D23's detector stops it."""
    from crane_adaptive.core.plant import SimulationDiverged

    try:  # without the detector: the swing the law then runs into
        unguarded = simulate(_lagged(0.5, runaway_periods=0), duration=100.0)
        lost = float(np.degrees(np.abs(unguarded.payload_swing).max()))
    except SimulationDiverged:
        lost = 90.0
    assert lost > 45.0
    guarded = simulate(_lagged(0.5), duration=100.0)
    mode = guarded['mode']
    stopped = np.flatnonzero(mode == MODE_CODES[RUNAWAY])
    assert stopped.size and np.all(mode[stopped[0]:] == MODE_CODES[RUNAWAY])  # latched
    assert np.all(guarded['force'][stopped[0]:] == 0.0)  # the safe command from then on
    before = np.degrees(np.abs(guarded.payload_swing[:stopped[0]]).max())
    assert before < 30.0 < lost  # seen coming, well before the crane is lost


@pytest.mark.parametrize('law', ['adaptive', 'oracle', 'frozen', 'lqr', 'energy', 'zv', 'zvd',
                                 'smc'])
def test_the_detector_is_silent_on_bounded_runs(law):
    """The nominal crane, a 0.1 s drive lag, a 30 deg initial sway, two family cranes."""
    from crane_adaptive.study.family import CraneFamily, generate_family

    base = load_config('config/crane.yaml')
    swayed = replace(base, simulation=replace(base.simulation,
                                              initial_state=(0.0, 0.0, math.radians(30), 0.0)))
    accepted, _ = generate_family(CraneFamily(), base, 1, 2)
    for config in (base, _lagged(0.1), swayed, *(member.config for member in accepted)):
        assert isinstance(config, CraneConfig)
        result = simulate(config, duration=120.0, controller_kind=law)
        assert not np.any(result['mode'] == MODE_CODES[RUNAWAY])


def test_the_detector_stops_the_lqr_whipping_a_heavy_rope_before_it_diverges():
    """The LQR on a 19-link rope of 5 % of the payload, the sweep's runaway: stopped in 5 s."""
    from crane_adaptive.core.plant import SimulationDiverged

    base = load_config('config/crane.yaml')
    heavy = {**base.to_parameters(), **AXES[AXIS_NAMES.index('cable_mass')].overrides(
        0.05, base), 'simulation.plant_max_step': 0.01}
    unguarded = CraneConfig.from_parameters({**heavy, 'safety.runaway_rate': 0.0,
                                             'safety.runaway_periods': 0})
    with pytest.raises(SimulationDiverged) as caught:  # the whip loses the crane ...
        simulate(unguarded, duration=20.0, controller_kind='lqr')  # past 90 deg at 16.3 s
    assert caught.value.verdict == 'physics'  # ... at a finer plant step too
    guarded = simulate(CraneConfig.from_parameters(heavy), duration=30.0,
                       controller_kind='lqr')
    mode = guarded['mode']
    stopped = np.flatnonzero(mode == MODE_CODES[RUNAWAY])
    assert stopped.size and np.all(mode[stopped[0]:] == MODE_CODES[RUNAWAY])
    assert np.all(guarded['force'][stopped[0]:] == 0.0)
    assert guarded['t'][stopped[0]] < 5.0
    # the payload stays where it was when the law was stopped: bounded to the end, below 10 deg
    assert np.degrees(np.abs(guarded.payload_swing).max()) < 10.0
