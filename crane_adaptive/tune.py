"""
Optuna search of the estimator settings on a crane family (``crane-adaptive tune``).

The search space is the table :data:`SEARCH_SPACE`, one line per parameter; a line whose
parameter the configuration does not know (``controller.forgetting`` until it lands) is
skipped, so a new estimator parameter is searched by adding one line.

Objective (minimised): the 90th percentile (inverted CDF) of the identification time over the
family's cranes, a crane never identified counting as ``NEVER_FACTOR`` x the run's duration.
Constraint: on every crane the settled hold error stays within ``hold_ratio`` (1.1) x the
oracle's on the same crane, and no run diverges; a trial that breaks it is *infeasible*
(``Trial.set_constraint``, which the TPE sampler takes into account) and never chosen as the
result.

The study lives in Optuna's storage (``sqlite:///runs/tune.db`` by default, any RDB URL to spread
trials over machines), so a tune that is interrupted or run again continues the same study.
"""

from dataclasses import dataclass
import math
from pathlib import Path
from typing import Any, Mapping, Sequence

from .core.config import CraneConfig, load_config, parameter_names
from .core.family import CraneFamily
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
NEVER_FACTOR = 2.0
HOLD_RATIO = 1.1
INFEASIBLE = 1.0e3  # constraint value of a diverged run


def active_search_space(space: Sequence[SearchParameter] = SEARCH_SPACE) -> list:
    """Return the lines of ``space`` whose parameter the configuration knows."""
    known = set(parameter_names())
    return [parameter for parameter in space if parameter.name in known]


def objective_value(evaluation: Evaluation, quantile_level: float = 0.9) -> float:
    """Return the quantile of identification time (never: NEVER_FACTOR x the run)."""
    cranes = evaluation.settings[0]['cranes']
    never = NEVER_FACTOR * evaluation.duration
    times = [row['identification_time'] if math.isfinite(row['identification_time'])
             else never for row in cranes]
    return quantile(times, quantile_level)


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
    """The best feasible trial (None if none is feasible) and the study's size."""

    study_name: str
    storage: str
    trials: int
    best_values: dict | None
    best_objective: float | None
    best_trial: int | None


def _feasible(trial) -> bool:
    constraints = trial.constraints
    return bool(constraints) and all(value <= 0.0 for value in constraints.values())


def best_feasible(study):
    """Return the completed feasible trial with the smallest objective, or None."""
    import optuna

    trials = [trial for trial in study.get_trials(states=(optuna.trial.TrialState.COMPLETE,))
              if _feasible(trial)]
    return min(trials, key=lambda trial: (trial.value, trial.number)) if trials else None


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
            stream.write(f'  trial {trial.number}: p90 identification {value:.0f} s, '
                         f'hold ratio - {hold_ratio:g} = {constraint:+.3f} '
                         f'({"feasible" if constraint <= 0.0 else "infeasible"}), '
                         f'{evaluation.wall_time:.1f} s\n')
            stream.flush()
        return value

    study.optimize(objective, n_trials=trials)
    best = best_feasible(study)
    return TuneResult(study_name, storage, len(study.trials),
                      dict(best.params) if best is not None else None,
                      best.value if best is not None else None,
                      best.number if best is not None else None)


def _finite_or_none(value: float):
    return value if isinstance(value, float) and math.isfinite(value) else None
