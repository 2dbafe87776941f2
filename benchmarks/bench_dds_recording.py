#!/usr/bin/env python3
"""
Benchmark the DDS recording of the process composition: what flow control costs, what is kept.

The composition of ``ros2 launch crane_adaptive crane_sim.launch.py record:=`` without launch
(test/test_recording_complete.py's ``record_composition``: the ``recorder`` process, then
``reference``, ``controller`` and ``plant``):

1. **Lockstep, the cost of waiting**: ``--duration`` s of simulated time at 100 Hz with the
   recorder and without it, interleaved, ``--repeat`` times; the plant's steps per second of
   wall time (its ``simulation finished`` log), medians.
2. **Wall clock, what is kept**: ``--wall-duration`` s at 100 Hz with all cores but one kept
   busy (a spinning process each): the steps the plant published, the joint states recorded,
   what the recorder counted lost, and the longest gap between recorded stamps (the plant's
   own late ticks: a timer behind its rate skips, nothing is dropped).

Figures go to docs/ros.md ("Nothing lost, and said when it is").

Usage: ``python benchmarks/bench_dds_recording.py [--duration S] [--repeat N]
[--wall-duration S]``
"""

import argparse
import os
from pathlib import Path
import re
import statistics
import sys
import tempfile

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', '43')
ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / 'test')]

from crane_adaptive import topics  # noqa: E402
from test_recording_complete import CORES, cpu_hog, record_composition  # noqa: E402

STEPS_PER_SECOND = re.compile(r'simulation finished: .* \((\d+) steps in .* (\d+) steps/s\)')


def plant_figures(output: str) -> tuple:
    """Return (steps published, steps per wall second) from the plant's last log line."""
    found = STEPS_PER_SECOND.search(output)
    if found is None:
        raise RuntimeError(f'the plant did not say how fast it ran:\n{output[-2000:]}')
    return int(found.group(1)), int(found.group(2))


def lockstep_cost(duration: float, repeat: int) -> dict:
    """Return the lockstep plant's steps per second with and without the recorder."""
    rates = {True: [], False: []}
    for _ in range(repeat):
        for record in (True, False):
            with tempfile.TemporaryDirectory() as folder:
                _, outputs = record_composition(Path(folder), duration, record=record)
            rates[record].append(plant_figures(outputs['plant'])[1])
    return {'with': rates[True], 'without': rates[False]}


def wall_clock_kept(duration: float) -> dict:
    """Return what was published, recorded and counted lost, and the longest stamp gap."""
    with tempfile.TemporaryDirectory() as folder, cpu_hog(max(1, CORES - 1), 3 * duration + 240):
        series, outputs = record_composition(Path(folder), duration, lockstep=False)
    joint_states = series[topics.JOINT_STATES]
    stamps = joint_states.stamps_ns
    published, rate = plant_figures(outputs['plant'])
    return {'published': published, 'steps_per_second': rate, 'recorded': len(joint_states),
            'lost': {topic: recorded.lost for topic, recorded in series.items()
                     if recorded.lost},
            'longest_gap_s': float(max(stamps[1:] - stamps[:-1]) * 1e-9)}


def main() -> None:
    """Run both measurements and print them."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--duration', type=float, default=20.0)
    parser.add_argument('--repeat', type=int, default=3)
    parser.add_argument('--wall-duration', type=float, default=60.0)
    arguments = parser.parse_args()
    cost = lockstep_cost(arguments.duration, arguments.repeat)
    print(f'lockstep, {arguments.duration:g} s at 100 Hz: steps/s with the recorder '
          f'{cost["with"]} (median {statistics.median(cost["with"]):g}), without '
          f'{cost["without"]} (median {statistics.median(cost["without"]):g})')
    kept = wall_clock_kept(arguments.wall_duration)
    print(f'wall clock, {arguments.wall_duration:g} s at 100 Hz, {max(1, CORES - 1)} of {CORES} '
          f'cores busy: published {kept["published"]} ({kept["steps_per_second"]} steps/s), '
          f'recorded {kept["recorded"]}, counted lost {kept["lost"] or "nothing"}, longest '
          f'stamp gap {kept["longest_gap_s"]:.3f} s')


if __name__ == '__main__':
    main()
