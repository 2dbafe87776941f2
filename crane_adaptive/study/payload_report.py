"""
The second half of docs/identification.md: targets, payload changes, the cost of adaptation.

Run by ``make identification`` after ``crane-adaptive evaluate`` has written the family part.
Every figure is measured here, with the runs of :func:`crane_adaptive.study.evaluate.run_task`:

- the targets of identification: the paper's scenario with the tuned settings (identification time,
  settled hold error against the oracle), the held-apart family of the evaluate step (median
  identification time against the paper's settings, cranes diverging or more than 10 % worse
  in settled hold error than with the paper's settings), and a +50 % payload step after
  convergence (re-identification with a reset, D15, and with forgetting alone, D14);
- re-identification after several payload changes (the ``payload_changes`` scenario: lift,
  move, set down, lift) on the paper's crane and, through :func:`evaluate`, on the family;
- the control cost of faster adaptation: hold error, swing, force and, with the ``noise``
  fault, how much of the sensor noise reaches the drive.
"""

import json
import math
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from .evaluate import (
    apply_overrides, distribution, evaluate, format_number, format_seconds, json_safe,
    load_setting, Runner, RunTask, Setting)
from .family import load_family
from ..core.config import ConfigError, CraneConfig, load_config
from ..core.scenarios import PAYLOAD_CHANGE_FACTORS, PAYLOAD_CHANGE_TIMES, scenario

TARGET_IDENTIFICATION = 300.0  # s, the paper's scenario with the tuned settings
TARGET_HOLD_VS_ORACLE = 1.1
TARGET_MEDIAN_FACTOR = 0.5  # tuned median identification time <= 0.5 x the paper's
TARGET_HOLD_VS_PAPER = 1.1  # no crane more than 10 % worse than with the paper's settings
TARGET_REIDENTIFY_RESET = 300.0  # s after the step, with a reset
TARGET_REIDENTIFY_FORGETTING = 600.0  # s after the step, forgetting alone
CLEAN_DURATION = 2000.0
STEP_TIME = 800.0  # the single +50 % step, after the tuned settings' first identification
STEP_DURATION = 1600.0
CHANGES_DURATION = scenario('payload_changes').changes['simulation']['duration']
RESET = {'simulation.estimate_reset': 'payload_steps'}
STEP = {'faults.payload_step_time': STEP_TIME, 'faults.payload_step_factor': 1.5}
CHANGES = {'faults.payload_step_times': list(PAYLOAD_CHANGE_TIMES),
           'faults.payload_step_factors': list(PAYLOAD_CHANGE_FACTORS)}
NOISE = {f'faults.{key}': (list(value) if isinstance(value, tuple) else value)
         for key, value in scenario('noise').changes['faults'].items()}


def _with_unit(value) -> str:
    text = format_seconds(value)
    return text if text in ('never', '-') else f'{text} s'


def _first(row: Mapping[str, Any]) -> float:
    """Return the first re-identification time of ``row`` (inf: never, or it diverged)."""
    times = row['reidentification_times']
    return times[0] if times else math.inf


def _times(row: Mapping[str, Any]) -> str:
    """Format the re-identification times of ``row`` (:func:`_measured` says if it diverged)."""
    return ', '.join(format_seconds(value) for value in row['reidentification_times'])


def _value(value) -> str:
    """Format a setting's value: a number to 4 significant digits, a choice as it is."""
    return value if isinstance(value, str) else f'{value:.4g}'


def _degrees(value: float) -> str:
    """Format an angle in deg to 0.1 ('-' if there is none: every run diverged)."""
    return f'{value:.1f}' if math.isfinite(value) else '-'


def _mark(ok: bool) -> str:
    return 'met' if ok else '**not met**'


def _measured(run: Mapping[str, Any], text: str) -> str:
    """``text``, or that the run diverged and why."""
    return f'diverged ({run["failure"]})' if run['failed'] else text


def single_crane_plan(base: CraneConfig, settings: Mapping[str, Mapping[str, Any]],
                      rate: float) -> list:
    """Return the runs on the paper's crane, each case with the oracle: (case, name, RunTask)."""
    cases = {'clean': ({}, CLEAN_DURATION), 'noise': (NOISE, CLEAN_DURATION),
             'step': (STEP, STEP_DURATION), 'changes': (CHANGES, CHANGES_DURATION)}
    plan = []
    for case, (changes, duration) in cases.items():
        steady = case in ('clean', 'noise')  # no payload change: a reset has nothing to do
        runs = [(name, 'adaptive', overrides) for name, overrides in settings.items()
                if not (steady and RESET.items() <= overrides.items())]
        oracles = [(f'oracle ({name})', 'oracle', overrides)  # each setting's own filter gain
                   for name, _, overrides in runs if steady and overrides]
        for name, kind, overrides in [*runs, ('oracle', 'oracle', {}), *oracles]:
            parameters = apply_overrides(base, {**overrides, **changes}).to_parameters()
            plan.append((case, name, RunTask((case, name), parameters, kind, duration, rate)))
    return plan


def own_oracle(runs: Mapping[tuple, dict], case: str, name: str) -> dict:
    """Return the oracle run with the settings of ``name`` (the base's for the base)."""
    return runs.get((case, f'oracle ({name})'), runs[(case, 'oracle')])


def read_family_json(path: Path, names: Sequence[str]) -> dict:
    """
    Read crane-adaptive evaluate's JSON; ConfigError (one line) unless it has the ``names``.

    The settings are named after their params files (``--settings config/tuned.yaml``:
    ``tuned``).
    """
    try:
        document = json.loads(Path(path).read_text(encoding='utf-8'))
        settings = {setting['name']: setting for setting in document['settings']}
        if not {'seed', 'duration'} <= set(document):
            raise KeyError('seed, duration')
    except OSError as error:
        raise ConfigError(f'cannot read {path}: {error.strerror}') from None
    except (ValueError, KeyError, TypeError) as error:
        raise ConfigError(f"{path} is not crane-adaptive evaluate's JSON "
                          f'({type(error).__name__}: {error})') from None
    missing = [name for name in names if name not in settings]
    if missing:
        raise ConfigError(f'{path} has no setting {", ".join(map(repr, missing))} (it has '
                          f'{", ".join(map(repr, settings)) or "none"}): evaluate it with '
                          f'--settings {" --settings ".join(f"<{name}>.yaml" for name in names)}')
    return document


def family_targets(family_json: Mapping[str, Any], paper: str, tuned: str) -> dict:
    """From the evaluate step's JSON: tuned against paper settings, crane by crane."""
    settings = {setting['name']: setting for setting in family_json['settings']}
    paper_rows = {row['index']: row for row in settings[paper]['cranes']}
    worse, diverged, ratios = [], [], []
    for row in settings[tuned]['cranes']:
        reference = paper_rows[row['index']]
        if row['failed']:
            diverged.append(row['index'])
            continue
        if reference['failed'] or not reference['settled_hold_error']:
            continue
        ratio = row['settled_hold_error'] / reference['settled_hold_error']
        ratios.append(ratio)
        if ratio > TARGET_HOLD_VS_PAPER:
            worse.append((row['index'], ratio, row.get('hold_error_ratio', math.nan),
                          reference.get('hold_error_ratio', math.nan)))

    def median(name):
        value = settings[name]['summary']['identification_time']['median']
        return math.inf if value is None else value

    def largest_swing(name):  # null in the JSON: every crane diverged
        value = settings[name]['summary']['max_swing_deg']['max']
        return math.nan if value is None else value
    return {'paper_median': median(paper), 'tuned_median': median(tuned),
            'diverged': diverged, 'worse': worse,
            'worst_ratio': max(ratios) if ratios else math.nan,
            'median_ratio': float(np.median(ratios)) if ratios else math.nan,
            'cranes': len(settings[tuned]['cranes']), 'seed': family_json['seed'],
            'duration': family_json['duration'],
            'paper_max_swing': largest_swing(paper), 'tuned_max_swing': largest_swing(tuned)}


def report(runs: Mapping[tuple, dict], family: dict | None, changes_family, tuned_values,
           names: Sequence[str]) -> list:
    """Return the Markdown lines of the report."""
    tuned = names[1]
    settings = ', '.join(f'`{key} = {_value(value)}`' for key, value in tuned_values.items())
    lines = ['## Targets of identification', '',
             f'Tuned settings: `config/tuned.yaml` ({settings}). '
             f'The paper’s crane is the (4.33)-(4.36) scenario; "within" is 2 % (M) / 5 % (m).',
             '', '| target | measured | |', '|---|---|---|']
    note = ''
    clean, oracle = runs[('clean', tuned)], own_oracle(runs, 'clean', tuned)
    ratio = clean['settled_hold_error'] / oracle['settled_hold_error']
    versus_paper = clean['settled_hold_error'] / runs[('clean', 'oracle')]['settled_hold_error']
    lines.append(f'| paper’s scenario, tuned: identified in <= {TARGET_IDENTIFICATION:g} s | '
                 f'{_measured(clean, _with_unit(clean["identification_time"]))} | '
                 f'{_mark(clean["identification_time"] <= TARGET_IDENTIFICATION)} |')
    lines.append(f'| paper’s scenario, tuned: settled hold error <= '
                 f'{TARGET_HOLD_VS_ORACLE:g} x the oracle’s (with the tuned filter gain; '
                 f'{format_number(versus_paper)} x the paper settings’ oracle) | '
                 f'{_measured(clean, f"{ratio:.4f} x")} | '
                 f'{_mark(ratio <= TARGET_HOLD_VS_ORACLE)} |')
    if family is not None:
        factor = family['tuned_median'] / family['paper_median'] \
            if math.isfinite(family['paper_median']) else 0.0
        lines.append(
            f'| held-apart family (seed {family["seed"]}, {family["cranes"]} cranes, '
            f'{family["duration"]:g} s): median identification time <= '
            f'{TARGET_MEDIAN_FACTOR:g} x the paper settings’ | tuned '
            f'{_with_unit(family["tuned_median"])}, paper {_with_unit(family["paper_median"])}'
            f' | {_mark(factor <= TARGET_MEDIAN_FACTOR)} |')
        worse = ', '.join(f'{index} ({value:.2f} x; tuned / its oracle {format_number(versus)} x, '
                          f'paper / its oracle {format_number(paper_versus)} x)'
                          for index, value, versus, paper_versus in family['worse'])
        lines.append(
            f'| held-apart family: no crane diverging or > 10 % worse in settled hold error '
            f'than with the paper’s settings | {len(family["diverged"])} diverged, '
            f'{len(family["worse"])} worse{": " + worse if worse else ""} (worst '
            f'{family["worst_ratio"]:.3f} x, median {family["median_ratio"]:.3f} x) | '
            f'{_mark(not family["diverged"] and not family["worse"])} |')
        lucky = [entry for entry in family['worse']
                 if entry[3] < 1.0 and entry[2] <= TARGET_HOLD_VS_PAPER]
        if lucky:
            note = (f'On {len(lucky)} of the {len(family["worse"])} cranes worse than with the '
                    f'paper’s settings ({", ".join(str(entry[0]) for entry in lucky)}), the '
                    f'paper’s settings, which have not identified theta there, hold *better* '
                    f'than the oracle of the same settings (the true theta), and the tuned '
                    f'settings hold within {TARGET_HOLD_VS_PAPER:g} x their oracle: an '
                    f'estimator that identifies theta holds like the oracle and cannot meet '
                    f'this target on them.')
    reset, plain = runs[('step', f'{tuned} + reset')], runs[('step', tuned)]
    lines.append(f'| +50 % payload step at {STEP_TIME:g} s, tuned, with a reset: back within '
                 f'2 % / 5 % in <= {TARGET_REIDENTIFY_RESET:g} s | '
                 f'{_measured(reset, _with_unit(_first(reset)))} | '
                 f'{_mark(_first(reset) <= TARGET_REIDENTIFY_RESET)} |')
    lines.append(f'| the same step, forgetting alone (no reset): <= '
                 f'{TARGET_REIDENTIFY_FORGETTING:g} s | '
                 f'{_measured(plain, _with_unit(_first(plain)))} | '
                 f'{_mark(_first(plain) <= TARGET_REIDENTIFY_FORGETTING)} |')
    lines += ['', note, ''] if note else ['']

    lines += ['## Re-identification after payload changes', '',
              f'The paper’s crane. *step*: m x 1.5 at {STEP_TIME:g} s, {STEP_DURATION:g} s. '
              f'*changes* (the `payload_changes` scenario): lift (m x 1.5) at 800 s, move, set '
              f'down (back to m) at 1600 s, lift again at 2400 s, {CHANGES_DURATION:g} s. '
              'Re-identification time: from the change, the first time after which theta_hat '
              'stays within 2 % / 5 % of the new truth until the next change or the end '
              '("never": outside then). "+ reset": `simulation.estimate_reset: payload_steps`, '
              'the estimator reset at each change as an operator calling `~/reset_estimate` '
              'would (D15); otherwise only the averaging (forgetting, D14) follows the change.',
              '', '| setting | step: re-identified after [s] | changes: after each [s] | '
              'changes: hold err / oracle (paper’s k) | changes: max swing [deg] |',
              '|---|---|---|---|---|']
    changes_oracle = runs[('changes', 'oracle')]
    for name in names:
        step, changes = runs[('step', name)], runs[('changes', name)]
        step_times, change_times = _times(step), _times(changes)
        ratio = changes['settled_hold_error'] / changes_oracle['settled_hold_error']
        lines.append(f'| {name} | {_measured(step, step_times)} | '
                     f'{_measured(changes, change_times)} | {format_number(ratio)} | '
                     f'{format_number(changes["max_swing_deg"])} |')
    lines += ['']
    if changes_family is not None:
        lines += [f'The same changes on {len(changes_family.accepted)} cranes of the held-apart '
                  f'family seed {changes_family.seed} (`crane-adaptive evaluate`, '
                  f'{changes_family.duration:g} s; the changes multiply each crane’s drawn m). '
                  'Per crane the slowest of its three re-identifications:', '',
                  '| setting | median [s] | p90 [s] | max [s] | never | hold err / oracle '
                  'median | max | max swing [deg] | failures |', '|---|---|---|---|---|---|---|'
                  '---|---|']
        for setting in changes_family.settings:
            slowest = [max(row['reidentification_times']) if row['reidentification_times']
                       else math.inf for row in setting['cranes']]
            spread = distribution(slowest)
            summary = setting['summary']
            lines.append(
                f'| {setting["name"]} | {format_seconds(spread["median"])} | '
                f'{format_seconds(spread["p90"])} | {format_seconds(spread["max"])} | '
                f'{spread["inf"]} | {format_number(summary["hold_error_ratio"]["median"])} | '
                f'{format_number(summary["hold_error_ratio"]["max"])} | '
                f'{format_number(summary["max_swing_deg"]["max"])} | {summary["failures"]} |')
        lines += ['']

    lines += ['## The control cost of faster adaptation', '',
              f'The paper’s crane, {CLEAN_DURATION:g} s, without and with the `noise` fault '
              '(5 mm on q1, 0.5 deg on q2, white). Hold error: settled, over the last 20 % of '
              'the run. Force variation: the rms of the command’s change from one sample to '
              'the next over the same stretch, how much of the sensor noise reaches the drive. '
              '"/ oracle": against the oracle with the same settings (the filter gain k of '
              '(3.22) differs); "oracle": with the paper’s.',
              '', '| case | setting | identified [s] | hold err [m] | / oracle | max swing '
              '[deg] | max abs tau [N] | rms tau [N] | force variation [N] |',
              '|---|---|---|---|---|---|---|---|---|']
    for case in ('clean', 'noise'):
        oracles = [name for (kind, name) in runs if kind == case and name.startswith('oracle')]
        for name in [*names, *oracles]:
            if (case, name) not in runs:
                continue
            row, oracle = runs[(case, name)], name.startswith('oracle')
            reference = row if oracle else own_oracle(runs, case, name)
            lines.append(
                f'| {case} | {name} | '
                f'{"-" if oracle else format_seconds(row["identification_time"])} | '
                f'{format_number(row["settled_hold_error"])} | '
                f'{format_number(row["settled_hold_error"] / reference["settled_hold_error"])} | '
                f'{format_number(row["max_swing_deg"])} | {format_number(row["max_force"], 4)} | '
                f'{format_number(row["rms_force"], 4)} | '
                f'{format_number(row["settled_force_variation"])} |')
    if family is not None:
        lines += ['', f'On the held-apart family the largest swing is '
                      f'{_degrees(family["tuned_max_swing"])} deg with the tuned settings and '
                      f'{_degrees(family["paper_max_swing"])} deg with the paper’s.']
    lines += ['']
    return lines


def payload_report(paper_path: Path, tuned_path: Path, family_path: Path | None, seed: int,
                   cranes: int, runner: Runner, family_json: Path | None = None,
                   progress=None, log=lambda text: None) -> tuple:
    """
    Measure the report: the paper's crane with and without resets, then ``cranes`` cranes.

    Return ``(text, document)``: the Markdown report and its figures as a JSON document.
    ``family_json`` is crane-adaptive evaluate's JSON of the paper and tuned settings on the
    held-apart family (its targets go in the report); ``cranes`` = 0 leaves out the family
    with payload changes.
    """
    base = load_config(paper_path)
    paper, tuned = paper_path.stem, tuned_path.stem
    tuned_values = dict(load_setting(tuned_path).overrides)
    # every input read and checked before the first run
    family_ranges = load_family(family_path) if cranes > 0 else None
    family_document = None if family_json is None \
        else read_family_json(family_json, (paper, tuned))
    settings = {paper: {}, f'{paper} + reset': dict(RESET), tuned: tuned_values,
                f'{tuned} + reset': {**tuned_values, **RESET}}
    names = [paper, tuned, f'{paper} + reset', f'{tuned} + reset']
    rate = base.simulation.rate
    plan = single_crane_plan(base, settings, rate)
    log(f'payload report: {len(plan)} runs on the paper’s crane, {runner.describe()}\n')
    results = runner.run([task for _, _, task in plan], progress)
    runs = {(case, name): result for (case, name, _), result in zip(plan, results)}
    changes_family = None
    if cranes > 0:
        family_settings = [Setting(name, {**overrides, **CHANGES})
                           for name, overrides in settings.items()
                           if name in (paper, tuned, f'{tuned} + reset')]
        log(f'payload report: {cranes} cranes of family seed {seed} with the payload '
            f'changes\n')
        changes_family = evaluate(family_ranges, base, family_settings, seed,
                                  cranes, CHANGES_DURATION, rate, runner, progress)
    family = None if family_document is None \
        else family_targets(family_document, paper, tuned)
    text = '\n'.join(report(runs, family, changes_family, tuned_values, names))
    document = json_safe({
        'runs': [{'case': case, 'setting': name, **result}
                 for (case, name), result in runs.items()],
        'family_targets': family,
        'payload_changes_family': changes_family.to_json() if changes_family is not None
        else None})
    return text, document
