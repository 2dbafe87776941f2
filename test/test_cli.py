"""`crane-adaptive simulate` end to end: the files it writes and what they hold."""

import json
import os
from pathlib import Path
import shutil
import subprocess
import sys

from crane_adaptive import topics
from crane_adaptive.core.control import DIAGNOSTIC_LABELS
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest

EXPECTED_TYPES = {
    topics.JOINT_STATES: 'sensor_msgs/msg/JointState',
    topics.REFERENCE: 'std_msgs/msg/Float64',
    topics.EFFORT_COMMANDS: 'std_msgs/msg/Float64MultiArray',
    topics.THETA_HAT: 'std_msgs/msg/Float64MultiArray',
    topics.DISTURBANCE_ESTIMATE: 'std_msgs/msg/Float64',
    topics.CONTROLLER_STATE: 'std_msgs/msg/Float64MultiArray',
    topics.PLANT_DISTURBANCE: 'std_msgs/msg/Float64',
}


def crane_adaptive(*arguments, cwd=None):
    executable = shutil.which('crane-adaptive') or str(Path(sys.executable).with_name(
        'crane-adaptive'))
    return subprocess.run([executable, *arguments], cwd=cwd, capture_output=True, text=True,
                          env=dict(os.environ), timeout=300)


@pytest.fixture(scope='module')
def recorded_run(tmp_path_factory):
    out = tmp_path_factory.mktemp('run')
    completed = crane_adaptive('simulate', '--duration', '45', '--rate', '50', '--out',
                               str(out))
    assert completed.returncode == 0, completed.stderr
    return out, completed


def test_simulate_writes_recording_summary_and_figures(recorded_run):
    out, completed = recorded_run
    names = sorted(path.name for path in out.iterdir())
    assert names == ['fig_4_1_theta_hat.png', 'fig_4_2_tracking.png', 'run.mcap',
                     'summary.json']
    for figure in ('fig_4_1_theta_hat.png', 'fig_4_2_tracking.png'):
        assert (out / figure).read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert str(out / 'run.mcap') in completed.stderr  # it says where its outputs are
    assert 'simulated 100 %' in completed.stderr      # and shows progress


def test_recording_is_a_ros2_mcap_of_the_node_topics_in_simulation_time(recorded_run):
    out, _ = recorded_run
    with open(out / 'run.mcap', 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        summary = reader.get_summary()
        assert header.profile == 'ros2'
        channels = {channel.topic: channel for channel in summary.channels.values()}
        assert set(channels) == set(EXPECTED_TYPES)
        for topic, channel in channels.items():
            assert channel.message_encoding == 'cdr'
            schema = summary.schemas[channel.schema_id]
            assert (schema.name, schema.encoding) == (EXPECTED_TYPES[topic], 'ros2msg')
            assert summary.statistics.channel_message_counts[channel.id] == 45 * 50 + 1
        decoded = {topic: [] for topic in EXPECTED_TYPES}
        for _, channel, message, ros in reader.iter_decoded_messages():
            decoded[channel.topic].append((message.log_time, ros))
    joint_states = decoded[topics.JOINT_STATES]
    assert [stamp for stamp, _ in joint_states[:3]] == [0, 20_000_000, 40_000_000]
    last_time, last = joint_states[-1]
    assert last_time == 45 * 10 ** 9
    assert (last.header.stamp.sec, last.header.stamp.nanosec) == (45, 0)
    assert list(last.name) == list(topics.JOINT_NAMES)
    state = decoded[topics.CONTROLLER_STATE][-1][1]
    assert state.layout.dim[0].label.split(',') == list(DIAGNOSTIC_LABELS)
    assert len(state.data) == len(DIAGNOSTIC_LABELS)
    theta_hat = decoded[topics.THETA_HAT][-1][1]
    summary_json = json.loads((out / 'summary.json').read_text())
    assert list(theta_hat.data) == [summary_json['theta_hat_final']['M_hat'],
                                    summary_json['theta_hat_final']['m_hat']]
    command = np.array([ros.data[0] for _, ros in decoded[topics.EFFORT_COMMANDS]])
    effort = np.array([ros.effort[0] for _, ros in joint_states])
    assert np.array_equal(command, effort)
    assert summary_json['max_force'] == np.abs(command).max()


def test_no_record_writes_only_the_summary(tmp_path):
    completed = crane_adaptive('simulate', '--duration', '10', '--no-record', '--out',
                               str(tmp_path / 'quick'))
    assert completed.returncode == 0, completed.stderr
    assert sorted(path.name for path in (tmp_path / 'quick').iterdir()) == ['summary.json']


def test_default_output_is_a_new_folder_under_runs(tmp_path):
    for _ in range(2):
        completed = crane_adaptive('simulate', '--duration', '1', '--no-record', cwd=tmp_path)
        assert completed.returncode == 0, completed.stderr
    folders = sorted((tmp_path / 'runs').iterdir())
    assert len(folders) == 2 and all(folder.name.startswith('simulate-') for folder in folders)


def test_invalid_config_exits_with_a_message_naming_the_field(tmp_path):
    params = tmp_path / 'bad.yaml'
    params.write_text('/**:\n  ros__parameters:\n    crane:\n      cable_length: -1.0\n')
    completed = crane_adaptive('simulate', '--config', str(params), '--no-record', '--out',
                               str(tmp_path / 'never'))
    assert completed.returncode == 2
    assert 'crane.cable_length = -1.0 is out of range' in completed.stderr
    assert not (tmp_path / 'never').exists()


@pytest.mark.parametrize('arguments', [['--duration', '-5'], ['--rate', 'fast'],
                                       ['--duration', 'inf']])
def test_bad_arguments_are_refused(arguments):
    completed = crane_adaptive('simulate', '--no-record', *arguments)
    assert completed.returncode == 2
    assert 'must be a positive' in completed.stderr or 'not a number' in completed.stderr


def test_unwritable_output_is_a_clear_error(tmp_path):
    blocker = tmp_path / 'a_file'
    blocker.write_text('not a folder')
    completed = crane_adaptive('simulate', '--duration', '1', '--no-record', '--out',
                               str(blocker / 'run'))
    assert completed.returncode == 1
    assert 'cannot write the outputs' in completed.stderr
    assert 'Traceback' not in completed.stderr


def test_a_diverging_closed_loop_is_reported_not_raised(tmp_path):
    params = tmp_path / 'wild.yaml'
    # A constant push of 2 MN, far beyond what the crane can hold: the loop diverges.
    params.write_text('/**:\n  ros__parameters:\n    disturbance:\n      offset: 2.0e6\n')
    completed = crane_adaptive('simulate', '--config', str(params), '--duration', '20',
                               '--no-record', '--out', str(tmp_path / 'out'))
    assert completed.returncode == 1, completed.stderr
    assert 'simulation failed: the p' in completed.stderr  # the payload swung over / diverged
    assert 'Traceback' not in completed.stderr


def test_the_controller_and_the_scenario_are_selectable(tmp_path):
    completed = crane_adaptive('simulate', '--duration', '20', '--no-record', '--controller',
                               'frozen', '--scenario', 'heavy_payload', '--out',
                               str(tmp_path / 'frozen'))
    assert completed.returncode == 0, completed.stderr
    assert 'frozen' in completed.stderr
    summary = json.loads((tmp_path / 'frozen' / 'summary.json').read_text())
    assert summary['theta_true'] == {'M': 4660.0, 'm': 2000.0}  # the scenario's payload
    assert summary['theta_hat_final'] == {'M_hat': 2330.0, 'm_hat': 80.0}  # no adaptation
    refused = crane_adaptive('simulate', '--no-record', '--controller', 'pid')
    assert refused.returncode == 2 and 'invalid choice' in refused.stderr


def test_simulate_loads_configs_in_order_then_the_sets(tmp_path):
    from crane_adaptive.cli.main import build_parser, main
    from crane_adaptive.cli.arguments import configuration

    files = {'first': {'controller': {'window': 5.0}, 'safety': {'max_effort': 1000.0}},
             'second': {'controller': {'window': 7.0}}}
    paths = []
    for name, tree in files.items():
        paths += ['--config', str(tmp_path / f'{name}.yaml')]
        (tmp_path / f'{name}.yaml').write_text(json.dumps({'/**': {'ros__parameters': tree}}))
    arguments = build_parser().parse_args(['simulate', *paths, '--set',
                                           'safety.max_effort=1500', '--set',
                                           'plant.cable_links=3'])
    config, assignments = configuration(arguments)
    assert config.controller.window == 7.0 and config.safety.max_effort == 1000.0  # later wins
    assert assignments == {'safety.max_effort': 1500, 'plant.cable_links': 3}
    out = tmp_path / 'run'
    assert main(['simulate', *paths, '--set', 'safety.max_effort=1500', '--duration', '20',
                 '--no-record', '--out', str(out)]) == 0
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['max_force'] == 1500.0  # the --set limit, not the file's 1000 N
    assert summary['safety'] == [] and summary['max_rope_swing_deg'] == summary['max_swing_deg']
    assert main(['simulate', '--set', 'plant.cable_links=19.0', '--no-record', '--out',
                 str(out)]) == 2  # an integer: refused in one line (test_mistakes)
