"""
Write the measured blocks of docs/benchmarks.md and README.md from the benchmark results.

    python benchmarks/report.py [--results docs/benchmarks]

Reads ``compare.json`` (benchmarks/compare.py), ``compute.json`` (bench_compute.py),
``ros_loop.json`` (bench_ros_loop.py) and ``wall_clock.json`` (bench_wall_clock.py) from
``--results``; a missing file leaves its block saying so.
"""

import argparse
import json
from pathlib import Path
import sys

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from crane_adaptive.core.scenarios import scenario  # noqa: E402
from mdblocks import replace_block, table  # noqa: E402

WITHIN = 0.10  # the adaptive law's settled hold error within 10 % of the oracle's
REJECTION_SCENARIO = 'paper'


def load(folder: Path, name: str):
    path = folder / name
    return json.loads(path.read_text()) if path.exists() else None


def number(value, digits: int = 3, scale: float = 1.0) -> str:
    return '–' if value is None else f'{value * scale:.{digits}f}'


def runs_by_key(compare: dict) -> dict:
    return {(run['scenario'], run['controller']): run for run in compare['runs']}


def ordered(compare: dict, field: str) -> list:
    seen = []
    for run in compare['runs']:
        if run[field] not in seen:
            seen.append(run[field])
    return seen


def settled(run) -> float | None:
    return run['metrics']['settled_hold_error'] if run and run.get('metrics') else None


def summary_table(compare: dict) -> str:
    """Scenarios x controllers: the settled hold error, and adaptive / oracle."""
    runs = runs_by_key(compare)
    kinds = ordered(compare, 'controller')
    rows = []
    for name in ordered(compare, 'scenario'):
        cells = [f'`{name}`']
        for kind in kinds:
            run = runs.get((name, kind))
            cells.append('diverged' if run and run.get('diverged') else number(settled(run)))
        adaptive = settled(runs.get((name, 'adaptive')))
        oracle = settled(runs.get((name, 'oracle')))
        cells.append(number(adaptive / oracle, 2) if adaptive and oracle else '–')
        rows.append(cells)
    return table(['scenario', *[f'{kind} [m]' for kind in kinds], 'adaptive / oracle'], rows)


def scenario_tables(compare: dict) -> str:
    runs = runs_by_key(compare)
    header = ['controller', '‖x1−x1d‖₂ [m·s^½]', 'hold max [m]', 'settled hold [m]',
              'max swing [°]', 'residual swing [°]', 'settling median / max [s] (settled)',
              '‖τ‖₂ [kN·s^½]', '‖τ‖∞ [kN]', '\\|θ̂−θ\\|/θ [M, m]']
    blocks = []
    for name in ordered(compare, 'scenario'):
        rows = []
        for kind in ordered(compare, 'controller'):
            run = runs.get((name, kind))
            if run is None:
                continue
            if run.get('diverged'):
                rows.append([kind, f"diverged: {run['diverged']}"] + [''] * (len(header) - 2))
                continue
            m = run['metrics']
            theta = [abs(value) for value in m['theta_final_relative_error']] \
                if kind == 'adaptive' else None
            rows.append([
                kind, number(m['trolley_error_l2'], 1), number(m['hold_error'], 2),
                number(m['settled_hold_error'], 4), number(m['max_swing_deg'], 2),
                number(m['residual_swing_deg'], 3),
                f"{number(m['settling_time_median'], 1)} / {number(m['settling_time_max'], 1)}"
                f" ({m['steps_settled']}/{m['steps']})",
                number(m['force_l2'], 1, 1e-3), number(m['max_force'], 2, 1e-3),
                f'{100 * theta[0]:.2f} %, {100 * theta[1]:.2f} %' if theta else ''])
        blocks.append(f'### `{name}`: {scenario(name).title}\n\n{table(header, rows)}')
    return '\n\n'.join(blocks)


def findings(compare: dict) -> str:
    """Check the expected outcome against the numbers; return Markdown bullets."""
    runs = runs_by_key(compare)
    names = ordered(compare, 'scenario')
    lines = []
    ratios = {name: settled(runs.get((name, 'adaptive'))) / settled(runs.get((name, 'oracle')))
              for name in names
              if settled(runs.get((name, 'adaptive'))) and settled(runs.get((name, 'oracle')))}
    within = [name for name, ratio in ratios.items() if ratio <= 1.0 + WITHIN]
    outside = [f'`{name}` ({ratio:.2f})' for name, ratio in ratios.items()
               if ratio > 1.0 + WITHIN]
    if ratios:
        low, high = min(ratios.values()), max(ratios.values())
        lines.append(f'* **Adaptive against oracle** (settled hold error, last 20 % of '
                     f'{compare["duration"]:g} s): within {100 * WITHIN:.0f} % in {len(within)}'
                     f' of {len(ratios)} scenarios; the ratio adaptive / oracle is {low:.2f} to'
                     f' {high:.2f}.' + (f' Outside: {", ".join(outside)}.' if outside else ''))
    reference = settled(runs.get((REJECTION_SCENARIO, 'adaptive')))
    for rival in ('frozen', 'lqr', 'energy', 'zv', 'zvd', 'smc'):
        other = runs.get((REJECTION_SCENARIO, rival))
        if reference and settled(other):
            verdict = 'beats' if reference < settled(other) else 'does not beat'
            lines.append(f'* **Disturbance rejection, adaptive against {rival}** '
                         f'(`{REJECTION_SCENARIO}`): the adaptive law {verdict} it, '
                         f'{reference:.4f} m against {settled(other):.4f} m '
                         f'({settled(other) / reference:.1f} x).')
    for name in names:
        best = min((kind for kind in ordered(compare, 'controller')
                    if settled(runs.get((name, kind))) is not None),
                   key=lambda kind: settled(runs[(name, kind)]))
        if best not in ('adaptive', 'oracle'):
            lines.append(f'* **Not everywhere best**: on `{name}` `{best}` has the smallest '
                         f'settled hold error, {settled(runs[(name, best)]):.4f} m against '
                         f"the adaptive law's {number(settled(runs.get((name, 'adaptive'))), 4)}"
                         f' m.')
    for run in compare['runs']:
        if run.get('diverged'):
            lines.append(f"* **Diverged**: `{run['controller']}` on `{run['scenario']}`: "
                         f"{run['diverged']}.")
    return '\n'.join(lines)


def compute_block(compute, ros_loop, wall_clock) -> str:
    parts = []
    if compute:
        rows = [[kind, number(f['median_us'], 2), number(f['p99_us'], 2),
                 f"{f['ratio_to_floor']:.2f} "
                 f"({f['ratio_range'][0]:.2f}–{f['ratio_range'][1]:.2f})"]
                for kind, f in compute['controllers'].items()]
        parts.append('Controller update, inside the closed loop at 1 kHz (bench_compute.py, '
                     f"{compute['repeat']} interleaved repetitions, medians; compiled: "
                     f"{', '.join(compute['compiled']) or 'none'}; load "
                     f"{compute['load'][0]:.2f}):\n\n"
                     + table(['controller', 'median [µs]', 'p99 [µs]',
                              f"× {compute['floor']} (run by run)"], rows))
        factors = compute['real_time_factor']
        parts.append('Library simulator, paper scenario with the adaptive law and the '
                     'supervised loop: '
                     + '; '.join(f"{rate} Hz: {f['median']:.0f} × real time "
                                 f"({f['min']:.0f}–{f['max']:.0f})"
                                 for rate, f in factors.items()) + '.')
    else:
        parts.append('Controller update cost: not measured (run `make bench`).')
    if ros_loop:
        medians = ros_loop['medians']
        pairs = ros_loop['pair_ratios']
        parts.append(table(['what', 'rate', 'ratio'], [
            ['bare rclpy echo floor', f"{medians['floor']:.0f} round trips/s", ''],
            ['three-node lockstep loop', f"{medians['loop']:.0f} steps/s",
             f"{100 * ros_loop['ratio']:.0f} % of the floor "
             f'({100 * min(pairs):.0f}–{100 * max(pairs):.0f} % run by run)'],
            ['with MCAP recording', f"{medians['loop_recording']:.0f} steps/s", '']]))
    else:
        parts.append('ROS lockstep loop: not measured.')
    if wall_clock:
        rows = [[f"{r['requested_hz']:g}", number(r['achieved_hz'], 1),
                 number(r.get('answered_fraction'), 4),
                 number(r.get('jitter_p50_us'), 0), number(r.get('jitter_p99_us'), 0),
                 number(r.get('plant_hz'), 1), number(r.get('plant_jitter_p99_us'), 0),
                 number(r.get('latency_p50_us'), 0), number(r.get('latency_p99_us'), 0)]
                for r in wall_clock['rates']]
        parts.append('Controller node on the wall clock (bench_wall_clock.py; '
                     f"{wall_clock.get('layout', '')}):\n\n"
                     + table(['requested [Hz]', 'commands [Hz]', 'answered',
                              'jitter p50 [µs]', 'jitter p99 [µs]', 'plant [Hz]',
                              'plant jitter p99 [µs]', 'latency p50 [µs]',
                              'latency p99 [µs]'], rows))
    else:
        parts.append('Wall-clock rates: not measured.')
    return '\n\n'.join(parts)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--results', type=Path, default=ROOT / 'docs' / 'benchmarks')
    parser.add_argument('--document', type=Path, default=ROOT / 'docs' / 'benchmarks.md')
    parser.add_argument('--readme', type=Path, default=ROOT / 'README.md')
    arguments = parser.parse_args(argv)
    compare = load(arguments.results, 'compare.json')
    if compare is None:
        raise SystemExit(f'{arguments.results}/compare.json is missing: run benchmarks/compare.py')
    summary = summary_table(compare)
    replace_block(arguments.document, 'benchmarks-summary', summary)
    replace_block(arguments.document, 'benchmarks-findings', findings(compare))
    replace_block(arguments.document, 'benchmarks-scenarios', scenario_tables(compare))
    replace_block(arguments.document, 'benchmarks-compute', compute_block(
        load(arguments.results, 'compute.json'), load(arguments.results, 'ros_loop.json'),
        load(arguments.results, 'wall_clock.json')))
    replace_block(arguments.readme, 'benchmarks-summary', summary)
    print(f'wrote {arguments.document} and the summary in {arguments.readme}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
