"""
The design from the data sheet across the industrial family: which cranes it sets up (D27).

Each accepted crane of the family (D24, :func:`~.family.generate_family`) has the data sheet its
maker would state (:func:`datasheet_of`: the trolley, the rated load, the hook, the rope and the
rigging, the drive's force, lag and rate limit, the loop's rate and delay, the moves, the
friction), with the entries the family does not draw given for every crane alike (the rope's
bending, the hook's joint, the swing sensor: ``entries``). :func:`design_scan` runs the
design's choice of pole (:func:`~crane_adaptive.core.design.choose_pole`: the linearised loop's
margins at the empty hook and at the rated load) on each; the simulated check is not run here.

``python -m crane_adaptive.study.designed --cranes 24 --seed 7 --set hook_joint_damping=2000``
prints one line per crane and the count designed (docs/derivation.md, D27, has the figures:
0 of 24 as the family draws them, 22 of 24 with the rope's bending, the hook's joint and the
payload's line; about 25 s per crane of 19 links).
"""

import argparse
import math
import sys
from typing import Any, Mapping, Sequence

from .family import generate_family, load_family
from ..core.config import CraneConfig, parse_assignment
from ..core.design import choose_pole, DataSheet, design_targets, DesignError, robustness


def datasheet_of(parameters: Mapping[str, Any], **entries: Any) -> DataSheet:
    """Return the data sheet of a family crane's drawn ``parameters``, with ``entries`` on top."""
    sheet = {
        'trolley_mass': parameters['crane.trolley_mass'],
        'rated_load': parameters['adaptation.rated_load'],
        'hook_mass': parameters['plant.hook_mass'],
        'rope_length': parameters['plant.cable_length'],
        'rigging_length': parameters['plant.rigging_length'],
        'rope_mass': parameters['plant.cable_mass'],
        'rope_links': int(parameters['plant.cable_links']),
        'drive_force': parameters['faults.actuator_limit'],
        'drive_time_constant': parameters['plant.drive_time_constant'],
        'drive_rate_limit': parameters['plant.drive_rate_limit'],
        'rate': parameters['simulation.rate'],
        'delay': parameters['faults.input_delay'],
        'speed': parameters['reference.rate_limit'],
        'travel': 2.0 * parameters['reference.amplitude'],
        'move_period': parameters['reference.period'],
        'coulomb_friction': parameters['plant.coulomb_friction'],
        'static_friction': parameters['plant.static_friction'],
    }
    return DataSheet(**{**sheet, **entries})


def design_row(sheet: DataSheet) -> dict:
    """Return the pole :func:`choose_pole` takes for ``sheet`` and its margins, or the refusal."""
    try:
        candidate = choose_pole(sheet)
    except DesignError as error:
        return {'designed': False, 'refusal': str(error)}
    targets = design_targets(sheet)
    worst = candidate.worst
    return {'designed': True, 'pole': candidate.pole,
            'filter_gain': candidate.config.controller.filter_gain,
            'score': min(robustness(margins, targets) for margins in candidate.margins.values()),
            'phase_deg': worst.phase, 'gain_db': worst.gain, 'delay_margin_s': worst.delay}


def design_scan(family_path, seed: int, cranes: int,
                entries: Mapping[str, Any] | None = None) -> list:
    """Design ``cranes`` accepted cranes of the family (seed ``seed``); one row per crane."""
    family = load_family(family_path)
    accepted, _ = generate_family(family, CraneConfig(), seed, cranes)
    rows = []
    for member in accepted:
        sheet = datasheet_of(member.changes, **(entries or {}))
        rows.append({'index': member.index, 'rope_length': sheet.rope_length,
                     'suspended': sheet.hook_mass + member.changes['crane.payload_mass'],
                     'rate': sheet.rate, 'delay': sheet.delay, **design_row(sheet)})
    return rows


def describe(row: Mapping[str, Any]) -> str:
    """Return one line of a crane's row."""
    crane = (f'crane {row["index"]:3d}: rope {row["rope_length"]:5.1f} m, '
             f'{row["suspended"] / 1000.0:5.1f} t hung, {row["rate"]:5.1f} Hz, '
             f'delay {row["delay"]:.3f} s: ')
    if not row['designed']:
        return crane + 'refused (' + row['refusal'].rsplit('(', 1)[-1]
    return crane + (f'p = {row["pole"]:.3f} rad/s, PM {row["phase_deg"]:.1f} deg, GM '
                    f'{row["gain_db"]:.1f} dB, DM {row["delay_margin_s"]:.3f} s '
                    f'(score {row["score"]:.2f})')


def main(argv: Sequence[str] | None = None) -> int:
    """Print the design of each crane of the family and how many are designed."""
    parser = argparse.ArgumentParser(prog='python -m crane_adaptive.study.designed',
                                     description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--family', default='config/industrial_family.yaml')
    parser.add_argument('--seed', type=int, default=7)
    parser.add_argument('--cranes', type=int, default=40)
    parser.add_argument('--set', action='append', default=[], metavar='ENTRY=VALUE',
                        help='a data-sheet entry for every crane (repeatable)')
    arguments = parser.parse_args(argv)
    entries = dict(parse_assignment(text) for text in arguments.set)
    rows = design_scan(arguments.family, arguments.seed, arguments.cranes, entries)
    for row in rows:
        print(describe(row))
    designed = [row for row in rows if row['designed']]
    scores = sorted(row['score'] for row in designed)
    median = scores[len(scores) // 2] if scores else math.nan
    print(f'designed {len(designed)} of {len(rows)} (seed {arguments.seed}, entries '
          f'{entries or "none"}); median score of the designed {median:.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
