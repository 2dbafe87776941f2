"""
CDR of the fixed-layout messages the package publishes and records, without rclpy objects.

Every message type the nodes publish and the simulator records has a fixed serialized size
once its strings (labels, joint names, frame id) and array lengths are fixed.  A
:class:`FixedCdrLayout` describes such a layout: a byte template holding every constant byte
(sequence counts, string lengths and contents, padding) plus the offsets of the numeric
fields.  Two users need it, for speed:

* ``crane-adaptive simulate`` records 1.4 M messages (200 s at 1 kHz, 7 topics).  Built as
  rclpy messages and serialized one by one (``rclpy.serialization.serialize_message``) they
  take about 15 us each, ~20 s, twice the 10 s budget of the whole run
  (``benchmarks/bench_recording.py``); the numpy encoders here (:func:`float64_messages`...)
  broadcast the template and fill the fields column-wise in ~0.5 s, and ``read_topics``
  decodes the recorded payloads back column-wise the same way.
* The nodes publish and take raw bytes (the per-message :class:`FixedEncoder` and decoders
  below): rclpy turns every message into Python objects and back (a JointState is a Header,
  a Time and four lists), which at 1 kHz on ten topics is most of the lockstep loop's time.
  A received message is decoded directly when it has the expected layout; anything else
  (another joint order, more joints, a frame id, big-endian CDR) goes through rclpy's
  deserializer, so every valid message is read.

The encoding is the one used by rmw_fastrtps (Fast-CDR, XCDR1 / plain CDR, little endian):
a 4-byte encapsulation header ``00 01 00 00``, alignment of each primitive to its own size
(8 for float64, 4 for (u)int32) counted from the first byte after the encapsulation header,
strings as a uint32 length that includes the terminating NUL followed by the bytes and the
NUL, and sequences as a uint32 element count followed by the elements (an empty sequence of
float64 is not followed by alignment padding).  ``test/test_codec.py`` checks every layout
against rclpy's serializer and deserializer.
"""

from dataclasses import dataclass
import struct
from typing import NamedTuple

import numpy as np

from .core.units import NANOSECONDS

ENCAPSULATION_HEADER = b'\x00\x01\x00\x00'
FLOAT64 = 'std_msgs/msg/Float64'
FLOAT64_MULTIARRAY = 'std_msgs/msg/Float64MultiArray'
JOINT_STATE = 'sensor_msgs/msg/JointState'
LABEL_SEPARATOR = ','

_INT32_MIN = -(2 ** 31)
_INT32_MAX = 2 ** 31 - 1


@dataclass(frozen=True)
class FixedCdrLayout:
    """
    Byte layout of one fixed-size CDR message, encapsulation header included.

    :ivar size: serialized size of one message in bytes.
    :ivar template: ``np.uint8`` array of shape ``(size,)`` holding every constant byte, with
        zeros in place of the variable fields.
    :ivar structure_mask: boolean array of shape ``(size,)``, True for the bytes that identify
        the layout (encapsulation header, sequence counts, string lengths and contents).
        Padding and variable fields are False.
    :ivar fields: variable field name -> ``(byte offset, element count)``.
    """

    size: int
    template: np.ndarray
    structure_mask: np.ndarray
    fields: dict

    def empty_messages(self, count):
        """Return ``count`` copies of the template as an ``(count, size)`` uint8 array."""
        messages = np.empty((count, self.size), dtype=np.uint8)
        messages[:] = self.template
        return messages

    def field_view(self, messages, name, dtype):
        """
        Return a writable ``(N, count)`` view of a variable field inside ``messages``.

        :param messages: ``(N, size)`` uint8 array laid out according to this layout.
        :param name: field name, a key of :attr:`fields`.
        :param dtype: numpy dtype of the field elements (little endian).
        """
        dtype = np.dtype(dtype)
        offset, count = self.fields[name]
        return messages[:, offset:offset + dtype.itemsize * count].view(dtype)

    def matches(self, messages):
        """
        Tell whether every row of ``messages`` has this layout's size and structure bytes.

        :param messages: 2-D uint8 array of raw CDR payloads.
        """
        if messages.ndim != 2 or messages.shape[1] != self.size:
            return False
        structural_columns = np.flatnonzero(self.structure_mask)
        return bool(
            np.all(messages[:, structural_columns] == self.template[structural_columns]))


class _LayoutBuilder:
    """Append CDR fields one by one, tracking alignment, constants and variable offsets."""

    def __init__(self):
        self._bytes = bytearray(ENCAPSULATION_HEADER)
        self._structural = [True] * len(ENCAPSULATION_HEADER)
        self._fields = {}

    def _append(self, data, structural):
        """Append raw bytes, all marked structural or not."""
        self._bytes += data
        self._structural += [structural] * len(data)

    def _align(self, alignment):
        """Append zero padding up to the next multiple of ``alignment`` (CDR body offset)."""
        body_length = len(self._bytes) - len(ENCAPSULATION_HEADER)
        self._append(b'\x00' * (-body_length % alignment), structural=False)

    def constant_uint32(self, value):
        """Append a constant uint32 (a sequence count, a size...)."""
        self._align(4)
        self._append(int(value).to_bytes(4, 'little'), structural=True)

    def constant_string(self, text):
        """Append a constant string: uint32 length including the NUL, bytes, NUL."""
        encoded = text.encode('utf-8')
        if b'\x00' in encoded:
            raise ValueError(f'CDR strings cannot contain NUL characters: {text!r}')
        self.constant_uint32(len(encoded) + 1)
        self._append(encoded + b'\x00', structural=True)

    def variable(self, name, itemsize, count=1):
        """Append ``count`` variable primitives of ``itemsize`` bytes, aligned to itemsize."""
        if count > 0:
            self._align(itemsize)
        self._fields[name] = (len(self._bytes), count)
        self._append(b'\x00' * (itemsize * count), structural=False)

    def float64_sequence(self, name, count):
        """Append a float64 sequence of fixed length ``count``."""
        self.constant_uint32(count)
        self.variable(name, 8, count)

    def build(self):
        """Return the finished :class:`FixedCdrLayout`."""
        return FixedCdrLayout(
            size=len(self._bytes),
            template=np.frombuffer(bytes(self._bytes), dtype=np.uint8).copy(),
            structure_mask=np.array(self._structural, dtype=bool),
            fields=dict(self._fields),
        )


def float64_layout():
    """Return the layout of ``std_msgs/msg/Float64`` (field ``data``)."""
    builder = _LayoutBuilder()
    builder.variable('data', 8)
    return builder.build()


def clock_layout():
    """Return the layout of ``rosgraph_msgs/msg/Clock`` (fields ``sec``, ``nanosec``)."""
    builder = _LayoutBuilder()
    builder.variable('sec', 4)
    builder.variable('nanosec', 4)
    return builder.build()


def join_layout_labels(labels):
    """Join column labels into the single MultiArrayDimension label, validating them."""
    labels = [str(label) for label in labels]
    for label in labels:
        if LABEL_SEPARATOR in label:
            raise ValueError(f'label {label!r} contains the separator {LABEL_SEPARATOR!r}')
    return LABEL_SEPARATOR.join(labels)


def float64_multiarray_layout(labels):
    """
    Return the layout of ``std_msgs/msg/Float64MultiArray`` with one labelled dimension.

    The layout has one dimension whose label is the comma-joined ``labels``, size = stride =
    ``len(labels)``, data_offset = 0, followed by ``len(labels)`` float64 values (field
    ``data``).
    """
    label = join_layout_labels(labels)
    column_count = len(labels)
    builder = _LayoutBuilder()
    builder.constant_uint32(1)  # layout.dim: one dimension
    builder.constant_string(label)  # dim[0].label
    builder.constant_uint32(column_count)  # dim[0].size
    builder.constant_uint32(column_count)  # dim[0].stride
    builder.constant_uint32(0)  # layout.data_offset
    builder.float64_sequence('data', column_count)
    return builder.build()


def joint_state_layout(names, frame_id='', position_count=None, velocity_count=None,
                       effort_count=None):
    """
    Return the layout of ``sensor_msgs/msg/JointState``.

    Variable fields: ``sec`` (int32), ``nanosec`` (uint32), ``position``, ``velocity`` and
    ``effort`` (float64).  Each array count defaults to ``len(names)``; 0 means an empty array.
    """
    joint_count = len(names)
    builder = _LayoutBuilder()
    builder.variable('sec', 4)
    builder.variable('nanosec', 4)
    builder.constant_string(frame_id)
    builder.constant_uint32(joint_count)
    for name in names:
        builder.constant_string(str(name))
    for field_name, count in (('position', position_count), ('velocity', velocity_count),
                              ('effort', effort_count)):
        builder.float64_sequence(field_name, joint_count if count is None else count)
    return builder.build()


def float64_messages(values):
    """
    Serialise ``std_msgs/msg/Float64`` messages.

    :param values: array-like of shape ``(N,)``.
    :return: ``np.uint8`` array of shape ``(N, 12)``, one CDR payload per row.
    """
    values = np.asarray(values, dtype=np.float64)
    if values.ndim != 1:
        raise ValueError(f'values must have shape (N,), got {values.shape}')
    layout = float64_layout()
    messages = layout.empty_messages(len(values))
    layout.field_view(messages, 'data', '<f8')[:, 0] = values
    return messages


def float64_multiarray_messages(data, labels):
    """
    Serialise ``std_msgs/msg/Float64MultiArray`` messages with one labelled dimension.

    :param data: array-like of shape ``(N, K)``.
    :param labels: K column labels (no commas), stored comma-joined as ``dim[0].label``.
    :return: ``np.uint8`` array of shape ``(N, message_size)``.
    """
    data = np.asarray(data, dtype=np.float64)
    if data.ndim != 2:
        raise ValueError(f'data must have shape (N, K), got {data.shape}')
    if data.shape[1] != len(labels):
        raise ValueError(f'data has {data.shape[1]} columns but {len(labels)} labels were given')
    layout = float64_multiarray_layout(labels)
    messages = layout.empty_messages(data.shape[0])
    if data.shape[1]:
        layout.field_view(messages, 'data', '<f8')[:] = data
    return messages


def parse_layout_labels(msg):
    """
    Return the column labels of a decoded Float64MultiArray written by this module.

    :param msg: a decoded message with ``layout.dim`` (e.g. from mcap_ros2), or a label string.
    :return: the list of labels (empty when there is no dimension or the label is empty).
    """
    if isinstance(msg, str):
        label = msg
    else:
        dimensions = msg.layout.dim
        if not dimensions:
            return []
        label = dimensions[0].label
    return label.split(LABEL_SEPARATOR) if label else []


def split_stamps(stamps_ns):
    """
    Split int64 nanosecond stamps into ROS ``(sec, nanosec)`` arrays.

    ``nanosec`` is always in ``[0, 1e9)`` (so -1.7 s is sec=-2, nanosec=3e8).
    """
    stamps_ns = np.asarray(stamps_ns, dtype=np.int64)
    sec, nanosec = np.divmod(stamps_ns, NANOSECONDS)
    if sec.size and (sec.min() < _INT32_MIN or sec.max() > _INT32_MAX):
        raise ValueError('stamps do not fit in builtin_interfaces/Time (int32 seconds)')
    return sec.astype(np.int32), nanosec.astype(np.uint32)


def _joint_array(values, sample_count, name):
    """Validate a JointState array argument; None means an empty array."""
    if values is None:
        return np.empty((sample_count, 0), dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    if values.ndim != 2 or values.shape[0] != sample_count:
        raise ValueError(f'{name} must have shape (N, J) with N={sample_count}, '
                         f'got {values.shape}')
    return values


def joint_state_messages(stamps_ns, names, position, velocity, effort, frame_id=''):
    """
    Serialise ``sensor_msgs/msg/JointState`` messages.

    :param stamps_ns: int64 array ``(N,)`` of header stamps in nanoseconds.
    :param names: the J joint names (constant over all messages).
    :param position: array ``(N, J)`` (or None for an empty array in every message).
    :param velocity: array ``(N, J)`` or None.
    :param effort: array ``(N, J)`` or None.
    :param frame_id: header frame id.
    :return: ``np.uint8`` array of shape ``(N, message_size)``.
    """
    stamps_ns = np.asarray(stamps_ns, dtype=np.int64)
    if stamps_ns.ndim != 1:
        raise ValueError(f'stamps_ns must have shape (N,), got {stamps_ns.shape}')
    sample_count = len(stamps_ns)
    arrays = {
        'position': _joint_array(position, sample_count, 'position'),
        'velocity': _joint_array(velocity, sample_count, 'velocity'),
        'effort': _joint_array(effort, sample_count, 'effort'),
    }
    for field_name, values in arrays.items():
        if values.shape[1] not in (0, len(names)):
            raise ValueError(f'{field_name} has {values.shape[1]} columns for '
                             f'{len(names)} joint names')
    layout = joint_state_layout(
        names, frame_id, *(values.shape[1] for values in arrays.values()))
    messages = layout.empty_messages(sample_count)
    sec, nanosec = split_stamps(stamps_ns)
    layout.field_view(messages, 'sec', '<i4')[:, 0] = sec
    layout.field_view(messages, 'nanosec', '<u4')[:, 0] = nanosec
    for field_name, values in arrays.items():
        if values.shape[1]:
            layout.field_view(messages, field_name, '<f8')[:] = values
    return messages


class JointStateArrays(NamedTuple):
    """Numeric content of a series of JointState messages."""

    stamps_ns: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


def decode_float64_messages(payloads):
    """Decode ``(N, 12)`` Float64 payloads into a float64 array ``(N,)``."""
    layout = float64_layout()
    if not layout.matches(payloads):
        raise ValueError('payloads do not have the std_msgs/msg/Float64 CDR layout')
    return layout.field_view(payloads, 'data', '<f8')[:, 0].copy()


def decode_float64_multiarray_messages(payloads, labels):
    """
    Decode Float64MultiArray payloads written with ``labels`` into an ``(N, K)`` array.

    :raises ValueError: if the payloads do not have exactly that layout.
    """
    layout = float64_multiarray_layout(labels)
    if not layout.matches(payloads):
        raise ValueError('payloads do not have the expected Float64MultiArray CDR layout')
    if not labels:
        return np.empty((payloads.shape[0], 0), dtype=np.float64)
    return layout.field_view(payloads, 'data', '<f8').copy()


def decode_joint_state_messages(payloads, names, frame_id='', position_count=None,
                                velocity_count=None, effort_count=None):
    """
    Decode JointState payloads with the given fixed layout into :class:`JointStateArrays`.

    :raises ValueError: if the payloads do not have exactly that layout.
    """
    layout = joint_state_layout(names, frame_id, position_count, velocity_count, effort_count)
    if not layout.matches(payloads):
        raise ValueError('payloads do not have the expected JointState CDR layout')
    sec = layout.field_view(payloads, 'sec', '<i4')[:, 0].astype(np.int64)
    nanosec = layout.field_view(payloads, 'nanosec', '<u4')[:, 0].astype(np.int64)
    arrays = {}
    for field_name in ('position', 'velocity', 'effort'):
        if layout.fields[field_name][1]:
            arrays[field_name] = layout.field_view(payloads, field_name, '<f8').copy()
        else:
            arrays[field_name] = np.empty((payloads.shape[0], 0), dtype=np.float64)
    return JointStateArrays(stamps_ns=sec * NANOSECONDS + nanosec, **arrays)


# -- visualization_msgs/MarkerArray, one message at a time (the visualizer) -------------------

MARKER_ARRAY = 'visualization_msgs/msg/MarkerArray'


class MarkerFields(NamedTuple):
    """The fields of a visualization_msgs/Marker the visualizer sets; the rest stay empty."""

    sec: int
    nanosec: int
    frame_id: str
    ns: str
    marker_id: int
    marker_type: int
    action: int
    position: tuple = (0.0, 0.0, 0.0)
    orientation: tuple = (0.0, 0.0, 0.0, 1.0)  # x, y, z, w
    scale: tuple = (0.0, 0.0, 0.0)
    color: tuple = (0.0, 0.0, 0.0, 0.0)  # r, g, b, a (float32)
    points: tuple = ()  # (x, y, z) each
    text: str = ''


class _CdrFormat:
    """
    Build one struct format (and its values) of a plain little-endian CDR message.

    Alignment is counted from the first byte after the encapsulation header; padding goes in
    as ``x`` pad bytes, so the message is packed in one call (``struct`` caches the formats).
    """

    def __init__(self) -> None:
        self.format = ['<']
        self.values: list = []
        self.position = 0

    def add(self, align: int, pattern: str, size: int, *values) -> None:
        padding = -self.position % align
        self.format.append('x' * padding + pattern)
        self.values.extend(values)
        self.position += padding + size

    def string(self, text: str) -> None:
        data = text.encode('utf-8')
        self.add(4, f'I{len(data) + 1}s', 4 + len(data) + 1, len(data) + 1, data)

    def pack(self) -> bytes:
        return ENCAPSULATION_HEADER + struct.pack(''.join(self.format), *self.values)


_MARKER_ARRAY_FORMATS: dict = {}  # shape -> struct.Struct (a few: the text's length varies)
_EMPTY_STRING = b'\x01\x00\x00\x00\x00'  # a CDR string '': its length 1, then the NUL


def encode_marker_array(markers) -> bytes:
    """
    Serialize a visualization_msgs/MarkerArray of :class:`MarkerFields` (Jazzy's Marker).

    Lifetime 0 (for ever), frame_locked false, no per-point colours, texture, UV coordinates
    or mesh: the bytes rclpy's serializer gives for the same message (test_codec.py), in a
    tenth of the time of building and serializing the rclpy objects.
    """
    packer, values, _ = marker_array_layout(markers)
    return ENCAPSULATION_HEADER + packer.pack(*values)


# Where a marker's fields sit among its values in marker_array_layout (from its stamp's sec)
MARKER_NANOSEC = 1
MARKER_POSITION = 9  # x, y, z
MARKER_POINTS = 24  # x, y, z of each point; the text's length + 1 and the text follow them


def marker_array_layout(markers) -> tuple:
    """
    Return (struct, values, starts) of a MarkerArray of :class:`MarkerFields`.

    ``struct.pack(*values)`` is the message after its encapsulation header; ``starts[i]`` is
    the index in ``values`` of marker i's stamp (sec), its other fields at the offsets
    MARKER_NANOSEC, MARKER_POSITION, ... from there. :class:`MarkerArrayStream` keeps a layout
    and writes only what changes into a copy of ``values``.
    """
    encoded = [(marker.frame_id.encode('utf-8'), marker.ns.encode('utf-8'),
                marker.text.encode('utf-8')) for marker in markers]
    shape = tuple((len(frame_id), len(ns), len(text), len(marker.points))
                  for marker, (frame_id, ns, text) in zip(markers, encoded))
    packer = _MARKER_ARRAY_FORMATS.get(shape)
    if packer is None:
        if len(_MARKER_ARRAY_FORMATS) > 256:
            _MARKER_ARRAY_FORMATS.clear()
        packer = _MARKER_ARRAY_FORMATS[shape] = struct.Struct(_marker_array_format(shape))
    values: list = [len(markers)]
    starts = []
    for marker, (frame_id, ns, text) in zip(markers, encoded):
        starts.append(len(values))
        values += (marker.sec, marker.nanosec, len(frame_id) + 1, frame_id, len(ns) + 1, ns,
                   marker.marker_id, marker.marker_type, marker.action, *marker.position,
                   *marker.orientation, *marker.scale, *marker.color, len(marker.points))
        for point in marker.points:
            values += point
        values += (_EMPTY_STRING, _EMPTY_STRING, _EMPTY_STRING, len(text) + 1, text,
                   _EMPTY_STRING, _EMPTY_STRING)
    return packer, values, starts


class MarkerArrayStream:
    """
    Serialize MarkerArrays that repeat a few layouts, writing only what changes (the visualizer).

    A layout is everything of the markers but their stamps, positions, points and texts (those
    of the same length): each call looks its layout up by ``layout_key`` and writes just those
    into a copy of its values. The same bytes as :func:`encode_marker_array`
    (test_codec.py); in the visualizer's 30 Hz scene it takes the place of building
    :class:`MarkerFields` and encoding them: 10.7 us a call against 22.1 us
    (benchmarks/bench_visualizer.py --micro).
    """

    def __init__(self) -> None:
        self._layouts: dict = {}

    def encode(self, layout_key, sec: int, nanosec: int, changes, build) -> bytes:
        """
        Return the MarkerArray of ``layout_key`` stamped (sec, nanosec), with ``changes``.

        ``changes`` gives, marker by marker, (position, points, text bytes) (None: as in the
        layout); ``build()`` returns the :class:`MarkerFields` of the layout, called the first
        time the key is seen (the key must tell every field but those apart).
        """
        layout = self._layouts.get(layout_key)
        if layout is None:
            if len(self._layouts) > 256:
                self._layouts.clear()
            layout = self._layouts[layout_key] = marker_array_layout(build())
        packer, template, starts = layout
        values = template.copy()
        for start, (position, points, text) in zip(starts, changes):
            values[start] = sec
            values[start + MARKER_NANOSEC] = nanosec
            if position is not None:
                values[start + MARKER_POSITION:start + MARKER_POSITION + 3] = position
            if points:
                index = start + MARKER_POINTS
                for point in points:
                    values[index:index + 3] = point
                    index += 3
                if text is not None:
                    values[index + 4] = text
            elif text is not None:
                values[start + MARKER_POINTS + 4] = text
        return ENCAPSULATION_HEADER + packer.pack(*values)


def _marker_array_format(shape) -> str:
    """
    Return the struct format of a MarkerArray of markers of ``shape``.

    ``shape`` is (len(frame_id), len(ns), len(text), points) of each marker, in bytes; the
    constant fields (lifetime, frame_locked, the empty colours, texture, UV coordinates and
    mesh) are pad bytes (zeros) or the empty strings (_EMPTY_STRING) of the values.
    """
    cdr = _CdrFormat()
    cdr.add(4, 'I', 4)
    for frame_id, ns, text, points in shape:
        cdr.add(4, 'iI', 8)
        cdr.add(4, f'I{frame_id + 1}s', 5 + frame_id)
        cdr.add(4, f'I{ns + 1}s', 5 + ns)
        cdr.add(4, 'iii', 12)
        cdr.add(8, '10d', 80)  # position, orientation, scale
        cdr.add(4, '4f', 16)  # color
        cdr.add(4, '9x', 9)  # lifetime (0 s, 0 ns), frame_locked (false)
        cdr.add(4, 'I', 4)  # points
        for _ in range(points):
            cdr.add(8, '3d', 24)
        # colors (none), texture_resource '', texture: stamp 0 0, frame_id '', format '',
        # data (none); uv_coordinates (none): as bytes
        cdr.add(4, '4x', 4)
        cdr.add(4, '5s', 5)
        cdr.add(4, '8x', 8)
        cdr.add(4, '5s', 5)
        cdr.add(4, '5s', 5)
        cdr.add(4, '8x', 8)
        cdr.add(4, f'I{text + 1}s', 5 + text)
        # mesh_resource '', mesh_file: filename '', data (none); mesh_use_embedded_materials
        cdr.add(4, '5s', 5)
        cdr.add(4, '5s', 5)
        cdr.add(4, '4x', 4)
        cdr.add(1, 'x', 1)
    return ''.join(cdr.format)
