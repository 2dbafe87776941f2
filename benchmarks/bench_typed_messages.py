#!/usr/bin/env python3
"""
Benchmark the nodes' serialized-CDR hot path against rclpy message objects, in the full loop.

The nodes publish and take serialized bytes (``crane_adaptive/nodes/messages.py``). That
fast path is kept only if the typed path (rclpy message objects, rclpy's own
serialization) costs more than a quarter of the lockstep loop. ``typed_nodes.patch`` turns the
plant, reference and controller into typed nodes (the rest unchanged); this script applies it
to a copy of the package (compiled core modules included), then runs the three-node lockstep
loop of each, interleaved, in processes of their own, and checks that both end with the same
theta_hat.

Measured on the 2-core machine (the other core busy), 6001 steps, 4 runs each, twice: bytes
median 8688 and 6985 steps/s, typed 4430 and 4091: the typed path costs 101-111 us of a
226-244 us step, 41-49 % of the typed loop, so the fast path stays.

Usage: ``python benchmarks/bench_typed_messages.py [--steps N] [--repeat N]``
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

ROOT = Path(__file__).resolve().parents[1]
PATCH = Path(__file__).with_name('typed_nodes.patch')
RUN_ONE = """
import json, sys
from pathlib import Path
from crane_adaptive.nodes.bringup import Bringup
import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter
steps = int(sys.argv[1])
context = Context()
rclpy.init(context=context)
bringup = Bringup(context=context, parameter_overrides=[
    Parameter('simulation.duration', value=(steps - 1) / 100.0)])
try:
    assert bringup.run(wall_timeout=600.0), 'the loop did not complete'
    result = {'rate': bringup.plant.steps_published / bringup.run_wall_time,
              'theta_hat': list(bringup.controller.loop.controller.theta_hat)}
finally:
    bringup.close()
    rclpy.try_shutdown(context=context)
print(json.dumps(result))
"""


def typed_copy(folder: Path) -> Path:
    """Copy the package into ``folder`` and apply typed_nodes.patch there."""
    shutil.copytree(ROOT / 'crane_adaptive', folder / 'crane_adaptive',
                    ignore=shutil.ignore_patterns('__pycache__'))
    for library in ROOT.glob('crane_adaptive_core__mypyc*.so'):
        shutil.copy2(library, folder)
    subprocess.run(['patch', '-s', '-p1', '-i', str(PATCH)], cwd=folder, check=True)
    return folder


def run_loop(package_root: Path, steps: int) -> dict:
    environment = dict(os.environ, PYTHONPATH=str(package_root))
    environment.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    environment.setdefault('ROS_DOMAIN_ID', '42')
    done = subprocess.run([sys.executable, '-c', RUN_ONE, str(steps)], env=environment,
                          cwd=package_root, check=True, capture_output=True, text=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--steps', type=int, default=6001)
    parser.add_argument('--repeat', type=int, default=4)
    arguments = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix='crane-typed-') as folder:
        typed = typed_copy(Path(folder))
        runs = {'bytes': [], 'typed': []}
        for _ in range(arguments.repeat):
            for name, root in (('bytes', ROOT), ('typed', typed)):
                runs[name].append(run_loop(root, arguments.steps))
    thetas = {tuple(run['theta_hat']) for kind in runs.values() for run in kind}
    assert len(thetas) == 1, f'the two paths disagree: {thetas}'
    rates = {name: [run['rate'] for run in kind] for name, kind in runs.items()}
    medians = {name: statistics.median(values) for name, values in rates.items()}
    cost = 1.0 / medians['typed'] - 1.0 / medians['bytes']
    for name, values in rates.items():
        print(f'{name:5}: median {medians[name]:6.0f} steps/s '
              f'(runs: {", ".join(f"{value:.0f}" for value in values)})')
    print(f'the typed path costs {1e6 * cost:.0f} us of a {1e6 / medians["typed"]:.0f} us '
          f'step: {100 * cost * medians["typed"]:.0f} % of the typed loop (fast path kept '
          f'above 25 %); theta_hat identical: {thetas.pop()}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
