"""Recording on the mcap library: schemas, channel metadata, writer, readers, simulate."""

import os
import re
import subprocess
import sys
import threading

from crane_adaptive import codec, topics
from crane_adaptive.core.config import CraneConfig
from crane_adaptive.core.simulator import simulate
from crane_adaptive.recording import ros2_schemas
from crane_adaptive.recording.mcap_writer import FixedSizeChannel, McapWriter, write_ros2_mcap
from crane_adaptive.recording.read import read_topics, series_of_channels
from crane_adaptive.recording.replay import result_from_recording
from crane_adaptive.recording.simulation import record_simulation, simulation_channels
from mcap.reader import make_reader
from mcap.writer import CompressionType, IndexType, Writer
from mcap_ros2.reader import read_ros2_messages
import numpy as np
import pytest
from rosbags.highlevel import AnyReader

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SHARE = os.path.join(sys.prefix, 'share')
SEPARATOR = '=' * 80
RECORDED_TYPES = ['builtin_interfaces/msg/Time', 'diagnostic_msgs/msg/DiagnosticArray',
                  'rosgraph_msgs/msg/Clock', codec.FLOAT64, codec.FLOAT64_MULTIARRAY,
                  codec.JOINT_STATE]
NODE_QOS_YAML = (
    '- history: keep_last\n  depth: 10\n  reliability: reliable\n  durability: volatile\n'
    '  deadline:\n    sec: 0\n    nsec: 0\n  lifespan:\n    sec: 0\n    nsec: 0\n'
    '  liveliness: system_default\n  liveliness_lease_duration:\n    sec: 0\n    nsec: 0\n'
    '  avoid_ros_namespace_conventions: false')


def installed_msg(short_name):
    """Return the installed .msg text of ``pkg/Name``."""
    package, name = short_name.split('/')
    with open(os.path.join(SHARE, package, 'msg', name + '.msg'), encoding='utf-8') as file:
        return file.read()


def rosbag2_full_text(type_name):
    """Re-implement rosbag2's LocalMessageDefinitionSource::get_full_text on the .msg files."""
    field_type = re.compile(r'^\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+\w+\s*(=?)', re.M)
    seen = set()

    def append_recursive(name):
        text = installed_msg(name)
        package = name.split('/')[0]
        dependencies = set()
        for match in field_type.finditer(re.sub('#.*', '', text)):
            dependency, constant = match.groups()
            if constant or dependency in ros2_schemas.BUILTIN_TYPES:
                continue
            dependency = 'std_msgs/Header' if dependency == 'Header' else dependency
            dependencies.add(dependency if '/' in dependency else f'{package}/{dependency}')
        for dependency in sorted(dependencies):
            if dependency not in seen:
                seen.add(dependency)
                text += f'\n{SEPARATOR}\nMSG: {dependency}\n' + append_recursive(dependency)
        return text

    return append_recursive(type_name.replace('/msg/', '/'))


@pytest.mark.parametrize('type_name', RECORDED_TYPES)
def test_definitions_are_the_installed_msg_files_concatenated_like_rosbag2(type_name):
    assert ros2_schemas.message_definition(type_name) == rosbag2_full_text(type_name)


def test_diagnostic_array_definition_has_each_dependency_once_depth_first():
    text = ros2_schemas.message_definition('diagnostic_msgs/msg/DiagnosticArray')
    names = [line for line in text.splitlines() if line.startswith('MSG: ')]
    assert names == ['MSG: diagnostic_msgs/DiagnosticStatus', 'MSG: diagnostic_msgs/KeyValue',
                     'MSG: std_msgs/Header', 'MSG: builtin_interfaces/Time']


def test_every_installed_message_gets_a_definition_with_each_dependency_once():
    type_names = sorted(f'{package}/msg/{name[:-4]}' for package in os.listdir(SHARE)
                        if os.path.isdir(os.path.join(SHARE, package, 'msg'))
                        for name in os.listdir(os.path.join(SHARE, package, 'msg'))
                        if name.endswith('.msg'))
    assert len(type_names) > 50
    for type_name in type_names:
        names = [line for line in ros2_schemas.message_definition(type_name).splitlines()
                 if line.startswith('MSG: ')]
        assert len(names) == len(set(names)), type_name


def test_msg_dependencies_parse_field_types():
    text = ('# Header comment with a Type name\nHeader header  # the ROS 1 alias\n'
            'uint8 KIND_A=1\nstring NAME = "x"\nint32[] values\nfloat64[3] fixed\n'
            'Point[<=4] bounded_points\nstring<=10 short_text\nwstring<=5[<=2] wide\n'
            'Local nested 0\ngeometry_msgs/Pose pose\nbuiltin_interfaces/msg/Time stamp\n'
            '   \nbool flag true\n')
    assert ros2_schemas.msg_dependencies(text, 'my_msgs') == {
        'std_msgs/Header', 'my_msgs/Point', 'my_msgs/Local', 'geometry_msgs/Pose',
        'builtin_interfaces/Time'}
    with pytest.raises(ValueError, match='line 1'):
        ros2_schemas.msg_dependencies('float64\n', 'my_msgs')


def test_definitions_come_from_the_ament_index_and_a_missing_one_is_named(
        tmp_path, monkeypatch):
    share = tmp_path / 'prefix' / 'share'
    (share / 'ament_index' / 'resource_index' / 'packages').mkdir(parents=True)
    (share / 'ament_index' / 'resource_index' / 'packages' / 'crane_test_msgs').write_text('')
    (share / 'crane_test_msgs' / 'msg').mkdir(parents=True)
    (share / 'crane_test_msgs' / 'msg' / 'Thing.msg').write_text('Part[] parts\nMissing m\n')
    (share / 'crane_test_msgs' / 'msg' / 'Part.msg').write_text('# a part\nstring name\n')
    monkeypatch.setenv('AMENT_PREFIX_PATH', f'{tmp_path / "prefix"}:{sys.prefix}')
    ros2_schemas.message_definition.cache_clear()
    try:
        assert ros2_schemas.message_definition('crane_test_msgs/msg/Part') == \
            '# a part\nstring name\n'
        with pytest.raises(LookupError, match='Missing.msg'):
            ros2_schemas.message_definition('crane_test_msgs/msg/Thing')
    finally:
        ros2_schemas.message_definition.cache_clear()


def test_channel_metadata_is_what_rosbag2_jazzy_writes():
    metadata = ros2_schemas.rosbag2_metadata(codec.FLOAT64)
    assert metadata == {
        'offered_qos_profiles': NODE_QOS_YAML,
        'topic_type_hash':
            'RIHS01_705ba9c3d1a09df43737eb67095534de36fd426c0587779bda2bc51fe790182a'}
    assert 'depth: 3\n' in ros2_schemas.rosbag2_metadata(codec.JOINT_STATE, depth=3)[
        'offered_qos_profiles']


def test_recording_needs_no_rclpy():
    script = ('import sys\n'
              'from crane_adaptive.recording import read, ros2_schemas, simulation\n'
              'ros2_schemas.rosbag2_metadata("diagnostic_msgs/msg/DiagnosticArray")\n'
              'assert "rclpy" not in sys.modules, "rclpy imported"\n')
    subprocess.run([sys.executable, '-c', script], cwd=ROOT, check=True,
                   env=dict(os.environ, PYTHONPATH=ROOT))


# --------------------------------------------------------------------------- files


def read_with_mcap_ros2(path):
    """Topic -> number of messages decoded by mcap_ros2."""
    counts = {}
    with open(path, 'rb') as stream:
        for message in read_ros2_messages(stream):
            counts[message.channel.topic] = counts.get(message.channel.topic, 0) + 1
    return counts


def read_with_rosbags(path):
    """Topic -> number of messages deserialized by rosbags (an independent rosbag2 reader)."""
    with AnyReader([path]) as reader:
        counts = {connection.topic: 0 for connection in reader.connections}
        for connection, _, raw in reader.messages():
            reader.deserialize(raw, connection.msgtype)
            counts[connection.topic] += 1
    return counts


@pytest.fixture(scope='module')
def simulated(tmp_path_factory):
    """Return a 6 s paper run at 1 kHz and its recording (two chunks of 4 MiB)."""
    result = simulate(CraneConfig(), duration=6.0, rate=1000.0)
    path = record_simulation(result, tmp_path_factory.mktemp('sim') / 'run.mcap')
    return result, path


def test_a_simulate_recording_is_read_by_mcap_ros2_and_rosbags(simulated):
    result, path = simulated
    expected = {channel.topic: len(result.log) for channel in simulation_channels(result)}
    assert len(expected) == 7
    assert read_with_mcap_ros2(path) == expected
    assert read_with_rosbags(path) == expected


def test_a_simulate_recording_is_a_rosbag2_mcap(simulated):
    _, path = simulated
    with open(path, 'rb') as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        assert reader.get_header().profile == 'ros2'
        sequences = {}
        for _, channel, message in reader.iter_messages():
            sequences.setdefault(channel.id, []).append(message.sequence)
            assert message.publish_time == message.log_time
    assert len(summary.chunk_indexes) > 1
    assert {index.compression for index in summary.chunk_indexes} == {'lz4'}
    assert summary.statistics.message_count == 7 * 6001
    for channel in summary.channels.values():
        schema = summary.schemas[channel.schema_id]
        assert (channel.message_encoding, schema.encoding) == ('cdr', 'ros2msg')
        assert schema.data.decode() == ros2_schemas.message_definition(schema.name)
        assert channel.metadata == ros2_schemas.rosbag2_metadata(schema.name)
        assert sequences[channel.id] == list(range(6001))


def test_a_simulate_recording_equals_the_simulation_log_to_the_bit(simulated):
    result, path = simulated
    recorded = result_from_recording(path, CraneConfig())
    np.testing.assert_array_equal(read_topics(path)[topics.JOINT_STATES].stamps_ns,
                                  np.rint(result['t'] * 1e9))  # time is stamped in ns
    for column in ('q1', 'dq1', 'q2', 'dq2', 'x1d', 'force', 'M_hat', 'm_hat',
                   'disturbance', 'disturbance_estimate', 'delta', 'assumption2_term'):
        np.testing.assert_array_equal(recorded[column], result[column], err_msg=column)


def test_the_figures_series_of_simulate_equal_reading_its_recording(simulated):
    result, path = simulated
    from_file = read_topics(path)
    in_memory = series_of_channels(simulation_channels(result))
    assert set(from_file) == set(in_memory)
    for topic, series in from_file.items():
        other = in_memory[topic]
        assert (series.schema_name, series.labels, series.names) == (
            other.schema_name, other.labels, other.names)
        for name in ('log_times_ns', 'values', 'stamps_ns', 'position', 'velocity', 'effort'):
            if getattr(series, name) is not None:
                np.testing.assert_array_equal(getattr(series, name), getattr(other, name))


def rclpy_messages():
    """Return ``[(topic, type name, message)]`` of variable layouts, built with rclpy."""
    from builtin_interfaces.msg import Time
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    diagnostics = DiagnosticArray(status=[DiagnosticStatus(
        level=DiagnosticStatus.WARN, name='estimator', message='slow',
        values=[KeyValue(key='M_hat', value='2.5')])])
    diagnostics.header.stamp = Time(sec=12, nanosec=345)
    joints = JointState(name=['a', 'b', 'c'], position=[0.25, -1.5, 3.0], velocity=[1.0] * 3,
                        effort=[2.0] * 3)
    return [('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', diagnostics),
            ('/clock', 'rosgraph_msgs/msg/Clock', Clock(clock=Time(sec=42, nanosec=9))),
            ('/joint_states', codec.JOINT_STATE, joints)]


def test_streamed_rclpy_messages_read_back_by_both_readers_and_read_topics(tmp_path):
    from rclpy.serialization import serialize_message

    path = tmp_path / 'stream.mcap'
    with McapWriter(path, chunk_size=200) as writer:
        for topic, type_name, message in rclpy_messages():
            channel = writer.register_channel(topic, type_name)
            for time in range(3):
                writer.write_message(channel, 10 * time, serialize_message(message))
    assert writer.close() == {'message_count': 9,
                              'channel_message_counts': {1: 3, 2: 3, 3: 3}}
    assert read_with_mcap_ros2(path) == read_with_rosbags(path) == {
        '/diagnostics': 3, '/clock': 3, '/joint_states': 3}
    series = read_topics(path)
    assert series['/diagnostics'].messages[0].status[0].values[0].value == '2.5'
    assert series['/clock'].messages[2].clock.nanosec == 9
    joints = series['/joint_states']
    assert joints.names == ['a', 'b', 'c'] and joints.effort.shape == (3, 3)
    np.testing.assert_array_equal(joints.position[:, 2], [3.0, 3.0, 3.0])
    with pytest.raises(ValueError, match='closed'):
        writer.write_message(1, 40, b'')


def test_concurrent_writers_lose_no_message_and_keep_sequences(tmp_path):
    path = tmp_path / 'threads.mcap'
    payload = codec.float64_messages([1.5])[0].tobytes()
    with McapWriter(path, chunk_size=4096) as writer:
        channels = [writer.register_channel(f'/t{index}', codec.FLOAT64) for index in range(4)]

        def write_many(channel):
            for time in range(2000):
                writer.write_message(channel, time, payload)
        threads = [threading.Thread(target=write_many, args=(channel,)) for channel in channels]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
    with open(path, 'rb') as stream:
        sequences = {}
        for _, channel, message in make_reader(stream).iter_messages(log_time_order=False):
            sequences.setdefault(channel.topic, []).append(message.sequence)
    assert {topic: sorted(found) for topic, found in sequences.items()} == {
        f'/t{index}': list(range(2000)) for index in range(4)}


def test_bulk_channels_are_merged_in_log_time_order_ties_in_channel_order(tmp_path):
    path = tmp_path / 'merged.mcap'
    write_ros2_mcap(path, [
        FixedSizeChannel('/a', codec.FLOAT64, np.array([0, 20, 20]),
                         codec.float64_messages([1.0, 2.0, 3.0])),
        FixedSizeChannel('/b', codec.FLOAT64, np.array([5, 20]), codec.float64_messages([4, 5])),
        FixedSizeChannel('/empty', codec.FLOAT64, np.array([], dtype=np.int64),
                         codec.float64_messages([]))])
    with open(path, 'rb') as stream:
        order = [(channel.topic, message.log_time, message.sequence) for _, channel, message
                 in make_reader(stream).iter_messages(log_time_order=False)]
    assert order == [('/a', 0, 0), ('/b', 5, 0), ('/a', 20, 1), ('/a', 20, 2), ('/b', 20, 1)]
    series = read_topics(path)
    np.testing.assert_array_equal(series['/a'].values, [1.0, 2.0, 3.0])
    assert len(series['/empty']) == 0 and series['/empty'].values.shape == (0,)


@pytest.mark.parametrize('index_types', [IndexType.ALL, IndexType.NONE])
def test_read_topics_on_files_of_mcap_s_own_writer(tmp_path, index_types):
    count = 12
    names = [['trolley', 'payload'] if index % 2 else ['x', 'payload'] for index in range(count)]
    path = tmp_path / 'official.mcap'
    with open(path, 'wb') as stream:
        writer = Writer(stream, chunk_size=500, compression=CompressionType.NONE,
                        index_types=index_types)
        writer.start(profile='ros2', library='test')
        joint_schema, array_schema = (
            writer.register_schema(name, 'ros2msg',
                                   ros2_schemas.message_definition(name).encode())
            for name in (codec.JOINT_STATE, codec.FLOAT64_MULTIARRAY))
        joints = writer.register_channel('/joint_states', 'cdr', joint_schema)
        arrays = writer.register_channel('/theta', 'cdr', array_schema)
        for index, joint_names in enumerate(names):
            position = np.full((1, 2), float(index))
            payload = codec.joint_state_messages([index * 10], joint_names, position, position,
                                                 None)
            writer.add_message(joints, index * 10, payload[0].tobytes(), index * 10, index)
            theta = codec.float64_multiarray_messages([[index, -index]], topics.THETA_HAT_LABELS)
            writer.add_message(arrays, index * 10 + 5, theta[0].tobytes(), index * 10 + 5, index)
        writer.finish()
    series = read_topics(path)
    joints = series['/joint_states']
    np.testing.assert_array_equal(joints.log_times_ns, np.arange(count) * 10)
    np.testing.assert_array_equal(joints.position[:, 1], np.arange(count, dtype=float))
    assert joints.names == names[0] and joints.effort.shape == (count, 0)
    theta = series['/theta']
    assert theta.labels == ['M_hat', 'm_hat']
    np.testing.assert_array_equal(theta.column('m_hat'), -np.arange(count, dtype=float))
