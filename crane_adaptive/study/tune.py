"""
Optuna search of the estimator settings on a crane family (``crane-adaptive tune``).

The search space is the table :data:`SEARCH_SPACE`, one line per parameter; a line whose
parameter the configuration does not know is skipped, so a new estimator parameter is
searched by adding one line.

Objective (minimised): the 90th percentile (inverted CDF) of the identification time over the
family's cranes. A crane not identified by the end of the run counts as T (1 + ln r), T the
run's duration and r >= 1 its final error in tolerances, max(|e_M| / 2 %, |e_m| / 5 %), so that
trials where few cranes identify still differ (:func:`crane_score`).
Constraints (``Trial.set_constraint``, which the TPE sampler takes into account; a trial that
breaks one is *infeasible*): on every crane the settled hold error stays within ``hold_ratio``
(1.1) x the oracle's and within ``hold_ratio`` x the base settings' (the paper's, run once per
crane before the trials) on the same crane; the swing stays below ``max_swing`` (15 deg); no
run diverges; and on the base crane (the paper's) with a +50 % payload step after convergence
(:data:`PAYLOAD_CHECK`) theta_hat settles on the new payload within ``PAYLOAD_CHECK_LIMIT``
without a reset (forgetting alone). The result is the best
feasible trial; when no trial is feasible, the least infeasible one, said so. A new study's
first trial is the base configuration's values (the paper's), so the result is never worse
than those on the tuning seed.

The study lives in Optuna's storage (``sqlite:///runs/tune.db`` by default, any RDB URL to spread
trials over machines), so a tune that is interrupted or run again continues the same study.
"""

from dataclasses import dataclass
import math
from pathlib import Path
from typing import Any, Mapping, Sequence

from .evaluate import (
    apply_overrides, evaluate, Evaluation, json_safe, quantile, Runner, RunTask, Setting,
    SWING_FLAG_FACTOR, SWING_FLAG_FLOOR)
from .family import CraneFamily
from .identification import IDENTIFICATION_TOLERANCE
from ..core.config import CraneConfig, INTEGER, load_config, parameter_names, parameter_specs


@dataclass(frozen=True)
class SearchParameter:
    """One searched parameter: its dotted name, range and scale."""

    name: str
    low: float
    high: float
    log: bool = True


SEARCH_SPACE = (
    SearchParameter('controller.window', 2.0, 200.0),
    SearchParameter('controller.adaptation_gain', 1.0e3, 1.0e7),
    SearchParameter('controller.averaging_power', 1.0, 30.0),
    SearchParameter('controller.averaging_offset', 1.0e-2, 1.0e4),
    SearchParameter('controller.filter_gain', 0.2, 10.0),
    SearchParameter('controller.forgetting', 1.0e-4, 1.0e-1),
)
NEVER_FACTOR = 5.0  # cap of a crane's score, and a diverged run's, in run durations
HOLD_RATIO = 1.1
MAX_SWING_DEG = 15.0
INFEASIBLE = 1.0e3  # constraint value of a diverged run
# The payload-step check of each trial: the base crane, m x 1.5 at 600 s, run to 1500 s.
PAYLOAD_CHECK = {'faults.payload_step_time': 600.0, 'faults.payload_step_factor': 1.5}
PAYLOAD_CHECK_DURATION = 1500.0
PAYLOAD_CHECK_LIMIT = 600.0  # s to re-identify after the step
CONSTRAINT_LABELS = {'hold_error_ratio': 'vs oracle', 'hold_error_vs_base': 'vs base',
                     'max_swing': 'swing', 'payload_step': 'payload step'}  # a trial's line


def active_search_space(space: Sequence[SearchParameter] = SEARCH_SPACE) -> list:
    """Return the lines of ``space`` whose parameter the configuration knows."""
    known = set(parameter_names())
    return [parameter for parameter in space if parameter.name in known]


def crane_score(row: Mapping[str, Any], duration: float,
                tolerance: Sequence[float] = IDENTIFICATION_TOLERANCE) -> float:
    """Return the identification time of a crane, or T (1 + ln r) if not identified."""
    if math.isfinite(row['identification_time']):
        return row['identification_time']
    ratio = None if row['failed'] else errors_in_tolerances(row, tolerance)
    if ratio is None:
        return NEVER_FACTOR * duration
    return min(duration * (1.0 + math.log(ratio)), NEVER_FACTOR * duration)


def errors_in_tolerances(row: Mapping[str, Any],
                         tolerance: Sequence[float] = IDENTIFICATION_TOLERANCE) -> float | None:
    """Return r = max(|e_M| / tol_M, |e_m| / tol_m, 1) of the final errors (None: none)."""
    errors = row.get('theta_final_relative_error')
    if not errors or not all(math.isfinite(value) for value in errors):
        return None
    return max(abs(errors[0]) / tolerance[0], abs(errors[1]) / tolerance[1], 1.0)


def objective_value(evaluation: Evaluation, quantile_level: float = 0.9) -> float:
    """Return the quantile of the crane scores (:func:`crane_score`) of the first setting."""
    cranes = evaluation.settings[0]['cranes']
    return quantile([crane_score(row, evaluation.duration) for row in cranes], quantile_level)


def constraint_value(evaluation: Evaluation, hold_ratio: float = HOLD_RATIO) -> float:
    """Return max over cranes of hold error / oracle's - hold_ratio (<= 0: feasible)."""
    worst = -math.inf
    for row in evaluation.settings[0]['cranes']:
        ratio = row['hold_error_ratio']
        if row['failed'] or row['oracle_failed'] or not math.isfinite(ratio):
            return INFEASIBLE
        worst = max(worst, ratio - hold_ratio)
    return worst


def base_hold_constraint(evaluation: Evaluation, base_hold: Mapping[int, float],
                         hold_ratio: float = HOLD_RATIO) -> float:
    """
    Return max over cranes of hold error / the base settings' - hold_ratio (<= 0: feasible).

    ``base_hold``: crane index to the base settings' settled hold error (a crane the base
    settings failed on, or NaN, is not constrained).
    """
    worst = -math.inf
    for row in evaluation.settings[0]['cranes']:
        reference = base_hold.get(row['index'], math.nan)
        if not (math.isfinite(reference) and reference > 0.0):
            continue
        if row['failed'] or not math.isfinite(row['settled_hold_error']):
            return INFEASIBLE
        worst = max(worst, row['settled_hold_error'] / reference - hold_ratio)
    return worst


def swing_constraint(evaluation: Evaluation, max_swing: float = MAX_SWING_DEG) -> float:
    """
    Return the worst (max swing - bound) / bound over the cranes (<= 0: feasible).

    The bound of a crane is ``max_swing``, or less where the frozen law (no adaptation) swings
    little: max(SWING_FLAG_FLOOR, SWING_FLAG_FACTOR x its max swing), the bound beyond which
    evaluate flags a crane (adaptation must not swing the load more than the plain law).
    """
    worst = -math.inf
    for row in evaluation.settings[0]['cranes']:
        if row['failed'] or not math.isfinite(row['max_swing_deg']):
            return INFEASIBLE
        frozen = row.get('frozen_max_swing_deg', math.nan)
        bound = max_swing if not math.isfinite(frozen) else \
            min(max_swing, max(SWING_FLAG_FLOOR, SWING_FLAG_FACTOR * frozen))
        worst = max(worst, (row['max_swing_deg'] - bound) / bound)
    return worst


def payload_constraint(row: Mapping[str, Any], limit: float = PAYLOAD_CHECK_LIMIT) -> float:
    """Return (re-identification time - limit) / limit of a payload-step run (<= 0: feasible)."""
    times = row.get('reidentification_times') or []
    if row['failed'] or not times:
        return INFEASIBLE
    if math.isfinite(max(times)):
        return (max(times) - limit) / limit
    # Not settled by the end: graded by the final error in tolerances r, 1 + ln r (as
    # crane_score), so that trials that do not meet it still differ.
    ratio = errors_in_tolerances(row)
    if ratio is None:
        return INFEASIBLE
    return min(1.0 + math.log(ratio), INFEASIBLE)


def write_params_file(path, values: Mapping[str, Any], header: str = '') -> Path:
    """Write ``values`` (dotted names) as a ROS 2 params file; check that it loads."""
    import yaml

    kinds = {spec.name: spec.kind for spec in parameter_specs()}
    tree: dict[str, Any] = {}
    for name, value in values.items():
        node = tree
        *sections, key = name.split('.')
        for section in sections:
            node = node.setdefault(section, {})
        node[key] = value if isinstance(value, str) or kinds.get(name) == INTEGER \
            else [float(item) for item in value] if isinstance(value, (list, tuple)) \
            else float(value)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = yaml.safe_dump({'/**': {'ros__parameters': tree}}, sort_keys=False)
    comments = ''.join(f'# {line}\n' if line else '#\n' for line in header.splitlines())
    path.write_text(comments + text, encoding='utf-8')
    load_config(path)  # the nodes and simulate load it: refuse to ship one that does not
    return path


@dataclass
class TuneResult:
    """The best trial (:func:`best_trial`; None: no trial completed) and the study's size."""

    study_name: str
    storage: str
    trials: int
    best_values: dict | None
    best_objective: float | None
    best_trial: int | None
    feasible: bool = False
    violation: float | None = None  # the largest constraint value (<= 0: feasible)


def best_trial(study):
    """
    Return the best completed trial and whether it is feasible (None, False if none).

    The feasible trial with the smallest objective; if none is feasible, the one with the
    smallest constraint violation.
    """
    import optuna

    trials = study.get_trials(states=(optuna.trial.TrialState.COMPLETE,))
    feasible = [trial for trial in trials if trial.constraints
                and all(value <= 0.0 for value in trial.constraints.values())]
    if feasible:
        return min(feasible, key=lambda trial: (trial.value, trial.number)), True
    constrained = [trial for trial in trials if trial.constraints]
    if not constrained:
        return None, False
    return min(constrained, key=lambda trial: (
        max(trial.constraints.values()), trial.value, trial.number)), False


def tune(family: CraneFamily, base: CraneConfig, seed: int, count: int, duration: float,
         rate: float, trials: int, storage: str, study_name: str, runner: Runner,
         sampler_seed: int = 0, hold_ratio: float = HOLD_RATIO, stream=None,
         max_swing: float = MAX_SWING_DEG, payload_check: bool = True) -> TuneResult:
    """Run ``trials`` more trials of the study ``study_name`` in ``storage``."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    space = active_search_space()
    existing = 0
    try:
        existing = len(optuna.load_study(study_name=study_name, storage=storage).trials)
    except KeyError:
        pass
    # A resumed study gets a sampler seed of its own, so it does not replay the first trials.
    sampler = optuna.samplers.TPESampler(seed=sampler_seed + existing, n_startup_trials=8)
    study = optuna.create_study(study_name=study_name, storage=storage, direction='minimize',
                                sampler=sampler, load_if_exists=True)
    if existing == 0:  # the base settings first: the result is never worse than they are
        parameters = base.to_parameters()
        # A base value outside a searched range (forgetting 0, off) is its nearest end.
        study.enqueue_trial({parameter.name: min(max(float(parameters[parameter.name]),
                                                     parameter.low), parameter.high)
                             for parameter in space})
    for key, value in (('family_seed', seed), ('cranes', count), ('duration', duration),
                       ('rate', rate)):
        study.set_user_attr(key, value)
    oracle_cache: dict = {}
    # The base settings once per crane, for the constraint against their hold error.
    reference = evaluate(family, base, [Setting('base', {})], seed, count, duration, rate,
                         runner, oracle_cache=oracle_cache)
    base_hold = {row['index']: (math.nan if row['failed'] else row['settled_hold_error'])
                 for row in reference.settings[0]['cranes']}

    def objective(trial):
        values = {parameter.name: trial.suggest_float(parameter.name, parameter.low,
                                                      parameter.high, log=parameter.log)
                  for parameter in space}
        configured = apply_overrides(base, values)  # every suggestion lies in the ranges
        evaluation = evaluate(family, base, [Setting(f'trial {trial.number}', values)], seed,
                              count, duration, rate, runner, oracle_cache=oracle_cache)
        value = objective_value(evaluation)
        constraints = {  # <= 0: feasible
            'hold_error_ratio': constraint_value(evaluation, hold_ratio),
            'hold_error_vs_base': base_hold_constraint(evaluation, base_hold, hold_ratio),
            'max_swing': swing_constraint(evaluation, max_swing)}
        if payload_check:
            parameters = apply_overrides(configured, PAYLOAD_CHECK).to_parameters()
            constraints['payload_step'] = payload_constraint(runner.run([RunTask(
                ('payload',), parameters, 'adaptive', PAYLOAD_CHECK_DURATION, rate)])[0])
        for name, bound in constraints.items():
            trial.set_constraint(name, bound)
        constraint = max(constraints.values())
        summary = evaluation.settings[0]['summary']
        trial.set_user_attr('identification_median',
                            json_safe(summary['identification_time']['median']))
        trial.set_user_attr('never_identified', summary['identification_time']['inf'])
        trial.set_user_attr('failures', summary['failures'])
        if stream is not None:
            each = ', '.join(f'{label} {constraints.get(name, math.nan):+.3f}'
                             for name, label in CONSTRAINT_LABELS.items())
            stream.write(f'  trial {trial.number}: p90 score {value:.0f} s, worst constraint '
                         f'{constraint:+.3f} ({"feasible" if constraint <= 0.0 else "infeasible"}'
                         f': {each}), {evaluation.wall_time:.1f} s\n')
            stream.flush()
        return value

    study.optimize(objective, n_trials=trials)
    best, feasible = best_trial(study)
    if best is None:
        return TuneResult(study_name, storage, len(study.trials), None, None, None, feasible)
    return TuneResult(study_name, storage, len(study.trials), dict(best.params), best.value,
                      best.number, feasible, max(best.constraints.values()))
