#!/usr/bin/env python3
"""
Benchmark the structured plant (core/rigging.py): wall seconds per simulated second.

The closed loop of the paper scenario (``simulate``, adaptive law, 100 Hz, plant substep
``simulation.plant_max_step`` = 2 ms) on the crane (2.1) and on structured plants: a double
pendulum (hook and rigging), the same with drive lag, friction and gusts, and a heavy rope of
19 lumped links (HoistingToolbox's count) with and without a hook. Each figure is the best of
``--repeat`` runs of ``--duration`` simulated seconds.

Measured on the 2-core development machine (numpy 2.4, shared with other jobs, load about
2.5; best of 3 runs of 20 s): (2.1) 0.0024 s per simulated second (CranePlant, compiled);
double pendulum 0.080; double pendulum with lag, friction and gusts 0.14; 19-link rope 0.11;
19-link rope with a hook 0.10. The cost is that of numpy's per-call overhead (a dense Cholesky
solve of the (n + 1)-square mass matrix and a dozen array operations, about 20-30 us per RK4
stage for any n up to 20), so a heavy rope costs little more than a hook: a 2000 s run with a
19-link rope takes about 3.5 minutes.

Usage: ``python benchmarks/bench_plant_structure.py [--duration S] [--repeat N]``
"""

import argparse
import math
from pathlib import Path
import sys

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from crane_adaptive.core.config import CraneConfig  # noqa: E402
from crane_adaptive.core.plant import PlantSimulator  # noqa: E402
from crane_adaptive.core.rigging import STABILITY  # noqa: E402
from crane_adaptive.core.simulator import simulate  # noqa: E402

HOOK = {'hook_mass': 100.0, 'rigging_length': 2.0}
REALISM = {'drive_time_constant': 0.1, 'drive_rate_limit': 2.0e4, 'viscous_friction': 100.0,
           'coulomb_friction': 200.0, 'wind_gust_std': 200.0, 'wind_seed': 1}
ROPE = {'cable_mass': 50.0, 'cable_links': 19, 'cable_length': 5.0}
CASES = {
    '(2.1)': {},
    'double pendulum': HOOK,
    'double pendulum, lag, friction, gusts': {**HOOK, **REALISM},
    '19-link rope': ROPE,
    '19-link rope and hook': {**ROPE, **HOOK},
}


def seconds_per_simulated_second(config: CraneConfig, duration: float, repeat: int) -> float:
    """Return the best wall time of ``simulate`` over ``repeat`` runs, per simulated second."""
    return min(simulate(config, duration=duration).wall_time for _ in range(repeat)) / duration


def main() -> None:
    """Print one line per case: links, fastest mode, substep, wall s per simulated s."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--duration', type=float, default=20.0)
    parser.add_argument('--repeat', type=int, default=3, help='take the best of N runs')
    arguments = parser.parse_args()
    base = CraneConfig()
    print(f'{"plant":40s} {"links":>5s} {"omega_max":>10s} {"substep":>9s} {"s/sim s":>8s}')
    for name, changes in CASES.items():
        config = base.with_parameters(plant=changes)
        plant = PlantSimulator(config, config.simulation.rate).plant
        chain = getattr(plant, 'chain', None)
        links = chain.links if chain is not None else 1
        fastest = getattr(plant, 'fastest_mode', math.nan)
        substep = config.simulation.plant_max_step
        if fastest > 0.0:
            substep = min(substep, STABILITY / fastest)
        cost = seconds_per_simulated_second(config, arguments.duration, arguments.repeat)
        omega = f'{fastest:10.1f}' if math.isfinite(fastest) else f'{"-":>10s}'
        print(f'{name:40s} {links:5d} {omega} {substep * 1e3:7.3f}ms {cost:8.4f}')


if __name__ == '__main__':
    main()
