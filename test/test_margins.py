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
from crane_adaptive.core.config import load_config
from crane_adaptive.core.loop import RUNAWAY
from crane_adaptive.core.simulator import MODE_CODES, simulate
from crane_adaptive.study.margins import AXES, Axis, CellTask, margin, run_cell, sweep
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
