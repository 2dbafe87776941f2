"""
Where the estimator's drift comes from: the residual W against the excitation Delta over time.

    python benchmarks/drift.py [--config FILE] [--duration S] [--window S]
                               [--seed N --crane I ...]

For each crane (the drifting crane, 64 deg with the paper's estimator, and cranes of a family
seed), the closed loop runs
with the estimator of ``--config`` (default: the paper's); per time window the table gives the
excitation Delta of (3.29), the residual Wcal = Ycal - Delta theta (known here, theta being
the plant's), the ratio |Wcal| / |Delta theta| that tells which of the two the regression
follows, the implied parameter theta* = Ycal / Delta towards which (3.32) pulls theta_hat,
theta_hat itself, and the largest swing (docs/derivation.md, "The drift").
"""

import argparse
import sys

from crane_adaptive.core.config import CraneConfig, load_config
from crane_adaptive.core.scenarios import scenario
from crane_adaptive.core.simulator import simulate
from crane_adaptive.study.family import DEFAULT_FAMILY, family_member
import numpy as np


def drift_rows(config: CraneConfig, duration: float, window: float) -> list:
    """Return one row per ``window`` s: Delta, W, theta*, theta_hat and swing figures."""
    result = simulate(config, duration=duration)
    t, delta = result['t'], result['delta']
    mixed = np.stack([result['ycal1'], result['ycal2']], axis=1)
    theta = np.array(config.crane.theta)
    residual = mixed - delta[:, None] * theta
    with np.errstate(divide='ignore', invalid='ignore'):
        ratio = np.linalg.norm(residual, axis=1) / (np.abs(delta) * np.linalg.norm(theta))
        implied = mixed / delta[:, None]
    rows = []
    for start in np.arange(0.0, duration, window):
        inside = (t >= start) & (t < start + window)
        if not inside.any():
            continue
        last = np.flatnonzero(inside)[-1]
        rows.append({
            'from': float(start), 'to': float(start + window),
            'delta': float(np.median(delta[inside])),
            'w_over_delta_theta': float(np.nanmax(ratio[inside])),
            'implied': np.nanmedian(implied[inside], axis=0),
            'theta_hat': result.theta_hat[last],
            'max_swing_deg': float(np.degrees(np.abs(result['q2'][inside]).max())),
        })
    return rows


def table(rows: list) -> str:
    """Return the rows as a Markdown table."""
    lines = ['| t [s] | Delta | max \\|W\\| / \\|Delta theta\\| | theta* = Ycal/Delta [kg] | '
             'theta_hat at the end [kg] | max \\|x3\\| [deg] |', '|---|---|---|---|---|---|']
    for row in rows:
        implied, estimate = row['implied'], row['theta_hat']
        lines.append(f'| {row["from"]:.0f}-{row["to"]:.0f} | {row["delta"]:.2e} | '
                     f'{row["w_over_delta_theta"]:.2f} | [{implied[0]:.0f}, {implied[1]:.0f}] '
                     f'| [{estimate[0]:.0f}, {estimate[1]:.0f}] | {row["max_swing_deg"]:.1f} |')
    return '\n'.join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--config', help='params file of the settings (default: the paper)')
    parser.add_argument('--duration', type=float, default=150.0)
    parser.add_argument('--window', type=float, default=10.0, help='table row width [s]')
    parser.add_argument('--seed', type=int, help='family seed of the --crane cranes')
    parser.add_argument('--crane', type=int, action='append', default=[],
                        help='crane index in the family seed (repeatable)')
    arguments = parser.parse_args(argv)
    base = load_config(arguments.config)
    cranes = [('the drifting crane', scenario('drifting_crane').config(base))]
    for index in arguments.crane:
        member = family_member(DEFAULT_FAMILY, base, arguments.seed, index)
        if member.config is None:
            raise SystemExit(f'crane {index} of seed {arguments.seed}: {member.rejection}')
        cranes.append((f'crane {index} of family seed {arguments.seed}', member.config))
    for name, config in cranes:
        crane = config.crane
        print(f'### {name}: M {crane.trolley_mass:.0f} kg, m {crane.payload_mass:.0f} kg, '
              f'l {crane.cable_length:.2f} m, theta_hat(t0) '
              f'{[round(value) for value in config.controller.initial_estimate]}\n')
        print(table(drift_rows(config, arguments.duration, arguments.window)) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
