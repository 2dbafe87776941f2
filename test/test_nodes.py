"""The three nodes in-process: lockstep equals the library run, remapping, parameters."""

import json
import math
from pathlib import Path
import shutil
import subprocess

from crane_adaptive import topics
from crane_adaptive.core.config import (
    ConfigError, CraneConfig, FLOAT, load_config, parameter_specs)
from crane_adaptive.core.simulator import simulate
from crane_adaptive.nodes.bringup import Bringup
from crane_adaptive.nodes.controller import ControllerNode
from crane_adaptive.nodes.plant import PlantNode
from crane_adaptive.nodes.recorder import PER_STEP_TOPICS, RECORDED_TOPICS, type_name
from crane_adaptive.nodes.reference import ReferenceNode
from crane_adaptive.recording.read import read_topics
from crane_adaptive.recording.replay import result_from_recording
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from node_helpers import spin_until
import numpy as np
import pytest
from rcl_interfaces.msg import FloatingPointRange, IntegerRange
from rclpy.parameter import Parameter

ROOT = Path(__file__).resolve().parents[1]
PAPER_YAML = ROOT / 'config' / 'paper.yaml'
DURATION = 30.0
RATE = 100.0


@pytest.fixture(scope='module')
def lockstep_run(tmp_path_factory):
    """30 s of the paper scenario, lockstep at 100 Hz, three nodes + recorder in-process."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context)
    path = tmp_path_factory.mktemp('lockstep') / 'run.mcap'
    bringup = Bringup(context=context, record_path=path, parameter_overrides=[
        Parameter('simulation.duration', value=DURATION)])
    try:
        completed = bringup.run(wall_timeout=120.0)
        steps = bringup.plant.steps_published
    finally:
        statistics = bringup.close()
        rclpy.try_shutdown(context=context)
    library = simulate(CraneConfig(), duration=DURATION, rate=RATE)
    visualizer = bringup.visualizer
    return {'completed': completed, 'steps': steps, 'path': path, 'statistics': statistics,
            'series': read_topics(path), 'library': library, 'wall_time': bringup.run_wall_time,
            'markers_live': visualizer.published, 'markers_drawn_late': visualizer.drawn_late}


def test_the_lockstep_run_completes_every_step(lockstep_run):
    assert lockstep_run['completed']
    steps = int(round(DURATION * RATE)) + 1
    assert lockstep_run['steps'] == steps == len(lockstep_run['library'].log)


def test_the_recording_holds_one_message_per_step_on_every_topic(lockstep_run):
    series, steps = lockstep_run['series'], lockstep_run['steps']
    assert set(series) == set(RECORDED_TOPICS)
    stop_outputs = {topics.EFFORT_COMMANDS, topics.THETA_HAT, topics.DISTURBANCE_ESTIMATE,
                    topics.CONTROLLER_STATE}
    for topic in PER_STEP_TOPICS:
        # the controller's topics end with the safe stop's outputs, at the last step's time
        assert len(series[topic]) == steps + (topic in stop_outputs), topic
    assert series[topics.EFFORT_COMMANDS].values[-1, 0] == 0.0
    # /diagnostics: one per diagnostics_period (1 s) of simulated time, at least.
    assert len(series[topics.DIAGNOSTICS]) >= DURATION
    assert lockstep_run['statistics']['message_count'] == sum(len(s) for s in series.values())
    for topic, recorded in series.items():
        assert np.all(np.diff(recorded.log_times_ns) >= 0), topic
        assert recorded.schema_name == type_name(RECORDED_TOPICS[topic])
    stamps = series[topics.JOINT_STATES].stamps_ns
    np.testing.assert_array_equal(np.diff(stamps), 10_000_000)


def test_lockstep_reproduces_the_library_run(lockstep_run):
    library = lockstep_run['library']
    recorded = result_from_recording(lockstep_run['path'], CraneConfig())
    for column in ('M_hat', 'm_hat', 'q1', 'dq1', 'q2', 'dq2', 'force', 'x1d'):
        np.testing.assert_allclose(recorded[column], library[column], rtol=1e-9, atol=1e-12,
                                   err_msg=column)
    assert np.all(np.isfinite(recorded['force']))
    assert np.degrees(np.abs(recorded['q2']).max()) < 10.0
    # theta_hat has left theta_0 towards [M, m]: the estimator runs through ROS.
    initial, true = CraneConfig().controller.initial_estimate, CraneConfig().crane.theta
    assert initial[0] + 10.0 < recorded['M_hat'][-1] < true[0]


def test_every_recorded_message_decodes_with_its_schema(lockstep_run):
    seen = {}
    with open(lockstep_run['path'], 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for schema, channel, _, message in reader.iter_decoded_messages():
            seen.setdefault(channel.topic, message)
            assert channel.metadata['offered_qos_profiles']
    assert set(seen) == set(RECORDED_TOPICS)
    status = seen[topics.DIAGNOSTICS].status[0]
    assert status.name == 'crane_adaptive: controller' and status.hardware_id == '/controller'
    assert list(seen[topics.JOINT_STATES].name) == list(topics.JOINT_NAMES)


def test_the_recording_is_read_by_mcap_ros2_and_rosbags_with_every_message(lockstep_run):
    from test_recording import read_with_mcap_ros2, read_with_rosbags

    counts = {topic: len(series) for topic, series in lockstep_run['series'].items()}
    assert read_with_mcap_ros2(lockstep_run['path']) == counts
    assert read_with_rosbags(lockstep_run['path']) == counts
    with open(lockstep_run['path'], 'rb') as stream:
        summary = make_reader(stream).get_summary()
    assert {index.compression for index in summary.chunk_indexes} == {'lz4'}
    for channel in summary.channels.values():
        assert channel.metadata['topic_type_hash'].startswith('RIHS01_'), channel.topic


def test_diagnostics_report_ok_while_running(lockstep_run):
    with open(lockstep_run['path'], 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        statuses = [(message.status[0].level, message.status[0].message) for _, _, _, message
                    in reader.iter_decoded_messages(topics=[topics.DIAGNOSTICS])]
    levels = [level for level, _ in statuses]
    running = levels[levels.index(0):-1]  # WARN before start, and once stopped at the end
    assert len(running) >= DURATION and set(running) == {0}
    assert statuses[-1][0] == 1 and 'stop' in statuses[-1][1], statuses[-1]


def test_a_remapped_controller_closes_the_loop_like_a_hardware_driver(ros_context):
    """The driver's topics are /crane/joint_states and /crane/effort_controller/commands."""
    from crane_adaptive.nodes.runtime import make_executor

    joints = ['cart', 'rope_angle']
    remap = ['--ros-args', '-r', 'joint_states:=/crane/joint_states',
             '-r', 'effort_controller/commands:=/crane/effort_controller/commands']
    overrides = [Parameter('use_sim_time', value=True), Parameter('lockstep', value=True),
                 Parameter('reference_sync', value=True), Parameter('joints', value=joints),
                 Parameter('trolley_joint', value=joints[0]),
                 Parameter('simulation.duration', value=5.0)]
    plant = PlantNode(context=ros_context, cli_args=remap, parameter_overrides=overrides)
    reference = ReferenceNode(context=ros_context, parameter_overrides=overrides)
    controller = ControllerNode(context=ros_context, cli_args=remap,
                                parameter_overrides=overrides)
    outputs, forces = [], []
    controller.output_hook = lambda output: (outputs.append(output.theta_hat),
                                             forces.append(output.force))
    executor = make_executor('events', ros_context)
    for node in (plant, reference, controller):
        executor.add_node(node)
    try:
        spin_until(executor, lambda: plant.finished, timeout=60.0)
        assert controller.count_publishers('/crane/effort_controller/commands') == 1
        assert controller.count_publishers('/effort_controller/commands') == 0
        assert controller.count_subscribers('/crane/joint_states') == 1
    finally:
        for node in (plant, reference, controller):
            executor.remove_node(node)
            node.destroy_node()
    library = simulate(CraneConfig(), duration=5.0, rate=RATE)
    # one command per step, then the safe command (zero) when the controller is destroyed
    assert plant.steps_published == len(library.log) == len(outputs) - 1
    assert forces[-1] == 0.0 and abs(forces[-2]) > 0.0
    np.testing.assert_allclose(np.array(outputs[:-1]), library.theta_hat, rtol=1e-9)
    assert plant.simulator.state[0] == pytest.approx(library['q1'][-1], abs=0.05)


# -- parameters ------------------------------------------------------------------------------

def test_every_configuration_field_is_declared_with_a_description_and_range(ros_context):
    node = ControllerNode(context=ros_context)
    try:
        for spec in parameter_specs():
            descriptor = node.describe_parameter(spec.name)
            assert descriptor.description, spec.name
            if spec.bound is not None and spec.length == 0:
                (allowed,) = descriptor.floating_point_range or descriptor.integer_range
                assert isinstance(allowed, FloatingPointRange if spec.kind == FLOAT
                                  else IntegerRange), spec.name
                assert spec.bound.contains(allowed.from_value), spec.name
                assert spec.bound.contains(allowed.to_value), spec.name
    finally:
        node.destroy_node()


@pytest.mark.parametrize('name, value, reason', [
    ('controller.window', -1.0, 'out of range'),
    ('controller.gains', [1.0, 2.0, 3.0, 4.0], 'Hurwitz'),
    ('reference.profile', 'triangle', 'square_wave'),
    ('simulation.initial_state', [0.0, 0.0, 2.0, 0.0], 'Assumption 1'),
    ('joints', ['trolley_joint', 'trolley_joint'], 'distinct'),
    ('controller_kind', 'pid', 'adaptive'),
])
def test_an_out_of_range_value_is_refused_at_run_time_with_its_reason(
        ros_context, name, value, reason):
    # inactive (unconfigured): a parameter that restarts the law is validated, not locked
    node = ControllerNode(context=ros_context,
                          parameter_overrides=[Parameter('autostart', value=False)])
    try:
        before = node.get_parameter(name).value
        (result,) = node.set_parameters([Parameter(name, value=value)])
        assert not result.successful
        assert reason in result.reason
        assert node.get_parameter(name).value == before
    finally:
        node.destroy_node()


def test_an_accepted_change_takes_effect_and_integers_are_taken_as_doubles(ros_context):
    node = ReferenceNode(context=ros_context)
    try:
        (result,) = node.set_parameters([Parameter('reference.amplitude', value=4)])
        assert result.successful, result.reason
        assert node.parameters.config.reference.amplitude == 4.0
        assert node.generator.parameters.amplitude == 4.0
    finally:
        node.destroy_node()


def test_a_run_time_profile_change_mid_move_keeps_the_set_point_speed(ros_context):
    """reference.* changed while x_1d accelerates: x_1d' goes on from where it was."""
    acceleration, step = 0.5, 10_000_000  # m/s^2; 10 ms in ns
    node = ReferenceNode(context=ros_context, parameter_overrides=[
        Parameter('reference.acceleration_limit', value=acceleration)])
    try:
        values = []
        for sample in range(401):  # 4 s of the first move (2 m/s reached at 4 s)
            if sample == 200:  # at 2 s: 1 m/s
                before = node.generator.velocity
                (result,) = node.set_parameters([Parameter('reference.amplitude', value=12.0)])
                assert result.successful, result.reason
            node._publish_at(sample * step)
            values.append(node.generator.value)
        speeds = np.diff(values) / (step * 1e-9)
        assert before == pytest.approx(1.0, abs=0.01)
        assert node.generator.parameters.amplitude == 12.0
        # continuous through the change: each 10 ms step changes the speed by A dt at most
        assert np.abs(np.diff(speeds)).max() <= acceleration * step * 1e-9 + 1e-9, speeds[195:205]
        assert speeds[-1] == pytest.approx(2.0, abs=0.01)  # on to the top speed at 4 s
    finally:
        node.destroy_node()


def test_the_paper_yaml_is_a_params_file_for_all_three_nodes(ros_context):
    expected = load_config(PAPER_YAML)
    for kind in (PlantNode, ReferenceNode, ControllerNode):
        node = kind(context=ros_context, cli_args=['--ros-args', '--params-file',
                                                   str(PAPER_YAML)])
        try:
            assert node.parameters.config == expected
        finally:
            node.destroy_node()


def test_an_out_of_range_value_is_refused_at_start_up(ros_context, tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text(PAPER_YAML.read_text().replace('window: 10.0', 'window: -10.0'))
    with pytest.raises(ConfigError, match='controller.window'):
        ControllerNode(context=ros_context, cli_args=['--ros-args', '--params-file', str(bad)])
    with pytest.raises(ConfigError, match='Hurwitz'):
        ControllerNode(context=ros_context, parameter_overrides=[
            Parameter('controller.gains', value=[16.0, 32.0, 24.0, 8.0])])
    node = ControllerNode(context=ros_context, cli_args=['--ros-args', '-p',
                                                         'simulation.rate:=50'])
    try:
        assert node.parameters.config.simulation.rate == 50.0
        assert math.isclose(node.loop.nominal_period, 0.02)
    finally:
        node.destroy_node()


def test_on_the_wall_clock_the_plant_steps_one_period_at_a_time_with_the_last_command_held(
        ros_context):
    """
    Stamped with the system clock, in order; each step one period of 1/rate with the command.

    What the wall clock runs at on a shared machine is not asserted (benchmarks/ measures it).
    """
    import time

    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from crane_adaptive.nodes.runtime import make_executor

    plant = PlantNode(context=ros_context, parameter_overrides=[
        Parameter('crane.payload_mass', value=1e-6), Parameter('disturbance.amplitude',
                                                               value=0.0),
        Parameter('disturbance.offset', value=0.0)])
    driver = Node('driver', context=ros_context)
    received = []
    driver.create_subscription(JointState, topics.JOINT_STATES, received.append, 100)
    commands = driver.create_publisher(Float64MultiArray, topics.EFFORT_COMMANDS, 10)
    executor = make_executor('events', ros_context)
    executor.add_node(plant)
    executor.add_node(driver)
    try:
        spin_until(executor, lambda: plant.command_subscription.get_publisher_count() > 0)
        commands.publish(Float64MultiArray(data=[4660.0]))  # 1 m/s^2 on the trolley, once
        spin_until(executor, lambda: plant.commands_received == 1)
        count = len(received)
        spin_until(executor, lambda: len(received) >= count + 50, what='50 more steps')
    finally:
        for node in (plant, driver):
            executor.remove_node(node)
            node.destroy_node()
    stamps = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in received])
    assert np.all(np.diff(stamps) > 0)
    assert 1e9 < stamps[-1] <= time.time()  # the system clock (simulated time starts at 0)
    # The command is held: the trolley keeps accelerating at F / M after it was sent once, by
    # F / M / rate per step (a step is one period of simulated time, whatever the wall clock).
    velocity = np.array([m.velocity[0] for m in received[count:]])
    steps = np.diff(velocity) / (1.0 / 100.0)
    assert np.all(steps > 0.5)
    np.testing.assert_allclose(steps, np.round(steps), rtol=0, atol=1e-3)  # whole periods
    assert np.median(steps) == pytest.approx(1.0, abs=1e-3)


FOXGLOVE_READER = Path(__file__).parent / 'foxglove' / 'read.mjs'


def test_the_recording_is_read_by_the_mcap_typescript_reader(lockstep_run):
    """Foxglove's reader (@mcap/core, rosmsg2-serialization) decodes every recorded message."""
    assert shutil.which('node') is not None and \
        (FOXGLOVE_READER.parent / 'node_modules' / '@mcap').is_dir(), \
        'needs node and test/foxglove/node_modules: make install (npm ci --prefix test/foxglove)'
    done = subprocess.run(['node', str(FOXGLOVE_READER), str(lockstep_run['path'])],
                          capture_output=True, text=True, timeout=120, check=True)
    read = json.loads(done.stdout)
    series = lockstep_run['series']
    assert read['profile'] == 'ros2'
    assert read['total'] == read['statistics'] == sum(len(s) for s in series.values())
    assert read['counts'] == {topic: len(recorded) for topic, recorded in series.items()}


def test_the_recording_holds_the_visualizer_markers_at_its_rate(lockstep_run):
    """The bringup runs the visualizer: 30 Hz of MarkerArray on the simulated clock, decoded."""
    from crane_adaptive.core.scene import NAMES

    series = lockstep_run['series']
    markers = series[topics.MARKERS]
    assert markers.schema_name == 'visualization_msgs/msg/MarkerArray'
    assert len(markers) == int(DURATION * 30) + 1  # t = 0 ... 30 s at 30 Hz, in phase
    # the true masses go out with the first markers of each second (they do not change here)
    marker_times = markers.log_times_ns
    firsts = np.searchsorted(marker_times, np.arange(0, DURATION + 1) * 1_000_000_000)
    np.testing.assert_array_equal(series[topics.TRUE_THETA].log_times_ns,
                                  marker_times[firsts[firsts < len(marker_times)]])
    np.testing.assert_array_equal(series[topics.TRUE_THETA].values[-1], CraneConfig().crane.theta)
    joints = series[topics.JOINT_STATES]
    by_stamp = dict(zip(joints.stamps_ns.tolist(), zip(joints.joint(topics.TROLLEY_JOINT),
                                                       joints.joint(topics.PAYLOAD_JOINT))))
    length = CraneConfig().crane.cable_length
    for array in markers.messages[1::50]:  # at t = 0 no command yet: no force arrow
        shapes = {marker.ns: marker for marker in array.markers}
        assert set(shapes) == set(NAMES)
        assert all(marker.action == 0 for marker in array.markers)  # ADD: every input known
        stamp = shapes['payload'].header.stamp
        q1, q2 = by_stamp[stamp.sec * 1_000_000_000 + stamp.nanosec]
        position = shapes['payload'].pose.position
        assert position.x == pytest.approx(q1 + length * math.sin(q2), abs=1e-9)
        assert position.z == pytest.approx(-length * math.cos(q2), abs=1e-9)


def test_live_markers_follow_the_wall_clock_and_the_recording_has_every_frame(lockstep_run):
    """
    The lockstep runs faster than real time: 30 Hz of live markers on the wall clock.

    The frames in between are drawn for the recording when the run ends, each logged at its
    stamp: the recording has all of them, at 30 Hz of simulated time, in log-time order.
    """
    markers = lockstep_run['series'][topics.MARKERS]
    live, late = lockstep_run['markers_live'], lockstep_run['markers_drawn_late']
    assert 1 <= live <= 30 * lockstep_run['wall_time'] + 2
    assert live + late == len(markers) == int(DURATION * 30) + 1 and late > live
    stamps = [shapes.markers[0].header.stamp for shapes in markers.messages]
    np.testing.assert_array_equal(markers.log_times_ns,
                                  [stamp.sec * 1_000_000_000 + stamp.nanosec for stamp in stamps])
    intervals = np.diff(markers.log_times_ns)
    assert set(intervals.tolist()) == {30_000_000, 40_000_000}  # 30 Hz on the 100 Hz steps


def _layout_panels(item) -> list:
    if item.get('type') == 'split':
        return [panel for child in item['items'] for panel in _layout_panels(child['content'])]
    return [item]


def test_every_topic_and_message_path_of_the_shipped_layout_is_in_the_recording(lockstep_run):
    """foxglove/crane.json is the generated layout, and the recording has what it shows."""
    import re

    from crane_adaptive.cli.layout import crane_layout

    shipped = (ROOT / 'foxglove' / 'crane.json').read_text(encoding='utf-8')
    assert shipped == crane_layout()
    panels = _layout_panels(json.loads(shipped)['content'])
    scene_topics = [topic for panel in panels if panel['panelType'] == 'ThreeDee'
                    for topic in panel['config']['topics']]
    paths = [series['value'] for panel in panels if panel['panelType'] == 'Plot'
             for series in panel['config']['paths']]
    assert scene_topics == [topics.MARKERS] and len(paths) >= 12
    first = {}
    with open(lockstep_run['path'], 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _, channel, _, message in reader.iter_decoded_messages():
            first.setdefault(channel.topic, message)
    assert set(scene_topics) <= set(first)
    for path in paths:
        match = re.fullmatch(r'(/[\w/]+)\.(\w+)(?:\[(\d+)\])?', path)
        assert match, path
        topic, field, index = match.groups()
        assert topic in first, path
        value = getattr(first[topic], field)  # AttributeError: no such field
        if index is None:
            assert isinstance(value, float), path
        else:
            assert int(index) < len(value), path
    # the labels of the paths into controller/state are those the controller publishes
    state = first[topics.CONTROLLER_STATE]
    labels = state.layout.dim[0].label.split(',')
    assert '/controller/state.data[%d]' % labels.index('x1_ref') in paths
    assert '/controller/state.data[%d]' % labels.index('x3_ref') in paths
