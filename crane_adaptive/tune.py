"""
Optuna search of the estimator settings on a crane family (``crane-adaptive tune``).

The search space is the table :data:`SEARCH_SPACE`, one line per parameter; a line whose
parameter the configuration does not know (``controller.forgetting`` until it lands) is
skipped, so a new estimator parameter is searched by adding one line.

Objective (minimised): the 90th percentile (inverted CDF) of the identification time over the
family's cranes. A crane not identified by the end of the run counts as T (1 + ln r), T the
run's duration and r >= 1 its final error in tolerances, max(|e_M| / 2 %, |e_m| / 5 %), so that
trials where few cranes identify still differ (:func:`crane_score`).
Constraint: on every crane the settled hold error stays within ``hold_ratio`` (1.1) x the
oracle's on the same crane, and no run diverges; a trial that breaks it is *infeasible*
(``Trial.set_constraint``, which the TPE sampler takes into account). The result is the best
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

from .core.config import CraneConfig, load_config, parameter_names
from .core.family import CraneFamily
from .core.identification import IDENTIFICATION_TOLERANCE
from .evaluate import (
    apply_overrides, evaluate, Evaluation, quantile, Runner, Setting)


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
    SearchParameter('controller.forgetting', 1.0e-4, 1.0e-1),  # once the parameter exists
)
NEVER_FACTOR = 5.0  # cap of a crane's score, and a diverged run's, in run durations
HOLD_RATIO = 1.1
INFEASIBLE = 1.0e3  # constraint value of a diverged run


def active_search_space(space: Sequence[SearchParameter] = SEARCH_SPACE) -> list:
    """Return the lines of ``space`` whose parameter the configuration knows."""
    known = set(parameter_names())
    return [parameter for parameter in space if parameter.name in known]


def crane_score(row: Mapping[str, Any], duration: float,
                tolerance: Sequence[float] = IDENTIFICATION_TOLERANCE) -> float:
    """Return the identification time of a crane, or T (1 + ln r) if not identified."""
    if math.isfinite(row['identification_time']):
        return row['identification_time']
    errors = row.get('theta_final_relative_error')
    if row['failed'] or not errors or not all(math.isfinite(value) for value in errors):
        return NEVER_FACTOR * duration
    ratio = max(abs(errors[0]) / tolerance[0], abs(errors[1]) / tolerance[1], 1.0)
    return min(duration * (1.0 + math.log(ratio)), NEVER_FACTOR * duration)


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


def write_params_file(path, values: Mapping[str, Any], header: str = '') -> Path:
    """Write ``values`` (dotted names) as a ROS 2 params file; check that it loads."""
    import yaml

    tree: dict[str, Any] = {}
    for name, value in values.items():
        node = tree
        *sections, key = name.split('.')
        for section in sections:
            node = node.setdefault(section, {})
        node[key] = float(value)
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


def _feasible(trial) -> bool:
    constraints = trial.constraints
    return bool(constraints) and all(value <= 0.0 for value in constraints.values())


def best_trial(study):
    """
    Return the best completed trial and whether it is feasible (None, False if none).

    The feasible trial with the smallest objective; if none is feasible, the one with the
    smallest constraint violation.
    """
    import optuna

    trials = study.get_trials(states=(optuna.trial.TrialState.COMPLETE,))
    feasible = [trial for trial in trials if _feasible(trial)]
    if feasible:
        return min(feasible, key=lambda trial: (trial.value, trial.number)), True
    constrained = [trial for trial in trials if trial.constraints]
    if not constrained:
        return None, False
    return min(constrained, key=lambda trial: (
        max(trial.constraints.values()), trial.value, trial.number)), False


def tune(family: CraneFamily, base: CraneConfig, seed: int, count: int, duration: float,
         rate: float, trials: int, storage: str, study_name: str, runner: Runner,
         sampler_seed: int = 0, hold_ratio: float = HOLD_RATIO, stream=None) -> TuneResult:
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
        study.enqueue_trial({parameter.name: float(parameters[parameter.name])
                             for parameter in space
                             if parameter.low <= parameters[parameter.name] <= parameter.high})
    study.set_user_attr('family_seed', seed)
    study.set_user_attr('cranes', count)
    study.set_user_attr('duration', duration)
    study.set_user_attr('rate', rate)
    oracle_cache: dict = {}

    def objective(trial):
        values = {parameter.name: trial.suggest_float(parameter.name, parameter.low,
                                                      parameter.high, log=parameter.log)
                  for parameter in space}
        apply_overrides(base, values)  # every suggestion lies in the allowed ranges
        evaluation = evaluate(family, base, [Setting(f'trial {trial.number}', values)], seed,
                              count, duration, rate, runner, oracle_cache=oracle_cache)
        value = objective_value(evaluation)
        constraint = constraint_value(evaluation, hold_ratio)
        trial.set_constraint('hold_error_ratio', constraint)  # <= 0: feasible
        summary = evaluation.settings[0]['summary']
        trial.set_user_attr('identification_median',
                            _finite_or_none(summary['identification_time']['median']))
        trial.set_user_attr('never_identified', summary['identification_time']['inf'])
        trial.set_user_attr('failures', summary['failures'])
        if stream is not None:
            stream.write(f'  trial {trial.number}: p90 score {value:.0f} s, '
                         f'hold ratio - {hold_ratio:g} = {constraint:+.3f} '
                         f'({"feasible" if constraint <= 0.0 else "infeasible"}), '
                         f'{evaluation.wall_time:.1f} s\n')
            stream.flush()
        return value

    study.optimize(objective, n_trials=trials)
    best, feasible = best_trial(study)
    return TuneResult(study_name, storage, len(study.trials),
                      dict(best.params) if best is not None else None,
                      best.value if best is not None else None,
                      best.number if best is not None else None, feasible,
                      max(best.constraints.values()) if best is not None else None)


def _finite_or_none(value: float):
    return value if isinstance(value, float) and math.isfinite(value) else None
