#!/usr/bin/env python3
"""
Benchmark recording on the mcap library: a 1 kHz, 200 s run (7 topics, 1.4 M messages).

Measures, on the machine at hand:

* CDR serialisation of every message with the numpy codec (``crane_adaptive.codec``) against
  rclpy's ``serialize_message`` (timed on a sample, extrapolated): the reason the bulk path
  stays;
* writing them with ``mcap``'s Writer (``write_ros2_mcap``), and reading them back
  (``read_topics``, mcap's reader);
* the per-message cost of ``McapWriter.write_message`` (the live recorder makes the same
  ``add_message`` calls, batched in ``write_channel_messages``), and what it adds to the
  180,000 messages of ``make demo`` (budget: 1.5 s).

Measured on the 2-core development machine (shared with other jobs, so the figures vary by
about 1.5x): serialisation 0.5 s with numpy (rclpy ~20 s), mcap's Writer 5.8 s (4.1
us/message), read_topics 7.8 s (5.6 us/message); the streaming writer 3.5-4.5 us/message,
0.6-0.8 s for the demo's 180,000 messages.

Usage: ``python benchmarks/bench_recording.py [--samples N] [--compression lz4|zstd|none]``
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
from crane_adaptive.recording.simulation import simulation_channels  # noqa: E402
import numpy as np  # noqa: E402

DEMO_MESSAGES = 180_000
RCLPY_SAMPLE = 20_000


def random_result(sample_count, rng):
    """Return a random 1 kHz log shaped like the simulator's."""
    log = rng.standard_normal((sample_count, len(LOG_COLUMNS)))
    log[:, LOG_COLUMNS.index('t')] = np.arange(sample_count) * 1e-3
    log[:, LOG_COLUMNS.index('q2')] *= 0.1
    return SimulationResult(log=log, config=CraneConfig(), wall_time=0.0)


def rclpy_serialisation_seconds(result, message_count):
    """Time rclpy building and serialising RCLPY_SAMPLE JointStates, scaled to the count."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    start = time.perf_counter()
    for index in range(RCLPY_SAMPLE):
        message = JointState(name=['trolley_joint', 'payload_swing_joint'])
        message.header.stamp.sec, message.header.stamp.nanosec = divmod(index * 10 ** 6, 10 ** 9)
        message.position = [float(result['q1'][index]), float(result['q2'][index])]
        message.velocity = [float(result['dq1'][index]), float(result['dq2'][index])]
        message.effort = [float(result['force'][index]), 0.0]
        serialize_message(message)
    return (time.perf_counter() - start) / RCLPY_SAMPLE * message_count


def streaming_seconds_per_message(path, message_count, compression):
    """Write 100-byte messages one by one on 9 channels, as the recorder does; s/message."""
    payload = bytes(100)
    with McapWriter(path, compression=compression, fsync=False) as writer:
        channels = [writer.register_channel(f'/stream_{index}', 'std_msgs/msg/Float64')
                    for index in range(9)]
        start = time.perf_counter()
        for index in range(message_count):
            writer.write_message(channels[index % 9], index * 1000, payload)
        writer.close()
        return (time.perf_counter() - start) / message_count


def main():
    """Run the benchmark and print the timings."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--samples', type=int, default=200_000)
    parser.add_argument('--compression', choices=['lz4', 'zstd', 'none'], default='lz4')
    arguments = parser.parse_args()
    compression = '' if arguments.compression == 'none' else arguments.compression
    result = random_result(arguments.samples, np.random.default_rng(0))

    with tempfile.TemporaryDirectory() as directory:
        path = os.path.join(directory, 'bench.mcap')
        start = time.perf_counter()
        channels = simulation_channels(result)
        serialised = time.perf_counter()
        statistics = write_ros2_mcap(path, channels, compression=compression)
        written = time.perf_counter()
        topics = read_topics(path)
        read = time.perf_counter()
        file_size = os.path.getsize(path)
        per_message = streaming_seconds_per_message(
            os.path.join(directory, 'stream.mcap'), DEMO_MESSAGES, compression)
    message_count = statistics['message_count']
    rclpy_seconds = rclpy_serialisation_seconds(result, message_count)
    assert all(len(series) == arguments.samples for series in topics.values())
    print(f'messages:             {message_count} ({arguments.samples} samples x '
          f'{len(channels)} topics); file {file_size / 1e6:.1f} MB '
          f'(compression {compression or "none"!r})')
    print(f'serialisation, numpy: {serialised - start:.3f} s '
          f'(rclpy serialize_message: ~{rclpy_seconds:.1f} s, from {RCLPY_SAMPLE} JointStates)')
    print(f'mcap Writer:          {written - serialised:.3f} s '
          f'({(written - serialised) / message_count * 1e6:.2f} us/message)')
    print(f'read_topics:          {read - written:.3f} s '
          f'({(read - written) / message_count * 1e6:.2f} us/message)')
    print(f'streaming writes:     {per_message * 1e6:.2f} us/message; '
          f'{DEMO_MESSAGES} messages (make demo): {per_message * DEMO_MESSAGES:.2f} s')


if __name__ == '__main__':
    main()
