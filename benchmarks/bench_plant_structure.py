#!/usr/bin/env python3
"""
Benchmark the structured plant (core/rigging.py): wall seconds per simulated second.

Two figures per plant, side by side in one run, with the ratio to the crane (2.1)
(``CranePlant``) of the same run: the closed loop of the paper scenario (``simulate``: the
adaptive law and its supervisor at 100 Hz included, plant substep
``simulation.plant_max_step`` = 2 ms), and the plant alone (``PlantSimulator.advance`` under
the same 100 Hz forces, no controller). The plants: (2.1); one link with a drive lag, a rate
limit and friction; a double pendulum (hook and rigging), the same with lag, friction and
gusts; a heavy rope of 19 lumped links (HoistingToolbox's count) with and without a hook; and
the heavy container crane of config/container_crane.yaml (20 Hz, its rope's fastest mode at
605 rad/s: 31 substeps a sample, some refined). The runs are interleaved (every plant once,
``--repeat`` times) and each figure is the best of its repeats, so that a load on the machine
weighs on every plant alike. The compiled path (numba, core/chain_kernel.py) is warmed up
first: loading it from numba's cache takes about 0.6 s in a new process, compiling it once
about 10 s.

Measured once on the 2-core development machine, the core compiled by mypyc (``make install``),
numpy 2.4, numba 0.68, best of 3 interleaved runs of 20 s; the machine was shared with three
other engineers' builds and tests (load average 22-26 on 2 cores: the absolute figures are about
2.4 x those of a quiet machine, where (2.1)'s closed loop took 0.0024 s; the ratios, measured
side by side, are what to compare):

    plant                                   links  substep  closed loop  ratio    plant  ratio
    (2.1)                                       1   2.000ms      0.0058    1.0   0.0005    1.0
    one link, lag, rate limit, friction         1   2.000ms      0.0242    4.2   0.0106   20.9
    double pendulum                             2   2.000ms      0.0223    3.8   0.0079   15.7
    double pendulum, lag, friction, gusts       2   2.000ms      0.0246    4.2   0.0106   21.0
    19-link rope                               19   2.000ms      0.0584   10.0   0.0344   68.0
    19-link rope and hook                      20   2.000ms      0.0541    9.3   0.0342   67.6
    container crane (20 Hz)                    20   1.613ms      0.0424      -   0.0396      -

The structured plant alone costs 80-110 us a 10 ms sample with one or two links (a third of it
Python around the kernel: tau_d at the 11 stage times, the drive's bookkeeping, numba's
dispatch of 22 arguments), 340 us with 20. Before the compiled path (numpy per RK4 stage,
20-30 us each for any n up to 20) the closed loop took 0.080 (double pendulum) to 0.19 s per
simulated second on a quiet machine; measured side by side on the loaded one without mypyc,
the compiled path is 13 x faster on one link with lag and friction (0.0165 against 0.216 s)
and 4.9 x on the 19-link rope (0.0345 against 0.169 s).

Usage: ``python benchmarks/bench_plant_structure.py [--duration S] [--repeat N]``
"""

import argparse
import math
from pathlib import Path
import sys
import time

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from crane_adaptive.core.config import (  # noqa: E402
    CraneConfig, load_config, parse_params_document, read_yaml)
from crane_adaptive.core.plant import PlantSimulator  # noqa: E402
from crane_adaptive.core.simulator import simulate  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
HOOK = {'hook_mass': 100.0, 'rigging_length': 2.0}
LAG_FRICTION = {'drive_time_constant': 0.1, 'drive_rate_limit': 2.0e4,
                'viscous_friction': 100.0, 'coulomb_friction': 200.0,
                'static_friction': 250.0}
REALISM = {**LAG_FRICTION, 'wind_gust_std': 200.0, 'wind_seed': 1}
ROPE = {'cable_mass': 50.0, 'cable_links': 19, 'cable_length': 5.0}
CASES = {
    '(2.1)': {},
    'one link, lag, rate limit, friction': LAG_FRICTION,
    'double pendulum': HOOK,
    'double pendulum, lag, friction, gusts': {**HOOK, **REALISM},
    '19-link rope': ROPE,
    '19-link rope and hook': {**ROPE, **HOOK},
}
CONTAINER_CRANE = 'container crane (20 Hz)'
CONTAINER_DURATION = 20.0  # s at most: the adaptive law loses this crane at 24.6 s


def container_crane() -> CraneConfig:
    """Return config/container_crane.yaml on top of config/crane.yaml."""
    parameters = load_config(ROOT / 'config' / 'crane.yaml').to_parameters()
    path = ROOT / 'config' / 'container_crane.yaml'
    parameters.update(parse_params_document(read_yaml(path), str(path)))
    return CraneConfig.from_parameters(parameters)


def closed_loop(config: CraneConfig, duration: float) -> float:
    """Return the wall time of ``simulate`` per simulated second."""
    return simulate(config, duration=duration).wall_time / duration


def plant_alone(config: CraneConfig, duration: float) -> float:
    """Return the wall time of the plant under a swinging force per simulated second."""
    rate = config.simulation.rate
    simulator = PlantSimulator(config, rate)
    steps = int(round(duration * rate))
    amplitude = 0.2 * config.safety.max_effort
    started = time.perf_counter()
    for step in range(steps):
        simulator.advance(amplitude * math.sin(0.5 * step / rate))
    return (time.perf_counter() - started) / duration


def main() -> None:
    """Print one line per plant: links, fastest mode, substep, the two figures and ratios."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--duration', type=float, default=20.0)
    parser.add_argument('--repeat', type=int, default=3, help='take the best of N runs')
    arguments = parser.parse_args()
    base = CraneConfig()
    configs = {name: base.with_parameters(plant=changes) for name, changes in CASES.items()}
    configs[CONTAINER_CRANE] = container_crane()
    for config in configs.values():  # warm up: numba's cache, the first calls
        closed_loop(config, 0.2)
    best: dict = {name: [math.inf, math.inf] for name in configs}
    for _ in range(arguments.repeat):
        for name, config in configs.items():
            duration = arguments.duration if name != CONTAINER_CRANE \
                else min(arguments.duration, CONTAINER_DURATION)
            figures = best[name]
            figures[0] = min(figures[0], closed_loop(config, duration))
            figures[1] = min(figures[1], plant_alone(config, duration))
    reference = best['(2.1)']
    print(f'{"plant":40s} {"links":>5s} {"omega_max":>10s} {"substep":>9s} '
          f'{"closed loop":>11s} {"ratio":>6s} {"plant":>8s} {"ratio":>6s}  [wall s per sim s]')
    for name, config in configs.items():
        plant = PlantSimulator(config, config.simulation.rate).plant
        chain = getattr(plant, 'chain', None)
        links = chain.links if chain is not None else 1
        fastest = getattr(plant, 'fastest_mode', math.nan)
        period = 1.0 / config.simulation.rate
        substep = period / plant.substeps(period) if chain is not None \
            else config.simulation.plant_max_step
        omega = f'{fastest:10.1f}' if math.isfinite(fastest) else f'{"-":>10s}'
        loop, alone = best[name]
        same_loop = config.simulation.rate == base.simulation.rate
        ratios = (f'{loop / reference[0]:6.1f}', f'{alone / reference[1]:6.1f}') if same_loop \
            else (f'{"-":>6s}', f'{"-":>6s}')
        print(f'{name:40s} {links:5d} {omega} {substep * 1e3:7.3f}ms {loop:11.4f} '
              f'{ratios[0]} {alone:8.4f} {ratios[1]}')


if __name__ == '__main__':
    main()
