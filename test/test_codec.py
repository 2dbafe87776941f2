"""The package's CDR codec agrees with rclpy's serializer and deserializer."""

from builtin_interfaces.msg import Time
from crane_adaptive import codec
from crane_adaptive.nodes import messages
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension

NAMES = ['trolley_joint', 'payload_swing_joint']
VALUES = [0.0, -0.0, 1.5, -2.25e300, float('inf'), 5e-324]


def assert_same_message(ours, message):
    """
    Assert that rclpy reads ``ours`` as ``message``.

    Bytes are not compared: rclpy leaves the alignment padding uninitialised, and pads an
    empty float64 sequence to 8 bytes where the codec (and rclpy's reader) does not.
    """
    assert deserialize_message(ours, type(message)) == message


def joint_state(stamp_ns, position, velocity=(), effort=(), names=NAMES):
    """Return the rclpy JointState of these values."""
    sec, nanosec = divmod(stamp_ns, codec.NANOSECONDS)
    message = JointState(name=list(names), position=list(position), velocity=list(velocity),
                         effort=list(effort))
    message.header.stamp = Time(sec=sec, nanosec=nanosec)
    return message


def multiarray(values, labels):
    """Return the rclpy Float64MultiArray with one dimension labelled as the codec does."""
    message = Float64MultiArray(data=list(values))
    message.layout.dim = [MultiArrayDimension(label=','.join(labels), size=len(labels),
                                              stride=len(labels))]
    return message


def test_float64_bulk_single_and_decoders_agree_with_rclpy():
    rows = codec.float64_messages(VALUES)
    for row, value in zip(rows, VALUES):
        expected = serialize_message(Float64(data=value))
        # no padding
        assert row.tobytes() == expected == messages.float64_encoder().encode((value,))
        assert messages.decode_float64(expected) == value
    np.testing.assert_array_equal(codec.decode_float64_messages(rows), VALUES)


@pytest.mark.parametrize('labels', [['trolley_joint'], ['M_hat', 'm_hat'], ['a'] * 7])
def test_float64_multiarray_agrees_with_rclpy(labels):
    data = np.arange(3 * len(labels), dtype=float).reshape(3, len(labels)) - 1.5
    rows = codec.float64_multiarray_messages(data, labels)
    for row, values in zip(rows, data):
        expected = serialize_message(multiarray(values, labels))
        assert_same_message(row.tobytes(), multiarray(values, labels))
        assert messages.labelled_array_encoder(labels).encode(values) == row.tobytes()
        assert messages.decode_float64_array(expected) == list(values)
        decoded = deserialize_message(row.tobytes(), Float64MultiArray)
        assert codec.parse_layout_labels(decoded) == labels
    np.testing.assert_array_equal(codec.decode_float64_multiarray_messages(rows, labels), data)


def test_the_array_decoder_that_learns_the_last_layout_reads_every_message_as_rclpy():
    """Float64ArrayDecoder: layouts, labels and counts change; each message reads as rclpy's."""
    decoder = messages.Float64ArrayDecoder()
    sequence = []
    for labels in (['M_hat', 'm_hat'], ['M_hat', 'm_hat'], ['trolley_joint'], ['a_hat', 'b_hat'],
                   ['M_hat', 'm_hat'], ['a'] * 7):
        for values in (np.arange(len(labels)) + 0.5, -np.arange(len(labels)) * 1e300):
            sequence += [codec.float64_multiarray_messages(values[None, :], labels)[0].tobytes(),
                         serialize_message(multiarray(values, labels)),
                         serialize_message(Float64MultiArray(data=list(values)))]
    sequence.append(serialize_message(Float64MultiArray(data=[])))
    for data in sequence:
        assert decoder.decode(data) == list(deserialize_message(data, Float64MultiArray).data)


def test_joint_state_agrees_with_rclpy_both_ways_negative_stamps_included():
    stamps = np.array([0, 1_700_000_000, -1_700_000_000, 2 ** 31 * codec.NANOSECONDS - 1])
    position, velocity, effort = (np.arange(8, dtype=float).reshape(4, 2) * sign
                                  for sign in (1.0, -0.5, 2.0))
    rows = codec.joint_state_messages(stamps, NAMES, position, velocity, effort)
    decoder = messages.JointStateDecoder(NAMES)
    for index, row in enumerate(rows):
        message = joint_state(int(stamps[index]), position[index], velocity[index],
                              effort[index])
        expected = serialize_message(message)
        assert_same_message(row.tobytes(), message)
        sec, nanosec = messages.split_stamp(int(stamps[index]))
        assert messages.joint_state_encoder(NAMES).encode(
            (sec,), (nanosec,), position[index], velocity[index], effort[index]) == row.tobytes()
        assert decoder.decode(expected) == (int(stamps[index]), tuple(NAMES),
                                            tuple(position[index]), tuple(velocity[index]),
                                            tuple(effort[index]))
        assert messages.joint_state_stamp(expected) == int(stamps[index])
    arrays = codec.decode_joint_state_messages(rows, NAMES)
    np.testing.assert_array_equal(arrays.stamps_ns, stamps)
    np.testing.assert_array_equal(arrays.effort, effort)


def test_position_only_joint_states_and_other_layouts_decode_like_rclpy():
    expected = serialize_message(joint_state(5, [1.0, 2.0]))
    assert_same_message(messages.joint_state_encoder(NAMES, position_only=True).encode(
        (0,), (5,), [1.0, 2.0]), joint_state(5, [1.0, 2.0]))
    assert messages.JointStateDecoder(NAMES, position_only=True).decode(expected) == (
        5, tuple(NAMES), (1.0, 2.0), (), ())
    other = serialize_message(joint_state(7, [3.0], [4.0], [], names=['x']))
    assert messages.JointStateDecoder(NAMES).decode(other) == (7, ('x',), (3.0,), (4.0,), ())


def test_clock_agrees_with_rclpy():
    expected = serialize_message(Clock(clock=Time(sec=42, nanosec=999_999_999)))
    assert messages.clock_encoder().encode((42,), (999_999_999,)) == expected
    assert messages.decode_clock(expected) == 42_999_999_999


def test_bulk_decoders_refuse_another_layout():
    rows = codec.float64_multiarray_messages(np.zeros((2, 2)), ['a', 'b'])
    with pytest.raises(ValueError, match='layout'):
        codec.decode_float64_multiarray_messages(rows, ['a', 'c'])
    with pytest.raises(ValueError, match='separator'):
        codec.float64_multiarray_messages(np.zeros((1, 1)), ['a,b'])


@pytest.mark.parametrize('q2', [0.3, -0.3])
@pytest.mark.parametrize('complete', [True, False])
def test_the_marker_array_encoding_is_rclpys(q2, complete):
    """
    The visualizer's MarkerArray bytes decode (rclpy) to the markers built as rclpy objects.

    Byte for byte only up to padding: rclpy does not zero the padding it leaves.
    """
    from crane_adaptive.core.scene import NAMES, scene
    from crane_adaptive.nodes.visualizer import marker, marker_fields
    from visualization_msgs.msg import Marker, MarkerArray

    extra = {'setpoint': 4.0, 'force': -1234.5, 'theta_hat': (4100.0, 750.0),
             'theta': (4660.0, 800.0)} if complete else {}
    primitives = scene(2.5, q2, 1.3, **extra)
    stamp = Time(sec=12, nanosec=340_000_000)
    shown = {primitive.name for primitive in primitives}
    expected = [marker(primitive, 'world', stamp, NAMES.index(primitive.name))
                for primitive in primitives]
    for index, name in enumerate(NAMES):
        if name not in shown:
            gone = Marker(ns=name, id=index, action=Marker.DELETE)
            gone.header.frame_id = 'world'
            gone.header.stamp = stamp
            expected.append(gone)
    order = {name: index for index, name in enumerate(NAMES)}
    expected.sort(key=lambda message: order[message.ns])
    encoded = codec.encode_marker_array(marker_fields(primitives, 'world', 12, 340_000_000))
    decoded = deserialize_message(encoded, MarkerArray)
    reference = serialize_message(MarkerArray(markers=expected))  # colours: float32 there
    assert decoded == deserialize_message(reference, MarkerArray)
    assert len(encoded) == len(reference)
    assert [message.ns for message in decoded.markers] == list(NAMES)


def test_the_marker_stream_gives_the_bytes_of_the_marker_array_encoding():
    """Scene after scene, inputs coming and going, texts changing length: byte for byte."""
    from crane_adaptive.core.scene import scene
    from crane_adaptive.nodes.visualizer import encode_scene, marker_fields

    stream = codec.MarkerArrayStream()
    generator = np.random.default_rng(5)
    layouts = set()
    for step in range(300):
        extra = {}
        if step % 7:
            extra['setpoint'] = float(generator.uniform(-10.0, 10.0))
        if step % 5:
            extra['force'] = float(generator.choice([np.nan, 1.0]) * generator.normal(0, 3e3))
        if step % 3:
            extra['theta_hat'] = tuple(generator.uniform(0.0, 10.0 ** generator.integers(1, 6),
                                                         size=2))
        primitives = scene(float(generator.uniform(-10.0, 10.0)),
                           float(generator.uniform(-1.5, 1.5)), 1.3, **extra)
        sec, nanosec = step, int(generator.integers(0, 10**9))
        expected = codec.encode_marker_array(marker_fields(primitives, 'world', sec, nanosec))
        assert encode_scene(stream, primitives, 'world', sec, nanosec) == expected
        layouts.add(len(expected))
    assert len(layouts) > 10  # the texts' lengths and the missing inputs made many layouts
