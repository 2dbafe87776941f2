"""
The nodes' hot path: one message at a time, in the fixed CDR layouts of :mod:`..codec`.

The nodes publish and take serialized bytes: in the full lockstep loop, rclpy message objects
instead cost 101-111 us of a 226-244 us step, 41-49 % of the loop (the typed nodes of
``benchmarks/typed_nodes.patch`` against these, ``benchmarks/bench_typed_messages.py``), above
the quarter that would make them worth it. A message of another layout (another joint order,
more joints, a frame id) goes through rclpy's deserializer: this module belongs to the node
layer. ``test_codec.py`` checks every encoder and decoder against rclpy's serialization.
"""

import struct
from typing import Sequence

import numpy as np

from ..codec import (
    clock_layout, FixedCdrLayout, float64_layout, float64_multiarray_layout, joint_state_layout)
from ..core.units import NANOSECONDS

_LITTLE_ENDIAN_HEADER = b'\x00\x01'
_UINT32 = struct.Struct('<I')
_STAMP = struct.Struct('<iI')
_DOUBLE = struct.Struct('<d')


def _deserialize(data: bytes, message_type: str):
    """Deserialize with rclpy: ``message_type`` is 'package.msg.Name'."""
    from importlib import import_module
    from rclpy.serialization import deserialize_message
    module, name = message_type.rsplit('.', 1)
    return deserialize_message(data, getattr(import_module(module), name))


def split_stamp(stamp: int) -> tuple:
    """Nanoseconds -> (sec, nanosec) of builtin_interfaces/Time."""
    return divmod(stamp, NANOSECONDS)


class FixedEncoder:
    """Serialize messages of one fixed layout: a template with the variable fields packed in."""

    def __init__(self, layout: FixedCdrLayout, fields: Sequence[tuple]) -> None:
        self._template = bytes(layout.template)
        self._packers = [(struct.Struct('<' + code * layout.fields[name][1]),
                          layout.fields[name][0]) for name, code in fields]

    def encode(self, *values: Sequence) -> bytes:
        """One sequence of values per field, in the order given at construction."""
        buffer = bytearray(self._template)
        for (packer, offset), items in zip(self._packers, values):
            packer.pack_into(buffer, offset, *items)
        return bytes(buffer)


def clock_encoder() -> FixedEncoder:
    """rosgraph_msgs/Clock: encode((sec,), (nanosec,))."""
    return FixedEncoder(clock_layout(), [('sec', 'i'), ('nanosec', 'I')])


def float64_encoder() -> FixedEncoder:
    """std_msgs/Float64: encode((value,))."""
    return FixedEncoder(float64_layout(), [('data', 'd')])


def labelled_array_encoder(labels: Sequence[str]) -> FixedEncoder:
    """std_msgs/Float64MultiArray with one labelled dimension: encode(values)."""
    return FixedEncoder(float64_multiarray_layout(labels), [('data', 'd')])


def joint_state_encoder(names: Sequence[str], position_only: bool = False) -> FixedEncoder:
    """
    sensor_msgs/JointState: encode((sec,), (nanosec,), position, velocity, effort).

    ``position_only``: velocity and effort are empty; encode((sec,), (nanosec,), position).
    """
    if position_only:
        return FixedEncoder(joint_state_layout(names, velocity_count=0, effort_count=0),
                            [('sec', 'i'), ('nanosec', 'I'), ('position', 'd')])
    return FixedEncoder(joint_state_layout(names), [
        ('sec', 'i'), ('nanosec', 'I'), ('position', 'd'), ('velocity', 'd'), ('effort', 'd')])


def decode_clock(data: bytes) -> int:
    """rosgraph_msgs/Clock -> nanoseconds."""
    if len(data) == 12 and data[:2] == _LITTLE_ENDIAN_HEADER:
        sec, nanosec = _STAMP.unpack_from(data, 4)
    else:
        message = _deserialize(data, 'rosgraph_msgs.msg.Clock')
        sec, nanosec = message.clock.sec, message.clock.nanosec
    return sec * NANOSECONDS + nanosec


def joint_state_stamp(data: bytes) -> int:
    """sensor_msgs/JointState -> its header stamp in nanoseconds (the rest left undecoded)."""
    if len(data) >= 12 and data[:2] == _LITTLE_ENDIAN_HEADER:
        sec, nanosec = _STAMP.unpack_from(data, 4)
    else:
        stamp = _deserialize(data, 'sensor_msgs.msg.JointState').header.stamp
        sec, nanosec = stamp.sec, stamp.nanosec
    return sec * NANOSECONDS + nanosec


def decode_float64(data: bytes) -> float:
    """std_msgs/Float64 -> its value."""
    if len(data) == 12 and data[:2] == _LITTLE_ENDIAN_HEADER:
        return _DOUBLE.unpack_from(data, 4)[0]
    return _deserialize(data, 'std_msgs.msg.Float64').data


def decode_float64_array(data: bytes) -> list:
    """std_msgs/Float64MultiArray -> its data (any layout)."""
    if data[:2] == _LITTLE_ENDIAN_HEADER:
        try:
            return _read_multiarray(data)
        except (struct.error, ValueError):
            pass
    return list(_deserialize(data, 'std_msgs.msg.Float64MultiArray').data)


class Float64ArrayDecoder:
    """
    std_msgs/Float64MultiArray -> its data (a list), as :func:`decode_float64_array`.

    Direct for the layout of the last message it decoded: a message of the same size that
    begins with the same bytes up to its data (the layout, the labels, the count) has its data
    in the rest. The visualizer reads each input through one: 0.5 us a message against 1.8 us.
    """

    def __init__(self) -> None:
        self._size = -1
        self._prefix = b''
        self._data: struct.Struct = struct.Struct('<')

    def decode(self, data: bytes) -> list:
        if len(data) == self._size and data.startswith(self._prefix):
            return list(self._data.unpack_from(data, len(self._prefix)))
        if data[:2] == _LITTLE_ENDIAN_HEADER:
            try:
                values = _read_multiarray(data)  # the data end the message
            except (struct.error, ValueError):
                pass
            else:
                self._size = len(data)
                self._prefix = data[:len(data) - 8 * len(values)]
                self._data = struct.Struct(f'<{len(values)}d')
                return values
        return decode_float64_array(data)


def _read_multiarray(data: bytes) -> list:
    offset = 4
    (dimensions,) = _UINT32.unpack_from(data, offset)
    offset += 4
    if dimensions > len(data):
        raise ValueError('truncated')
    for _ in range(dimensions):
        (length,) = _UINT32.unpack_from(data, offset)
        offset += 4 + length
        offset += -(offset - 4) % 4
        offset += 8  # size, stride
    offset += 4  # data_offset
    (count,) = _UINT32.unpack_from(data, offset)
    offset += 4
    offset += -(offset - 4) % 8
    if offset + 8 * count != len(data):
        raise ValueError('size mismatch')
    return list(struct.unpack_from(f'<{count}d', data, offset))


class JointStateDecoder:
    """
    sensor_msgs/JointState -> (stamp ns, names, position, velocity, effort).

    Direct for the layout of ``names`` (as the plant, or with ``position_only`` the reference
    node, publishes it), rclpy otherwise.
    """

    def __init__(self, names: Sequence[str], position_only: bool = False) -> None:
        empty = 0 if position_only else None
        layout = joint_state_layout(names, velocity_count=empty, effort_count=empty)
        self.names = tuple(names)
        self._size = layout.size
        self._template = bytes(layout.template)
        mask = np.concatenate([[False], layout.structure_mask, [False]]).astype(np.int8)
        edges = np.flatnonzero(np.diff(mask))
        self._segments = [(int(start), int(end)) for start, end in zip(edges[::2], edges[1::2])]
        self._stamp_offset = layout.fields['sec'][0]
        self._vectors = [(struct.Struct(f'<{layout.fields[name][1]}d'), layout.fields[name][0])
                         for name in ('position', 'velocity', 'effort')]

    def decode(self, data: bytes) -> tuple:
        if len(data) == self._size and all(data[start:end] == self._template[start:end]
                                           for start, end in self._segments):
            sec, nanosec = _STAMP.unpack_from(data, self._stamp_offset)
            (position, at_position), (velocity, at_velocity), (effort, at_effort) = \
                self._vectors
            return (sec * NANOSECONDS + nanosec, self.names,
                    position.unpack_from(data, at_position),
                    velocity.unpack_from(data, at_velocity), effort.unpack_from(data, at_effort))
        message = _deserialize(data, 'sensor_msgs.msg.JointState')
        stamp = message.header.stamp
        return (stamp.sec * NANOSECONDS + stamp.nanosec, tuple(message.name),
                tuple(message.position), tuple(message.velocity), tuple(message.effort))
