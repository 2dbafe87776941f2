"""
``crane-adaptive design``: the params file of a crane, from its data sheet (D27).

The work is :mod:`crane_adaptive.core.design`; here are its options (one per data-sheet entry,
on top of the ``datasheet:`` file), its output and the params file it writes.
"""

from dataclasses import fields
import json
import math
from pathlib import Path
import sys

from .arguments import input_file, output_file, positive_float
from ..core.config import SWING_SENSORS
from ..core.controllers import CONTROLLER_KINDS
from ..core.design import DataSheet, design, design_report, DesignError, load_datasheet
from ..study.tune import write_params_file

# What the design writes: the sections it sets (the rest keeps config/paper.yaml's values).
WRITTEN_SECTIONS = ('crane', 'controller', 'reference', 'disturbance', 'simulation', 'safety',
                    'adaptation', 'faults', 'plant', 'baselines')


def add_design_command(commands) -> None:
    """Add the design subcommand to crane-adaptive's subparsers."""
    run = commands.add_parser(
        'design', help="write a crane's params file from its data sheet, margins stated",
        description="Choose the reference model's pole, the filter and estimator settings, the "
                    "safeguards and the baselines from the crane's data sheet; state the "
                    'stability margins of the linearised loop (sampling, delay, drive lag, hook '
                    'and rope modes); check the design by simulating it on the structured '
                    'plant, and write it only if the check keeps the crane (docs/usage.md, '
                    'docs/derivation.md D27).')
    run.add_argument('datasheet', type=input_file, nargs='?',
                     help='YAML file with a "datasheet:" mapping (entries: the options below)')
    for spec in fields(DataSheet):
        if spec.name == 'swing_sensor':
            run.add_argument('--swing-sensor', choices=SWING_SENSORS, default=None,
                             help=f'data sheet: what the swing sensor measures (plant.'
                                  f'swing_sensor; default {spec.default})')
            continue
        run.add_argument(f'--{spec.name.replace("_", "-")}', dest=spec.name,
                         type=float, default=None, metavar='X',
                         help=f'data sheet: {spec.name} (default {spec.default:g})')
    run.add_argument('--out', type=output_file, default=Path('runs/designed.yaml'),
                     help='the params file (default runs/designed.yaml; an --out of your own '
                          'goes into a folder that exists)')
    run.add_argument('--report', type=output_file, help='write the design, margins, schedule and '
                     'check as JSON')
    run.add_argument('--check-duration', type=positive_float, default=300.0,
                     help='simulated seconds of the check on the structured plant (default 300)')
    run.add_argument('--check-laws', nargs='*', default=['adaptive'],
                     choices=CONTROLLER_KINDS, metavar='LAW',
                     help='laws run in the check beside the adaptive one, e.g. lqr zvd energy '
                          '(only the adaptive law can refuse the design)')


def _margin_lines(stated: dict) -> list:
    lines = []
    for case, margins in stated.items():
        lines.append(f'{case:>6}: PM {margins["phase"]:.1f} deg at {margins["crossover"]:.3g} '
                     f'rad/s, GM +{margins["gain_up"]:.1f}/{margins["gain_down"]:.1f} dB, '
                     f'delay margin {margins["delay"]:.3f} s (unstable at '
                     f'+{margins["delay_periods"]} periods)')
    return lines


def _header(report: dict) -> str:
    sheet = report['datasheet']
    targets = report['targets']
    lines = ['Written by crane-adaptive design (docs/derivation.md, D27) from the data sheet:',
             ', '.join(f'{name} {value:g}' if isinstance(value, (int, float))
                       else f'{name} {value}' for name, value in sheet.items()) + '.',
             f'Reference-model poles: fourfold at -{report["pole"]:.4g} rad/s, K = '
             f'{[round(gain, 6) for gain in report["gains"]]}.',
             f'Stated margins of the linearised loop (targets: PM {targets["phase_deg"]:g} '
             f'deg, GM {targets["gain_db"]:g} dB, delay {targets["delay_s"]:.3g} s):',
             *_margin_lines(report['margins']),
             'The baselines, designed by the same rule (the worse load; smc: at the pole):',
             *_margin_lines(report['baseline_margins']),
             'Gain schedule over the hoist range (D27: p(l) chosen by the same rule at each '
             'rope length;',
             'the controller takes one l: use the row of the rope it runs on):',
             '  rope [m]  l [m]  pole [rad/s]  filter_gain  window [s]  PM [deg]  GM [dB]  '
             'DM [s]']
    for row in report['schedule']:
        lines.append(f'  {row["rope_length"]:8.3g} {row["model_length"]:6.3g} '
                     f'{row["pole"]:13.4g} {row["filter_gain"]:12.4g} {row["window"]:11.4g} '
                     f'{row["phase_deg"]:9.1f} {row["gain_db"]:8.1f} '
                     f'{row["delay_margin_s"]:7.3f}')
    lines.append('  K(l) = -[p^4, 4 p^3, 6 p^2, 4 p], filter_gain = p k/p, window = 20 / p, '
                 'adaptation_gain = 1e4 p / 2')
    lines.append('Simulated check on the structured plant:')
    for law, result in report['check'].items():
        lines.append(f'  {law}: {_check_line(result)}')
    lines.append('Load on top of config/paper.yaml: --params-file config/paper.yaml '
                 '--params-file <this file>, or crane-adaptive simulate --config <this file>.')
    return '\n'.join(lines)


def _check_line(result: dict) -> str:
    if result['diverged']:
        return f'diverged ({result["diverged"]})'
    flags = ' runaway stopped' if result['runaway'] else ''
    flags += ' faulted' if result['fault'] else ''
    return (f'max payload swing {result["max_swing_deg"]:.2f} deg, residual '
            f'{result["residual_swing_deg"]:.2f} deg, settled error '
            f'{result["settled_error_m"]:.4f} m{flags}')


def run_design(arguments, stream=None) -> Path | None:
    """Design, check and write; a refused design is one line on stderr and no file."""
    stream = sys.stderr if stream is None else stream
    overrides = {spec.name: getattr(arguments, spec.name) for spec in fields(DataSheet)}
    overrides['rope_links'] = None if overrides['rope_links'] is None \
        else int(overrides['rope_links'])
    sheet = load_datasheet(arguments.datasheet, overrides)
    try:
        result = design(sheet, check_duration=arguments.check_duration,
                        check_laws=arguments.check_laws)
    except DesignError as error:
        stream.write(f'crane-adaptive design: refused: {error}\n')
        return None
    report = design_report(result)
    header = _header(report)
    stream.write(header + '\n')
    parameters = result.config.to_parameters()
    values = {name: value for name, value in parameters.items()
              if name.split('.')[0] in WRITTEN_SECTIONS}
    path = write_params_file(arguments.out, values, header)
    if arguments.report is not None:
        arguments.report.write_text(json.dumps(report, indent=2, default=_plain) + '\n',
                                    encoding='utf-8')
    stream.write(f'  params file: {path}\n')
    return path


def _plain(value):
    """JSON for numpy scalars and infinities' stand-ins."""
    number = float(value)
    return number if math.isfinite(number) else str(number)
