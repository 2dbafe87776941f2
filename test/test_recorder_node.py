"""The ``recorder`` node: in-process and as its executable, stopped by real signals."""

from pathlib import Path
import signal
import subprocess
import time

from crane_adaptive.core.config import ConfigError
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Point
from mcap.reader import make_reader
from mcap_ros2.reader import read_ros2_messages
from process_helpers import executable, finish, problems, start
import pytest
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message
from rclpy.task import Future
from rosbags.highlevel import AnyReader
from sensor_msgs.msg import JointState

MESSAGES = 20
CUSTOM_TOPIC = 'custom/point'  # not a topic of the nodes: its type comes from the graph


def _spin_until(executor, condition, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, f'timed out waiting for {what}'
        executor.spin_until_future_complete(Future(), 0.05)


def _publish_both(executor, publisher_node, count: int = MESSAGES) -> None:
    """Publish ``count`` joint states and points, once both have their subscriber."""
    joint_states = publisher_node.create_publisher(JointState, 'joint_states', 10)
    points = publisher_node.create_publisher(Point, CUSTOM_TOPIC, 10)
    _spin_until(executor, lambda: joint_states.get_subscription_count() > 0
                and points.get_subscription_count() > 0, 30.0, 'the recorder to subscribe')
    # The writer can see the reader before the reader has matched the writer, which drops what
    # comes before. Each sample is acknowledged (reliable QoS: resent until the reader has it)
    # before the next, so that the recorder gets every one however slow discovery is.
    for index in range(count):
        joint_states.publish(JointState(name=['trolley_joint'], position=[float(index)]))
        points.publish(Point(x=float(index), y=-1.0, z=2.0))
        for publisher in (joint_states, points):
            assert publisher.wait_for_all_acked(Duration(seconds=10.0)), \
                f'sample {index} on {publisher.topic_name} was not acknowledged'
        executor.spin_until_future_complete(Future(), 0.01)


def _read_with_mcap(path: Path) -> dict:
    """Topic -> (type name, decoded messages), read by mcap-ros2-support; summary checked."""
    recorded = {}
    with open(path, 'rb') as stream:
        summary = make_reader(stream).get_summary()  # None if the file was not closed
        assert summary is not None and summary.statistics is not None
        stream.seek(0)
        for message in read_ros2_messages(stream):
            entry = recorded.setdefault(message.channel.topic, (message.schema.name, []))
            entry[1].append(message.ros_msg)
    return recorded


def _read_with_rosbags(path: Path) -> dict:
    """Topic -> (type name, message count), read by the rosbags package."""
    with AnyReader([path]) as reader:
        recorded = {connection.topic: [connection.msgtype, 0]
                    for connection in reader.connections}
        for connection, _, raw in reader.messages():
            reader.deserialize(raw, connection.msgtype)
            recorded[connection.topic][1] += 1
    return {topic: tuple(entry) for topic, entry in recorded.items()}


def _recorder(context, path: Path, topics=None, namespace: str = ''):
    from crane_adaptive.nodes.recorder import RecorderNode

    overrides = [Parameter('output', value=str(path))]
    if topics is not None:
        overrides.append(Parameter('topics', value=topics))
    return RecorderNode(context=context, namespace=namespace, parameter_overrides=overrides)


def test_recorder_node_records_a_known_and_a_graph_typed_topic_readable_by_two_readers(
        ros_context, tmp_path):
    path = tmp_path / 'new' / 'folder' / 'run.mcap'  # parent folders are created
    recorder = _recorder(ros_context, path, ['joint_states', CUSTOM_TOPIC])
    publisher_node = Node('publisher', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(recorder)
    executor.add_node(publisher_node)
    try:
        _publish_both(executor, publisher_node)
        _spin_until(executor, lambda: recorder.message_count >= 2 * MESSAGES, 10.0,
                    'the messages to arrive')
    finally:
        executor.remove_node(recorder)
        recorder.destroy_node()
        recorder.destroy_node()  # idempotent
        publisher_node.destroy_node()
        executor.shutdown()
    assert recorder.statistics['message_count'] == 2 * MESSAGES
    recorded = _read_with_mcap(path)
    assert set(recorded) == {'/joint_states', '/custom/point'}
    type_name, joint_states = recorded['/joint_states']
    assert type_name == 'sensor_msgs/msg/JointState'
    assert [message.position[0] for message in joint_states] == list(range(MESSAGES))
    type_name, points = recorded['/custom/point']
    assert type_name == 'geometry_msgs/msg/Point'
    assert [(message.x, message.y, message.z) for message in points] == \
        [(float(index), -1.0, 2.0) for index in range(MESSAGES)]
    assert _read_with_rosbags(path) == {
        '/joint_states': ('sensor_msgs/msg/JointState', MESSAGES),
        '/custom/point': ('geometry_msgs/msg/Point', MESSAGES)}


def test_by_default_it_records_the_nodes_topics_in_its_namespace_and_clock_at_the_root(
        ros_context, tmp_path):
    path = tmp_path / 'run.mcap'
    recorder = _recorder(ros_context, path, namespace='crane1')
    recorder.destroy_node()
    assert set(_read_with_rosbags(path)) == {
        '/clock', '/diagnostics', '/rosout', '/crane1/joint_states', '/crane1/plant/disturbance',
        '/crane1/reference', '/crane1/reference_stamped', '/crane1/effort_controller/commands',
        '/crane1/controller/theta_hat', '/crane1/controller/disturbance_estimate',
        '/crane1/controller/state', '/crane1/crane/markers', '/crane1/crane/theta'}


def test_an_existing_output_file_is_refused_and_left_as_it_was(ros_context, tmp_path):
    path = tmp_path / 'run.mcap'
    path.write_bytes(b'an earlier recording')
    with pytest.raises(ConfigError, match='already exists'):
        _recorder(ros_context, path)
    assert path.read_bytes() == b'an earlier recording'


def test_the_executable_exits_with_status_2_on_an_existing_output(tmp_path):
    path = tmp_path / 'run.mcap'
    path.write_bytes(b'keep me')
    completed = subprocess.run([executable('recorder'), '--ros-args', '-p',
                                f'output:={path}'], capture_output=True, text=True, timeout=60)
    assert completed.returncode == 2, completed.stdout + completed.stderr
    assert f'output {path} already exists' in completed.stderr
    assert path.read_bytes() == b'keep me'


@pytest.mark.parametrize('signals', [('SIGINT',), ('SIGTERM',), ('SIGINT', 'SIGINT')])
def test_the_executable_stopped_by_signals_leaves_a_valid_mcap_with_every_message(
        ros_context, tmp_path, signals):
    path = tmp_path / 'run.mcap'
    process = start([executable('recorder'), '--ros-args', '-p', f'output:={path}',
                     '-p', f'topics:=[joint_states, {CUSTOM_TOPIC}]'])
    publisher_node = Node('publisher', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(publisher_node)
    try:
        _publish_both(executor, publisher_node)  # each acknowledged: the recorder has it
        assert process.poll() is None
        for index, name in enumerate(signals):
            if index:
                time.sleep(0.2)
            process.send_signal(getattr(signal, name))
    finally:
        status, output = finish(process, timeout=30)
        publisher_node.destroy_node()
        executor.shutdown()
    assert not problems('recorder', status, output)
    assert f'to {path}' in output and f'recorded {2 * MESSAGES} messages' in output, output
    assert _read_with_rosbags(path) == {
        '/joint_states': ('sensor_msgs/msg/JointState', MESSAGES),
        '/custom/point': ('geometry_msgs/msg/Point', MESSAGES)}
    type_name, points = _read_with_mcap(path)['/custom/point']
    assert [message.x for message in points] == [float(index) for index in range(MESSAGES)]


def _payloads(path: Path) -> dict:
    """Topic -> [(log time, CDR bytes)] in file order, read by mcap's reader."""
    recorded: dict = {}
    with open(path, 'rb') as stream:
        for _, channel, message in make_reader(stream).iter_messages(log_time_order=False):
            recorded.setdefault(channel.topic, []).append((message.log_time, message.data))
    return recorded


def test_recording_at_the_source_is_the_dds_recording(tmp_path):
    """
    Record at the source what a TopicRecorder in the same run takes over DDS.

    The bringup records what its nodes publish (PublicationRecorder). Both files hold the same
    bytes, message by message, and the source's log times are the step stamps.
    """
    import rclpy
    from rclpy.context import Context
    from crane_adaptive.nodes.bringup import Bringup
    from crane_adaptive.nodes.recorder import PER_STEP_TOPICS, RECORDED_TOPICS
    from crane_adaptive.nodes.recorder import TopicRecorder
    from crane_adaptive.nodes.runtime import follow_clock

    context = Context()
    rclpy.init(context=context)
    at_source, over_dds = tmp_path / 'source.mcap', tmp_path / 'dds.mcap'
    try:
        # single: the TopicRecorder's callbacks take the message info (not the EventsExecutor)
        bringup = Bringup(context=context, record_path=at_source, executor_kind='single',
                          parameter_overrides=[Parameter('simulation.duration', value=5.0)])
        try:
            listener = bringup.add(Node('dds_recorder', context=context,
                                        parameter_overrides=[Parameter('use_sim_time',
                                                                       value=True)]))
            follow_clock(listener)
            dds = TopicRecorder(listener, over_dds, RECORDED_TOPICS)
            assert bringup.run(wall_timeout=60.0)
            steps = bringup.plant.steps_published
            _spin_until(bringup.executor,
                        lambda: all(dds.counts[topic] >= steps for topic in PER_STEP_TOPICS),
                        10.0, 'the DDS recorder to take the last step')
            dds.close()
        finally:
            bringup.close()
    finally:
        rclpy.try_shutdown(context=context)
    source, received = _payloads(at_source), _payloads(over_dds)
    assert steps == 501 and set(source) == set(received) == set(RECORDED_TOPICS)
    for topic in PER_STEP_TOPICS:
        sent = [data for _, data in source[topic]]
        taken = [data for _, data in received[topic]]
        assert len(taken) == steps and taken == sent[:steps], topic
        # after the run, the safe stop's outputs, which the DDS recorder is closed before
        assert len(sent) - steps <= 1, topic
    # /diagnostics (a message object, serialized by rclpy, whose padding bytes are not zeroed)
    # also goes out before the run, maybe before the DDS recorder has matched: what it took
    # is a subsequence of what was published.
    published = iter(deserialize_message(data, DiagnosticArray)
                     for _, data in source['/diagnostics'])
    taken = [deserialize_message(data, DiagnosticArray) for _, data in received['/diagnostics']]
    assert len(taken) >= 5 and all(any(message == sent for sent in published)
                                   for message in taken)
    stamps = [10_000_000 * step for step in range(steps)]
    assert [time for time, _ in source['/joint_states']] == stamps
    assert [time for time, _ in source['/clock']] == stamps
