"""
Run every controller through the same scenarios and measure the crane-benchmark figures.

    python benchmarks/compare.py [--duration S] [--jobs N] [--out docs/benchmarks]

Every run is the library simulator with the same supervised loop the controller node runs;
only ``controller_kind`` changes. Writes ``compare.json`` (the figures of every run) and the
plots into ``--out``; ``benchmarks/report.py`` turns them into docs/benchmarks.md.
"""

import argparse
from concurrent.futures import ProcessPoolExecutor
import json
import multiprocessing
import os
from pathlib import Path
import sys
import time

os.environ.setdefault('MPLBACKEND', 'Agg')
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from crane_adaptive.core import compiled_modules  # noqa: E402
from crane_adaptive.core.controllers import CONTROLLER_KINDS  # noqa: E402
from crane_adaptive.core.metrics import benchmark_metrics  # noqa: E402
from crane_adaptive.core.plant import SimulationDiverged  # noqa: E402
from crane_adaptive.core.scenarios import scenario  # noqa: E402
from crane_adaptive.core.simulator import simulate  # noqa: E402
import numpy as np  # noqa: E402

SCENARIOS = ('paper', 'no_disturbance', 'heavy_payload', 'noise', 'sampling_50ms',
             'delay_100ms', 'saturation_3kN_known', 'payload_step')
TRACE_SCENARIO = 'paper'
TRACE_SECONDS = 80.0  # the last two square-wave cycles
THETA_EVERY = 1.0  # s between the stored theta_hat samples


def run(name: str, kind: str, duration: float) -> dict:
    """Simulate ``kind`` on scenario ``name``; return its figures and a few traces."""
    config = scenario(name).config()
    started = time.perf_counter()
    record = {'scenario': name, 'controller': kind, 'duration': duration,
              'rate': config.simulation.rate}
    try:
        result = simulate(config, duration=duration, controller_kind=kind)
    except SimulationDiverged as error:
        record.update(wall_time=time.perf_counter() - started, diverged=str(error),
                      metrics=None)
        return record
    record.update(wall_time=time.perf_counter() - started, metrics=benchmark_metrics(result))
    t = result['t']
    if name == TRACE_SCENARIO:
        last = t >= t[-1] - TRACE_SECONDS
        record['trace'] = {'t': t[last].tolist(),
                           'error': (result['q1'] - result['x1d'])[last].tolist(),
                           'swing_deg': np.degrees(result['q2'][last]).tolist(),
                           'force': result['force'][last].tolist()}
    if kind == 'adaptive':
        step = max(1, int(round(THETA_EVERY * config.simulation.rate)))
        record['theta_hat'] = {'t': t[::step].tolist(),
                               'M_hat': result['M_hat'][::step].tolist(),
                               'm_hat': result['m_hat'][::step].tolist()}
    return record


def plot(records: list, out: Path) -> list:
    """Draw the comparison figures into ``out``; return their file names."""
    import matplotlib.pyplot as plt

    kinds = [kind for kind in CONTROLLER_KINDS if any(r['controller'] == kind for r in records)]
    names = [name for name in SCENARIOS if any(r['scenario'] == name for r in records)]
    by_key = {(r['scenario'], r['controller']): r for r in records}
    files = []

    figure, axis = plt.subplots(figsize=(11, 4.5))
    width = 0.8 / len(kinds)
    for index, kind in enumerate(kinds):
        values = [by_key[(name, kind)]['metrics']['settled_hold_error']
                  if by_key.get((name, kind), {}).get('metrics') else np.nan for name in names]
        axis.bar(np.arange(len(names)) + (index - (len(kinds) - 1) / 2) * width, values,
                 width, label=kind)
    axis.set_yscale('log')
    axis.set_xticks(np.arange(len(names)), names, rotation=20, ha='right')
    axis.set_ylabel('settled hold error, last 20 % [m]')
    axis.set_title('max |x1 - x1d| in the hold phases after convergence')
    axis.grid(axis='y', which='both', alpha=0.3)
    axis.legend(ncol=len(kinds))
    figure.tight_layout()
    files.append('settled_hold_error.png')
    figure.savefig(out / files[-1], dpi=110)
    plt.close(figure)

    traced = [by_key[(TRACE_SCENARIO, kind)] for kind in kinds
              if 'trace' in by_key.get((TRACE_SCENARIO, kind), {})]
    if traced:
        figure, axes = plt.subplots(3, 1, figsize=(11, 8), sharex=True)
        for record in traced:
            trace = record['trace']
            axes[0].plot(trace['t'], trace['error'], label=record['controller'], lw=1)
            axes[1].plot(trace['t'], trace['swing_deg'], lw=1)
            axes[2].plot(trace['t'], trace['force'], lw=1)
        axes[0].set_ylabel('x1 - x1d [m]')
        axes[0].set_ylim(-0.3, 0.3)
        axes[1].set_ylabel('x3 [deg]')
        axes[2].set_ylabel('tau [N]')
        axes[2].set_xlabel('t [s]')
        axes[0].set_title(f'{TRACE_SCENARIO} scenario, the last {TRACE_SECONDS:g} s '
                          f'(error axis clipped at 0.3 m)')
        axes[0].legend(ncol=len(traced))
        for axis in axes:
            axis.grid(alpha=0.3)
        figure.tight_layout()
        files.append('paper_last_cycles.png')
        figure.savefig(out / files[-1], dpi=110)
        plt.close(figure)

    adaptive = [r for r in records if r['controller'] == 'adaptive' and 'theta_hat' in r]
    if adaptive:
        figure, axes = plt.subplots(1, 2, figsize=(11, 4))
        for record in adaptive:
            config = scenario(record['scenario']).config()
            mass, payload = config.crane.theta
            theta = record['theta_hat']
            axes[0].plot(theta['t'], np.array(theta['M_hat']) / mass, label=record['scenario'])
            axes[1].plot(theta['t'], np.array(theta['m_hat']) / payload)
        axes[0].set_ylabel('M_hat / M')
        axes[1].set_ylabel('m_hat / m (before any payload step)')
        for axis in axes:
            axis.axhline(1.0, color='k', lw=0.8)
            axis.set_xlabel('t [s]')
            axis.grid(alpha=0.3)
        axes[0].legend(fontsize=8)
        figure.suptitle('adaptive: theta_hat over theta, every scenario')
        figure.tight_layout()
        files.append('theta_hat.png')
        figure.savefig(out / files[-1], dpi=110)
        plt.close(figure)
    return files


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--duration', type=float, default=2000.0,
                        help='simulated seconds per run (the adaptive law converges slowly)')
    parser.add_argument('--jobs', type=int, default=os.cpu_count() or 1)
    parser.add_argument('--scenarios', nargs='+', default=list(SCENARIOS), choices=SCENARIOS)
    parser.add_argument('--controllers', nargs='+', default=list(CONTROLLER_KINDS),
                        choices=CONTROLLER_KINDS)
    parser.add_argument('--out', type=Path, default=Path('docs/benchmarks'))
    arguments = parser.parse_args(argv)
    arguments.out.mkdir(parents=True, exist_ok=True)
    cases = [(name, kind) for name in arguments.scenarios for kind in arguments.controllers]
    started = time.perf_counter()
    # forkserver: a fork of a process that has run DDS threads (the test suite) can die
    with ProcessPoolExecutor(max_workers=arguments.jobs,
                             mp_context=multiprocessing.get_context('forkserver')) as pool:
        futures = [pool.submit(run, name, kind, arguments.duration) for name, kind in cases]
        records = []
        for future in futures:
            record = future.result()
            records.append(record)
            metrics = record['metrics']
            outcome = record.get('diverged') or (
                f"settled hold error {metrics['settled_hold_error']:.4f} m, swing "
                f"{metrics['max_swing_deg']:.2f} deg")
            print(f"{record['scenario']:22s} {record['controller']:9s} {outcome}, "
                  f"{record['wall_time']:.1f} s", file=sys.stderr)
    files = plot(records, arguments.out)
    summary = {'duration': arguments.duration, 'compiled': compiled_modules(),
               'wall_time': time.perf_counter() - started, 'plots': files,
               'runs': [{key: value for key, value in record.items()
                         if key not in ('trace', 'theta_hat')} for record in records]}
    (arguments.out / 'compare.json').write_text(json.dumps(summary, indent=1) + '\n')
    print(f'wrote {arguments.out / "compare.json"} and {", ".join(files)}', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
