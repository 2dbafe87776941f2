"""
Read ROS 2 MCAP recordings back into numpy arrays, one :class:`TopicSeries` per topic.

Fast path: when the file has chunk and message indexes (as written by ``mcap_writer``), the
raw message records of each channel are gathered from every chunk with numpy using the
MessageIndex offsets, and payloads with one of our fixed CDR layouts are decoded column-wise
(see ``cdr``).  Anything else (other schemas, variable-size messages, files without indexes)
falls back to mcap / mcap_ros2 per-message decoding.
"""

from dataclasses import dataclass, field
import os
import struct
from typing import Optional

import lz4.frame
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import numpy as np

from . import cdr
from .mcap_writer import (
    MESSAGE_INDEX_ENTRY_DTYPE,
    MESSAGE_RECORD_PREFIX_SIZE,
    OPCODE_CHUNK,
    OPCODE_MESSAGE,
    OPCODE_MESSAGE_INDEX,
)
from .ros2_schemas import (
    FLOAT64_MULTIARRAY_SCHEMA_NAME,
    FLOAT64_SCHEMA_NAME,
    JOINT_STATE_SCHEMA_NAME,
)

_CDR = 'cdr'
_ROS2MSG = 'ros2msg'
_RECORD_HEADER_SIZE = 9
_LOG_TIME_OFFSET = 15  # opcode 1 + length 8 + channel id 2 + sequence 4


@dataclass
class TopicSeries:
    """
    All messages of one topic as numpy arrays.

    :ivar topic: topic name.
    :ivar schema_name: ROS type name, e.g. ``'std_msgs/msg/Float64'``.
    :ivar log_times_ns: int64 log times ``(N,)`` in nanoseconds, non-decreasing.
    :ivar log_times_s: the same in seconds (float64).
    :ivar values: Float64 -> ``(N,)``; Float64MultiArray -> ``(N, K)``; else None.
    :ivar labels: Float64MultiArray column labels (``dim[0].label`` split on commas).
    :ivar names: JointState joint names.
    :ivar stamps_ns: JointState header stamps in nanoseconds ``(N,)``.
    :ivar position: JointState positions ``(N, J)``.
    :ivar velocity: JointState velocities ``(N, J)``.
    :ivar effort: JointState efforts ``(N, J)``.
    :ivar messages: only for other message types: the mcap_ros2-decoded messages (ros2msg
        schemas) or the raw payload bytes (other encodings).
    """

    topic: str
    schema_name: str
    log_times_ns: np.ndarray
    log_times_s: np.ndarray
    values: Optional[np.ndarray] = None
    labels: list = field(default_factory=list)
    names: list = field(default_factory=list)
    stamps_ns: Optional[np.ndarray] = None
    position: Optional[np.ndarray] = None
    velocity: Optional[np.ndarray] = None
    effort: Optional[np.ndarray] = None
    messages: Optional[list] = None

    def __len__(self):
        """Return the number of messages."""
        return int(self.log_times_ns.size)

    def column(self, label):
        """Return the Float64MultiArray column ``(N,)`` with the given label."""
        if label not in self.labels:
            raise ValueError(f'topic {self.topic!r} has no column {label!r} '
                             f'(labels: {self.labels})')
        return self.values[:, self.labels.index(label)]

    def joint(self, name, quantity='position'):
        """Return the JointState ``quantity`` ('position', 'velocity', 'effort') of a joint."""
        if name not in self.names:
            raise ValueError(f'topic {self.topic!r} has no joint {name!r} (joints: {self.names})')
        if quantity not in ('position', 'velocity', 'effort'):
            raise ValueError(f'unknown JointState quantity {quantity!r}')
        array = getattr(self, quantity)
        if array is None or array.shape[1] != len(self.names):
            raise ValueError(f'topic {self.topic!r} has no {quantity} for every joint')
        return array[:, self.names.index(name)]


class _FastPathUnavailable(Exception):
    """The file cannot be read with the index-based numpy fast path."""


def read_topics(path):
    """
    Read a ROS 2 MCAP file and return ``{topic: TopicSeries}``.

    Topics whose channels have no messages are included with zero-length arrays.
    """
    with open(os.fspath(path), 'rb') as stream:
        summary = make_reader(stream).get_summary()
        raw = None
        if summary is not None and summary.chunk_indexes:
            try:
                raw = _gather_raw_with_indexes(stream, summary)
            except _FastPathUnavailable:
                raw = None
        if raw is None:
            stream.seek(0)
            schemas, channels, raw = _gather_raw_by_iteration(stream)
        else:
            schemas, channels = summary.schemas, summary.channels

    by_topic = {}
    for channel_id, channel in channels.items():
        by_topic.setdefault(channel.topic, []).append(channel_id)
    result = {}
    for topic, channel_ids in by_topic.items():
        schema_ids = {channels[channel_id].schema_id for channel_id in channel_ids}
        if len(schema_ids) != 1:
            raise ValueError(f'topic {topic!r} is recorded with several schemas')
        schema = schemas.get(schema_ids.pop())
        log_times, payloads = _merge_channels([raw.get(channel_id, ([], []))
                                               for channel_id in channel_ids])
        result[topic] = _decode_topic(topic, schema, channels[channel_ids[0]], log_times,
                                      payloads)
    return result


def _gather_raw_with_indexes(stream, summary):
    """Return ``{channel_id: (log_times list, payload arrays list)}`` using the indexes."""
    raw = {}
    for chunk_index in summary.chunk_indexes:
        if not chunk_index.message_index_offsets:
            raise _FastPathUnavailable()
        records = _read_chunk_records(stream, chunk_index)
        stream.seek(min(chunk_index.message_index_offsets.values()))
        index_block = stream.read(chunk_index.message_index_length)
        index_start = min(chunk_index.message_index_offsets.values())
        for channel_id, offset in chunk_index.message_index_offsets.items():
            entries = _parse_message_index(index_block, offset - index_start, channel_id)
            log_times, payloads = _gather_channel_records(records, entries, channel_id)
            channel_raw = raw.setdefault(channel_id, ([], []))
            channel_raw[0].append(log_times)
            channel_raw[1].append(payloads)
    statistics = summary.statistics
    if statistics is not None and statistics.channel_message_counts:
        # The indexes must account for every message, or some would be silently dropped.
        for channel_id in summary.channels:
            indexed_count = sum(times.size for times in raw.get(channel_id, ([], []))[0])
            if indexed_count != statistics.channel_message_counts.get(channel_id, 0):
                raise _FastPathUnavailable()
    return raw


def _read_chunk_records(stream, chunk_index):
    """Read one Chunk record and return its decompressed records as a uint8 array."""
    stream.seek(chunk_index.chunk_start_offset)
    chunk = stream.read(chunk_index.chunk_length)
    if len(chunk) < 41 or chunk[0] != OPCODE_CHUNK:
        raise _FastPathUnavailable()
    uncompressed_size = struct.unpack_from('<Q', chunk, 25)[0]
    compression_length = struct.unpack_from('<I', chunk, 37)[0]
    compression = chunk[41:41 + compression_length].decode()
    data_start = 41 + compression_length + 8
    data_length = struct.unpack_from('<Q', chunk, data_start - 8)[0]
    data = chunk[data_start:data_start + data_length]
    if compression == 'lz4':
        data = lz4.frame.decompress(data)
    elif compression != '':
        raise _FastPathUnavailable()
    if len(data) != uncompressed_size:
        raise _FastPathUnavailable()
    return np.frombuffer(data, dtype=np.uint8)


def _parse_message_index(block, position, channel_id):
    """Parse the MessageIndex record at ``block[position:]`` into a structured array."""
    start = position + 15  # opcode, record length, channel id, entries byte length
    if position < 0 or start > len(block):
        raise _FastPathUnavailable()
    opcode, _, record_channel_id, entries_length = struct.unpack_from('<BQHI', block, position)
    if (opcode != OPCODE_MESSAGE_INDEX or record_channel_id != channel_id
            or start + entries_length > len(block)
            or entries_length % MESSAGE_INDEX_ENTRY_DTYPE.itemsize):
        raise _FastPathUnavailable()
    return np.frombuffer(block[start:start + entries_length], dtype=MESSAGE_INDEX_ENTRY_DTYPE)


def _gather_channel_records(records, entries, channel_id):
    """Gather a channel's fixed-size message records of one chunk; return (times, payloads)."""
    offsets = entries['offset'].astype(np.int64)
    if offsets.size == 0:
        return np.empty(0, dtype=np.int64), np.empty((0, 0), dtype=np.uint8)
    if offsets.max() + MESSAGE_RECORD_PREFIX_SIZE > records.size:
        raise _FastPathUnavailable()
    prefix_rows = _gather_rows(records, offsets, MESSAGE_RECORD_PREFIX_SIZE)
    record_lengths = prefix_rows[:, 1:9].copy().view('<u8')[:, 0]
    if (np.any(prefix_rows[:, 0] != OPCODE_MESSAGE)
            or np.any(record_lengths != record_lengths[0])
            or np.any(prefix_rows[:, 9:11].copy().view('<u2')[:, 0] != channel_id)):
        raise _FastPathUnavailable()
    record_size = _RECORD_HEADER_SIZE + int(record_lengths[0])
    if record_size < MESSAGE_RECORD_PREFIX_SIZE or offsets.max() + record_size > records.size:
        raise _FastPathUnavailable()
    rows = _gather_rows(records, offsets, record_size)
    log_times = rows[:, _LOG_TIME_OFFSET:_LOG_TIME_OFFSET + 8].copy().view('<u8')[:, 0]
    return log_times.astype(np.int64), rows[:, MESSAGE_RECORD_PREFIX_SIZE:]


def _gather_rows(buffer, offsets, width):
    """Return ``buffer[offset:offset + width]`` for every offset as an ``(n, width)`` array."""
    view = np.ndarray(shape=(buffer.size - width + 1,), dtype=np.dtype(f'V{width}'),
                      buffer=buffer, offset=0, strides=(1,))
    return view[offsets].view(np.uint8).reshape(offsets.size, width)


def _gather_raw_by_iteration(stream):
    """Read every message with mcap's reader; return (schemas, channels, raw)."""
    reader = make_reader(stream)
    raw = {}
    schemas = {}
    channels = {}
    for schema, channel, message in reader.iter_messages(log_time_order=True):
        channels[channel.id] = channel
        if schema is not None:
            schemas[schema.id] = schema
        channel_raw = raw.setdefault(channel.id, ([], []))
        channel_raw[0].append(message.log_time)
        channel_raw[1].append(message.data)
    summary = reader.get_summary() if hasattr(stream, 'seek') else None
    if summary is not None:
        for channel_id, channel in summary.channels.items():
            channels.setdefault(channel_id, channel)
        for schema_id, schema in summary.schemas.items():
            schemas.setdefault(schema_id, schema)
    raw = {channel_id: ([np.asarray(times, dtype=np.int64)], [payloads])
           for channel_id, (times, payloads) in raw.items()}
    return schemas, channels, raw


def _merge_channels(channel_raws):
    """
    Merge raw (log_times, payloads) parts of one topic, sorted stably by log time.

    Payload parts are 2-D uint8 arrays (fast path) or lists of bytes (fallback).  Returns
    ``(log_times int64 (N,), payloads)`` where payloads is a 2-D array when every part is one
    of the same width, else a list of bytes.
    """
    time_parts = [part for times, _ in channel_raws for part in times]
    payload_parts = [part for _, payloads in channel_raws for part in payloads]
    if not time_parts:
        return np.empty(0, dtype=np.int64), []
    log_times = np.concatenate(time_parts).astype(np.int64)
    non_empty = [part for part in payload_parts if len(part)]
    if all(isinstance(part, np.ndarray) for part in non_empty) and \
            len({part.shape[1] for part in non_empty}) <= 1:
        payloads = np.concatenate(non_empty) if non_empty else np.empty((0, 0), np.uint8)
    else:
        payloads = [bytes(row) for part in payload_parts for row in part]
    if log_times.size > 1 and np.any(np.diff(log_times) < 0):
        order = np.argsort(log_times, kind='stable')
        log_times = log_times[order]
        payloads = (payloads[order] if isinstance(payloads, np.ndarray)
                    else [payloads[position] for position in order])
    return log_times, payloads


def _decode_topic(topic, schema, channel, log_times, payloads):
    """Decode one topic's payloads into a :class:`TopicSeries`."""
    schema_name = schema.name if schema is not None else ''
    series = TopicSeries(topic=topic, schema_name=schema_name, log_times_ns=log_times,
                         log_times_s=log_times / 1e9)
    known = (schema is not None and schema.encoding == _ROS2MSG
             and channel.message_encoding == _CDR)
    if not known:
        series.messages = [bytes(payload) for payload in payloads]
        return series
    if len(payloads) == 0:
        _fill_empty(series)
        return series
    decode = DecoderFactory().decoder_for(channel.message_encoding, schema)
    first = decode(bytes(payloads[0]))
    if isinstance(payloads, np.ndarray) and _decode_fixed_layout(series, first, payloads):
        return series
    _decode_generic(series, [decode(bytes(payload)) for payload in payloads])
    return series


def _fill_empty(series):
    """Give a topic without messages empty arrays of the right dimensionality."""
    if series.schema_name == FLOAT64_SCHEMA_NAME:
        series.values = np.empty(0)
    elif series.schema_name == FLOAT64_MULTIARRAY_SCHEMA_NAME:
        series.values = np.empty((0, 0))
    elif series.schema_name == JOINT_STATE_SCHEMA_NAME:
        series.stamps_ns = np.empty(0, dtype=np.int64)
        series.position = np.empty((0, 0))
        series.velocity = np.empty((0, 0))
        series.effort = np.empty((0, 0))
    else:
        series.messages = []


def _decode_fixed_layout(series, first, payloads):
    """Decode with numpy if the payloads have our fixed layout; return whether it worked."""
    try:
        if series.schema_name == FLOAT64_SCHEMA_NAME:
            series.values = cdr.decode_float64_messages(payloads)
        elif series.schema_name == FLOAT64_MULTIARRAY_SCHEMA_NAME:
            labels = cdr.parse_layout_labels(first)
            if len(first.layout.dim) != 1 or len(labels) != len(first.data):
                return False
            series.values = cdr.decode_float64_multiarray_messages(payloads, labels)
            series.labels = labels
        elif series.schema_name == JOINT_STATE_SCHEMA_NAME:
            arrays = cdr.decode_joint_state_messages(
                payloads, list(first.name), first.header.frame_id, len(first.position),
                len(first.velocity), len(first.effort))
            series.names = list(first.name)
            series.stamps_ns = arrays.stamps_ns
            series.position = arrays.position
            series.velocity = arrays.velocity
            series.effort = arrays.effort
        else:
            return False
    except ValueError:
        return False
    return True


def _decode_generic(series, messages):
    """Fill ``series`` from mcap_ros2-decoded messages (any layout)."""
    if series.schema_name == FLOAT64_SCHEMA_NAME:
        series.values = np.array([message.data for message in messages], dtype=np.float64)
    elif series.schema_name == FLOAT64_MULTIARRAY_SCHEMA_NAME:
        series.values = np.array([list(message.data) for message in messages],
                                 dtype=np.float64)
        series.labels = cdr.parse_layout_labels(messages[0])
    elif series.schema_name == JOINT_STATE_SCHEMA_NAME:
        series.names = list(messages[0].name)
        series.stamps_ns = np.array(
            [message.header.stamp.sec * cdr.NANOSECONDS_PER_SECOND + message.header.stamp.nanosec
             for message in messages], dtype=np.int64)
        for quantity in ('position', 'velocity', 'effort'):
            setattr(series, quantity, np.array(
                [list(getattr(message, quantity)) for message in messages], dtype=np.float64))
    else:
        series.messages = messages
