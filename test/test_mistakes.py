"""
Every mistake gets one clear line and a non-zero exit status, with no traceback.

The executables (the nodes and bringup) on a misspelt parameter, a params file that is missing,
is not YAML or names an unknown parameter, a bad value; ``crane-adaptive`` on a count, a path
or an option that is wrong, refused before it computes anything; and a diverged run through the
payload report, reported. Each runs the installed executable as a real process.
"""

import dataclasses
import json
import math
import os
from pathlib import Path
import subprocess

from crane_adaptive.core.config import ConfigError, CraneConfig
from crane_adaptive.core.simulator import simulate
from crane_adaptive.nodes.ros_arguments import check_ros_arguments, package_parameter_names
from crane_adaptive.recording.mcap_writer import write_ros2_mcap
from crane_adaptive.recording.simulation import simulation_channels
from crane_adaptive.study.evaluate import run_task, RunTask
from crane_adaptive.study.payload_report import report, RESET, single_crane_plan
from process_helpers import executable
import pytest

ROOT = Path(__file__).resolve().parents[1]
NODES = ('plant', 'reference', 'controller', 'recorder', 'visualizer', 'bringup')
PARAMS_FILES = ('paper.yaml', 'crane.yaml', 'tuned.yaml', 'payload_changes.yaml')


def run(command: list, cwd=None, timeout: float = 120.0) -> subprocess.CompletedProcess:
    """Run ``command`` to its end; its output captured."""
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'  # conftest
    return subprocess.run(command, cwd=cwd, capture_output=True, text=True, timeout=timeout,
                          stdin=subprocess.DEVNULL)


def one_line(completed: subprocess.CompletedProcess, *expected: str) -> str:
    """Assert a non-zero exit with exactly one line on stderr holding every ``expected``."""
    lines = completed.stderr.splitlines()
    assert completed.returncode != 0, completed.stderr
    assert 'Traceback' not in completed.stderr + completed.stdout, completed.stderr
    assert len(lines) == 1, completed.stderr
    for text in expected:
        assert text in lines[0], lines[0]
    return lines[0]


@pytest.fixture(scope='module')
def params(tmp_path_factory) -> dict:
    """Write the params files of the mistakes: a misspelt name, not YAML, not a params file."""
    folder = tmp_path_factory.mktemp('params')
    files = {'misspelt': '/**:\n  ros__parameters:\n    controller: {windw: 5.0}\n',
             'broken': '/**:\n  ros__parameters:\n    controller: [window: 5.0\n',
             'shapeless': '- 1\n- 2\n',
             'string': '/**:\n  ros__parameters:\n    controller: {window: abc}\n',
             'links': '/**:\n  ros__parameters:\n    plant: {cable_links: 19}\n',
             'float_links': '/**:\n  ros__parameters:\n    plant: {cable_links: 19.0}\n'}
    paths = {}
    for name, text in files.items():
        paths[name] = folder / f'{name}.yaml'
        paths[name].write_text(text, encoding='utf-8')
    paths['missing'] = folder / 'missing.yaml'
    return paths


@pytest.mark.parametrize('name', NODES)
def test_a_misspelt_parameter_is_refused_with_the_nearest_name(name):
    extra = ['--no-record'] if name == 'bringup' else []
    completed = run([executable(name), *extra, '--ros-args', '-p', 'simulation.duraton:=5.0'])
    line = one_line(completed, "unknown parameter 'simulation.duraton'",
                    "(did you mean 'simulation.duration'?)")
    assert line.startswith(f'{name}: ')
    assert completed.returncode == 2


def test_a_params_file_naming_an_unknown_parameter_is_refused_naming_the_file(params):
    completed = run([executable('controller'), '--ros-args', '--params-file',
                     str(params['misspelt'])])
    one_line(completed, str(params['misspelt']), "unknown parameter 'controller.windw'",
             "(did you mean 'controller.window'?)")


@pytest.mark.parametrize('case, expected', [
    ('missing', ['cannot read params file', 'No such file']),
    ('broken', ['invalid YAML', 'line 4']),
    ('shapeless', ['not a ROS 2 params file']),
    ('misspelt', ["unknown parameter 'controller.windw'", "'controller.window'"])])
def test_a_missing_or_malformed_params_file_is_one_line_naming_it(case, expected, params,
                                                                  capsys):
    from crane_adaptive.nodes.bringup import main

    status = main(['bringup', '--no-record', '--ros-args', '--params-file', str(params[case])])
    completed = subprocess.CompletedProcess([], status, '', capsys.readouterr().err)
    one_line(completed, 'bringup: ', str(params[case]), *expected)
    assert status == 2


def test_a_malformed_params_file_given_to_a_node_process_is_one_line(params):
    completed = run([executable('plant'), '--ros-args', '--params-file', str(params['broken'])])
    one_line(completed, 'plant: ', str(params['broken']), 'invalid YAML')


@pytest.mark.parametrize('name, value, expected', [
    ('simulation.duration', -5.0, 'simulation.duration = -5.0: allowed (0, inf)'),
    ('simulation.duration', 'abc', "simulation.duration = 'abc': expected a number"),
    ('controller_kind', 'foo', 'controller_kind: must be one of'),
    ('plant.cable_links', 19.0, 'plant.cable_links = 19.0: expected an integer (write 19)'),
    ('safety.runaway_periods', 2.5, 'safety.runaway_periods = 2.5: expected an integer'),
    ('faults.noise_seed', -1, 'faults.noise_seed = -1: allowed [0, inf)')])
def test_a_bad_value_is_one_line_naming_the_parameter(name, value, expected, ros_context):
    from crane_adaptive.nodes.bringup import Bringup
    from rclpy.parameter import Parameter

    with pytest.raises(ConfigError) as refused:
        Bringup(context=ros_context, parameter_overrides=[Parameter(name, value=value)])
    assert expected in str(refused.value) and '\n' not in str(refused.value)


def test_a_bad_value_given_to_a_node_process_is_one_line_naming_it():
    completed = run([executable('controller'), '--ros-args', '-p', 'controller.window:=-1.0'])
    one_line(completed, 'controller: invalid parameters: ', 'controller.window = -1.0')
    assert completed.returncode == 2


@pytest.mark.parametrize('arguments, expected', [
    (['-p'], '-p needs a value'), (['-p', 'window'], 'expected NAME:=VALUE'),
    (['-r', 'nonsense'], "Couldn't parse remap rule"),
    (['--log-level', 'loud'], "Couldn't parse log level")])
def test_ros_arguments_rcl_refuses_are_one_line(arguments, expected, capsys):
    from crane_adaptive.nodes.bringup import main

    status = main(['bringup', '--no-record', '--ros-args', *arguments])
    one_line(subprocess.CompletedProcess([], status, '', capsys.readouterr().err), expected)


def test_what_rcl_refuses_is_one_line_from_a_node_process():
    one_line(run([executable('reference'), '--ros-args', '-r', 'nonsense']),
             'reference: invalid --ros-args: ', "Couldn't parse remap rule")


def test_an_integer_parameter_takes_19_and_refuses_19_0_in_one_line(params):
    check_ros_arguments(['plant', '--ros-args', '--params-file', str(params['links'])])
    completed = run([executable('plant'), '--ros-args', '--params-file',
                     str(params['float_links'])])
    one_line(completed, 'plant: invalid parameters: ',
             'plant.cable_links = 19.0: expected an integer (write 19)')
    assert completed.returncode == 2


@pytest.mark.parametrize('name', PARAMS_FILES)
def test_the_shipped_params_files_are_accepted_by_every_node(name):
    check_ros_arguments(['bringup', '--ros-args', '--params-file', str(ROOT / 'config' / name)])


def test_a_name_unknown_to_one_node_but_known_to_another_is_accepted(params):
    # a /** section serves every node: the plant's lockstep reaches the controller too
    check_ros_arguments(['controller', '--ros-args', '-p', 'lockstep:=true', '-p',
                         'output:=x.mcap', '-p', 'foxglove_port:=0', '-p', 'use_sim_time:=true',
                         '-p', 'qos_overrides./clock.publisher.depth:=1'])
    assert {'lockstep', 'output', 'foxglove_port', 'trolley_joint'} <= package_parameter_names()
    with pytest.raises(ConfigError, match="unknown parameter 'lockstp'.*'lockstep'"):
        check_ros_arguments(['controller', '--ros-args', '-p', 'lockstp:=true'])


def test_the_bringup_in_process_refuses_an_unknown_override(ros_context):
    from crane_adaptive.nodes.bringup import Bringup
    from rclpy.parameter import Parameter

    with pytest.raises(ConfigError, match=r"'controller\.windw' \(did you mean "
                                          r"'controller\.window'\?\)"):
        Bringup(context=ros_context, parameter_overrides=[
            Parameter('controller.windw', value=5.0)])


def test_bringup_refuses_animate_without_a_recording(tmp_path, capsys):
    from crane_adaptive.nodes.bringup import main

    status = main(['bringup', '--animate', '--no-record', '--out', str(tmp_path / 'out')])
    one_line(subprocess.CompletedProcess([], status, '', capsys.readouterr().err),
             '--animate', '--no-record')
    assert not (tmp_path / 'out').exists()


@pytest.fixture
def crane_adaptive(capsys, monkeypatch):
    """Run ``crane-adaptive`` in-process (from the repository); its exit status and output."""
    from crane_adaptive.cli.main import main

    monkeypatch.chdir(ROOT)

    def command(*arguments) -> subprocess.CompletedProcess:
        capsys.readouterr()
        try:
            status = main(list(arguments))
        except SystemExit as stop:  # argparse, and the refusals
            status = stop.code
        output = capsys.readouterr()
        return subprocess.CompletedProcess(arguments, status, output.out, output.err)
    return command


@pytest.mark.parametrize('arguments, expected', [
    (['evaluate', '--seed', '-1'], "--seed: '-1' must be at least 0"),
    (['margins', '--cranes', '-1'], "--cranes: '-1' must be at least 0"),
    (['payload-report', '--cranes', '-1'], "--cranes: '-1' must be at least 0"),
    (['evaluate', '--cranes', '0'], "--cranes: '0' must be at least 1"),
    (['tune', '--trials', 'many'], "--trials: 'many' is not an integer")])
def test_counts_follow_one_rule(arguments, expected, crane_adaptive):
    completed = crane_adaptive(*arguments)
    one_line(completed, f'crane-adaptive {arguments[0]}: error: ', expected)
    assert completed.returncode == 2


@pytest.mark.parametrize('command', [['evaluate', '--config'], ['simulate', '--config'],
                                     ['payload-report', '--family-json'], ['animate'],
                                     ['margins', '--family']])
def test_a_missing_input_file_is_refused_first(command, tmp_path, crane_adaptive):
    missing = tmp_path / 'missing.yaml'
    one_line(crane_adaptive(*command, str(missing)), str(missing), 'no such file')


def test_an_output_file_in_a_missing_folder_is_refused_and_no_folder_made(tmp_path,
                                                                          crane_adaptive):
    target = tmp_path / 'absent' / 'results.json'
    one_line(crane_adaptive('evaluate', '--cranes', '1', '--json', str(target)),
             str(tmp_path / 'absent'), 'does not exist')
    assert not target.parent.exists()


def test_margins_plots_without_the_report_is_refused(tmp_path, crane_adaptive):
    one_line(crane_adaptive('margins', '--plots', str(tmp_path / 'plots')),
             '--plots', '--markdown')
    assert not (tmp_path / 'plots').exists()


@pytest.mark.parametrize('storage, expected', [('notaurl', 'not a database URL'),
                                               ('sqlite:///{}/absent/t.db', 'does not exist')])
def test_tune_refuses_a_storage_it_cannot_open_and_makes_no_folder(storage, expected, tmp_path,
                                                                   crane_adaptive):
    url = storage.format(tmp_path)
    one_line(crane_adaptive('tune', '--cranes', '1', '--trials', '1', '--storage', url,
                            '--out', str(tmp_path / 'tuned.yaml')), url, expected)
    assert not (tmp_path / 'absent').exists() and not (tmp_path / 'tuned.yaml').exists()


def test_payload_report_refuses_an_evaluation_without_the_tuned_setting(tmp_path,
                                                                        crane_adaptive):
    evaluation = tmp_path / 'family.json'
    completed = crane_adaptive('evaluate', '--cranes', '1', '--duration', '2', '--rate', '20',
                               '--json', str(evaluation))
    assert completed.returncode == 0, completed.stderr
    names = [setting['name'] for setting in json.loads(evaluation.read_text())['settings']]
    assert names == ['paper']  # no tuned setting in it
    completed = crane_adaptive('payload-report', '--family-json', str(evaluation),
                               '--tuned', str(ROOT / 'config' / 'tuned.yaml'),
                               '--paper', str(ROOT / 'config' / 'paper.yaml'))
    one_line(completed, str(evaluation), "has no setting 'tuned'")
    assert 'runs on the paper' not in completed.stderr  # refused before the first run


@pytest.mark.parametrize('content', [b'not a recording\n', b'', b'\x89MCAP0\r\n'])
def test_animate_refuses_a_file_that_is_not_mcap(content, tmp_path, crane_adaptive):
    recording = tmp_path / 'run.mcap'
    recording.write_bytes(content)  # text, empty, the magic alone
    one_line(crane_adaptive('animate', str(recording)), str(recording),
             'is not an MCAP recording')
    assert not (tmp_path / 'crane.gif').exists()


@pytest.fixture(scope='module')
def short_run():
    return simulate(CraneConfig(), duration=2.0, rate=20.0)


def test_animate_finds_the_topics_under_a_launchs_namespace(short_run, tmp_path, crane_adaptive):
    recording = tmp_path / 'run.mcap'
    write_ros2_mcap(recording, [dataclasses.replace(channel, topic=f'/crane1{channel.topic}')
                                for channel in simulation_channels(short_run)])
    completed = crane_adaptive('animate', str(recording), '--out', str(tmp_path / 'a.gif'))
    assert completed.returncode == 0, completed.stderr
    assert (tmp_path / 'a.gif').stat().st_size > 0


def test_animate_names_the_topics_a_recording_has_when_it_has_no_joint_states(
        short_run, tmp_path, crane_adaptive):
    recording = tmp_path / 'run.mcap'
    channels = [channel for channel in simulation_channels(short_run)
                if channel.topic != '/joint_states']
    write_ros2_mcap(recording, channels)
    one_line(crane_adaptive('animate', str(recording)), str(recording), 'has no /joint_states',
             channels[0].topic)


def test_simulate_with_a_law_that_does_not_adapt_prints_no_theta_hat(tmp_path, crane_adaptive):
    completed = crane_adaptive('simulate', '--controller', 'lqr', '--duration', '2',
                               '--no-record', '--out', str(tmp_path / 'lqr'))
    assert completed.returncode == 0, completed.stderr
    assert 'lqr does not estimate theta' in completed.stderr
    assert 'theta_hat =' not in completed.stderr and 'errors' not in completed.stderr
    adaptive = crane_adaptive('simulate', '--duration', '2', '--no-record', '--out',
                              str(tmp_path / 'adaptive'))
    assert 'theta_hat = [' in adaptive.stderr and 'errors' in adaptive.stderr


def test_a_diverged_run_through_the_payload_report_is_reported_not_raised():
    # the tuned setting diverges (a dead time of 1 s, the runaway detector off): its runs
    # have no re-identification time at all
    base = CraneConfig()
    unstable = {'faults.input_delay': 1.0, 'safety.runaway_periods': 0}
    settings = {'paper': {}, 'paper + reset': dict(RESET), 'unstable': unstable,
                'unstable + reset': {**unstable, **RESET}}
    plan = single_crane_plan(base, settings, 20.0)
    # the report's own plan, each run shortened to 30 s (the divergence comes within it)
    runs = {(case, name): run_task(dataclasses.replace(task, duration=30.0))
            for case, name, task in plan if isinstance(task, RunTask)}
    assert runs[('step', 'unstable')]['failed'] and \
        not runs[('step', 'unstable')]['reidentification_times']
    lines = report(runs, None, None, unstable,
                   ['paper', 'unstable', 'paper + reset', 'unstable + reset'])
    text = '\n'.join(lines)
    failure = runs[('step', 'unstable + reset')]['failure']
    assert f'diverged ({failure})' in text
    row = next(line for line in lines if line.startswith('| +50 % payload step'))
    assert 'diverged' in row and '**not met**' in row


def test_a_crane_behind_a_huge_drive_lag_is_reported_by_evaluate_markdown(tmp_path):
    from crane_adaptive.cli.main import main
    from crane_adaptive.study.evaluate import RunFigures

    out = {name: tmp_path / f'evaluate.{name}' for name in ('json', 'md')}
    lag = ['--set', 'plant.drive_time_constant=2.0', '--set', 'safety.runaway_periods=0']
    assert main(['evaluate', '--cranes', '2', '--duration', '60', '--workers', '1', *lag,
                 '--json', str(out['json']), '--markdown', str(out['md'])]) == 0
    (setting,) = json.loads(out['json'].read_text())['settings']
    diverged = [row for row in setting['cranes'] if row['failed']]
    assert diverged and len(diverged) < len(setting['cranes'])  # one diverges, one does not
    fields = {field.name for field in dataclasses.fields(RunFigures)}
    for row in setting['cranes']:  # every run has every figure (null where none)
        assert fields <= set(row)
    assert diverged[0]['theta_final_relative_error'] == [None, None]
    line = next(line for line in out['md'].read_text().splitlines()
                if line.startswith(f'| {diverged[0]["index"]} |'))
    assert 'swung past' in line and 'diverged (physics)' in line


def test_a_family_that_diverges_through_the_payload_report_is_reported(tmp_path):
    from crane_adaptive.cli.main import main
    from crane_adaptive.study.payload_report import family_targets

    unstable = ['--set', 'faults.input_delay=1.0', '--set', 'safety.runaway_periods=0']
    family_json = tmp_path / 'evaluate.json'
    assert main(['evaluate', '--cranes', '1', '--duration', '30', '--rate', '50',
                 '--workers', '1', '--settings', str(ROOT / 'config' / 'paper.yaml'),
                 '--settings', str(ROOT / 'config' / 'tuned.yaml'), *unstable,
                 '--json', str(family_json)]) == 0
    family = family_targets(json.loads(family_json.read_text()), 'paper', 'tuned')
    assert family['diverged'] == [0] and math.isnan(family['tuned_max_swing'])
    names = ['paper', 'tuned', 'paper + reset', 'tuned + reset']
    plan = single_crane_plan(CraneConfig(), {name: RESET if 'reset' in name else {}
                                             for name in names}, 20.0)
    runs = {(case, name): run_task(dataclasses.replace(task, duration=2.0))
            for case, name, task in plan}
    text = '\n'.join(report(runs, family, None, {}, names))
    assert 'diverged' in text and 'largest swing is - deg' in text
