#!/usr/bin/env python3
"""
Benchmark what the visualizer costs the lockstep demo loop, and what its markers add to the file.

``Bringup`` (plant, reference, controller, lockstep on simulated time, recorded to MCAP, as
``make demo`` runs it) without and with the visualizer (crane/markers at 30 Hz of simulated
time), interleaved and repeated, each run in a process of its own as ``make demo`` is, in the
order without-with, with-without, ... (a drift of the machine then favours neither); medians
reported: the wall time of the loop (connect excluded, closing the recording included), steps
per second, and the recording's size.

Usage: ``python benchmarks/bench_visualizer.py [--steps N] [--repeat N] [--json FILE]``
(``--steps 20001`` is the demo: 200 s at 100 Hz). ``--micro`` times instead one scene's
serialization per way: :class:`MarkerArrayStream` against ``encode_marker_array`` of
``marker_fields``.
"""

import argparse
import json
import os
from pathlib import Path
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', '42')
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from crane_adaptive.core import compiled_modules  # noqa: E402
from crane_adaptive.nodes.bringup import Bringup  # noqa: E402
import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402


def demo_loop(steps: int, visualize: bool) -> dict:
    """Run the recorded lockstep loop for ``steps`` steps; return wall time, rate and size."""
    context = Context()
    rclpy.init(context=context)
    folder = Path(tempfile.mkdtemp(prefix='crane-bench-'))
    try:
        bringup = Bringup(context=context, record_path=folder / 'run.mcap', visualize=visualize,
                          parameter_overrides=[
                              Parameter('simulation.duration', value=(steps - 1) / 100.0)])
        try:
            assert bringup.run(wall_timeout=600.0), 'the loop did not complete'
        finally:
            started = time.perf_counter()
            statistics_ = bringup.close()
            closing = time.perf_counter() - started
        markers = bringup.recorder.counts.get('/crane/markers', 0)
        return {'wall_s': bringup.run_wall_time + closing,
                'steps_per_s': bringup.plant.steps_published / bringup.run_wall_time,
                'bytes': (folder / 'run.mcap').stat().st_size,
                'messages': statistics_['message_count'], 'marker_arrays': markers}
    finally:
        rclpy.try_shutdown(context=context)
        shutil.rmtree(folder, ignore_errors=True)


def micro(calls: int = 20000) -> None:
    """Print the time of one scene's serialization, by the stream and by the plain encoder."""
    import timeit

    from crane_adaptive.codec import encode_marker_array, MarkerArrayStream
    from crane_adaptive.core.scene import scene
    from crane_adaptive.nodes.visualizer import encode_scene, marker_fields

    primitives = scene(1.0, 0.1, 1.0, 2.0, 1000.0, [4000.0, 700.0], (4660.0, 800.0))
    stream = MarkerArrayStream()
    ways = {'scene()': lambda: scene(1.0, 0.1, 1.0, 2.0, 1000.0, [4000.0, 700.0],
                                     (4660.0, 800.0)),
            'encode_marker_array(marker_fields())': lambda: encode_marker_array(
                marker_fields(primitives, 'world', 1, 2)),
            'encode_scene (MarkerArrayStream)': lambda: encode_scene(
                stream, primitives, 'world', 1, 2)}
    for name, way in ways.items():
        best = min(timeit.repeat(way, number=calls, repeat=5)) / calls
        print(f'{name:>40}: {1e6 * best:6.1f} us a call')


def demo_loop_in_a_process(steps: int, visualize: bool) -> dict:
    """Run :func:`demo_loop` in a new Python process; return what it measured."""
    completed = subprocess.run(
        [sys.executable, __file__, '--steps', str(steps), '--child',
         'with' if visualize else 'without'], check=True, capture_output=True, text=True)
    return json.loads(completed.stdout.strip().splitlines()[-1])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--steps', type=int, default=20001, help='steps per measurement')
    parser.add_argument('--repeat', type=int, default=5)
    parser.add_argument('--json', type=Path, default=None, help='also write the results here')
    parser.add_argument('--child', choices=('with', 'without'), help=argparse.SUPPRESS)
    parser.add_argument('--micro', action='store_true', help='time one scene serialization')
    arguments = parser.parse_args()
    if arguments.micro:
        micro()
        return 0
    if arguments.child:  # one measurement, as JSON on the last line
        print(json.dumps(demo_loop(arguments.steps, arguments.child == 'with')))
        return 0
    runs = {'without': [], 'with': []}
    for pair in range(arguments.repeat):
        for visualize in ((False, True) if pair % 2 == 0 else (True, False)):
            runs['with' if visualize else 'without'].append(
                demo_loop_in_a_process(arguments.steps, visualize))
    medians = {kind: {key: statistics.median(run[key] for run in values)
                      for key in values[0]} for kind, values in runs.items()}
    overhead = medians['with']['wall_s'] / medians['without']['wall_s'] - 1
    pairs = [w['wall_s'] / wo['wall_s'] - 1 for w, wo in zip(runs['with'], runs['without'])]
    size = medians['with']['bytes'] - medians['without']['bytes']
    print(f'compiled core modules: {compiled_modules()}; {arguments.steps} steps, recorded')
    for kind in ('without', 'with'):
        print(f'{kind:>7} visualizer: {medians[kind]["wall_s"]:6.2f} s, '
              f'{medians[kind]["steps_per_s"]:6.0f} steps/s, '
              f'{medians[kind]["bytes"] / 1e6:6.2f} MB, {medians[kind]["messages"]:.0f} '
              f'messages (runs: '
              f'{", ".join(format(run["wall_s"], ".2f") for run in runs[kind])} s)')
    print(f'visualizer adds {100 * overhead:.0f} % wall time, the median pair '
          f'{100 * statistics.median(pairs):.1f} % (pair by pair: '
          f'{", ".join(f"{100 * value:.0f}" for value in pairs)} %), '
          f'{medians["with"]["marker_arrays"]:.0f} MarkerArrays, '
          f'{size / 1e6:+.2f} MB to the recording '
          f'({100 * size / medians["without"]["bytes"]:+.0f} %)')
    if arguments.json is not None:
        arguments.json.write_text(json.dumps({'runs': runs, 'medians': medians,
                                              'overhead': overhead, 'pair_overheads': pairs,
                                              'median_pair_overhead': statistics.median(pairs),
                                              'recording_bytes_added': size}, indent=2) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
