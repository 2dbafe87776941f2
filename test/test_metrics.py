"""The benchmark metrics on hand-made runs whose answers are known, and the benchmark report."""

import json
import math
from pathlib import Path
import shutil

from crane_adaptive.core.config import CraneConfig
from crane_adaptive.core.metrics import (
    benchmark_metrics, hold_mask, settled_hold_error, settling_times)
from crane_adaptive.core.simulator import LOG_COLUMNS, SimulationResult
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
RATE = 100.0


def fake_run(duration, level, x1d, q1, q2=None):
    """Build a SimulationResult whose columns are the given functions of t (others zero)."""
    t = np.arange(0.0, duration + 0.5 / RATE, 1.0 / RATE)
    log = np.zeros((t.size, len(LOG_COLUMNS)))
    columns = {'t': t, 'square_wave': level(t), 'x1d': x1d(t), 'q1': q1(t),
               'q2': np.zeros_like(t) if q2 is None else q2(t),
               'M_hat': np.full_like(t, 4660.0), 'm_hat': np.full_like(t, 800.0)}
    for name, values in columns.items():
        log[:, LOG_COLUMNS.index(name)] = values
    return SimulationResult(log=log, config=CraneConfig(), wall_time=0.0)


def step_at_zero(t):
    return np.where(t < 10.0, 10.0, -10.0)


def test_settling_time_is_when_the_error_last_leaves_the_band():
    # x1d jumps to its level; the error decays as 0.5 exp(-t) after each step: |e| <= 0.011 m
    # from ln(0.5 / 0.011) = 3.817 s after the step on.
    def error(t):
        since = np.where(t < 10.0, t, t - 10.0)
        return 0.5 * np.exp(-since)

    run = fake_run(19.99, step_at_zero, step_at_zero, lambda t: step_at_zero(t) + error(t))
    times = settling_times(run)
    assert len(times) == 2
    assert times == pytest.approx([math.log(0.5 / 0.011)] * 2, abs=0.011)


def test_a_step_that_never_settles_or_only_briefly_has_no_settling_time():
    swinging = fake_run(19.99, step_at_zero, step_at_zero, step_at_zero,
                        q2=lambda t: np.where(t < 10.0, 0.0, np.radians(1.0)))
    assert settling_times(swinging) == [0.0, None]
    late = fake_run(19.99, step_at_zero, step_at_zero,
                    lambda t: step_at_zero(t) + np.where((t > 10.0) & (t < 19.5), 0.1, 0.0))
    assert settling_times(late) == [0.0, None]  # inside for the last 0.5 s only: < 1 s dwell


def test_a_zero_level_sample_on_the_switch_is_not_a_step():
    def level(t):
        return np.where(np.isclose(t, 10.0), 0.0, step_at_zero(t))

    run = fake_run(19.99, level, step_at_zero, step_at_zero)
    assert settling_times(run) == [0.0, 0.0]


def test_the_settled_hold_error_skips_the_approach_and_the_ramp():
    def x1d(t):
        return np.minimum(2.0 * t, 10.0)  # ramp, then hold from t = 5 s

    def q1(t):
        return x1d(t) - np.where(t < 7.0, 1.0, 0.02) - np.where(t > 12.0, 0.03, 0.0)

    run = fake_run(20.0, lambda t: np.full_like(t, 10.0), x1d, q1)
    mask = hold_mask(run, settle=2.0)
    assert run['t'][mask][0] == pytest.approx(7.0)
    assert settled_hold_error(run, settle=2.0) == pytest.approx(0.05)
    assert settled_hold_error(run, settle=2.0, after=13.0) == pytest.approx(0.05)
    assert settled_hold_error(run, settle=0.0) == pytest.approx(1.0)
    metrics = benchmark_metrics(run, converged_after=0.0, settle=2.0)
    assert metrics['settled_hold_error'] == pytest.approx(0.05)
    assert metrics['hold_error'] == pytest.approx(1.0)
    assert metrics['theta_final_relative_error'] == [0.0, 0.0]


def test_the_benchmark_runner_and_report_fill_every_block(tmp_path, monkeypatch):
    # on the path while the runner's worker processes (forkserver) import `compare` too
    monkeypatch.syspath_prepend(str(ROOT / 'benchmarks'))
    import compare
    import report
    results = tmp_path / 'results'
    assert compare.main(['--duration', '45', '--jobs', '1', '--scenarios', 'paper',
                         'no_disturbance', '--controllers', 'adaptive', 'lqr',
                         '--out', str(results)]) == 0
    recorded = json.loads((results / 'compare.json').read_text())
    assert {(run['scenario'], run['controller']) for run in recorded['runs']} == {
        ('paper', 'adaptive'), ('paper', 'lqr'), ('no_disturbance', 'adaptive'),
        ('no_disturbance', 'lqr')}
    assert all((results / name).is_file() for name in recorded['plots'])
    document, readme = tmp_path / 'benchmarks.md', tmp_path / 'README.md'
    shutil.copy(ROOT / 'docs' / 'benchmarks.md', document)
    shutil.copy(ROOT / 'README.md', readme)
    assert report.main(['--results', str(results), '--document', str(document),
                        '--readme', str(readme)]) == 0
    text = document.read_text()
    paper = next(run for run in recorded['runs']
                 if run['scenario'] == 'paper' and run['controller'] == 'adaptive')
    assert f"{paper['metrics']['settled_hold_error']:.3f}" in text
    assert '| `no_disturbance` |' in readme.read_text()
    assert 'Wall-clock rates: not measured.' in text  # no wall_clock.json in the results
