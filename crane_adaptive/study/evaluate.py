"""
Monte Carlo evaluation of controller settings on a family of cranes (``crane-adaptive evaluate``).

Each accepted crane of the family (:mod:`.family`) runs once per setting with the chosen
controller kind, once with the oracle (the same law with the true masses, the same settings)
and once with the frozen law (theta_hat(t0), no adaptation) on the same crane. Per crane:
identification time (:mod:`.identification`), settled hold error
(:func:`~crane_adaptive.core.metrics.settled_hold_error`, over the last 20 % of the run) and its
ratio to the oracle's, max swing and its ratio to the frozen law's (a crane beyond
:func:`swing_flag`'s bound is flagged), max |tau|, seconds of safe command, and a failure
(:class:`SimulationDiverged`) with its reason and the verdict of the re-run at a finer plant
step: 'diverged (physics)' or 'numerical blow-up'. Distributions: median, 90th percentile
and max, with the *inverted-CDF* quantile (an actual sample, so ``inf`` = never identified
stays ``inf`` instead of turning into NaN).

Runs are independent and deterministic, so the back-end does not change the numbers: serial
(``workers=1``), a local process pool (default, ``forkserver`` start: no fork of a process
that may hold DDS threads) or Dask distributed (a LocalCluster, or a scheduler's address).
Results are put back in crane order.
"""

from concurrent.futures import as_completed, ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
import json
import math
import multiprocessing
import os
from pathlib import Path
import time
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from .family import CraneFamily, generate_family
from .identification import (
    IDENTIFICATION_TOLERANCE, payload_change_times, result_identification_time,
    result_reidentification_times)
from ..core.config import (
    CraneConfig, ESTIMATOR, parameter_specs, parse_params_document, read_yaml)
from ..core.loop import FAULT, RUNAWAY, STALE, STOPPING
from ..core.metrics import safety_record, settled_hold_error, theta_final_relative_error
from ..core.plant import NUMERICS, SimulationDiverged
from ..core.simulator import MODE_CODES, simulate

# Estimator-only parameters: they change nothing in the oracle's run (cached across them),
# the adaptive law's safeguards among them (the oracle and the frozen law do not adapt): those
# whose declaration (core/config.py) says a change at run time matters to the estimator only.
ESTIMATOR_ONLY = tuple(spec.name for spec in parameter_specs() if ESTIMATOR in spec.at_run_time)
SETTLED_FRACTION = 0.8  # the settled hold error is taken over t >= 80 % of the run
HOLD_SETTLE = 5.0  # s into each hold phase
QUANTILE_METHOD = 'inverted_cdf'
SUMMARIZED = ('identification_time', 'settled_hold_error', 'oracle_settled_hold_error',
              'hold_error_ratio', 'max_swing_deg', 'max_force', 'frozen_max_swing_deg',
              'swing_vs_frozen', 'hold_error_vs_frozen', 'safe_command_seconds',
              'swing_fault_seconds')  # distributions per setting
# A crane is flagged when adaptation swings the load more than the plain law would: a max swing
# above max(SWING_FLAG_FLOOR, SWING_FLAG_FACTOR x the frozen law's on the same crane).
SWING_FLAG_FLOOR = 10.0  # deg
SWING_FLAG_FACTOR = 1.5
BASELINES = ('oracle', 'frozen')  # run beside every setting on every crane
SAFE_MODES = (MODE_CODES[FAULT], MODE_CODES[STALE], MODE_CODES[STOPPING],
              MODE_CODES[RUNAWAY])


@dataclass(frozen=True)
class Setting:
    """A named set of parameter overrides (dotted names), run with one controller kind."""

    name: str
    overrides: Mapping[str, Any] = field(default_factory=dict)
    controller_kind: str = 'adaptive'


def load_setting(path) -> Setting:
    """Load a :class:`Setting` from a ROS 2 params file (only the parameters it gives)."""
    path = Path(path)
    overrides = parse_params_document(read_yaml(path, 'settings'), str(path))
    CraneConfig.from_parameters(overrides)  # refuse an unknown or invalid value now
    return Setting(path.stem, overrides)


def apply_overrides(config: CraneConfig, overrides: Mapping[str, Any]) -> CraneConfig:
    """Return ``config`` with the dotted ``overrides`` (validated)."""
    return CraneConfig.from_parameters({**config.to_parameters(), **overrides})


@dataclass(frozen=True)
class RunTask:
    """One closed-loop run: picklable, executed by :func:`run_task` in any process."""

    key: tuple
    parameters: Mapping[str, Any]  # the whole configuration, dotted names
    controller_kind: str
    duration: float
    rate: float | None  # None: the crane's simulation.rate
    tolerance: tuple = IDENTIFICATION_TOLERANCE


@dataclass
class RunFigures:
    """
    The figures of one run (:func:`run_task`): every run has every field.

    A diverged run (``failed``) is never identified (``identification_time`` inf) and has
    NaN for every figure it did not measure, empty lists for its times and changes. The swing
    is the payload's (``SimulationResult.payload_swing``, as :mod:`.margins` takes it);
    ``max_rope_swing_deg`` is the rope's angle at the trolley (q2, what the sensor measures),
    the same on the crane (2.1), apart with a hook, rigging or a heavy cable.
    """

    failed: bool
    failure: str | None  # why it diverged
    verdict: str | None  # physics or numerics (divergence_verdict)
    identification_time: float = math.inf
    settled_hold_error: float = math.nan
    max_swing_deg: float = math.nan  # the payload's
    max_rope_swing_deg: float = math.nan  # the rope's at the trolley (q2)
    max_force: float = math.nan
    rms_force: float = math.nan
    # the force's sample-to-sample change over the settled part: how much of the sensor noise
    # (the noise fault) reaches the drive
    settled_force_variation: float = math.nan
    theta_final_relative_error: list = field(  # after the payload changes, if any
        default_factory=lambda: [math.nan, math.nan])
    payload_change_times: list = field(default_factory=list)
    reidentification_times: list = field(default_factory=list)
    # seconds of samples with the safe command (a swing fault, stale input, a stop, a
    # runaway), and of those in a swing fault
    safe_command_seconds: float = math.nan
    swing_fault_seconds: float = math.nan
    mode_changes: list = field(default_factory=list)  # what the safety layer did
    wall_time: float = 0.0

    def as_row(self) -> dict:
        """Return the figures as a dict of JSON-able values (the rows of :class:`Evaluation`)."""
        return asdict(self)


def diverged_row(failure: str, verdict: str, wall_time: float) -> dict:
    """
    Return the figures of a run that diverged: never identified, no figure measured.

    ``verdict`` says whether it was the crane (physics) or the integration (numerics).
    """
    return RunFigures(True, failure, verdict, wall_time=wall_time).as_row()


def run_task(task: RunTask) -> dict:
    """Run one crane; return its figures (:class:`RunFigures` as a row; a failure too)."""
    config = CraneConfig.from_parameters(task.parameters)
    started = time.perf_counter()
    try:
        result = simulate(config, duration=task.duration, rate=task.rate,
                          controller_kind=task.controller_kind)
    except SimulationDiverged as error:
        return diverged_row(str(error), error.verdict, time.perf_counter() - started)
    t = result['t']
    period = float(t[1] - t[0]) if t.size > 1 else 0.0
    mode = result['mode']
    after = t[0] + SETTLED_FRACTION * (t[-1] - t[0])
    force = result['force']
    settled = t >= after
    return RunFigures(
        False, None, None,
        identification_time=result_identification_time(result, task.tolerance),
        settled_hold_error=settled_hold_error(result, HOLD_SETTLE, after),
        max_swing_deg=float(np.degrees(np.abs(result.payload_swing).max())),
        max_rope_swing_deg=float(np.degrees(np.abs(result['q2']).max())),
        max_force=float(np.abs(force).max()),
        rms_force=float(np.sqrt(np.mean(force * force))),
        settled_force_variation=float(np.sqrt(np.mean(np.diff(force[settled]) ** 2)))
        if np.count_nonzero(settled) > 1 else math.nan,
        theta_final_relative_error=[float(value)
                                    for value in theta_final_relative_error(result)],
        payload_change_times=payload_change_times(result),
        reidentification_times=result_reidentification_times(result, task.tolerance),
        safe_command_seconds=float(np.isin(mode, SAFE_MODES).sum() * period),
        swing_fault_seconds=float((mode == MODE_CODES[FAULT]).sum() * period),
        mode_changes=safety_record(result) or [],
        wall_time=time.perf_counter() - started,
    ).as_row()


OWNER_CHECK_PERIOD = 1.0  # s


def end_with_the_owner(owner: int) -> None:
    """
    Pool worker initializer: end this worker within a second of the process ``owner`` ending.

    Without it, a SIGTERM to ``crane-adaptive evaluate`` (or tune, margins) left its workers
    computing their task for up to 40 minutes: their parent is the forkserver, which outlives
    the command.
    """
    import threading

    def watch() -> None:
        while True:
            time.sleep(OWNER_CHECK_PERIOD)
            try:
                os.kill(owner, 0)
            except ProcessLookupError:
                os._exit(1)
            except PermissionError:  # a process of another user took the pid: ours is gone
                os._exit(1)

    threading.Thread(target=watch, name='owner_watch', daemon=True).start()


class Runner:
    """
    Runs :class:`RunTask` lists: serially, in a process pool or on Dask; reusable.

    ``backend``: 'serial', 'pool' or 'dask'; for Dask, ``scheduler`` is a scheduler's address
    (None: a LocalCluster of ``workers`` single-threaded processes, started here).
    """

    def __init__(self, backend: str = 'pool', workers: int | None = None,
                 scheduler: str | None = None):
        if backend not in ('serial', 'pool', 'dask'):
            raise ValueError(f'backend {backend!r} is not serial, pool or dask')
        self.workers = max(1, workers or os.cpu_count() or 1)
        self.backend = 'serial' if backend == 'pool' and self.workers == 1 else backend
        self._pool = self._client = self._cluster = None
        if self.backend == 'pool':
            context = multiprocessing.get_context('forkserver')
            context.set_forkserver_preload(['crane_adaptive.study.evaluate',
                                            'crane_adaptive.core.simulator'])
            self._pool = ProcessPoolExecutor(self.workers, mp_context=context,
                                             initializer=end_with_the_owner,
                                             initargs=(os.getpid(),))
        elif self.backend == 'dask':
            from distributed import Client, LocalCluster

            if scheduler is None:
                self._cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1,
                                             processes=True, dashboard_address=None)
                self._client = Client(self._cluster)
            else:
                self._client = Client(scheduler)

    def describe(self) -> str:
        if self.backend == 'serial':
            return 'serial'
        if self.backend == 'pool':
            return f'process pool of {self.workers}'
        return f'dask ({self._client.scheduler.address})'

    def run(self, tasks: Sequence, progress: Callable[[int, int], object] | None = None,
            function: Callable = run_task) -> list:
        """Run ``function(task)`` (a module-level function) for ``tasks``; results in order."""
        results: list = [None] * len(tasks)
        if progress is not None:
            progress(0, len(tasks))
        if self.backend == 'serial':  # (index, result) pairs, each run as it is asked for
            completed = ((index, function(task)) for index, task in enumerate(tasks))
        else:
            if self.backend == 'pool':
                submitted = [self._pool.submit(function, task) for task in tasks]
                finished = as_completed(submitted)
            else:
                from distributed import as_completed as dask_as_completed

                submitted = self._client.map(function, list(tasks), pure=False)
                finished = dask_as_completed(submitted)
            futures = {future: index for index, future in enumerate(submitted)}
            completed = ((futures[future], future.result()) for future in finished)
        for done, (index, result) in enumerate(completed, 1):
            results[index] = result
            if progress is not None:
                progress(done, len(tasks))
        return results

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(cancel_futures=True)
        for dask in (self._client, self._cluster):
            if dask is not None:
                dask.close()
        self._pool = self._client = self._cluster = None

    def __enter__(self):
        return self

    def __exit__(self, *exc_info):
        self.close()


def _baseline_key(parameters: Mapping[str, Any], kind: str) -> tuple:
    """Return what a baseline's run depends on: the frozen law theta_hat(t0), the oracle not."""
    kept = ('controller.initial_estimate',) if kind == 'frozen' else ()
    return (kind,) + tuple((name, tuple(value) if isinstance(value, list) else value)
                           for name, value in sorted(parameters.items())
                           if name not in ESTIMATOR_ONLY or name in kept)


def _ratio(value: float, reference: float) -> float:
    return value / reference if reference > 0.0 else math.nan


def swing_flag(max_swing: float, frozen_max_swing: float) -> bool:
    """Tell whether a run swings more than the frozen law's bound allows (or diverged)."""
    bound = max(SWING_FLAG_FLOOR, SWING_FLAG_FACTOR * frozen_max_swing)
    return not max_swing <= bound  # NaN (a failed run) is flagged too


def quantile(values: Sequence[float], q: float) -> float:
    """Return the q-quantile of ``values`` (an actual sample: inverted CDF); NaN if none."""
    array = np.asarray([value for value in values if not math.isnan(value)], dtype=float)
    if array.size == 0:
        return math.nan
    return float(np.quantile(array, q, method=QUANTILE_METHOD))


def distribution(values: Sequence[float]) -> dict:
    """Return median, p90, max, mean (finite values), count of inf and NaN of ``values``."""
    array = np.asarray(values, dtype=float)
    finite = array[np.isfinite(array)]
    return {
        'median': quantile(values, 0.5), 'p90': quantile(values, 0.9),
        'max': float(np.max(array[~np.isnan(array)])) if (~np.isnan(array)).any() else math.nan,
        'mean_finite': float(finite.mean()) if finite.size else math.nan,
        'count': int(array.size), 'inf': int(np.isinf(array).sum()),
        'nan': int(np.isnan(array).sum()),
    }


@dataclass
class Evaluation:
    """The outcome of :func:`evaluate`: per setting, per crane rows and distributions."""

    seed: int
    duration: float
    rate: float | None  # None: each crane's simulation.rate
    family: CraneFamily
    accepted: list
    rejected: list
    settings: list  # of dicts: name, controller_kind, overrides, cranes, summary
    wall_time: float = 0.0
    backend: str = 'serial'

    def to_json(self) -> dict:
        """Return a JSON-safe dict (inf and NaN become null)."""
        return json_safe({
            'seed': self.seed, 'duration': self.duration, 'rate': self.rate,
            'family': self.family.to_mapping(), 'backend': self.backend,
            'wall_time_s': self.wall_time, 'cranes': len(self.accepted),
            'rejected': [{'index': member.index, 'reason': member.rejection,
                          'drawn': dict(member.changes)} for member in self.rejected],
            'settings': self.settings,
        })


def json_safe(value):
    """Return ``value`` with non-finite floats as None, recursively (JSON has no inf)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {key: json_safe(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(item) for item in value]
    return value


def write_json(path: Path, document) -> None:
    """Write ``document`` as indented JSON (no inf or NaN: :func:`json_safe` it first)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, 'w', encoding='utf-8') as stream:
        json.dump(document, stream, indent=2, allow_nan=False)
        stream.write('\n')


def evaluate(family: CraneFamily, base: CraneConfig, settings: Sequence[Setting], seed: int,
             count: int, duration: float, rate: float | None, runner: Runner | None = None,
             progress: Callable[[int, int], object] | None = None,
             oracle_cache: dict | None = None,
             tolerance: Sequence[float] = IDENTIFICATION_TOLERANCE) -> Evaluation:
    """
    Run ``count`` accepted cranes of family seed ``seed`` for every setting, and the baselines.

    Beside every run are the oracle (the true theta) and the frozen law (theta_hat(t0), no
    adaptation) on the same crane: the hold error is compared with the oracle's, the swing
    with the frozen law's (:func:`swing_flag`); ``rate`` None runs each crane at its own
    simulation.rate (a family that draws the sampling). ``oracle_cache`` (a dict kept by the
    caller, e.g. across tuning trials) holds the baselines' results by configuration, the
    estimator-only parameters aside.
    """
    started = time.perf_counter()
    accepted, rejected = generate_family(family, base, seed, count)
    cache = oracle_cache if oracle_cache is not None else {}
    tasks: list[RunTask] = []
    plan = []  # per setting, per crane: (task index, baseline keys)
    baseline_tasks: dict[tuple, int] = {}
    for setting in settings:
        configured = apply_overrides(base, setting.overrides)
        rows = []
        for member in accepted:
            parameters = member.config_for(configured).to_parameters()
            index = len(tasks)
            tasks.append(RunTask(('run', setting.name, member.index), parameters,
                                 setting.controller_kind, duration, rate, tuple(tolerance)))
            keys = []
            for kind in BASELINES:
                key = (_baseline_key(parameters, kind), duration, rate)
                if key not in cache and key not in baseline_tasks:
                    baseline_tasks[key] = len(tasks)
                    tasks.append(RunTask((kind, member.index), parameters, kind, duration,
                                         rate, tuple(tolerance)))
                keys.append(key)
            rows.append((index, keys))
        plan.append(rows)
    runner = runner or Runner('serial')  # a serial runner holds nothing to close
    results = runner.run(tasks, progress)
    for key, index in baseline_tasks.items():
        cache[key] = results[index]
    outcome = []
    for setting, rows in zip(settings, plan):
        cranes = []
        for member, (index, keys) in zip(accepted, rows):
            run = results[index]
            oracle, frozen = (cache[key] for key in keys)
            cranes.append({
                'index': member.index, 'drawn': dict(member.changes), **run,
                'oracle_settled_hold_error': oracle['settled_hold_error'],
                'oracle_failed': oracle['failed'],
                'hold_error_ratio': _ratio(run['settled_hold_error'],
                                           oracle['settled_hold_error']),
                'frozen_max_swing_deg': frozen['max_swing_deg'],
                'frozen_settled_hold_error': frozen['settled_hold_error'],
                'frozen_failed': frozen['failed'],
                'swing_vs_frozen': _ratio(run['max_swing_deg'], frozen['max_swing_deg']),
                'hold_error_vs_frozen': _ratio(run['settled_hold_error'],
                                               frozen['settled_hold_error']),
                'swing_flag': swing_flag(run['max_swing_deg'], frozen['max_swing_deg']),
            })
        outcome.append({'name': setting.name, 'controller_kind': setting.controller_kind,
                        'overrides': dict(setting.overrides), 'cranes': cranes,
                        'summary': summarize_cranes(cranes)})
    return Evaluation(seed, duration, rate, family, accepted, rejected, outcome,
                      time.perf_counter() - started, runner.describe())


def summarize_cranes(cranes: Sequence[Mapping[str, Any]]) -> dict:
    """Return the distributions over the cranes of one setting."""
    failed = [row for row in cranes if row['failed']]
    return {**{name: distribution([row[name] for row in cranes]) for name in SUMMARIZED},
            'failures': len(failed),
            # of them, the runs finite at a finer plant step (divergence_verdict)
            'numerical_blow_ups': sum(row.get('verdict') == NUMERICS for row in failed),
            'failure_reasons': [f'crane {row["index"]}: {row["failure"]}' for row in failed],
            'swing_flags': [row['index'] for row in cranes if row['swing_flag']]}


def describe_rate(rate: float | None) -> str:
    """Say at what rate the runs went: 'R Hz', or each crane's own."""
    return "each crane's simulation.rate" if rate is None else f'{rate:g} Hz'


def format_seconds(value: float) -> str:
    """Format a time in s for the tables: '-' if missing, 'never' if infinite."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return '-'
    return 'never' if math.isinf(value) else f'{value:.0f}'


def format_number(value: float, digits: int = 3) -> str:
    """Format a number with ``digits`` significant digits, '-' if missing or not finite."""
    if value is None or not math.isfinite(value):
        return '-'
    return f'{value:.{digits}g}'


def format_swing(row: Mapping[str, Any]) -> str:
    """Format a run's max swing: the payload's, the rope's at the trolley beside where apart."""
    payload, rope = format_number(row['max_swing_deg']), format_number(row['max_rope_swing_deg'])
    return payload if rope == payload else f'{payload} (rope {rope})'


def describe_stops(row: Mapping[str, Any]) -> str:
    """Say when the safety layer took over in a run: its first mode change, e.g. a runaway."""
    changes = row['mode_changes']
    if not changes:
        return ''
    first = changes[0]
    more = f' (+{len(changes) - 1} mode changes)' if len(changes) > 1 else ''
    return f'{first["mode"]} at {first["time"]:.1f} s{more}'


def crane_table(setting: Mapping[str, Any]) -> str:
    """
    Return the per-crane table of one setting (Markdown, readable in a terminal).

    The max swing is the payload's, the rope's angle at the trolley beside it where they
    differ (:func:`format_swing`); the last column says why a run failed, when the safety
    layer took over (:func:`describe_stops`), and marks **SWINGS** a crane that swings more
    than the frozen law's bound (:func:`swing_flag`).
    """
    rows = [f'setting {setting["name"]} ({setting["controller_kind"]})',
            '| crane | M [kg] | m [kg] | l [m] | ident. time [s] | hold err [m] | oracle [m] '
            '| ratio | max swing [deg] | frozen [deg] | max abs tau [N] | safe cmd [s] '
            '| failure |',
            '|---|---|---|---|---|---|---|---|---|---|---|---|---|']
    for row in setting['cranes']:
        drawn = row['drawn']
        notes = [row['failure'], describe_stops(row), '**SWINGS**' * row['swing_flag']]
        rows.append(
            f'| {row["index"]} | {drawn["crane.trolley_mass"]:.0f} | '
            f'{drawn["crane.payload_mass"]:.0f} | {drawn["crane.cable_length"]:.2f} | '
            f'{format_seconds(row["identification_time"])} | '
            f'{format_number(row["settled_hold_error"])} | '
            f'{format_number(row["oracle_settled_hold_error"])} | '
            f'{format_number(row["hold_error_ratio"])} | {format_swing(row)} | '
            f'{format_number(row["frozen_max_swing_deg"])} | '
            f'{format_number(row["max_force"], 4)} | '
            f'{format_number(row["safe_command_seconds"])} | '
            f'{"; ".join(filter(None, notes))} |')
    return '\n'.join(rows)


def summary_table(settings: Sequence[Mapping[str, Any]]) -> str:
    """Return the distributions of every setting, one row each (Markdown)."""
    rows = ['| setting | cranes | ident. median [s] | ident. p90 [s] | never | '
            'hold err / oracle median | max | max swing [deg] | swing / frozen max | '
            'swings more (cranes) | max abs tau [N] | safe cmd max [s] | failures |',
            '|---|---|---|---|---|---|---|---|---|---|---|---|---|']
    for setting in settings:
        summary = setting['summary']
        ident = summary['identification_time']
        ratio = summary['hold_error_ratio']
        rows.append(
            f'| {setting["name"]} | {ident["count"]} | {format_seconds(ident["median"])} | '
            f'{format_seconds(ident["p90"])} | {ident["inf"]} | '
            f'{format_number(ratio["median"])} | '
            f'{format_number(ratio["max"])} | {format_number(summary["max_swing_deg"]["max"])} | '
            f'{format_number(summary["swing_vs_frozen"]["max"])} | '
            f'{", ".join(map(str, summary["swing_flags"])) or "none"} | '
            f'{format_number(summary["max_force"]["max"], 4)} | '
            f'{format_number(summary["safe_command_seconds"]["max"])} | {summary["failures"]} |')
    return '\n'.join(rows)


def plot_cdf(evaluation: Evaluation, path) -> None:
    """Plot the empirical CDF of identification time, one curve per setting."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(figsize=(7.0, 4.5))
    for setting in evaluation.settings:
        times = np.sort(np.asarray([row['identification_time'] for row in setting['cranes']],
                                   dtype=float))
        count = times.size
        finite = times[np.isfinite(times)]
        fractions = np.arange(1, finite.size + 1) / max(count, 1)
        axes.step(np.concatenate([[0.0], finite, [evaluation.duration]]),
                  np.concatenate([[0.0], fractions, [fractions[-1] if fractions.size else 0.0]]),
                  where='post', label=f'{setting["name"]} ({finite.size}/{count} identified)')
    axes.set_xlim(0.0, evaluation.duration)
    axes.set_ylim(0.0, 1.0)
    axes.set_xlabel('identification time [s] (theta_hat within 2 % / 5 % to the end)')
    axes.set_ylabel('fraction of cranes')
    axes.set_title(f'{len(evaluation.accepted)} cranes, family seed {evaluation.seed}, '
                   f'{evaluation.duration:g} s at {describe_rate(evaluation.rate)}')
    axes.grid(True, alpha=0.3)
    axes.legend(loc='lower right')
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)
