#!/usr/bin/env python3
"""
Benchmark ``crane-adaptive evaluate``: wall time serially and in the process pool.

Runs N cranes of the default family (the paper's settings, and the oracle beside each) for
the given duration, once serially and once in a process pool of ``--workers`` (default: the
CPU count), checks that both give the same numbers, and reports the wall times and the
speed-up (the target: 200 cranes x 600 s at 100 Hz, on this machine's cores).

Usage: ``python benchmarks/bench_evaluate.py [--cranes N] [--duration S] [--rate HZ]
[--workers N] [--json PATH]``
"""

import argparse
import json
import os
from pathlib import Path
import sys

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from crane_adaptive.core.config import CraneConfig  # noqa: E402
from crane_adaptive.study.evaluate import evaluate, Runner, Setting  # noqa: E402
from crane_adaptive.study.family import DEFAULT_FAMILY  # noqa: E402


def _numbers(evaluation) -> list:
    return [{key: value for key, value in row.items() if key != 'wall_time'}
            for row in evaluation.to_json()['settings'][0]['cranes']]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--cranes', type=int, default=200)
    parser.add_argument('--duration', type=float, default=600.0)
    parser.add_argument('--rate', type=float, default=100.0)
    parser.add_argument('--workers', type=int, default=os.cpu_count() or 1)
    parser.add_argument('--seed', type=int, default=1)
    parser.add_argument('--json', type=Path, default=None)
    arguments = parser.parse_args()
    timings = {}
    numbers = {}
    for label, backend, workers in (('serial', 'serial', 1),
                                    ('pool', 'pool', arguments.workers)):
        with Runner(backend, workers) as runner:
            evaluation = evaluate(DEFAULT_FAMILY, CraneConfig(), [Setting('paper')],
                                  arguments.seed, arguments.cranes, arguments.duration,
                                  arguments.rate, runner)
        timings[label] = evaluation.wall_time
        numbers[label] = _numbers(evaluation)
        print(f'{label:6s} ({runner.describe()}): {evaluation.wall_time:.1f} s for '
              f'{arguments.cranes} cranes x {arguments.duration:g} s at {arguments.rate:g} Hz '
              f'(+ the oracle on each)', flush=True)
    identical = numbers['serial'] == numbers['pool']
    speedup = timings['serial'] / timings['pool']
    print(f'speed-up of the pool of {arguments.workers}: {speedup:.2f}x; identical results: '
          f'{identical}')
    if arguments.json is not None:
        arguments.json.parent.mkdir(parents=True, exist_ok=True)
        arguments.json.write_text(json.dumps({
            'cranes': arguments.cranes, 'duration': arguments.duration, 'rate': arguments.rate,
            'workers': arguments.workers, 'cpu_count': os.cpu_count(),
            'serial_wall_time_s': timings['serial'], 'pool_wall_time_s': timings['pool'],
            'speedup': speedup, 'identical': identical}, indent=2) + '\n')
    return 0 if identical else 1


if __name__ == '__main__':
    sys.exit(main())
