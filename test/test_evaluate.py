"""crane-adaptive evaluate: the same numbers serially, in a process pool and on Dask."""

from dataclasses import fields
import io
import json
import math
import os
from pathlib import Path
import sys

from crane_adaptive.cli import main
from crane_adaptive.cli.progress import Progress
from crane_adaptive.core.config import CraneConfig, parse_assignment
from crane_adaptive.study.evaluate import (
    crane_table, distribution, evaluate, quantile, run_task, RunFigures, Runner, RunTask,
    Setting, swing_flag)
from crane_adaptive.study.family import DEFAULT_FAMILY
import pytest

ROOT = Path(__file__).resolve().parents[1]
PAPER = CraneConfig()
SETTINGS = [Setting('paper'), Setting('fast', {'controller.window': 40.0,
                                               'controller.adaptation_gain': 1.0e5})]
CRANES, DURATION, RATE = 3, 60.0, 50.0


def _without_wall_times(value):
    if isinstance(value, dict):
        return {key: _without_wall_times(item) for key, item in value.items()
                if key not in ('wall_time', 'wall_time_s', 'backend')}
    if isinstance(value, list):
        return [_without_wall_times(item) for item in value]
    return value


def _run(runner):
    with runner:
        evaluation = evaluate(DEFAULT_FAMILY, PAPER, SETTINGS, 11, CRANES, DURATION, RATE,
                              runner)
    return _without_wall_times(evaluation.to_json())


@pytest.fixture(scope='module')
def serial():
    return _run(Runner('serial'))


def test_an_evaluation_reports_every_crane_of_every_setting(serial):
    assert serial['cranes'] == CRANES
    assert [setting['name'] for setting in serial['settings']] == ['paper', 'fast']
    for setting in serial['settings']:
        assert len(setting['cranes']) == CRANES
        for row in setting['cranes']:
            assert not row['failed']
            assert row['max_swing_deg'] > 0.0 and row['max_force'] > 0.0
            assert row['oracle_settled_hold_error'] > 0.0
            assert row['hold_error_ratio'] == pytest.approx(
                row['settled_hold_error'] / row['oracle_settled_hold_error'])
    paper, fast = serial['settings']
    # The oracle depends on the crane, not on the estimator's settings: the same per crane.
    assert [row['oracle_settled_hold_error'] for row in paper['cranes']] == \
        [row['oracle_settled_hold_error'] for row in fast['cranes']]
    assert [row['settled_hold_error'] for row in paper['cranes']] != \
        [row['settled_hold_error'] for row in fast['cranes']]
    assert fast['overrides'] == {'controller.window': 40.0, 'controller.adaptation_gain': 1e5}


def test_every_crane_is_compared_with_the_frozen_law_and_flagged_if_it_swings_more(serial):
    paper, fast = serial['settings']
    for setting in serial['settings']:
        for row in setting['cranes']:
            assert row['frozen_max_swing_deg'] > 0.0 and not row['frozen_failed']
            assert row['swing_vs_frozen'] == pytest.approx(
                row['max_swing_deg'] / row['frozen_max_swing_deg'])
            assert row['swing_flag'] == (
                row['max_swing_deg'] > max(10.0, 1.5 * row['frozen_max_swing_deg']))
            assert row['swing_fault_seconds'] == 0.0
            # the paper's settings never need the safe command; gamma = 1e5 runs away on
            # cranes 0 and 1 (the swing past 35 deg without the runaway detector, D23)
            assert row['safe_command_seconds'] == 0.0 or setting is fast
        assert setting['summary']['swing_flags'] == [row['index'] for row in setting['cranes']
                                                     if row['swing_flag']]
    # The frozen law runs on theta_hat(t0), which the estimator settings do not change.
    assert [row['frozen_max_swing_deg'] for row in paper['cranes']] == \
        [row['frozen_max_swing_deg'] for row in fast['cranes']]


def test_the_swing_flag_is_10_deg_or_1_5_times_the_frozen_laws_swing():
    assert not swing_flag(9.9, 1.0) and swing_flag(10.1, 1.0)  # the 10 deg floor
    assert not swing_flag(14.9, 10.0) and swing_flag(15.1, 10.0)  # 1.5 x the frozen law's
    assert swing_flag(math.nan, 5.0)  # a failed run is flagged


def test_the_tables_show_the_frozen_law_and_the_flag():
    figures = RunFigures(False, None, None, settled_hold_error=0.1, max_swing_deg=64.4,
                         max_rope_swing_deg=64.4, max_force=2e4, safe_command_seconds=2.15)
    row = {'index': 3, 'drawn': {'crane.trolley_mass': 3000.0, 'crane.payload_mass': 500.0,
                                 'crane.cable_length': 2.0}, **figures.as_row(),
           'oracle_settled_hold_error': 0.05, 'hold_error_ratio': 2.0,
           'frozen_max_swing_deg': 5.2, 'swing_flag': True}
    table = crane_table({'name': 'paper', 'controller_kind': 'adaptive', 'cranes': [row]})
    assert '| 64.4 | 5.2 | 2e+04 | 2.15 | **SWINGS** |' in table
    # a hook: the payload's swing, the rope's beside it; a stop by the safety layer, said
    row.update(max_rope_swing_deg=60.1, mode_changes=[
        {'time': 16.04, 'mode': 'runaway', 'reason': 'the peak swing grew'},
        {'time': 30.0, 'mode': 'idle', 'reason': 'deactivated'}])
    table = crane_table({'name': 'paper', 'controller_kind': 'adaptive', 'cranes': [row]})
    assert ('| 64.4 (rope 60.1) | 5.2 | 2e+04 | 2.15 | runaway at 16.0 s (+1 mode changes); '
            '**SWINGS** |') in table


def test_a_diverged_run_has_every_figure_of_a_finished_one():
    finished = run_task(RunTask(('run',), PAPER.to_parameters(), 'adaptive', 5.0, None))
    diverged = run_task(RunTask(('run',), PAPER.with_parameters(
        faults={'input_delay': 1.0}, safety={'runaway_periods': 0}).to_parameters(),
        'adaptive', 30.0, 50.0))
    assert diverged['failed'] and not finished['failed']
    assert set(diverged) == set(finished) == {field.name for field in fields(RunFigures)}
    assert math.isnan(diverged['max_rope_swing_deg']) and diverged['mode_changes'] == []


def test_a_process_pool_gives_the_serial_results(serial):
    assert _run(Runner('pool', workers=2)) == serial


@pytest.mark.slow
def test_a_dask_local_cluster_gives_the_serial_results(serial):
    assert _run(Runner('dask', workers=2)) == serial


def test_a_diverged_run_is_a_failure_with_its_reason():
    unstable = Setting('delayed', {'faults.input_delay': 1.0,  # a dead time of 1 s
                                   'safety.runaway_periods': 0})  # not stopped (D23)
    evaluation = evaluate(DEFAULT_FAMILY, PAPER, [unstable], 2, 3, 30.0, 50.0)
    summary = evaluation.settings[0]['summary']
    assert summary['failures'] == 3
    assert all('swung past' in reason for reason in summary['failure_reasons'])
    row = evaluation.settings[0]['cranes'][0]
    assert row['failed'] and math.isinf(row['identification_time'])
    assert json.dumps(evaluation.to_json(), allow_nan=False)  # inf and NaN become null


def test_quantiles_keep_never_identified_cranes():
    times = [10.0, 20.0, math.inf, 30.0]
    assert quantile(times, 0.5) == 20.0
    assert quantile(times, 0.9) == math.inf  # an actual sample, not a NaN interpolation
    stats = distribution(times)
    assert stats['inf'] == 1 and stats['count'] == 4 and stats['mean_finite'] == 20.0
    assert math.isnan(quantile([math.nan], 0.5))


def test_set_assignments_are_yaml_values():
    assert parse_assignment('controller.window=40') == ('controller.window', 40.0)
    assert parse_assignment('controller.adaptation_gain=1e5')[1] == 1.0e5
    assert parse_assignment('controller.initial_estimate=[1, 2]')[1] == [1, 2]


def test_the_command_writes_json_a_plot_and_a_report(tmp_path, capsys):
    tuned = tmp_path / 'fast.yaml'
    tuned.write_text('/**:\n  ros__parameters:\n    controller:\n      window: 40.0\n')
    out = tmp_path / 'out'
    out.mkdir()  # the commands create no folder for a file they write
    code = main(['evaluate', '--cranes', '2', '--duration', '40', '--rate', '50',
                 '--workers', '1', '--seed', '4', '--settings', str(ROOT / 'config/paper.yaml'),
                 '--settings', str(tuned), '--set', 'controller.adaptation_gain=2e4',
                 '--json', str(out / 'e.json'), '--plot', str(out / 'cdf.png'),
                 '--markdown', str(out / 'report.md')])
    assert code == 0
    document = json.loads((out / 'e.json').read_text())
    assert [setting['name'] for setting in document['settings']] == ['paper', 'fast']
    fast = document['settings'][1]
    assert fast['overrides']['controller.window'] == 40.0
    assert fast['overrides']['controller.adaptation_gain'] == 2e4  # --set applies to all
    assert document['settings'][0]['overrides']['controller.adaptation_gain'] == 2e4
    assert (out / 'cdf.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    report = (out / 'report.md').read_text()
    assert '| paper | 2 |' in report and '| fast | 2 |' in report and 'cdf.png' in report
    printed = capsys.readouterr().out
    assert 'setting fast (adaptive)' in printed and 'ident. p90' in printed


def test_a_bad_override_is_refused_before_running(capsys):
    code = main(['evaluate', '--cranes', '1', '--duration', '10', '--workers', '1',
                 '--set', 'controller.window=-1'])
    assert code == 2
    assert 'controller.window' in capsys.readouterr().err


@pytest.mark.slow
def test_the_command_on_dask_prints_and_writes_the_serial_numbers(tmp_path):
    common = ['evaluate', '--cranes', '2', '--duration', '30', '--rate', '50', '--seed', '6']
    assert main([*common, '--workers', '1', '--json', str(tmp_path / 'serial.json')]) == 0
    assert main([*common, '--dask', '--workers', '2', '--json', str(tmp_path / 'dask.json')]) \
        == 0
    serial = json.loads((tmp_path / 'serial.json').read_text())
    on_dask = json.loads((tmp_path / 'dask.json').read_text())
    assert serial['backend'] == 'serial' and on_dask['backend'].startswith('dask')
    assert _without_wall_times(on_dask) == _without_wall_times(serial)


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_the_progress_bar_draws_on_a_terminal_also_when_it_defaults_to_stderr(monkeypatch):
    terminal = _Terminal()
    monkeypatch.setattr(sys, 'stderr', terminal)
    progress = Progress()
    progress(1, 4)
    progress(4, 4)
    assert '\r  ran [#######' in terminal.getvalue() and terminal.getvalue().endswith('\n')
    piped = io.StringIO()
    Progress(piped)(1, 4)
    assert '[' not in piped.getvalue() and '1/4 runs' in piped.getvalue()


def test_the_progress_of_a_simulation_counts_simulated_seconds_once_per_decile():
    piped = io.StringIO()
    progress = Progress(piped, 'simulated', 's sim').fraction(200.0)
    for step in range(101):
        progress(step / 100)
    lines = piped.getvalue().splitlines()
    assert len(lines) == 11
    assert lines[5].startswith('  simulated  50 % (100/200 s sim) in ')


def test_one_progress_bar_shows_every_run_of_a_command_from_its_start():
    piped = io.StringIO()
    progress = Progress(piped)
    for total in (4, 2):  # two runs, one after the other (payload-report does so)
        for done in range(total + 1):
            progress(done, total)
    lines = piped.getvalue().splitlines()
    assert [line.split(' in ')[0] for line in lines] == [
        '  ran   0 % (0/4 runs)', '  ran  25 % (1/4 runs)', '  ran  50 % (2/4 runs)',
        '  ran  75 % (3/4 runs)', '  ran 100 % (4/4 runs)',
        '  ran   0 % (0/2 runs)', '  ran  50 % (1/2 runs)', '  ran 100 % (2/2 runs)']


def test_a_terminated_evaluate_leaves_no_worker_running():
    """SIGTERM to the command: its pool's workers end within seconds (they watch it)."""
    import signal
    import subprocess
    import time

    def session(sid):
        members = []
        for process in Path('/proc').iterdir():
            try:
                fields = (process / 'stat').read_text().rsplit(')', 1)[1].split()
            except (OSError, IndexError):
                continue
            if process.name.isdigit() and int(fields[3]) == sid:
                members.append(int(process.name))
        return members

    command = Path(sys.executable).with_name('crane-adaptive')
    owner = subprocess.Popen([str(command), 'evaluate', '--cranes', '4', '--duration', '3000',
                              '--workers', '2'], stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 30.0
        while len(session(owner.pid)) < 4 and time.monotonic() < deadline:  # and 2 workers
            time.sleep(0.2)
        assert len(session(owner.pid)) >= 4
        owner.send_signal(signal.SIGTERM)
        owner.wait(timeout=10.0)
        deadline = time.monotonic() + 10.0
        while session(owner.pid) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert session(owner.pid) == []
    finally:
        for pid in session(owner.pid):
            os.kill(pid, signal.SIGKILL)
