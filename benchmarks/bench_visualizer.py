#!/usr/bin/env python3
"""
Benchmark what the visualizer costs the lockstep demo loop, and what its markers add to the file.

``Bringup`` (plant, reference, controller, lockstep on simulated time, recorded to MCAP, as
``make demo`` runs it) without and with the visualizer (crane/markers at 30 Hz of simulated
time), interleaved and repeated, each run in a process of its own as ``make demo`` is (or all
in this one, ``--in-process``), each turn in another order (without-with, with-without, ...: a
drift of the machine then favours neither); medians reported: the wall time of the loop
(connect excluded) and of closing the recording (where the visualizer draws the frames it
kept, ``VisualizerNode.keep_frames_for``), steps per second, the recording's size, and what the
visualizer adds to the loop and to the loop with the closing.

Usage: ``python benchmarks/bench_visualizer.py [--steps N] [--repeat N] [--rate HZ] [--idle]
[--in-process] [--json FILE]`` (``--steps 20001`` is the demo: 200 s at 100 Hz; ``--idle``
adds runs with the visualizer drawing once, which part is its presence and which its
drawing). ``--micro`` times instead one scene's serialization per way:
:class:`MarkerArrayStream` against ``encode_marker_array`` of ``marker_fields``.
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
from typing import Optional

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', '42')
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from crane_adaptive.core import compiled_modules  # noqa: E402
from crane_adaptive.nodes.bringup import Bringup  # noqa: E402
import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402


def demo_loop(steps: int, visualize: bool, rate: Optional[float] = None) -> dict:
    """
    Run the recorded lockstep loop for ``steps`` steps; return wall time, rate and size.

    ``rate``: the visualizer's (its default if None). The loop's time (connect excluded) and
    the closing's (where the visualizer draws the frames it kept for the recording) are apart.
    """
    context = Context()
    rclpy.init(context=context)
    folder = Path(tempfile.mkdtemp(prefix='crane-bench-'))
    try:
        bringup = Bringup(context=context, record_path=folder / 'run.mcap', visualize=visualize,
                          parameter_overrides=[
                              Parameter('simulation.duration', value=(steps - 1) / 100.0)])
        if rate is not None and bringup.visualizer is not None:
            bringup.visualizer.set_parameters([Parameter('rate', value=rate)])
        try:
            assert bringup.run(wall_timeout=600.0), 'the loop did not complete'
        finally:
            started = time.perf_counter()
            statistics_ = bringup.close()
            closing = time.perf_counter() - started
        markers = bringup.recorder.counts.get('/crane/markers', 0)
        visualizer = bringup.visualizer
        return {'loop_s': bringup.run_wall_time, 'close_s': closing,
                'wall_s': bringup.run_wall_time + closing,
                'steps_per_s': bringup.plant.steps_published / bringup.run_wall_time,
                'bytes': (folder / 'run.mcap').stat().st_size,
                'messages': statistics_['message_count'], 'marker_arrays': markers,
                'live': visualizer.published if visualizer else 0,
                'drawn_late': visualizer.drawn_late if visualizer else 0}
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


IDLE_RATE = 1e-3  # Hz: the visualizer there, drawing once (at t = 0): its presence alone


def measure(steps: int, kind: str, rate: Optional[float], in_process: bool) -> dict:
    """Run :func:`demo_loop` of ``kind`` (without, with, idle), in a new process or this one."""
    if kind == 'idle':
        kind, rate = 'with', IDLE_RATE
    if in_process:
        return demo_loop(steps, kind == 'with', rate)
    completed = subprocess.run(
        [sys.executable, __file__, '--steps', str(steps), '--child', kind]
        + ([] if rate is None else ['--rate', str(rate)]),
        check=True, capture_output=True, text=True)
    return json.loads(completed.stdout.strip().splitlines()[-1])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--steps', type=int, default=20001, help='steps per measurement')
    parser.add_argument('--repeat', type=int, default=5)
    parser.add_argument('--rate', type=float, default=None,
                        help="the visualizer's rate [Hz] (default: its parameter's default)")
    parser.add_argument('--idle', action='store_true',
                        help=f'also run the visualizer at {IDLE_RATE:g} Hz (its presence and '
                        'its check of each joint state, without drawing)')
    parser.add_argument('--in-process', action='store_true',
                        help='all runs in this process, one after the other (short runs: the '
                        'pairs are closer in time, the drift of the machine cancels better)')
    parser.add_argument('--json', type=Path, default=None, help='also write the results here')
    parser.add_argument('--child', choices=('with', 'without'), help=argparse.SUPPRESS)
    parser.add_argument('--micro', action='store_true', help='time one scene serialization')
    arguments = parser.parse_args()
    if arguments.micro:
        micro()
        return 0
    if arguments.child:  # one measurement, as JSON on the last line
        print(json.dumps(demo_loop(arguments.steps, arguments.child == 'with',
                                   arguments.rate)))
        return 0
    kinds = ['without', 'with'] + (['idle'] if arguments.idle else [])
    runs: dict = {kind: [] for kind in kinds}
    for turn in range(arguments.repeat):  # each turn in another order
        shift = turn % len(kinds)
        order = kinds[shift:] + kinds[:shift]
        for kind in (order if turn % 2 == 0 else order[::-1]):
            runs[kind].append(measure(arguments.steps, kind, arguments.rate,
                                      arguments.in_process))
    medians = {kind: {key: statistics.median(run[key] for run in values)
                      for key in values[0]} for kind, values in runs.items()}
    where = 'in this process' if arguments.in_process else 'a process each'
    print(f'compiled core modules: {compiled_modules()}; {arguments.steps} steps, recorded, '
          f'{where}')
    for kind in kinds:
        median = medians[kind]
        print(f'{kind:>7} visualizer: loop {median["loop_s"]:6.3f} s '
              f'({median["steps_per_s"]:4.0f} steps/s), close {median["close_s"]:5.3f} s, '
              f'{median["bytes"] / 1e6:6.2f} MB, {median["messages"]:.0f} messages, '
              f'{median["marker_arrays"]:.0f} MarkerArrays ({median["live"]:.0f} live) '
              f'(loops: {", ".join(format(run["loop_s"], ".2f") for run in runs[kind])} s)')
    results: dict = {'steps': arguments.steps, 'in_process': arguments.in_process,
                     'runs': runs, 'medians': medians}
    for kind in kinds[1:]:
        results[kind] = {}
        for measured, name in (('loop_s', 'the loop'), ('wall_s', 'the loop and closing')):
            pairs = [run[measured] / alone[measured] - 1
                     for run, alone in zip(runs[kind], runs['without'])]
            overhead = medians[kind][measured] / medians['without'][measured] - 1
            print(f'{kind}: the visualizer adds {100 * overhead:4.1f} % to {name} (ratio of '
                  f'medians), the median pair {100 * statistics.median(pairs):4.1f} % (pairs '
                  f'{100 * min(pairs):.0f} ... {100 * max(pairs):.0f} %)')
            results[kind][measured] = {'overhead': overhead, 'pair_overheads': pairs,
                                       'median_pair_overhead': statistics.median(pairs)}
        size = medians[kind]['bytes'] - medians['without']['bytes']
        print(f'{kind}: {size / 1e6:+.2f} MB to the recording '
              f'({100 * size / medians["without"]["bytes"]:+.0f} %)')
        results[kind]['recording_bytes_added'] = size
    if arguments.json is not None:
        arguments.json.write_text(json.dumps(results, indent=2) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
