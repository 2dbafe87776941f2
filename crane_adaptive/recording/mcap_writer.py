"""
ROS 2 MCAP files on ``mcap.writer.Writer``, laid out as rosbag2 writes them.

The library writes the records, the lz4-compressed chunks, the message and chunk indexes,
the statistics and the CRCs.  This module adds what makes the file a rosbag2 recording: the
``ros2`` profile, ``cdr`` messages, ``ros2msg`` schemas with the full definitions and the
channel metadata (see ``ros2_schemas``), and per-channel sequence numbers 0, 1, 2...

The library costs about 4 us per message (``benchmarks/bench_recording.py``): 0.6-0.8 s for
the 180,000 messages of ``make demo``, 5.8-6.7 s of the 10 s budget of ``crane-adaptive simulate``.
"""

from dataclasses import dataclass
import os
import threading

from mcap.writer import CompressionType, Writer
import numpy as np

from .losses import LOSS_METADATA, loss_record
from .ros2_schemas import message_definition, rosbag2_metadata

COMPRESSIONS = {'lz4': CompressionType.LZ4, 'zstd': CompressionType.ZSTD, '': CompressionType.NONE}


class McapWriter:
    """
    A ROS 2 MCAP file being written (thread-safe: executor threads may write concurrently).

    Do not :meth:`close` from a signal handler that can interrupt a write on the same thread
    (the lock is not re-entrant): request shutdown there and close afterwards.
    """

    def __init__(self, path, chunk_size=1024 * 1024, compression='lz4', fsync=True):
        """
        Create (truncate) the file at ``path``.

        :param fsync: whether :meth:`close` also ``os.fsync`` the file, so that a finished
            recording survives a power loss, not only a crash of this process.
        """
        self._fsync = fsync
        self._lock = threading.Lock()
        self._stream = open(os.fspath(path), 'wb')
        self._writer = Writer(self._stream, chunk_size=chunk_size,
                              compression=COMPRESSIONS[compression])
        self._writer.start(profile='ros2', library='crane_adaptive')
        self._schema_ids = {}
        self._counts = {}  # channel id -> messages written, the next sequence number
        self._result = None

    def __enter__(self):
        return self

    def __exit__(self, *exc_info):
        self.close()

    def register_channel(self, topic, type_name, depth=10):
        """Declare a topic of ROS type ``type_name`` (QoS depth ``depth``); return its id."""
        with self._lock:
            if self._result is not None:
                raise ValueError('closed')
            if type_name not in self._schema_ids:
                self._schema_ids[type_name] = self._writer.register_schema(
                    type_name, 'ros2msg', message_definition(type_name).encode())
            channel_id = self._writer.register_channel(
                topic, 'cdr', self._schema_ids[type_name], rosbag2_metadata(type_name, depth))
            self._counts[channel_id] = 0
            return channel_id

    def write_message(self, channel_id, log_time_ns, data):
        """Append one message (CDR bytes, encapsulation header included), published at log time."""
        with self._lock:
            if self._result is not None:
                raise ValueError('closed')
            sequence = self._counts[channel_id]
            self._writer.add_message(channel_id, log_time_ns, data, log_time_ns, sequence)
            self._counts[channel_id] = sequence + 1

    def write_channel_messages(self, channel_ids, log_times, payloads):
        """
        Append messages given as arrays, in the order given (one lock, one Python loop).

        :param channel_ids: ``(N,)`` channel ids; ``log_times``: ``(N,)`` nanoseconds, also
            the publish times; ``payloads``: N bytes-like CDR payloads.
        """
        channel_ids = np.asarray(channel_ids, dtype=np.int64)
        with self._lock:
            if self._result is not None:
                raise ValueError('closed')
            sequences = np.empty(channel_ids.size, dtype=np.int64)
            for channel_id in np.unique(channel_ids).tolist():
                mine = channel_ids == channel_id
                sequences[mine] = self._counts[channel_id] + np.arange(np.count_nonzero(mine))
                self._counts[channel_id] += int(np.count_nonzero(mine))
            add = self._writer.add_message
            times = np.asarray(log_times, dtype=np.int64).tolist()
            for arguments in zip(channel_ids.tolist(), times, payloads, times,
                                 sequences.tolist()):
                add(*arguments)

    def add_metadata(self, name, data):
        """Write a metadata record ``name`` (``data``: str -> str), as rosbag2 does its own."""
        with self._lock:
            if self._result is not None:
                raise ValueError('closed')
            self._writer.add_metadata(name, data)

    def close(self):
        """
        Finish the file (summary, indexes, footer) and close it; idempotent.

        :return: dict with ``message_count`` and ``channel_message_counts`` (id -> count).
        """
        with self._lock:
            if self._result is None:
                self._result = {'message_count': sum(self._counts.values()),
                                'channel_message_counts': dict(self._counts)}
                try:
                    self._writer.finish()
                    self._stream.flush()
                    if self._fsync:
                        os.fsync(self._stream.fileno())
                finally:
                    self._stream.close()
            return self._result


@dataclass
class FixedSizeChannel:
    """One topic of fixed-size CDR messages to record in bulk."""

    topic: str
    type_name: str
    log_times_ns: np.ndarray  # int64 (N,), both the log and the publish times
    payloads: np.ndarray  # uint8 (N, S), one CDR payload per row (see codec)
    depth: int = 10


def write_ros2_mcap(path, channels, chunk_size=4 * 1024 * 1024, compression='lz4'):
    """
    Write fixed-size-message topics to a ROS 2 MCAP file, merged in log-time order.

    Ties keep the channel order, then the message order.  Returns :meth:`McapWriter.close`'s
    statistics.
    """
    channels = list(channels)
    for channel in channels:
        if channel.payloads.ndim != 2 or len(channel.payloads) != len(channel.log_times_ns):
            raise ValueError(f'{channel.topic}: payloads must be (N, S) for N log times')
    with McapWriter(path, chunk_size, compression, fsync=False) as writer:
        ids = [writer.register_channel(channel.topic, channel.type_name, channel.depth)
               for channel in channels]
        if not channels:
            return writer.close()
        log_times = np.concatenate([channel.log_times_ns for channel in channels])
        order = np.argsort(log_times, kind='stable')
        channel_ids = np.repeat(ids, [len(channel.log_times_ns) for channel in channels])
        # One bytes object per message: the rows of each channel, then merged.
        payloads = [bytes(row) for channel in channels for row in channel.payloads]
        writer.write_channel_messages(channel_ids[order], log_times[order],
                                      [payloads[index] for index in order.tolist()])
        # written whole, from memory: nothing lost
        writer.add_metadata(LOSS_METADATA, loss_record(dict.fromkeys(
            (channel.topic for channel in channels), 0)))
    return writer.close()
