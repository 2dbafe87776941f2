"""
Identification time: when theta_hat has come to stay near the true [M, m].

The *identification time* of a run is the first time after which theta_hat stays within
``tolerance`` (relative: 2 % for M, 5 % for m by default) of the true theta to the end of the
run; ``inf`` if theta_hat is outside at the end (it never settled). A sample whose theta_hat
is NaN (nothing sent yet) counts as outside. With a payload step the true m changes at
``faults.payload_step_time`` (:func:`true_theta_series`), so an estimate that has not followed
the step is outside from then on.
"""

import math
from typing import Sequence

import numpy as np

IDENTIFICATION_TOLERANCE = (0.02, 0.05)  # relative, for [M, m]


def identification_time(t: np.ndarray, theta_hat: np.ndarray, theta_true,
                        tolerance: Sequence[float] = IDENTIFICATION_TOLERANCE) -> float:
    """
    Return the first t after which theta_hat stays within ``tolerance`` of theta_true.

    ``t``: (n,) sample times; ``theta_hat``: (n, 2); ``theta_true``: (2,) or (n, 2).
    ``t[0]`` if it is inside throughout, ``inf`` if it is outside at the last sample.
    """
    times = np.asarray(t, dtype=float)
    estimate = np.asarray(theta_hat, dtype=float)
    truth = np.broadcast_to(np.asarray(theta_true, dtype=float), estimate.shape)
    if times.ndim != 1 or estimate.shape != (times.size, 2):
        raise ValueError(f'expected t of shape (n,) and theta_hat of shape (n, 2), got '
                         f'{times.shape} and {estimate.shape}')
    if times.size == 0:
        return math.inf
    bound = np.asarray(tolerance, dtype=float) * np.abs(truth)
    with np.errstate(invalid='ignore'):
        inside = np.all(np.abs(estimate - truth) <= bound, axis=1)  # NaN compares False
    if not inside[-1]:
        return math.inf
    outside = np.flatnonzero(~inside)
    return float(times[0] if outside.size == 0 else times[outside[-1] + 1])


def true_theta_series(result) -> np.ndarray:
    """Return the plant's [M, m] at every sample of ``result`` (after a payload step, new m)."""
    t = result['t']
    config = result.config
    theta = np.tile(np.array(config.crane.theta, dtype=float), (t.size, 1))
    faults = config.faults
    if faults.payload_step_factor != 1.0:
        period = float(t[1] - t[0]) if t.size > 1 else 0.0
        # The plant steps at the first sample at or after the step time (PlantSimulator).
        stepped = t >= faults.payload_step_time - 1e-9 * period
        theta[stepped, 1] *= faults.payload_step_factor
    return theta


def result_identification_time(result,
                               tolerance: Sequence[float] = IDENTIFICATION_TOLERANCE) -> float:
    """Identification time of a :class:`SimulationResult` against its own true theta."""
    return identification_time(result['t'], result.theta_hat, true_theta_series(result),
                               tolerance)
