"""
The family-wide commands: ``evaluate``, ``tune``, ``payload-report`` and ``margins``.

The work is done by :mod:`crane_adaptive.study`; here are their options (``--help``; see
docs/usage.md and docs/identification.md) and their output.
"""

import argparse
from pathlib import Path
import sys
import time

from .arguments import (
    add_configuration, configuration, configuration_name, count, input_file, output_file,
    OUTPUTS, positive_float, positive_int, refuse)
from .progress import Progress
from ..core.config import AdaptationParameters, section_of
from ..core.controllers import CONTROLLER_KINDS
from ..study.combined import (
    combined, summary_table as combined_summary, worst_table, write_combined_json, write_section)
from ..study.evaluate import (
    apply_overrides, crane_table, describe_rate, evaluate, load_setting,
    plot_cdf, Runner, Setting, summary_table, SWING_FLAG_FACTOR, SWING_FLAG_FLOOR, write_json)
from ..study.family import CraneFamily, family_documentation, load_family
from ..study.margins import (
    AXES, AXIS_NAMES, LAWS, margins_table, sweep, write_report, write_sweep_json)
from ..study.payload_report import payload_report
from ..study.tune import HOLD_RATIO, MAX_SWING_DEG, PAYLOAD_CHECK_LIMIT, tune, write_params_file

DEFAULT_CRANES = 20
DEFAULT_DURATION = 600.0
DEFAULT_STORAGE = 'sqlite:///runs/tune.db'
MARGIN_CRANES = 1
MARGIN_DURATION = 100.0
MARGIN_FAMILY_DURATION = 60.0
MARGIN_CONFIG = Path('config/crane.yaml')  # margins' base crane, without a --config


def _engine(parser: argparse.ArgumentParser) -> None:
    """Add where the runs go (:func:`_runner`): --workers, and --dask or --scheduler."""
    parser.add_argument('--workers', type=positive_int, help='local process pool size, or '
                        'LocalCluster workers with --dask (default: the CPU count; 1 without '
                        '--dask: serial)')
    engine = parser.add_mutually_exclusive_group()
    engine.add_argument('--dask', action='store_true',
                        help='run on a Dask LocalCluster (of --workers processes)')
    engine.add_argument('--scheduler', metavar='ADDRESS', help='run on the Dask cluster of '
                        'this scheduler, e.g. tcp://10.0.0.5:8786')


def _common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--family', type=input_file, help='YAML file with a "family" block of '
                        'ranges (default: the built-in ranges, the same as config/family.yaml)')
    add_configuration(parser, assignments='override a parameter for every setting')
    parser.add_argument('--cranes', type=positive_int, default=DEFAULT_CRANES,
                        help=f'number of accepted cranes (default {DEFAULT_CRANES})')
    parser.add_argument('--seed', type=count, default=1, help='family seed (default 1)')
    parser.add_argument('--duration', type=positive_float, default=DEFAULT_DURATION,
                        help=f'simulated time per run in s (default {DEFAULT_DURATION:g})')
    parser.add_argument('--rate', type=positive_float,
                        help='control rate in Hz (default: simulation.rate)')
    _engine(parser)
    parser.add_argument('--json', type=output_file, help='write the results as JSON')


def add_commands(commands) -> None:
    """Add the evaluate, tune and payload-report subcommands to crane-adaptive's subparsers."""
    run = commands.add_parser(
        'evaluate', help='run N cranes of a family with given settings; distributions',
        description='Monte Carlo evaluation of controller settings on a crane family: '
                    'identification time, settled hold error against the oracle, max swing, '
                    'max |tau|, failures.')
    _common(run)
    run.add_argument('--settings', type=input_file, action='append', default=[], metavar='FILE',
                     help='a params file of settings to evaluate (repeatable; default: the '
                          'base configuration)')
    run.add_argument('--controller', choices=CONTROLLER_KINDS, default='adaptive',
                     help='control law of the evaluated runs (the oracle runs beside it)')
    run.add_argument('--plot', type=output_file,
                     help='write the CDF of identification time (PNG)')
    run.add_argument('--markdown', type=output_file,
                     help='write the tables as a Markdown report')
    tune = commands.add_parser(
        'tune', help='Optuna search of the estimator settings on a crane family',
        description='Search the estimator settings (crane_adaptive.study.tune.SEARCH_SPACE) '
                    'for the smallest 90th percentile of identification time on one family seed, '
                    "subject to a settled hold error within 1.1x the oracle's on every "
                    'crane; write the best as a params file and evaluate it on another seed.')
    _common(tune)
    tune.add_argument('--trials', type=positive_int, default=20,
                      help='trials to add to the study (default 20)')
    tune.add_argument('--storage', default=DEFAULT_STORAGE,
                      help=f'Optuna storage URL (default {DEFAULT_STORAGE}); an existing '
                           f'study resumes')
    tune.add_argument('--study', default='crane-tune', help='study name (default crane-tune)')
    tune.add_argument('--holdout-seed', type=count,
                      help='family seed of the held-apart evaluation (default: --seed + 1000)')
    tune.add_argument('--out', type=output_file, default=OUTPUTS / 'tuned.yaml',
                      help='params file of the tuned values (default runs/tuned.yaml)')
    tune.add_argument('--sampler-seed', type=count, default=0, help='TPE sampler seed')
    tune.add_argument('--hold-ratio', type=positive_float, default=HOLD_RATIO,
                      help="constraint: settled hold error <= this x the oracle's on every "
                           f'crane (default {HOLD_RATIO:g})')
    tune.add_argument('--max-swing', type=positive_float, default=MAX_SWING_DEG,
                      help=f'constraint: max swing in deg on every crane (default '
                           f'{MAX_SWING_DEG:g}), and at most max({SWING_FLAG_FLOOR:g} deg, '
                           f"{SWING_FLAG_FACTOR:g} x the frozen law's on the same crane)")
    tune.add_argument('--no-payload-check', action='store_true',
                      help='leave out the payload-step constraint (re-identification of a '
                           f'+50 %% step on the base crane within {PAYLOAD_CHECK_LIMIT:g} s, '
                           'without a reset)')
    report = commands.add_parser(
        'payload-report', help='the targets, payload changes and cost of adaptation '
                               '(the second half of docs/identification.md)',
        description='The second half of docs/identification.md: targets, payload changes, '
                    'the cost of adaptation.')
    report.add_argument('--family-json', type=input_file,
                        help="crane-adaptive evaluate's JSON of the paper and tuned settings")
    report.add_argument('--paper', type=input_file, default='config/paper.yaml')
    report.add_argument('--tuned', type=input_file, default='config/tuned.yaml')
    report.add_argument('--family', type=input_file, help='family ranges file')
    report.add_argument('--seed', type=count, default=1001)
    report.add_argument('--cranes', type=count, default=20,
                        help='cranes of the family run with the payload changes (0: none)')
    report.add_argument('--workers', type=positive_int)
    report.add_argument('--json', type=output_file)
    report.add_argument('--append', type=output_file,
                        help='Markdown file to append the report to (else stdout)')
    margins = commands.add_parser(
        'margins', help='sweep each departure of the plant from (2.1) for every law; margins',
        description="Sweep each departure of the plant from the controller's model (2.1) on "
                    'its own (drive lag, rope-length error, hook, rigging, cable mass, '
                    'friction, wind, initial sway) for every law, on the base crane and on '
                    "cranes of the family; report each law's margin per axis "
                    '(docs/margins.md). With --combined: the departures drawn together on '
                    'the industrial family, the distribution and the worst case per law.')
    add_configuration(margins, base=str(MARGIN_CONFIG), assignments='override a parameter '
                      'of the base crane')
    margins.add_argument('--family', type=input_file, help='family ranges file')
    margins.add_argument('--cranes', type=count, default=MARGIN_CRANES,
                         help=f'family cranes (default {MARGIN_CRANES}; 0: the base only)')
    margins.add_argument('--seed', type=count, default=1, help='family seed (default 1)')
    margins.add_argument('--duration', type=positive_float, default=MARGIN_DURATION,
                         help=f'simulated s on the base crane (default {MARGIN_DURATION:g})')
    margins.add_argument('--family-duration', type=positive_float,
                         default=MARGIN_FAMILY_DURATION,
                         help=f'simulated s on a family crane (default '
                              f'{MARGIN_FAMILY_DURATION:g})')
    margins.add_argument('--laws', nargs='+', choices=CONTROLLER_KINDS, default=list(LAWS))
    margins.add_argument('--axes', nargs='+', choices=AXIS_NAMES, default=list(AXIS_NAMES))
    _engine(margins)
    margins.add_argument('--combined', type=positive_int, metavar='POINTS',
                         help='instead of the sweep: POINTS of a Sobol design over the '
                              'departures drawn together, on --cranes cranes of --family '
                              '(default: the industrial family), --family-duration s each; '
                              'the --markdown file gets its section')
    margins.add_argument('--design-seed', type=count, default=1,
                         help='seed of the --combined design (default 1)')
    margins.add_argument('--json', type=output_file, help='write every cell as JSON')
    margins.add_argument('--markdown', type=output_file,
                         help='write the report (docs/margins.md)')
    margins.add_argument('--plots', type=Path,
                         help='folder of the per-axis plots, linked from --markdown (created)')


def _runner(arguments) -> Runner:
    dask = arguments.dask or arguments.scheduler is not None
    return Runner('dask' if dask else 'pool', arguments.workers, arguments.scheduler)


def _base(arguments) -> tuple:
    """Return the family, the base configuration and the --set overrides of a command."""
    return (load_family(arguments.family), *configuration(arguments))


def _rate(arguments, family, config) -> float | None:
    """Return --rate, else simulation.rate; None (each crane's) if the family draws it."""
    if arguments.rate is not None:
        return arguments.rate
    return None if family.draws_rate else config.simulation.rate


def run_evaluate(arguments, stream=None, out=None):
    """Run ``crane-adaptive evaluate``; return the :class:`Evaluation`."""
    stream = sys.stderr if stream is None else stream
    out = sys.stdout if out is None else out
    family, config, overrides = _base(arguments)
    rate = _rate(arguments, family, config)
    loaded = [load_setting(path) for path in arguments.settings] \
        or [Setting(configuration_name(arguments))]
    settings = [Setting(setting.name, {**setting.overrides, **overrides}, arguments.controller)
                for setting in loaded]
    for setting in settings:
        apply_overrides(config, setting.overrides)  # refuse a bad value before running
    with _runner(arguments) as runner:
        stream.write(f'crane-adaptive evaluate: {arguments.cranes} cranes of family seed '
                     f'{arguments.seed}, {len(settings)} setting(s), {arguments.duration:g} s '
                     f'at {describe_rate(rate)}, {runner.describe()}\n')
        evaluation = evaluate(family, config, settings, arguments.seed, arguments.cranes,
                              arguments.duration, rate, runner, Progress(stream))
    for member in evaluation.rejected:
        stream.write(f'  rejected crane {member.index}: {member.rejection}\n')
    for setting in evaluation.settings:
        out.write(crane_table(setting) + '\n\n')
    out.write(summary_table(evaluation.settings) + '\n')
    out.write(f'{len(evaluation.accepted)} cranes ({len(evaluation.rejected)} rejected) in '
              f'{evaluation.wall_time:.1f} s ({evaluation.backend})\n')
    if arguments.json is not None:
        write_json(arguments.json, evaluation.to_json())
    if arguments.plot is not None:
        plot_cdf(evaluation, arguments.plot)
    if arguments.markdown is not None:
        write_markdown(arguments.markdown, evaluation, arguments)
    return evaluation


def write_markdown(path: Path, evaluation, arguments) -> None:
    """Write the tables of an evaluation as a Markdown report (docs/identification.md)."""
    settings = ', '.join(f'`{setting["name"]}`' for setting in evaluation.settings)
    lines = [
        '# Identification on a crane family', '',
        'Generated by `make identification` (`crane-adaptive evaluate --markdown`, then '
        '`crane-adaptive payload-report --append`); do not edit.', '',
        f'{len(evaluation.accepted)} cranes of family seed {evaluation.seed} (a seed held '
        f'apart from tuning), {evaluation.duration:g} s at {describe_rate(evaluation.rate)}, '
        f'settings '
        f'{settings}; {len(evaluation.rejected)} drawn cranes rejected (assumptions). '
        f'Identification time: the first time after which theta_hat stays within 2 % (M) / '
        f'5 % (m) of the truth to the end of the run ("never": outside at the end). Hold '
        f'error: the settled hold error (max |x1 - x1d| from 5 s into each hold, over the '
        f"last 20 % of the run) divided by the oracle's on the same crane. Frozen: the max "
        f'swing of the frozen law (theta_hat(t0), no adaptation) on the same crane; a crane '
        f'whose max swing is above max({SWING_FLAG_FLOOR:g} deg, {SWING_FLAG_FACTOR:g} x the '
        f"frozen law's) is marked SWINGS. Max swing: the payload's (the rope's angle at the "
        f'trolley beside it where they differ: a hook, rigging, a heavy cable). Safe cmd: '
        f'seconds of the safe command (swing fault, stale input, a runaway); the failure '
        f'column says when the safety layer first took over. Quantiles are samples (inverted '
        f'CDF). Wall time '
        f'{evaluation.wall_time:.0f} s ({evaluation.backend}).', '',
        summary_table(evaluation.settings), '']
    if arguments.plot is not None:
        try:
            relative = arguments.plot.resolve().relative_to(path.resolve().parent)
        except ValueError:
            relative = arguments.plot
        lines += [f'![CDF of identification time]({relative.as_posix()})', '']
    lines += ['## Family', '', family_documentation(evaluation.family.model), '']
    for setting in evaluation.settings:
        lines += [f'## Setting `{setting["name"]}`', '',
                  'Overrides: ' + (', '.join(f'`{key} = {value}`'
                                             for key, value in setting['overrides'].items()
                                             if section_of(key) == 'controller')
                                   or 'none (the base configuration)'),
                  '', crane_table(setting), '']
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text('\n'.join(lines), encoding='utf-8')


def check_storage(url: str) -> None:
    """
    Refuse (one line) an Optuna storage URL that cannot be opened, before any trial runs.

    Not a database URL, a database without its driver, an SQLite file in a folder that does
    not exist (only the default's runs/ is created).
    """
    from sqlalchemy.engine import make_url
    from sqlalchemy.exc import ArgumentError, NoSuchModuleError

    try:
        parsed = make_url(url)
        parsed.get_dialect().import_dbapi()
    except ArgumentError:
        refuse('crane-adaptive tune', f'--storage {url}: not a database URL '
                                      f'(e.g. {DEFAULT_STORAGE})')
    except (ImportError, NoSuchModuleError) as error:
        refuse('crane-adaptive tune', f'--storage {url}: no driver for it ({error})')
    if parsed.get_backend_name() == 'sqlite' and parsed.database not in (None, '', ':memory:'):
        folder = Path(parsed.database).parent
        if folder == OUTPUTS:
            folder.mkdir(exist_ok=True)
        elif not folder.is_dir():
            refuse('crane-adaptive tune', f'--storage {url}: the folder {folder} does not '
                                          f'exist (create it first)')


def run_tune(arguments, stream=None, out=None):
    """Run ``crane-adaptive tune``; return (TuneResult, evaluations by seed)."""
    stream = sys.stderr if stream is None else stream
    out = sys.stdout if out is None else out
    family, config, overrides = _base(arguments)
    config = apply_overrides(config, overrides)
    rate = _rate(arguments, family, config)
    holdout = arguments.seed + 1000 if arguments.holdout_seed is None else arguments.holdout_seed
    if holdout == arguments.seed:
        refuse('crane-adaptive tune', '--holdout-seed must differ from --seed')
    if arguments.out == OUTPUTS / 'tuned.yaml':
        OUTPUTS.mkdir(exist_ok=True)  # the default's folder
    check_storage(arguments.storage)
    scope = (f'{arguments.cranes} cranes of family seed {arguments.seed}, '
             f'{arguments.duration:g} s at {describe_rate(rate)}')
    started = time.perf_counter()
    with _runner(arguments) as runner:
        stream.write(f'crane-adaptive tune: study {arguments.study!r} in {arguments.storage}, '
                     f'{arguments.trials} trial(s) of {scope}, {runner.describe()}\n')
        result = tune(family, config, arguments.seed, arguments.cranes, arguments.duration,
                      rate, arguments.trials, arguments.storage, arguments.study, runner,
                      arguments.sampler_seed, arguments.hold_ratio, stream=stream,
                      max_swing=arguments.max_swing,
                      payload_check=not arguments.no_payload_check)
        out.write(f'study {result.study_name!r}: {result.trials} trials in total\n')
        if result.best_values is None:
            out.write('no completed trial: nothing written\n')
            return result, {}
        constraint = (f"settled hold error within {arguments.hold_ratio:g}x the oracle's on "
                      f'every crane' if result.feasible else
                      f'NO FEASIBLE TRIAL: the least infeasible, settled hold error up to '
                      f"{arguments.hold_ratio + result.violation:.3g}x the oracle's")
        header = (f'Tuned by crane-adaptive tune (study {result.study_name}, trial '
                  f'{result.best_trial} of {result.trials}) on {scope}:\n'
                  f'p90 identification score {result.best_objective:.0f} s, {constraint}.\n'
                  f'Load on top of config/paper.yaml: --params-file config/paper.yaml '
                  f'--params-file <this file>, or crane-adaptive simulate --config <this file>.')
        # The values were tuned with the base's safeguards of adaptation: the file keeps them.
        safeguards = {} if config.adaptation == AdaptationParameters() else {
            name: value for name, value in config.to_parameters().items()
            if section_of(name) == 'adaptation'}
        if safeguards:
            header += ('\nTuned with the safeguards of adaptation of the base configuration '
                       "(adaptation.*, below): fill in your crane's data sheet there.")
        write_params_file(arguments.out, {**result.best_values, **safeguards}, header)
        status = 'feasible' if result.feasible else 'none feasible: least infeasible'
        out.write(f'best trial {result.best_trial} ({status}): p90 '
                  f'identification score {result.best_objective:.0f} s, '
                  f'{result.best_values}; wrote {arguments.out}\n')
        base_name = configuration_name(arguments)
        settings = [Setting(base_name, {}), Setting('tuned', dict(result.best_values))]
        evaluations = {}
        for seed, label in ((arguments.seed, 'tuned on'), (holdout, 'held apart')):
            evaluation = evaluate(family, config, settings, seed, arguments.cranes,
                                  arguments.duration, rate, runner)
            evaluations[seed] = evaluation
            out.write(f'\nfamily seed {seed} ({label}):\n'
                      + summary_table(evaluation.settings) + '\n')
    out.write(f'tune finished in {time.perf_counter() - started:.0f} s\n')
    if arguments.json is not None:
        write_json(arguments.json, {
            'study': result.study_name, 'storage': result.storage, 'trials': result.trials,
            'best_trial': result.best_trial, 'best_objective': result.best_objective,
            'feasible': result.feasible, 'violation': result.violation,
            'best_values': result.best_values,
            'evaluations': {str(seed): evaluation.to_json()
                            for seed, evaluation in evaluations.items()}})
    return result, evaluations


def run_payload_report(arguments, stream=None, out=None) -> None:
    """Run ``crane-adaptive payload-report``: append the report to a file, or print it."""
    stream = sys.stderr if stream is None else stream
    out = sys.stdout if out is None else out
    with Runner('pool', arguments.workers) as runner:
        text, document = payload_report(
            arguments.paper, arguments.tuned, arguments.family, arguments.seed,
            arguments.cranes, runner, arguments.family_json, Progress(stream), stream.write)
    if arguments.append is not None:
        with open(arguments.append, 'a', encoding='utf-8') as report:
            report.write('\n' + text + '\n')
    else:
        out.write(text + '\n')
    if arguments.json is not None:
        write_json(arguments.json, document)


def run_margins(arguments, stream=None, out=None):
    """Run ``crane-adaptive margins``; return the :class:`Sweep`."""
    stream = sys.stderr if stream is None else stream
    out = sys.stdout if out is None else out
    if arguments.plots is not None and arguments.markdown is None:
        refuse('crane-adaptive margins', '--plots draws the plots of the --markdown report: '
                                         'give --markdown too')
    base, overrides = configuration(arguments, [MARGIN_CONFIG])
    base = apply_overrides(base, overrides)
    if arguments.combined is not None:
        return run_combined(arguments, base, stream, out)
    axes = [axis for axis in AXES if axis.name in arguments.axes]
    with _runner(arguments) as runner:
        stream.write(f'crane-adaptive margins: {len(arguments.laws)} laws, {len(axes)} axes, '
                     f'the base crane and {arguments.cranes} of family seed {arguments.seed}, '
                     f'{runner.describe()}\n')
        result = sweep(base, load_family(arguments.family), arguments.cranes, arguments.seed,
                       arguments.duration, arguments.family_duration, arguments.laws, axes,
                       runner, Progress(stream))
    out.write(margins_table(result, result.margins(0)) + '\n')
    if len(result.cranes) > 1:
        out.write(f'\nthe worst of the {len(result.cranes) - 1} family cranes:\n'
                  + margins_table(result, result.family_margins()) + '\n')
    diverged = result.diverged_while_commanding()
    out.write(f'{sum(len(crane["cells"]) for crane in result.cranes)} runs in '
              f'{result.wall_time:.0f} s; {len(diverged)} diverged\n')
    if arguments.json is not None:
        write_sweep_json(result, arguments.json)
    if arguments.markdown is not None:
        write_report(result, arguments.markdown, arguments.plots, _margins_command())
    return result


def _margins_command() -> str:
    """Return the margins command line as run (for the generated report)."""
    return ' '.join(['crane-adaptive margins', *sys.argv[2:]]) \
        if sys.argv[1:2] == ['margins'] else 'crane-adaptive margins'


def run_combined(arguments, base, stream, out):
    """Run ``crane-adaptive margins --combined``; return the :class:`Combined`."""
    if arguments.cranes < 1:
        raise SystemExit('crane-adaptive margins: --combined runs on family cranes: give '
                         '--cranes 1 or more')
    family = load_family(arguments.family) if arguments.family is not None \
        else CraneFamily(model='industrial')
    with _runner(arguments) as runner:
        stream.write(f'crane-adaptive margins --combined: {arguments.combined} points '
                     f'(design seed {arguments.design_seed}) x {len(arguments.laws)} laws on '
                     f'{arguments.cranes} cranes of family seed {arguments.seed} '
                     f'({family.model}), {arguments.family_duration:g} s, '
                     f'{runner.describe()}\n')
        result = combined(base, family, arguments.cranes, arguments.seed, arguments.combined,
                          arguments.design_seed, arguments.family_duration, arguments.laws,
                          runner=runner, progress=Progress(stream))
    out.write(combined_summary(result) + '\n\n' + worst_table(result) + '\n')
    out.write(f'{sum(len(crane["runs"]) for crane in result.cranes)} runs in '
              f'{result.wall_time:.0f} s\n')
    if arguments.json is not None:
        write_combined_json(result, arguments.json)
    if arguments.markdown is not None:
        write_section(result, arguments.markdown, _margins_command())
    return result


COMMANDS = {'evaluate': run_evaluate, 'tune': run_tune, 'payload-report': run_payload_report,
            'margins': run_margins}
