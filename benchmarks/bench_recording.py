#!/usr/bin/env python3
"""
Benchmark recording of a full closed-loop run: 200 000 samples x 7 topics to one MCAP file.

Reports the wall time of CDR serialisation + MCAP writing (target: <= 3 s in total on a slow
2-core machine) and of reading everything back with ``read_topics``; then the per-message cost
of the streaming writer (``McapWriter.write_message``, as the live recorder uses it) for
100-byte payloads on 7 channels (target: <= 3 us/message).

Usage: ``python benchmarks/bench_recording.py [--samples N] [--compression lz4|none]
[--stream-messages N]``
"""

import argparse
import os
import sys
import tempfile
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))

from crane_adaptive.core.config import CraneConfig  # noqa: E402
from crane_adaptive.core.simulator import LOG_COLUMNS, SimulationResult  # noqa: E402
from crane_adaptive.recording.mcap_writer import McapWriter, write_ros2_mcap  # noqa: E402
from crane_adaptive.recording.read import read_topics  # noqa: E402
from crane_adaptive.recording.ros2_schemas import (  # noqa: E402
    FLOAT64_SCHEMA, FLOAT64_SCHEMA_NAME, rosbag2_qos_metadata)
from crane_adaptive.recording.simulation import simulation_channels  # noqa: E402
import numpy as np  # noqa: E402

STREAM_PAYLOAD_SIZE = 100
STREAM_CHANNELS = 7


def build_channels(sample_count, rng):
    """Serialise a random 1 kHz log through the simulator's own 7-topic mapping."""
    log = rng.standard_normal((sample_count, len(LOG_COLUMNS)))
    log[:, LOG_COLUMNS.index('t')] = np.arange(sample_count) * 1e-3
    result = SimulationResult(log=log, config=CraneConfig(), wall_time=0.0)
    return simulation_channels(result)


def bench_streaming(path, message_count, compression):
    """Write ``message_count`` 100-byte messages one by one; return (write s, close s)."""
    payloads = [bytes([index % 256]) * STREAM_PAYLOAD_SIZE for index in range(STREAM_CHANNELS)]
    writer = McapWriter(path, compression=compression)
    channel_ids = [writer.register_channel(f'/stream_{index}', FLOAT64_SCHEMA_NAME,
                                           FLOAT64_SCHEMA, rosbag2_qos_metadata())
                   for index in range(STREAM_CHANNELS)]
    write = writer.write_message
    start = time.perf_counter()
    for index in range(message_count):
        channel = index % STREAM_CHANNELS
        write(channel_ids[channel], index * 1000, payloads[channel])
    written = time.perf_counter()
    result = writer.close()
    closed = time.perf_counter()
    assert result['message_count'] == message_count
    return written - start, closed - written


def main():
    """Run the benchmark and print the timings."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--samples', type=int, default=200_000)
    parser.add_argument('--compression', choices=['lz4', 'none'], default='lz4')
    parser.add_argument('--stream-messages', type=int, default=200_000)
    arguments = parser.parse_args()
    compression = '' if arguments.compression == 'none' else arguments.compression
    rng = np.random.default_rng(0)

    with tempfile.TemporaryDirectory() as directory:
        path = os.path.join(directory, 'bench.mcap')
        start = time.perf_counter()
        channels = build_channels(arguments.samples, rng)
        serialised = time.perf_counter()
        result = write_ros2_mcap(path, channels, compression=compression)
        written = time.perf_counter()
        topics = read_topics(path)
        read = time.perf_counter()
        file_size = os.path.getsize(path)
        stream_write, stream_close = bench_streaming(
            os.path.join(directory, 'stream.mcap'), arguments.stream_messages, compression)

    message_count = result['message_count']
    payload_bytes = sum(channel.payloads.nbytes for channel in channels)
    assert all(len(series) == arguments.samples for series in topics.values())
    print(f'messages:           {message_count} ({arguments.samples} samples x '
          f'{len(channels)} topics), {result["chunk_count"]} chunks')
    print(f'payload bytes:      {payload_bytes / 1e6:.1f} MB; file {file_size / 1e6:.1f} MB '
          f'(compression {compression or "none"!r})')
    print(f'serialisation:      {serialised - start:.3f} s')
    print(f'MCAP writing:       {written - serialised:.3f} s')
    print(f'serialise + write:  {written - start:.3f} s '
          f'({(written - start) / message_count * 1e6:.2f} us/message)')
    print(f'read_topics:        {read - written:.3f} s')
    stream_total = stream_write + stream_close
    print(f'streaming writes:   {arguments.stream_messages} x {STREAM_PAYLOAD_SIZE} B: '
          f'{stream_total:.3f} s ({stream_total / arguments.stream_messages * 1e6:.2f} '
          f'us/message incl. close; write_message alone '
          f'{stream_write / arguments.stream_messages * 1e6:.2f} us/message)')


if __name__ == '__main__':
    main()
