"""
Writers of ROS 2 MCAP files: :class:`McapWriter` (streaming) and :func:`write_ros2_mcap` (bulk).

The file layout follows https://mcap.dev/spec and what rosbag2 produces:

``magic, Header(profile='ros2'), Schema*, Channel*, (Chunk, MessageIndex*)*, DataEnd,
summary (Schema*, Channel*, Statistics, ChunkIndex*), SummaryOffset*, Footer, magic``.

Schema and Channel records are written to the data section as soon as they are registered
(so they may also appear between chunks).  One code path closes chunks and writes the summary
for both ways of adding messages:

* :meth:`McapWriter.write_message` appends one Message record to the open chunk (a
  ``bytearray``) and its channel id, log time and offset to plain lists; the MessageIndex
  records are built with numpy when the chunk is closed.
* :meth:`McapWriter.write_batch` and :func:`write_ros2_mcap` add fixed-size messages in bulk
  with numpy: their record offsets come from a cumulative sum of the (per-channel constant)
  record sizes, and each chunk's records are filled with one scatter per channel, so Python
  work is per chunk and per channel, never per message.  :func:`write_ros2_mcap` first merges
  all channels' messages in stable log-time order.
"""

from dataclasses import dataclass, field
import os
import struct
import threading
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
_MESSAGE_FIELDS_SIZE = MESSAGE_RECORD_PREFIX_SIZE - _RECORD_HEADER_SIZE  # before the payload
_MESSAGE_PREFIX = struct.Struct('<BQHIQQ')  # the same prefix, for one message at a time
_SEQUENCE_MASK = 0xFFFFFFFF  # sequence numbers are uint32 and wrap around
_MAX_CHANNEL_ID = 0xFFFF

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


def _check_options(chunk_size, compression):
    """Raise ValueError for an unsupported compression or a non-positive chunk size."""
    if compression not in COMPRESSIONS:
        raise ValueError(f'unsupported compression {compression!r}; use one of {COMPRESSIONS}')
    if chunk_size <= 0:
        raise ValueError('chunk_size must be positive')


def _check_schema_text(schema_texts, schema_name, schema_text):
    """Raise ValueError if ``schema_name`` is already known with another text."""
    if schema_texts.get(schema_name, schema_text) != schema_text:
        raise ValueError(f'schema {schema_name!r} given with two different texts')


def _validated_fixed_size(name, log_times_ns, payloads):
    """Return ``(log_times uint64, payloads C-contiguous uint8)`` of fixed-size messages."""
    log_times = np.asarray(log_times_ns)
    payloads = np.ascontiguousarray(payloads)
    if log_times.ndim != 1:
        raise ValueError(f'{name}: log_times_ns must have shape (N,)')
    if log_times.size and not np.issubdtype(log_times.dtype, np.integer):
        raise ValueError(f'{name}: log_times_ns must be integer nanoseconds')
    if payloads.dtype != np.uint8 or payloads.ndim != 2:
        raise ValueError(f'{name}: payloads must be a 2-D uint8 array')
    if payloads.shape[0] != log_times.shape[0]:
        raise ValueError(f'{name}: {payloads.shape[0]} payloads for '
                         f'{log_times.shape[0]} log times')
    if log_times.size and log_times.min() < 0:
        raise ValueError(f'{name}: log times must be non-negative')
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


def _scatter_messages(records, starts, channel_id, sequences, log_times, payloads, rows):
    """
    Write complete Message records of one channel into ``records`` at byte offsets ``starts``.

    :param sequences: uint32-ranged sequence numbers, one per message.
    :param log_times: uint64 log times, also used as publish times.
    :param payloads: the channel's ``(N, S)`` payload array; ``rows`` selects one row per
        message.
    """
    prefixes = np.empty(starts.size, dtype=MESSAGE_RECORD_PREFIX_DTYPE)
    prefixes['opcode'] = OPCODE_MESSAGE
    prefixes['record_length'] = _MESSAGE_FIELDS_SIZE + payloads.shape[1]
    prefixes['channel_id'] = channel_id
    prefixes['sequence'] = sequences
    prefixes['log_time'] = log_times
    prefixes['publish_time'] = log_times
    prefix_view = _overlapping_record_view(records, MESSAGE_RECORD_PREFIX_SIZE)
    prefix_view[starts] = prefixes.view(np.dtype(f'V{MESSAGE_RECORD_PREFIX_SIZE}'))
    if payloads.shape[1]:
        payload_view = _overlapping_record_view(records, payloads.shape[1])
        contiguous = bool(np.all(np.diff(rows) == 1))
        selected = payloads[rows[0]:rows[-1] + 1] if contiguous else payloads[rows]
        payload_view[starts + MESSAGE_RECORD_PREFIX_SIZE] = _as_void_rows(selected)


class McapWriter:
    """
    Streaming writer of one ROS 2 MCAP file (thread-safe).

    Messages may be written in any log-time order; chunk and Statistics start/end times are
    the minimum/maximum log times they hold.  Every public method holds one
    :class:`threading.Lock`, so callbacks on several executor threads may write concurrently.
    Do not call :meth:`close` from a signal handler that can interrupt a write on the same
    thread (the lock is not re-entrant): request shutdown there and close afterwards.

    Usage::

        with McapWriter('run.mcap') as writer:
            channel_id = writer.register_channel('/clock', name, message_definition(name))
            writer.write_message(channel_id, log_time_ns, serialized_cdr_bytes)

    :ivar path: the output path, as given.
    """

    def __init__(self, path, chunk_size=1024 * 1024, compression='lz4',
                 library='crane_adaptive', *, fsync=True):
        """
        Create (truncate) the file at ``path`` and write its magic and Header record.

        :param chunk_size: a chunk is closed once its uncompressed records reach this size
            in bytes (so it holds at least one message).
        :param compression: ``'lz4'`` (lz4 frame) or ``''`` (uncompressed chunks).
        :param library: writer name stored in the Header record.
        :param fsync: whether :meth:`flush` and :meth:`close` also ``os.fsync`` the file (so
            flushed data survives a power loss, not only a crash of this process).
        """
        _check_options(chunk_size, compression)
        self.path = path
        self._fsync = fsync
        self._chunk_size = int(chunk_size)
        self._compression = compression
        self._lock = threading.Lock()
        self._closed = False
        self._result = None
        self._schema_ids = {}  # schema name -> schema id
        self._schema_texts = {}  # schema name -> text
        self._schema_records = []
        self._channel_records = []
        self._message_counts = {}  # channel id -> messages written (next sequence, unwrapped)
        self._message_count = 0
        self._time_range = None  # (min, max) log time of all closed chunks
        self._chunk_indexes = []  # ChunkIndex record bytes
        self._start_chunk()
        self._stream = open(os.fspath(path), 'wb')
        self._out = _CountingWriter(self._stream)
        try:
            self._out.write(MCAP_MAGIC)
            self._out.write(_record(OPCODE_HEADER, _string(PROFILE) + _string(library)))
        except BaseException:
            self._stream.close()
            raise

    def __enter__(self):
        """Return the writer itself."""
        return self

    def __exit__(self, exc_type, exc_value, traceback):
        """Close the file, also when the block raised."""
        self.close()
        return False

    @property
    def closed(self):
        """Return whether :meth:`close` has been called."""
        return self._closed

    @property
    def message_count(self):
        """Return the number of messages written so far (all channels)."""
        with self._lock:
            return self._message_count

    def register_channel(self, topic, schema_name, schema_text, metadata=None):
        """
        Declare a channel (``cdr`` messages with a ``ros2msg`` schema); return its id.

        Channel ids count from 1.  Schemas are shared by name: a name registered again must
        come with the same text (else ValueError).  The Schema (if new) and Channel records
        are written to the data section right away, and repeated in the summary.

        :param metadata: Channel metadata, str -> str (see
            ``ros2_schemas.rosbag2_qos_metadata``).
        """
        return self._register_channels([(topic, schema_name, schema_text, metadata)])[0]

    def _register_channels(self, specs):
        """
        Register ``(topic, schema_name, schema_text, metadata)`` channels; return their ids.

        Writes the new Schema records first, then the Channel records (rosbag2's layout); all
        are validated before anything is written.
        """
        with self._lock:
            if self._closed:
                raise ValueError('closed')
            if len(self._channel_records) + len(specs) > _MAX_CHANNEL_ID:
                raise ValueError('too many channels for uint16 channel ids')
            schema_ids = dict(self._schema_ids)
            schema_texts = dict(self._schema_texts)
            schema_records = []
            channel_records = []
            for topic, schema_name, schema_text, metadata in specs:
                _check_schema_text(schema_texts, schema_name, schema_text)
                if schema_name not in schema_ids:
                    schema_ids[schema_name] = len(schema_ids) + 1
                    schema_texts[schema_name] = schema_text
                    data = schema_text.encode('utf-8')
                    schema_records.append(_record(OPCODE_SCHEMA, (
                        struct.pack('<H', schema_ids[schema_name]) + _string(schema_name)
                        + _string(SCHEMA_ENCODING) + struct.pack('<I', len(data)) + data)))
                channel_id = len(self._channel_records) + len(channel_records) + 1
                channel_records.append(_record(OPCODE_CHANNEL, (
                    struct.pack('<HH', channel_id, schema_ids[schema_name]) + _string(topic)
                    + _string(MESSAGE_ENCODING) + _string_map(dict(metadata or {})))))
            for record in schema_records + channel_records:
                self._out.write(record)
            first_id = len(self._channel_records) + 1
            self._schema_ids = schema_ids
            self._schema_texts = schema_texts
            self._schema_records += schema_records
            self._channel_records += channel_records
            channel_ids = list(range(first_id, first_id + len(channel_records)))
            for channel_id in channel_ids:
                self._message_counts[channel_id] = 0
            return channel_ids

    def write_message(self, channel_id, log_time_ns, payload, publish_time_ns=None):
        """
        Append one message (``payload``: bytes-like CDR, encapsulation header included).

        Sequence numbers are 0, 1, 2... per channel.  ``publish_time_ns`` defaults to the
        log time.  Raises ValueError for an unknown channel, a negative (or over 64-bit)
        time, or after :meth:`close`.
        """
        with self._lock:
            if self._closed:
                raise ValueError('closed')
            count = self._message_counts.get(channel_id)
            if count is None:
                raise ValueError(f'unknown channel id {channel_id!r}')
            if publish_time_ns is None:
                publish_time_ns = log_time_ns
            if type(payload) is not bytes:
                payload = memoryview(payload).cast('B')
            try:
                prefix = _MESSAGE_PREFIX.pack(
                    OPCODE_MESSAGE, _MESSAGE_FIELDS_SIZE + len(payload), channel_id,
                    count & _SEQUENCE_MASK, log_time_ns, publish_time_ns)
            except struct.error:
                raise ValueError(f'invalid message: times must be integers in [0, 2**64) '
                                 f'(got {log_time_ns!r}, {publish_time_ns!r})') from None
            chunk = self._chunk
            self._chunk_offsets.append(len(chunk))
            self._chunk_channels.append(channel_id)
            self._chunk_times.append(log_time_ns)
            chunk += prefix
            chunk += payload
            self._message_counts[channel_id] = count + 1
            self._message_count += 1
            if len(chunk) >= self._chunk_size:
                self._close_chunk()

    def write_batch(self, channel_id, log_times_ns, payloads_2d):
        """
        Append fixed-size messages of one channel in the order given (vectorised).

        :param log_times_ns: integer array ``(N,)``; used as both log and publish times.
        :param payloads_2d: uint8 array ``(N, S)``, one CDR payload per row.
        """
        log_times, payloads = _validated_fixed_size(f'channel {channel_id}', log_times_ns,
                                                    payloads_2d)
        count = log_times.size
        self._write_merged([channel_id], [payloads], np.zeros(count, dtype=np.int64),
                           np.arange(count, dtype=np.int64), log_times)

    def flush(self):
        """
        Close the open chunk, flush and fsync the file (a no-op after :meth:`close`).

        Everything written before a flush can be read back even if the process dies later (the
        file then lacks its summary and footer, which streaming readers do not need).
        """
        with self._lock:
            if self._closed:
                return
            self._close_chunk()
            self._sync()

    def close(self):
        """
        Finish the file (chunk, DataEnd, summary, footer), fsync and close it.

        Idempotent: later calls return the same result.

        :return: dict with the written ``message_count``, ``chunk_count`` and
            ``channel_message_counts`` (channel id -> count).
        """
        with self._lock:
            if not self._closed:
                self._closed = True
                try:
                    self._close_chunk()
                    self._result = {
                        'message_count': self._message_count,
                        'chunk_count': len(self._chunk_indexes),
                        'channel_message_counts': dict(self._message_counts),
                    }
                    self._write_summary()
                    self._sync()
                finally:
                    self._stream.close()
            return self._result

    def _write_merged(self, channel_ids, payloads, merged_source, merged_row, merged_log_times):
        """
        Append fixed-size messages of several channels, vectorised, in the merged order given.

        Message ``i`` is row ``merged_row[i]`` of ``payloads[merged_source[i]]`` on channel
        ``channel_ids[merged_source[i]]``, logged at ``merged_log_times[i]``; every row of
        every payload array appears once, and rows of one channel in increasing order (their
        sequence numbers continue the channel's count in row order).
        """
        with self._lock:
            if self._closed:
                raise ValueError('closed')
            for channel_id in channel_ids:
                if channel_id not in self._message_counts:
                    raise ValueError(f'unknown channel id {channel_id!r}')
            record_sizes = np.array([MESSAGE_RECORD_PREFIX_SIZE + rows.shape[1]
                                     for rows in payloads], dtype=np.int64)
            record_ends = np.cumsum(record_sizes[merged_source])
            first = 0
            while first < merged_source.size:
                batch_base = int(record_ends[first - 1]) if first else 0
                room = self._chunk_size - len(self._chunk)
                last = min(int(np.searchsorted(record_ends, batch_base + room, side='left')) + 1,
                           merged_source.size)
                sources = merged_source[first:last]
                rows = merged_row[first:last]
                log_times = merged_log_times[first:last]
                starts = record_ends[first:last] - record_sizes[sources] - batch_base
                records = np.empty(int(record_ends[last - 1]) - batch_base, dtype=np.uint8)
                piece_channel_ids = np.empty(sources.size, dtype=np.uint16)
                present = np.flatnonzero(np.bincount(sources, minlength=len(payloads)))
                for position in present.tolist():
                    selected = np.flatnonzero(sources == position)
                    channel_id = channel_ids[position]
                    base_sequence = self._message_counts[channel_id]
                    _scatter_messages(records, starts[selected], channel_id,
                                      (rows[selected] + base_sequence) & _SEQUENCE_MASK,
                                      log_times[selected], payloads[position], rows[selected])
                    piece_channel_ids[selected] = channel_id
                self._append_records(records, piece_channel_ids, log_times,
                                     starts.astype(np.uint64))
                first = last
            for channel_id, rows in zip(channel_ids, payloads):
                self._message_counts[channel_id] += rows.shape[0]
                self._message_count += rows.shape[0]

    def _sync(self):
        """Flush the file to the operating system and (if enabled) to the disk."""
        self._stream.flush()
        if self._fsync:
            os.fsync(self._stream.fileno())

    def _start_chunk(self):
        """Start a new, empty open chunk."""
        self._chunk = bytearray()
        # Index of messages added one by one: plain lists, turned into arrays at chunk close.
        self._chunk_channels = []
        self._chunk_times = []
        self._chunk_offsets = []
        # Index of messages added in bulk and of earlier one-by-one runs:
        # (channel ids uint16, log times uint64, offsets uint64) arrays, in file order.
        self._chunk_parts = []

    def _stash_listed_index(self):
        """Move the one-by-one index lists of the open chunk into its array parts."""
        if self._chunk_channels:
            self._chunk_parts.append((np.array(self._chunk_channels, dtype=np.uint16),
                                      np.array(self._chunk_times, dtype=np.uint64),
                                      np.array(self._chunk_offsets, dtype=np.uint64)))
            self._chunk_channels = []
            self._chunk_times = []
            self._chunk_offsets = []

    def _append_records(self, records, channel_ids, log_times, offsets):
        """Append complete message records (uint8 array) and their index to the open chunk."""
        if not self._chunk and records.size >= self._chunk_size:
            # A whole chunk at once: write it from the array, without copying it.
            self._chunk_parts.append((channel_ids, log_times, offsets))
            self._close_chunk(records)
            return
        self._stash_listed_index()
        self._chunk_parts.append((channel_ids, log_times, offsets + len(self._chunk)))
        self._chunk += memoryview(records)
        if len(self._chunk) >= self._chunk_size:
            self._close_chunk()

    def _close_chunk(self, records=None):
        """
        Write the open chunk (if it holds messages) with its MessageIndex records.

        :param records: the chunk's records if they are not in the open chunk's bytearray.
        """
        self._stash_listed_index()
        parts = self._chunk_parts
        if not parts:
            return
        if records is None:
            records = self._chunk
        if len(parts) == 1:
            channel_ids, log_times, offsets = parts[0]
        else:
            channel_ids, log_times, offsets = (np.concatenate(column) for column in zip(*parts))
        start_time = int(log_times.min())
        end_time = int(log_times.max())
        uncompressed_size = memoryview(records).nbytes

        # MessageIndex records: entries grouped by channel id, in file order within a channel.
        order = np.argsort(channel_ids, kind='stable')
        entries = np.empty(order.size, dtype=MESSAGE_INDEX_ENTRY_DTYPE)
        entries['log_time'] = log_times[order]
        entries['offset'] = offsets[order]
        channel_counts = np.bincount(channel_ids)
        index_channels = np.flatnonzero(channel_counts)
        index_ends = np.cumsum(channel_counts[index_channels])
        message_indexes = []
        for channel_id, start, end in zip(index_channels.tolist(),
                                          (index_ends - channel_counts[index_channels]).tolist(),
                                          index_ends.tolist()):
            entry_bytes = entries[start:end].tobytes()
            message_indexes.append((channel_id, _record(
                OPCODE_MESSAGE_INDEX,
                struct.pack('<HI', channel_id, len(entry_bytes)) + entry_bytes)))

        uncompressed_crc = zlib.crc32(records)
        data = lz4.frame.compress(records) if self._compression == 'lz4' else records
        data_size = memoryview(data).nbytes
        out = self._out
        chunk_prefix = (struct.pack('<QQQI', start_time, end_time, uncompressed_size,
                                    uncompressed_crc)
                        + _string(self._compression) + struct.pack('<Q', data_size))
        chunk_start = out.position
        out.write(struct.pack('<BQ', OPCODE_CHUNK, len(chunk_prefix) + data_size)
                  + chunk_prefix)
        out.write(data)
        chunk_length = out.position - chunk_start

        message_index_start = out.position
        message_index_offsets = {}
        for channel_id, record in message_indexes:
            message_index_offsets[channel_id] = out.position
            out.write(record)
        message_index_length = out.position - message_index_start

        self._chunk_indexes.append(_record(OPCODE_CHUNK_INDEX, (
            struct.pack('<QQQQ', start_time, end_time, chunk_start, chunk_length)
            + _uint16_uint64_map(message_index_offsets)
            + struct.pack('<Q', message_index_length) + _string(self._compression)
            + struct.pack('<QQ', data_size, uncompressed_size))))
        if self._time_range is not None:
            start_time = min(start_time, self._time_range[0])
            end_time = max(end_time, self._time_range[1])
        self._time_range = (start_time, end_time)
        self._start_chunk()

    def _write_summary(self):
        """Write DataEnd, the summary section, SummaryOffset records, Footer and magic."""
        out = self._out
        out.write(_record(OPCODE_DATA_END, struct.pack('<I', out.crc)))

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

        start_time, end_time = self._time_range or (0, 0)
        statistics = struct.pack(
            '<QHIIIIQQ', self._message_count, len(self._schema_records),
            len(self._channel_records), 0, 0, len(self._chunk_indexes), start_time, end_time,
        ) + _uint16_uint64_map(self._message_counts)
        write_group(OPCODE_SCHEMA, self._schema_records)
        write_group(OPCODE_CHANNEL, self._channel_records)
        write_group(OPCODE_STATISTICS, [_record(OPCODE_STATISTICS, statistics)])
        write_group(OPCODE_CHUNK_INDEX, self._chunk_indexes)

        summary_offset_start = out.position
        for opcode, group_start, group_length in summary_offsets:
            out.write(_record(OPCODE_SUMMARY_OFFSET,
                              struct.pack('<BQQ', opcode, group_start, group_length)))

        footer_prefix = struct.pack('<BQQQ', OPCODE_FOOTER, 8 + 8 + 4, summary_start,
                                    summary_offset_start)
        summary_crc = zlib.crc32(footer_prefix, out.crc)
        out.write(footer_prefix + struct.pack('<I', summary_crc))
        out.write(MCAP_MAGIC)


def write_ros2_mcap(path, channels, chunk_size=4 * 1024 * 1024, compression='lz4',
                    library='crane_adaptive'):
    """
    Write fixed-size-message channels to a ROS 2 MCAP file (with :class:`McapWriter`).

    Messages of all channels are merged in non-decreasing log time (ties keep channel order,
    then message order).  Each channel's messages get sequence numbers 0, 1, 2... in the order
    given.  Channel ids and schema ids start at 1; schemas are shared by name.  Everything is
    validated before the file is created.

    :param path: output file path.
    :param channels: iterable of :class:`FixedSizeChannel`; empty channels are still declared.
    :param chunk_size: target uncompressed chunk size in bytes (a chunk is closed once it
        reaches this size, so it holds at least one message).
    :param compression: ``'lz4'`` (lz4 frame) or ``''`` (uncompressed chunks).
    :param library: writer name stored in the Header record.
    :return: dict with the written ``message_count``, ``chunk_count`` and
        ``channel_message_counts`` (channel id -> count).
    """
    _check_options(chunk_size, compression)
    channels = list(channels)
    if len(channels) > _MAX_CHANNEL_ID:
        raise ValueError('too many channels for uint16 channel ids')
    schema_texts = {}
    for channel in channels:
        _check_schema_text(schema_texts, channel.schema_name, channel.schema_text)
        schema_texts[channel.schema_name] = channel.schema_text
    validated = [_validated_fixed_size(channel.topic, channel.log_times_ns, channel.payloads)
                 for channel in channels]
    message_counts = np.array([log_times.size for log_times, _ in validated], dtype=np.int64)

    # Stable merge of all messages by log time; ties keep channel order then message order.
    if validated:
        all_log_times = np.concatenate([log_times for log_times, _ in validated])
    else:
        all_log_times = np.empty(0, dtype=np.uint64)
    order = np.argsort(all_log_times, kind='stable')
    merged_source = np.repeat(np.arange(len(channels), dtype=np.int64), message_counts)[order]
    merged_row = (np.arange(order.size, dtype=np.int64)
                  - np.repeat(np.cumsum(message_counts) - message_counts, message_counts))[order]

    with McapWriter(path, chunk_size=chunk_size, compression=compression, library=library,
                    fsync=False) as writer:
        channel_ids = writer._register_channels([
            (channel.topic, channel.schema_name, channel.schema_text, channel.metadata)
            for channel in channels])
        writer._write_merged(channel_ids, [payloads for _, payloads in validated],
                             merged_source, merged_row, all_log_times[order])
    return writer.close()
