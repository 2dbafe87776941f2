"""
Figures of merit of a closed-loop run, computed from the simulator's per-sample log.

Besides the paper's quantities (theta_hat, the swing angle) this reports the crane benchmark
measures of Mojallizadeh et al. (2023): trolley error norms, maximum and residual swing,
||F||_2 and ||F||_inf.

A *hold phase* is a stretch where x_1d sits on the square-wave level r (after its ramp). The
*hold-phase trolley error* of a cycle is max |x1 - x1_ref| there, x1_ref being the trolley
position of the reference model (3.18): the motion the controller is designed to reproduce
(xi_tilde -> 0). The distance to the set-point, |x1 - x1_d|, also contains the reference
model's own lag behind the ramp, which is by design and the same every cycle; its value at
the end of each hold phase is reported as the *residual set-point error*. The *residual swing*
is max |x3| over the last quarter of a hold phase, once the reference model has settled.
"""

import math

import numpy as np

from .modes import COMMANDS, LAW

HOLD_TOLERANCE = 1e-6  # |x1d - r| below this (relative to the amplitude) counts as holding


def _on_level(result) -> np.ndarray:
    """Select the samples where x_1d sits on the square-wave level r (within HOLD_TOLERANCE)."""
    tolerance = HOLD_TOLERANCE * max(abs(result.config.reference.amplitude), 1.0)
    return np.abs(result['x1d'] - result['square_wave']) <= tolerance


def last_residual_swing(cycles: list):
    """Return the larger residual swing of the last cycle with both hold phases, else None."""
    residual = [max(row['positive']['residual_swing_deg'], row['negative']['residual_swing_deg'])
                for row in cycles if row['positive'] and row['negative']]
    return residual[-1] if residual else None


def true_theta_series(result) -> np.ndarray:
    """Return the plant's [M, m] at every sample of ``result`` (after a payload change, new m)."""
    return true_theta_at(result['t'], result.config)


def true_theta_at(t: np.ndarray, config) -> np.ndarray:
    """
    Return the plant's [M, m] at the sample times ``t`` (``faults.payload_steps`` applied).

    m at a sample is the one the plant integrates over the period that follows it: a change
    at time s is in from the first sample at or after s (PlantSimulator), the factors
    multiplying in turn, exactly as the plant does.
    """
    times = np.asarray(t, dtype=float)
    theta = np.tile(np.array(config.crane.theta, dtype=float), (times.size, 1))
    period = float(times[1] - times[0]) if times.size > 1 else 0.0
    payload = np.full(times.size, float(config.crane.payload_mass))
    for time, factor in config.faults.payload_steps:
        stepped = times >= time - 1e-9 * period
        payload[stepped] = payload[stepped] * factor
    theta[:, 1] = payload
    return theta


def final_true_theta(result) -> np.ndarray:
    """Return the plant's [M, m] at the end of the run (after a payload step, if one came)."""
    return true_theta_at(result['t'][-1:], result.config)[0]


def hold_phase_cycles(result, swing=None) -> list:
    """
    Per square-wave cycle and polarity: the hold-phase errors (see the module docstring).

    ``swing`` is the swing angle per sample [rad] (default: x3, the rope at the trolley; the
    payload's, ``result.payload_swing``, where the plant has a hook or a heavy cable).
    """
    t = result['t']
    level = result['square_wave']
    period = result.config.reference.period
    holding = _on_level(result) & (level != 0.0)
    cycle = np.floor((t - t[0]) / period + 1e-9).astype(int)
    tracking_error = np.abs(result['q1'] - result['x1_ref'])
    setpoint_error = np.abs(result['q1'] - result['x1d'])
    swing = np.abs(result['q2'] if swing is None else swing)
    cycles = []
    for index in range(int(cycle[-1]) + 1):
        row = {'cycle': index + 1, 'start_time': float(t[0] + index * period)}
        for name, sign in (('positive', 1.0), ('negative', -1.0)):
            selected = np.flatnonzero(holding & (cycle == index) & (np.sign(level) == sign))
            if selected.size == 0:
                row[name] = None
                continue
            settled = selected[3 * selected.size // 4:]
            row[name] = {
                'max_trolley_error': float(tracking_error[selected].max()),
                'residual_setpoint_error': float(setpoint_error[selected[-1]]),
                'max_swing_deg': float(np.degrees(swing[selected].max())),
                'residual_swing_deg': float(np.degrees(swing[settled].max())),
                'hold_start': float(t[selected[0]]),
                'hold_end': float(t[selected[-1]]),
            }
        if row['positive'] or row['negative']:
            cycles.append(row)
    return cycles


def run_metrics(result) -> dict:
    """
    Compute the crane-benchmark measures every report shares, under the one set of names.

    The payload's max swing and the residual swing of the last cycle (deg;
    ``result.payload_swing``, as ``crane-adaptive margins`` takes it) and beside them the
    rope's max angle at the trolley (x3 = q2, what the sensor measures: the same on the crane
    (2.1), apart with a hook, rigging or a heavy cable), max |tau| and ||tau||_2, and the
    trolley error norm ||x1 - x1d||_2. :func:`summarize` (summary.json) and
    :func:`benchmark_metrics` (docs/benchmarks.md) both start from it; ``crane-adaptive
    evaluate`` rows use the same names.
    """
    t = result['t']
    dt = float(t[1] - t[0]) if t.size > 1 else 0.0
    force = result['force']
    error = result['q1'] - result['x1d']
    swing = result.payload_swing
    return {
        'max_swing_deg': float(np.degrees(np.abs(swing).max())),
        'max_rope_swing_deg': float(np.degrees(np.abs(result['q2']).max())),
        'residual_swing_deg': last_residual_swing(hold_phase_cycles(result, swing)),
        'max_force': float(np.abs(force).max()),
        'force_l2': float(math.sqrt(np.sum(force * force) * dt)),
        'trolley_error_l2': float(math.sqrt(np.sum(error * error) * dt)),
    }


def theta_final_relative_error(result) -> np.ndarray:
    """(theta_hat - theta) / theta at the end of the run, against the plant's final [M, m]."""
    theta = final_true_theta(result)
    return (result.theta_hat[-1] - theta) / theta


def safety_record(result) -> list | None:
    """
    Return what the safety layer did: each change of the loop's mode after the start.

    Each as {'time' [s], 'mode', 'reason'} (``result.mode_changes``); the start (idle to
    running at t0) is left out, so a run the layer never touched has none. None if the mode
    was not recorded (a run rebuilt from a recording).
    """
    mode = result['mode']
    if mode.size == 0 or math.isnan(float(mode[0])):
        return None
    changes = result.mode_changes
    start = 1 if changes and COMMANDS[changes[0].mode] == LAW and \
        changes[0].time == float(result['t'][0]) else 0
    return [{'time': change.time, 'mode': change.mode, 'reason': change.reason}
            for change in changes[start:]]


def summarize(result) -> dict:
    """
    summary.json content: final theta_hat and errors, swing, hold-phase errors, force.

    The swing is the payload's (:func:`run_metrics`), the rope's at the trolley beside it;
    ``safety`` is what the safety layer did (:func:`safety_record`).
    """
    theta = final_true_theta(result)
    final = result.theta_hat[-1]
    relative = theta_final_relative_error(result)
    t = result['t']
    dt = float(t[1] - t[0]) if t.size > 1 else 0.0
    return {
        'duration': float(t[-1] - t[0]),
        'rate': 1.0 / dt if dt else None,
        'theta_true': {'M': float(theta[0]), 'm': float(theta[1])},
        'theta_hat_final': {'M_hat': float(final[0]), 'm_hat': float(final[1])},
        'theta_final_relative_error': {'M': float(relative[0]), 'm': float(relative[1])},
        'max_swing_rad': float(np.abs(result.payload_swing).max()),
        **run_metrics(result),
        'reference_error_l2': float(math.sqrt(np.sum((result['q1'] - result['x1_ref']) ** 2)
                                              * dt)),
        'hold_phase_error_definition': 'max |x1 - x1_ref| while x1d holds the square-wave '
                                       'level; residual = |x1 - x1d| at the end of the hold',
        'hold_phases': hold_phase_cycles(result, result.payload_swing),
        'safety': safety_record(result),
    }


def hold_mask(result, settle: float = 0.0, after: float = -math.inf) -> np.ndarray:
    """
    Select the hold-phase samples at least ``settle`` s after their hold began, at t >= after.

    ``settle`` skips the reference model's approach to the new level.
    """
    t = result['t']
    holding = _on_level(result)
    begins = np.flatnonzero(holding & ~np.concatenate([[False], holding[:-1]]))
    hold_start = np.full(t.size, np.inf)
    if begins.size:
        index = np.searchsorted(begins, np.arange(t.size), side='right') - 1
        valid = index >= 0
        hold_start[valid] = t[begins[index[valid]]]
    return holding & (t - hold_start >= settle) & (t >= after)


def settled_hold_error(result, settle: float = 5.0, after: float = -math.inf) -> float:
    """Return max |x1 - x1_d| over the settled hold samples (:func:`hold_mask`); nan if none."""
    selected = hold_mask(result, settle, after)
    if not selected.any():
        return math.nan
    return float(np.abs(result['q1'] - result['x1d'])[selected].max())


SETTLING_SWING = math.radians(0.5)  # |x3| <= 0.5 deg ...
SETTLING_TROLLEY = 0.011  # ... and |x1 - x1d| <= 0.011 m, until the next reference step
SETTLING_DWELL = 1.0  # s the crane must stay settled before the next step for it to count


def settling_times(result, swing: float = SETTLING_SWING, trolley: float = SETTLING_TROLLEY,
                   dwell: float = SETTLING_DWELL) -> list:
    """
    Per reference step (a switch of the square wave): seconds until the crane settles.

    Settled means |x3| <= ``swing`` and |x1 - x1d| <= ``trolley`` from then until the next
    step, for at least ``dwell`` seconds before it; None for a step after which it does not.
    The time includes the ramp of x1d.
    """
    t = result['t']
    level = result['square_wave']
    inside = (np.abs(result['q2']) <= swing) & (np.abs(result['q1'] - result['x1d']) <= trolley)
    # sign(sin) is 0 on a sample at the switch itself: a step is a change of the nonzero level,
    # and the zero-level samples belong to no step.
    nonzero = np.flatnonzero(level != 0.0)
    if nonzero.size == 0:
        return []
    switches = nonzero[1:][np.diff(level[nonzero]) != 0.0]
    bounds = [int(nonzero[0]), *switches, int(nonzero[-1]) + 1]  # first step: x1(t0) -> r
    times: list = []
    for start, end in zip(bounds[:-1], bounds[1:]):
        segment = nonzero[(nonzero >= start) & (nonzero < end)]
        outside = segment[~inside[segment]]
        settled_from = start if outside.size == 0 else int(outside[-1]) + 1
        if settled_from > segment[-1] or t[segment[-1]] - t[settled_from] < dwell:
            times.append(None)
        else:
            times.append(float(t[settled_from] - t[start]))
    return times


def benchmark_metrics(result, converged_after: float | None = None, settle: float = 5.0) -> dict:
    """
    Compute the crane-benchmark figures of one run (docs/benchmarks.md).

    :func:`run_metrics`, and: ``converged_after`` (default: the last 20 % of the run) bounds
    the *settled hold error*, max |x1 - x1d| over the hold phases from ``settle`` s into each;
    *hold error* is the same over whole hold phases, the approach to the new level included.
    """
    t = result['t']
    after = t[0] + 0.8 * (t[-1] - t[0]) if converged_after is None else converged_after
    error = result['q1'] - result['x1d']
    holds = hold_mask(result, 0.0, after)
    settling = settling_times(result)
    settled = [value for value in settling if value is not None]
    return {
        **run_metrics(result),
        'hold_error': float(np.abs(error[holds]).max()) if holds.any() else math.nan,
        'settled_hold_error': settled_hold_error(result, settle, after),
        'settling_time_median': float(np.median(settled)) if settled else None,
        'settling_time_max': max(settled) if settled else None,
        'steps_settled': len(settled),
        'steps': len(settling),
        'theta_final_relative_error': [float(value)
                                       for value in theta_final_relative_error(result)],
    }
