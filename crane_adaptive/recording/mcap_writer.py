"""
Vectorised writer of ROS 2 MCAP files for channels of fixed-size messages.

The file layout follows https://mcap.dev/spec and what rosbag2 produces:

``magic, Header(profile='ros2'), Schema*, Channel*, (Chunk, MessageIndex*)*, DataEnd,
summary (Schema*, Channel*, Statistics, ChunkIndex*), SummaryOffset*, Footer, magic``.

Message records are built in bulk with numpy: all channels' messages are merged in stable
log-time order, their record offsets come from a cumulative sum of the (per-channel constant)
record sizes, and each chunk buffer is filled with one scatter per channel.  Python work is
per chunk and per channel, never per message.
"""

from dataclasses import dataclass, field
import os
import struct
import zlib

import lz4.frame
import numpy as np

MCAP_MAGIC = b'\x89MCAP0\r\n'
PROFILE = 'ros2'
MESSAGE_ENCODING = 'cdr'
SCHEMA_ENCODING = 'ros2msg'

OPCODE_HEADER = 0x01
OPCODE_FOOTER = 0x02
OPCODE_SCHEMA = 0x03
OPCODE_CHANNEL = 0x04
OPCODE_MESSAGE = 0x05
OPCODE_CHUNK = 0x06
OPCODE_MESSAGE_INDEX = 0x07
OPCODE_CHUNK_INDEX = 0x08
OPCODE_STATISTICS = 0x0B
OPCODE_SUMMARY_OFFSET = 0x0E
OPCODE_DATA_END = 0x0F

# Message record prefix: opcode, record length, then the message fields before the payload.
MESSAGE_RECORD_PREFIX_DTYPE = np.dtype([
    ('opcode', 'u1'),
    ('record_length', '<u8'),
    ('channel_id', '<u2'),
    ('sequence', '<u4'),
    ('log_time', '<u8'),
    ('publish_time', '<u8'),
])
MESSAGE_RECORD_PREFIX_SIZE = MESSAGE_RECORD_PREFIX_DTYPE.itemsize  # 31 bytes
_RECORD_HEADER_SIZE = 9  # opcode (1) + record content length (8)

MESSAGE_INDEX_ENTRY_DTYPE = np.dtype([('log_time', '<u8'), ('offset', '<u8')])

COMPRESSIONS = ('lz4', '')


@dataclass
class FixedSizeChannel:
    """
    One channel (topic) of fixed-size CDR messages to record.

    :ivar topic: ROS topic name, e.g. ``'/joint_states'``.
    :ivar schema_name: ROS type name, e.g. ``'sensor_msgs/msg/JointState'``.
    :ivar schema_text: complete ``ros2msg`` definition (see ``ros2_schemas``).
    :ivar log_times_ns: int64 array ``(N,)``; used as both log_time and publish_time.
    :ivar payloads: uint8 array ``(N, S)``, one CDR payload per row.
    :ivar metadata: optional Channel record metadata (e.g. rosbag2's ``offered_qos_profiles``).
    """

    topic: str
    schema_name: str
    schema_text: str
    log_times_ns: np.ndarray
    payloads: np.ndarray
    metadata: dict = field(default_factory=dict)


def _string(text):
    """Serialise an MCAP String (uint32 byte length + UTF-8 bytes)."""
    encoded = text.encode('utf-8')
    return struct.pack('<I', len(encoded)) + encoded


def _string_map(mapping):
    """Serialise an MCAP Map<string, string> (uint32 byte length + key/value pairs)."""
    entries = b''.join(_string(key) + _string(value) for key, value in mapping.items())
    return struct.pack('<I', len(entries)) + entries


def _uint16_uint64_map(mapping):
    """Serialise an MCAP Map<uint16, uint64>."""
    entries = b''.join(struct.pack('<HQ', key, value) for key, value in mapping.items())
    return struct.pack('<I', len(entries)) + entries


def _record(opcode, content):
    """Serialise a complete record: opcode, uint64 content length, content."""
    return struct.pack('<BQ', opcode, len(content)) + content


class _CountingWriter:
    """Binary file wrapper that tracks the write position and a running CRC32."""

    def __init__(self, stream):
        self._stream = stream
        self.position = 0
        self.crc = 0

    def write(self, data):
        """Write ``data`` (any bytes-like object), updating position and CRC."""
        self._stream.write(data)
        self.crc = zlib.crc32(data, self.crc)
        self.position += memoryview(data).nbytes

    def reset_crc(self):
        """Restart the running CRC (at the start of the summary section)."""
        self.crc = 0


def _validated_channel(channel):
    """Return ``(log_times uint64, payloads C-contiguous uint8)`` of a channel, validated."""
    log_times = np.asarray(channel.log_times_ns)
    payloads = np.ascontiguousarray(channel.payloads)
    if log_times.ndim != 1:
        raise ValueError(f'{channel.topic}: log_times_ns must have shape (N,)')
    if log_times.size and not np.issubdtype(log_times.dtype, np.integer):
        raise ValueError(f'{channel.topic}: log_times_ns must be integer nanoseconds')
    if payloads.dtype != np.uint8 or payloads.ndim != 2:
        raise ValueError(f'{channel.topic}: payloads must be a 2-D uint8 array')
    if payloads.shape[0] != log_times.shape[0]:
        raise ValueError(f'{channel.topic}: {payloads.shape[0]} payloads for '
                         f'{log_times.shape[0]} log times')
    if log_times.size and log_times.min() < 0:
        raise ValueError(f'{channel.topic}: log times must be non-negative')
    return log_times.astype(np.uint64), payloads


def _overlapping_record_view(buffer, record_size):
    """
    View a 1-D uint8 buffer as records of ``record_size`` bytes starting at EVERY byte offset.

    Element ``i`` of the view covers ``buffer[i:i + record_size]``, so assigning
    ``view[offsets] = records`` copies whole records to arbitrary byte offsets in one call.
    """
    return np.ndarray(shape=(buffer.size - record_size + 1,), dtype=np.dtype(f'V{record_size}'),
                      buffer=buffer, offset=0, strides=(1,))


def _as_void_rows(array_2d):
    """View a C-contiguous 2-D uint8 array as a 1-D array of opaque rows."""
    return array_2d.view(np.dtype(f'V{array_2d.shape[1]}')).reshape(-1)


def write_ros2_mcap(path, channels, chunk_size=4 * 1024 * 1024, compression='lz4',
                    library='crane_adaptive'):
    """
    Write fixed-size-message channels to a ROS 2 MCAP file.

    Messages of all channels are merged in non-decreasing log time (ties keep channel order,
    then message order).  Each channel's messages get sequence numbers 0, 1, 2... in the order
    given.  Channel ids and schema ids start at 1; schemas are shared by name.

    :param path: output file path.
    :param channels: iterable of :class:`FixedSizeChannel`; empty channels are still declared.
    :param chunk_size: target uncompressed chunk size in bytes (a chunk is closed once it
        reaches this size, so it holds at least one message).
    :param compression: ``'lz4'`` (lz4 frame) or ``''`` (uncompressed chunks).
    :param library: writer name stored in the Header record.
    :return: dict with the written ``message_count``, ``chunk_count`` and
        ``channel_message_counts`` (channel id -> count).
    """
    if compression not in COMPRESSIONS:
        raise ValueError(f'unsupported compression {compression!r}; use one of {COMPRESSIONS}')
    if chunk_size <= 0:
        raise ValueError('chunk_size must be positive')
    channels = list(channels)
    if len(channels) > 0xFFFF:
        raise ValueError('too many channels for uint16 channel ids')

    schema_ids = {}
    schema_texts = {}
    schema_records = []
    channel_records = []
    for channel in channels:
        if channel.schema_name not in schema_ids:
            schema_ids[channel.schema_name] = len(schema_ids) + 1
            schema_texts[channel.schema_name] = channel.schema_text
            data = channel.schema_text.encode('utf-8')
            schema_records.append(_record(OPCODE_SCHEMA, (
                struct.pack('<H', schema_ids[channel.schema_name]) + _string(channel.schema_name)
                + _string(SCHEMA_ENCODING) + struct.pack('<I', len(data)) + data)))
        elif schema_texts[channel.schema_name] != channel.schema_text:
            raise ValueError(f'schema {channel.schema_name!r} given with two different texts')
    for channel_id, channel in enumerate(channels, start=1):
        channel_records.append(_record(OPCODE_CHANNEL, (
            struct.pack('<HH', channel_id, schema_ids[channel.schema_name])
            + _string(channel.topic) + _string(MESSAGE_ENCODING)
            + _string_map(channel.metadata))))

    validated = [_validated_channel(channel) for channel in channels]
    message_counts = np.array([log_times.size for log_times, _ in validated], dtype=np.int64)
    record_sizes = np.array(
        [MESSAGE_RECORD_PREFIX_SIZE + payloads.shape[1] for _, payloads in validated],
        dtype=np.int64)

    # Stable merge of all messages by log time; ties keep channel order then message order.
    if validated:
        all_log_times = np.concatenate([log_times for log_times, _ in validated])
    else:
        all_log_times = np.empty(0, dtype=np.uint64)
    order = np.argsort(all_log_times, kind='stable')
    merged_channel = np.repeat(np.arange(len(channels), dtype=np.int64), message_counts)[order]
    merged_index = (np.arange(order.size, dtype=np.int64)
                    - np.repeat(np.cumsum(message_counts) - message_counts, message_counts))[order]
    merged_log_times = all_log_times[order]
    merged_record_ends = np.cumsum(record_sizes[merged_channel])

    chunk_indexes = []
    with open(os.fspath(path), 'wb') as stream:
        out = _CountingWriter(stream)
        out.write(MCAP_MAGIC)
        out.write(_record(OPCODE_HEADER, _string(PROFILE) + _string(library)))
        for record in schema_records + channel_records:
            out.write(record)

        first = 0
        while first < order.size:
            chunk_base = int(merged_record_ends[first - 1]) if first else 0
            last = min(int(np.searchsorted(merged_record_ends, chunk_base + chunk_size,
                                           side='left')) + 1, order.size)
            chunk_indexes.append(_write_chunk(
                out, first, last, chunk_base, merged_channel, merged_index, merged_log_times,
                merged_record_ends, record_sizes, validated, compression))
            first = last

        out.write(_record(OPCODE_DATA_END, struct.pack('<I', out.crc)))

        # Summary section.
        summary_start = out.position
        out.reset_crc()
        summary_offsets = []

        def write_group(opcode, records):
            """Write a group of summary records and remember its SummaryOffset."""
            if not records:
                return
            group_start = out.position
            for record in records:
                out.write(record)
            summary_offsets.append((opcode, group_start, out.position - group_start))

        total_messages = int(message_counts.sum())
        statistics = struct.pack(
            '<QHIIIIQQ', total_messages, len(schema_records), len(channels), 0, 0,
            len(chunk_indexes),
            int(merged_log_times[0]) if total_messages else 0,
            int(merged_log_times[-1]) if total_messages else 0,
        ) + _uint16_uint64_map(
            {channel_id: int(count) for channel_id, count in enumerate(message_counts, 1)})
        write_group(OPCODE_SCHEMA, schema_records)
        write_group(OPCODE_CHANNEL, channel_records)
        write_group(OPCODE_STATISTICS, [_record(OPCODE_STATISTICS, statistics)])
        write_group(OPCODE_CHUNK_INDEX, chunk_indexes)

        summary_offset_start = out.position
        for opcode, group_start, group_length in summary_offsets:
            out.write(_record(OPCODE_SUMMARY_OFFSET,
                              struct.pack('<BQQ', opcode, group_start, group_length)))

        footer_prefix = struct.pack('<BQQQ', OPCODE_FOOTER, 8 + 8 + 4, summary_start,
                                    summary_offset_start)
        summary_crc = zlib.crc32(footer_prefix, out.crc)
        out.write(footer_prefix + struct.pack('<I', summary_crc))
        out.write(MCAP_MAGIC)

    return {
        'message_count': total_messages,
        'chunk_count': len(chunk_indexes),
        'channel_message_counts': dict(enumerate(message_counts.tolist(), start=1)),
    }


def _write_chunk(out, first, last, chunk_base, merged_channel, merged_index, merged_log_times,
                 merged_record_ends, record_sizes, validated, compression):
    """
    Build, compress and write one chunk holding merged messages ``[first, last)``.

    Writes the Chunk record and its MessageIndex records; returns the ChunkIndex record bytes.
    """
    chunk_channels = merged_channel[first:last]
    chunk_log_times = merged_log_times[first:last]
    record_starts = merged_record_ends[first:last] - record_sizes[chunk_channels] - chunk_base
    uncompressed_size = int(merged_record_ends[last - 1]) - chunk_base
    records = np.empty(uncompressed_size, dtype=np.uint8)

    message_indexes = []  # (channel_id, MessageIndex record bytes)
    for channel_position in np.unique(chunk_channels).tolist():
        log_times, payloads = validated[channel_position]
        selected = np.flatnonzero(chunk_channels == channel_position)
        message_numbers = merged_index[first:last][selected]
        starts = record_starts[selected]
        times = chunk_log_times[selected]

        prefixes = np.empty(selected.size, dtype=MESSAGE_RECORD_PREFIX_DTYPE)
        prefixes['opcode'] = OPCODE_MESSAGE
        prefixes['record_length'] = record_sizes[channel_position] - _RECORD_HEADER_SIZE
        prefixes['channel_id'] = channel_position + 1
        prefixes['sequence'] = message_numbers
        prefixes['log_time'] = times
        prefixes['publish_time'] = times
        prefix_view = _overlapping_record_view(records, MESSAGE_RECORD_PREFIX_SIZE)
        prefix_view[starts] = prefixes.view(np.dtype(f'V{MESSAGE_RECORD_PREFIX_SIZE}'))
        if payloads.shape[1]:
            payload_view = _overlapping_record_view(records, payloads.shape[1])
            contiguous = bool(np.all(np.diff(message_numbers) == 1))
            rows = (payloads[message_numbers[0]:message_numbers[-1] + 1] if contiguous
                    else payloads[message_numbers])
            payload_view[starts + MESSAGE_RECORD_PREFIX_SIZE] = _as_void_rows(rows)

        entries = np.empty(selected.size, dtype=MESSAGE_INDEX_ENTRY_DTYPE)
        entries['log_time'] = times
        entries['offset'] = starts
        entry_bytes = entries.tobytes()
        message_indexes.append((channel_position + 1, _record(
            OPCODE_MESSAGE_INDEX,
            struct.pack('<HI', channel_position + 1, len(entry_bytes)) + entry_bytes)))

    uncompressed_crc = zlib.crc32(records)
    data = lz4.frame.compress(records) if compression == 'lz4' else records
    data_size = memoryview(data).nbytes
    message_start_time = int(chunk_log_times.min())
    message_end_time = int(chunk_log_times.max())
    chunk_prefix = (struct.pack('<QQQI', message_start_time, message_end_time,
                                uncompressed_size, uncompressed_crc)
                    + _string(compression) + struct.pack('<Q', data_size))
    chunk_start = out.position
    out.write(struct.pack('<BQ', OPCODE_CHUNK, len(chunk_prefix) + data_size) + chunk_prefix)
    out.write(data)
    chunk_length = out.position - chunk_start

    message_index_start = out.position
    message_index_offsets = {}
    for channel_id, record in message_indexes:
        message_index_offsets[channel_id] = out.position
        out.write(record)
    message_index_length = out.position - message_index_start

    return _record(OPCODE_CHUNK_INDEX, (
        struct.pack('<QQQQ', message_start_time, message_end_time, chunk_start, chunk_length)
        + _uint16_uint64_map(message_index_offsets)
        + struct.pack('<Q', message_index_length) + _string(compression)
        + struct.pack('<QQ', data_size, uncompressed_size)))
