#!/usr/bin/env python3
"""
Benchmark recording of a full closed-loop run: 200 000 samples x 7 topics to one MCAP file.

Reports the wall time of CDR serialisation + MCAP writing (target: <= 3 s in total on a slow
2-core machine) and of reading everything back with ``read_topics``.

Usage: ``python benchmarks/bench_recording.py [--samples N] [--compression lz4|none]``
"""

import argparse
import os
import sys
import tempfile
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))

from crane_adaptive.recording import cdr, ros2_schemas  # noqa: E402
from crane_adaptive.recording.mcap_writer import FixedSizeChannel  # noqa: E402
from crane_adaptive.recording.mcap_writer import write_ros2_mcap  # noqa: E402
from crane_adaptive.recording.read import read_topics  # noqa: E402
import numpy as np  # noqa: E402

STATE_LABELS = ['xi1', 'xi2', 'xi3', 'xi4', 'xi_ref1', 'xi_ref2', 'xi_ref3', 'xi_ref4',
                'delta', 'assumption2_term']


def build_channels(sample_count, rng):
    """Serialise random data for the simulator's 7 topics; return the channel list."""
    stamps_ns = np.arange(sample_count, dtype=np.int64) * 1_000_000  # 1 kHz
    float64 = (ros2_schemas.FLOAT64_SCHEMA_NAME, ros2_schemas.FLOAT64_SCHEMA)
    multiarray = (ros2_schemas.FLOAT64_MULTIARRAY_SCHEMA_NAME,
                  ros2_schemas.FLOAT64_MULTIARRAY_SCHEMA)
    joint_state = (ros2_schemas.JOINT_STATE_SCHEMA_NAME, ros2_schemas.JOINT_STATE_SCHEMA)
    effort = rng.standard_normal(sample_count)
    return [
        FixedSizeChannel('/joint_states', *joint_state, stamps_ns, cdr.joint_state_messages(
            stamps_ns, ['trolley', 'payload'], rng.standard_normal((sample_count, 2)),
            rng.standard_normal((sample_count, 2)),
            np.column_stack([effort, np.zeros(sample_count)]))),
        FixedSizeChannel('/effort_controller/commands', *multiarray, stamps_ns,
                         cdr.float64_multiarray_messages(effort[:, None], ['trolley'])),
        FixedSizeChannel('/controller/theta_hat', *multiarray, stamps_ns,
                         cdr.float64_multiarray_messages(
                             rng.standard_normal((sample_count, 2)), ['M_hat', 'm_hat'])),
        FixedSizeChannel('/controller/disturbance_estimate', *float64, stamps_ns,
                         cdr.float64_messages(rng.standard_normal(sample_count))),
        FixedSizeChannel('/controller/state', *multiarray, stamps_ns,
                         cdr.float64_multiarray_messages(
                             rng.standard_normal((sample_count, len(STATE_LABELS))),
                             STATE_LABELS)),
        FixedSizeChannel('/plant/disturbance', *float64, stamps_ns,
                         cdr.float64_messages(rng.standard_normal(sample_count))),
        FixedSizeChannel('/reference', *float64, stamps_ns,
                         cdr.float64_messages(rng.standard_normal(sample_count))),
    ]


def main():
    """Run the benchmark and print the timings."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--samples', type=int, default=200_000)
    parser.add_argument('--compression', choices=['lz4', 'none'], default='lz4')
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


if __name__ == '__main__':
    main()
