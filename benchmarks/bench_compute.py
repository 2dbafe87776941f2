"""
Compute cost of the controllers and the real-time factor of the library simulator.

    python benchmarks/bench_compute.py [--seconds S] [--repeat N] [--json PATH]

1. ``controller.update`` per call [us], median and p99, for every controller kind, timed
   inside the paper's closed loop at 1 kHz; the repetitions are interleaved across the kinds
   so that the machine's load affects all alike. The ratio to ``lqr`` (the cheapest law) is
   taken within each repetition.
2. The real-time factor (simulated s per wall s) of ``simulate`` on the paper scenario at
   100 Hz and 1 kHz, the supervised loop included.
"""

import argparse
import json
import os
from pathlib import Path
import statistics
import sys
import time

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from crane_adaptive.core import compiled_modules  # noqa: E402
from crane_adaptive.core.config import CraneConfig  # noqa: E402
from crane_adaptive.core.controllers import CONTROLLER_KINDS, make_controller  # noqa: E402
from crane_adaptive.core.plant import PlantSimulator  # noqa: E402
from crane_adaptive.core.reference import SetpointGenerator  # noqa: E402
from crane_adaptive.core.simulator import simulate  # noqa: E402

FLOOR = 'lqr'


def update_costs(config: CraneConfig, kind: str, seconds: float, rate: float) -> dict:
    """Per-call cost [us] of ``controller.update`` of ``kind`` inside the closed loop."""
    dt = 1.0 / rate
    controller = make_controller(kind, config)
    plant = PlantSimulator(config, rate)
    setpoint = SetpointGenerator(config.reference)
    clock = time.perf_counter_ns
    costs = []
    x, x1d = plant.state, setpoint.value
    for _ in range(int(seconds * rate)):
        started = clock()
        output = controller.update(x, x1d, dt)
        costs.append(clock() - started)
        x = plant.advance(output.force)
        x1d = setpoint.advance(dt)
    first = costs.pop(0)  # may discretise the reference model (a matrix exponential)
    costs.sort()
    return {'median_us': costs[len(costs) // 2] / 1e3,
            'p99_us': costs[int(0.99 * len(costs))] / 1e3,
            'max_us': costs[-1] / 1e3, 'first_call_us': first / 1e3, 'calls': len(costs) + 1}


def real_time_factor(config: CraneConfig, rate: float, duration: float) -> float:
    """Return simulated seconds per wall second of ``simulate`` (paper scenario, adaptive)."""
    return duration / simulate(config, duration=duration, rate=rate).wall_time


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--seconds', type=float, default=20.0,
                        help='simulated seconds per timing run (at 1 kHz)')
    parser.add_argument('--repeat', type=int, default=5)
    parser.add_argument('--json', type=Path, default=None)
    arguments = parser.parse_args(argv)
    config = CraneConfig()
    runs = {kind: [] for kind in CONTROLLER_KINDS}
    for _ in range(arguments.repeat):
        for kind in CONTROLLER_KINDS:
            runs[kind].append(update_costs(config, kind, arguments.seconds, 1000.0))
    ratios = {kind: [run['median_us'] / floor['median_us']
                     for run, floor in zip(runs[kind], runs[FLOOR])] for kind in CONTROLLER_KINDS}
    controllers = {}
    for kind in CONTROLLER_KINDS:
        controllers[kind] = {
            'median_us': statistics.median(run['median_us'] for run in runs[kind]),
            'p99_us': statistics.median(run['p99_us'] for run in runs[kind]),
            'median_us_range': [min(run['median_us'] for run in runs[kind]),
                                max(run['median_us'] for run in runs[kind])],
            'ratio_to_floor': statistics.median(ratios[kind]),
            'ratio_range': [min(ratios[kind]), max(ratios[kind])],
        }
    factors = {}
    for rate, duration in ((100.0, 200.0), (1000.0, 200.0)):
        values = [real_time_factor(config, rate, duration) for _ in range(3)]
        factors[f'{rate:g}'] = {'median': statistics.median(values), 'min': min(values),
                                'max': max(values), 'duration': duration}
    report = {'compiled': compiled_modules(), 'floor': FLOOR, 'load': os.getloadavg(),
              'repeat': arguments.repeat, 'controllers': controllers,
              'real_time_factor': factors}
    print(f'compiled core modules: {", ".join(report["compiled"]) or "none"}; '
          f'load {report["load"][0]:.2f}')
    for kind, figures in controllers.items():
        print(f'{kind:9s} update median {figures["median_us"]:6.2f} us, p99 '
              f'{figures["p99_us"]:6.2f} us, {figures["ratio_to_floor"]:.2f} x {FLOOR} '
              f'({figures["ratio_range"][0]:.2f}-{figures["ratio_range"][1]:.2f})')
    for rate, figures in factors.items():
        print(f'simulate at {rate} Hz: {figures["median"]:.0f} x real time '
              f'({figures["min"]:.0f}-{figures["max"]:.0f})')
    if arguments.json is not None:
        arguments.json.write_text(json.dumps(report, indent=1) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
