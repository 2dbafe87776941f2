"""The ``visualizer`` node over DDS in-process: the crane's markers, where the model puts them."""

import math
import struct

from crane_adaptive import topics
from crane_adaptive.core.scene import NAMES
from crane_adaptive.nodes.messages import decode_float64, split_stamp
from crane_adaptive.nodes.visualizer import VisualizerNode
from node_helpers import count_callbacks, joint_state, Listener, NodeRig, overrides
from node_helpers import spin_until
import numpy as np
import pytest
from rclpy.duration import Duration
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from visualization_msgs.msg import Marker, MarkerArray

LENGTH = 1.7  # m: not the default, so that the cable length is seen to come from the params


def _markers(array: MarkerArray) -> dict:
    return {marker.ns: marker for marker in array.markers}


def _send(rig, publisher, message, handled: dict, topic: str) -> None:
    """Publish ``message``, acknowledged, then spin until the visualizer has handled it."""
    before = handled[topic]
    publisher.publish(message)
    assert publisher.wait_for_all_acked(Duration(seconds=10.0))
    rig.spin_until(lambda: handled[topic] > before, 10.0, f'the visualizer to take {topic}')


@pytest.mark.parametrize('q2', [0.3, -0.3])
def test_the_payload_marker_is_where_the_model_puts_it(ros_context, q2):
    with NodeRig(ros_context) as rig:
        visualizer = rig.add(VisualizerNode(context=ros_context, parameter_overrides=overrides(
            {'crane.cable_length': LENGTH, 'crane.trolley_mass': 4000.0})))
        handled = count_callbacks(visualizer)
        listener = rig.add(Listener(ros_context))
        received = listener.listen(topics.MARKERS, MarkerArray)
        theta = listener.listen(topics.TRUE_THETA, Float64MultiArray,
                                lambda message: list(message.data))
        states = listener.create_publisher(JointState, topics.JOINT_STATES, 10)
        reference = listener.create_publisher(Float64, topics.REFERENCE, 10)
        commands = listener.create_publisher(Float64MultiArray, topics.EFFORT_COMMANDS, 10)
        theta_hat = listener.create_publisher(Float64MultiArray, topics.THETA_HAT, 10)
        rig.wait_connected()
        _send(rig, reference, Float64(data=4.0), handled, topics.REFERENCE)
        _send(rig, commands, Float64MultiArray(data=[-1500.0]), handled, topics.EFFORT_COMMANDS)
        _send(rig, theta_hat, Float64MultiArray(data=[3000.0, 500.0]), handled,
              topics.THETA_HAT)
        # other joints in the message, in another order: looked up by name
        _send(rig, states, joint_state(0, [9.9, q2, 2.0],
                                       names=['hoist', topics.PAYLOAD_JOINT,
                                              topics.TROLLEY_JOINT]),
              handled, topics.JOINT_STATES)
        rig.spin_until(lambda: received and theta, 10.0, 'the markers')
    markers = _markers(received[-1])
    assert set(markers) == set(NAMES)
    assert all(marker.action == Marker.ADD for marker in markers.values())
    payload = markers['payload']
    assert payload.type == Marker.SPHERE and payload.header.frame_id == 'world'
    position = payload.pose.position
    assert position.x == pytest.approx(2.0 + LENGTH * math.sin(q2), abs=1e-9)
    assert position.y == 0.0
    assert position.z == pytest.approx(-LENGTH * math.cos(q2), abs=1e-9)
    assert (position.x > 2.0) == (q2 > 0)  # positive q2: toward +x
    rope = markers['rope']
    assert rope.type == Marker.LINE_STRIP
    assert rope.points[1].x == pytest.approx(position.x, abs=1e-9)
    assert markers['trolley'].pose.position.x == 2.0
    assert markers['setpoint'].points[0].x == 4.0
    assert markers['force'].points[1].x < markers['force'].points[0].x  # -1500 N: toward -x
    assert 'M_hat = 3000 kg' in markers['theta_hat'].text
    assert 'M = 4000 kg' in markers['theta_hat'].text
    assert theta[-1] == [4000.0, 800.0]


def test_the_marker_rate_is_bounded_on_the_simulated_clock(ros_context):
    rate, steps = 30.0, 101  # 100 Hz of joint states for 1 s of simulated time
    with NodeRig(ros_context) as rig:
        visualizer = rig.add(VisualizerNode(context=ros_context, parameter_overrides=overrides(
            {'use_sim_time': True, 'rate': rate})))
        handled = count_callbacks(visualizer)
        listener = rig.add(Listener(ros_context))
        received = listener.listen(topics.MARKERS, MarkerArray)
        theta = listener.listen(topics.TRUE_THETA, Float64MultiArray,
                                lambda message: list(message.data))
        clock = listener.create_publisher(Clock, topics.CLOCK, 10)
        states = listener.create_publisher(JointState, topics.JOINT_STATES, 10)
        rig.wait_connected()

        def step_to(step):
            stamp = 10_000_000 * step
            message = Clock()
            message.clock.sec, message.clock.nanosec = split_stamp(stamp)
            _send(rig, clock, message, handled, topics.CLOCK)
            _send(rig, states, joint_state(stamp, [0.01 * step, 0.1]), handled,
                  topics.JOINT_STATES)

        for step in range(steps):
            step_to(step)
        rig.spin_until(lambda: len(received) >= 30 and len(theta) >= 2, 10.0, 'the markers')
        rig.spin_until(lambda: len(received) >= visualizer.published, 10.0, 'every marker')
        assert visualizer.published == len(received)
        first_second = list(received)
        # the true masses: at t = 0 and 1 s, and with the next markers when they change
        assert theta == [[4660.0, 800.0]] * 2
        visualizer.set_parameters([Parameter('crane.payload_mass', value=1200.0)])
        step_to(steps + 3)  # 1.04 s: due at 30 Hz
        rig.spin_until(lambda: len(theta) >= 3, 10.0, 'the new masses')
        assert theta[-1] == [4660.0, 1200.0]
    stamps = [array.markers[0].header.stamp.sec * 1_000_000_000
              + array.markers[0].header.stamp.nanosec for array in first_second]
    # 30 Hz in phase of 1 s at 100 Hz: t = 0, 0.04, 0.07, 0.10, ... 1.0 s
    assert len(first_second) == 31
    assert stamps[0] == 0 and stamps[-1] == 1_000_000_000
    assert all(later - earlier >= 20_000_000 for earlier, later in zip(stamps, stamps[1:]))
    for start in stamps:  # no window of a second holds more than rate + 1
        assert sum(start <= stamp < start + 1_000_000_000 for stamp in stamps) <= rate + 1
    # the trolley moves with the joint states
    trolleys = [_markers(array)['trolley'].pose.position.x for array in first_second]
    assert trolleys == sorted(trolleys) and trolleys[-1] == pytest.approx(1.0)


def test_joint_states_without_the_crane_joints_draw_nothing(ros_context):
    with NodeRig(ros_context) as rig:
        visualizer = rig.add(VisualizerNode(context=ros_context))
        handled = count_callbacks(visualizer)
        listener = rig.add(Listener(ros_context))
        states = listener.create_publisher(JointState, topics.JOINT_STATES, 10)
        rig.wait_connected()
        _send(rig, states, joint_state(0, [1.0, 0.2], names=['a', 'b']), handled,
              topics.JOINT_STATES)
        _send(rig, states, joint_state(0, [math.nan, 0.2]), handled, topics.JOINT_STATES)
        assert visualizer.published == 0 and visualizer.primitives() == []


def test_in_a_bringup_without_a_recording_the_markers_read_their_inputs_at_the_source(
        ros_context):
    """The set-point, the command and theta_hat as the nodes last published them, in sim time."""
    from crane_adaptive.nodes.bringup import Bringup

    # 10 s: the run takes several 30 Hz wall periods (a 2 s run took 30 ms at 6,000 steps/s,
    # within the first frame's period: its only frame, drawn at t0, had no command yet)
    bringup = Bringup(context=ros_context, parameter_overrides=[
        Parameter('simulation.duration', value=10.0)])
    try:
        listener = bringup.add(Listener(ros_context))
        received = listener.listen(topics.MARKERS, MarkerArray)
        assert bringup.run(wall_timeout=60.0)
        visualizer = bringup.visualizer
        spin_until(bringup.executor, lambda: len(received) >= visualizer.published >= 1, 10.0,
                   'every live frame')
        # live at 30 Hz of the wall clock too (the 2 s run takes a fraction of a second); with
        # no recording, the frames in between are not kept
        assert 1 <= visualizer.published <= 30 * bringup.run_wall_time + 2
        assert len(visualizer.kept) == 0 and visualizer.drawn_late == 0
        # what the nodes published last, read when the markers are drawn
        assert visualizer.setpoint == decode_float64(bringup.reference.publisher.last)
        assert bringup.reference.published > 100 and visualizer.setpoint is not None
        assert visualizer.force is not None and visualizer.theta_hat is not None
    finally:
        bringup.close()
    assert len(received) == visualizer.published
    last = _markers(received[-1])
    assert {'setpoint', 'force', 'theta_hat'} <= set(last)
    assert all(marker.action == Marker.ADD for marker in last.values())
    stamp = last['payload'].header.stamp
    assert stamp.sec * 1_000_000_000 + stamp.nanosec <= 10_000_000_000  # simulated time


def test_kept_frames_give_back_what_was_kept_in_order_and_are_then_empty():
    """The kept frames are copies of the inputs (None too), given back once, in order."""
    from crane_adaptive.nodes.visualizer import KeptFrames

    frames = [(0, 0.0, -0.0, None, None, None),
              (30_000_000, 1.5, -0.25, b'\x00\x01\x00\x00' + bytes(8), None, b'x' * 61),
              (-7, math.inf, math.nan, b'', b'\x00' * 3, b'abc'),
              (2 ** 62, -1e300, 5e-324, b'a', b'bc', b'def')]
    kept = KeptFrames()
    for frame in frames:
        message = bytearray(frame[3]) if frame[3] is not None else None
        kept.append(*frame[:3], message, *frame[4:])
        if message is not None:
            message[:] = b'changed'  # a copy is kept, not the caller's buffer
    assert len(kept) == len(frames)
    taken = list(kept.take())
    assert len(kept) == 0 and list(kept.take()) == []
    for got, expected in zip(taken, frames, strict=True):
        assert got[0] == expected[0] and got[3:] == expected[3:]
        for value, kept_value in zip(expected[1:3], got[1:3]):  # bit for bit: -0.0, nan
            assert struct.pack('<d', value) == struct.pack('<d', kept_value)


def test_kept_frames_are_drawn_when_there_are_too_many_and_the_recording_has_them_all(
        ros_context, tmp_path, monkeypatch):
    """At KEPT_FRAMES_LIMIT kept frames they are drawn at once; the file still has every one."""
    from crane_adaptive.nodes import visualizer as visualizer_module
    from crane_adaptive.nodes.bringup import Bringup
    from crane_adaptive.recording.read import read_topics

    monkeypatch.setattr(visualizer_module, 'KEPT_FRAMES_LIMIT', 7)
    bringup = Bringup(context=ros_context, record_path=tmp_path / 'run.mcap',
                      parameter_overrides=[Parameter('simulation.duration', value=2.0)])
    try:
        assert bringup.run(wall_timeout=60.0)
        visualizer = bringup.visualizer
        assert visualizer.drawn_late >= 7 and len(visualizer.kept) < 7  # drawn during the run
    finally:
        bringup.close()
    assert len(visualizer.kept) == 0
    markers = read_topics(tmp_path / 'run.mcap', topics=[topics.MARKERS])[topics.MARKERS]
    assert visualizer.published + visualizer.drawn_late == len(markers) == 61
    assert set(np.diff(markers.log_times_ns).tolist()) == {30_000_000, 40_000_000}
