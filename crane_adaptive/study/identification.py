"""
Identification time: when theta_hat has come to stay near the true [M, m].

The *identification time* of a run is the first time after which theta_hat stays within
``tolerance`` (relative: 2 % for M, 5 % for m by default) of the true theta to the end of the
run; ``inf`` if theta_hat is outside at the end (it never settled). A sample whose theta_hat
is NaN (nothing sent yet) counts as outside. With payload changes the true m changes at
``faults.payload_steps`` (:func:`true_theta_series`), so an estimate that has not followed
a change is outside from then on. The *re-identification time* of a change at t_c is the first
time after t_c after which theta_hat stays within the tolerance of the new truth until the next
change or the end, minus t_c (:func:`reidentification_times`).
"""

import math
from typing import Sequence

import numpy as np

from ..core.metrics import true_theta_series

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


def payload_change_times(result) -> list:
    """Return the sample times at which the plant's m changes (first sample of each)."""
    theta = true_theta_series(result)
    t = result['t']
    changed = np.flatnonzero(theta[1:, 1] != theta[:-1, 1]) + 1
    return [float(t[index]) for index in changed]


def reidentification_times(t: np.ndarray, theta_hat: np.ndarray, theta_true: np.ndarray,
                           tolerance: Sequence[float] = IDENTIFICATION_TOLERANCE) -> list:
    """
    Return the re-identification time (see the module) of each change of ``theta_true``.

    A change is a sample where ``theta_true`` differs from the one before; ``inf``: outside at
    the last sample before the next change; 0: inside throughout (the truth barely changed).
    """
    times = np.asarray(t, dtype=float)
    truth = np.asarray(theta_true, dtype=float)
    estimate = np.asarray(theta_hat, dtype=float)
    changes = list(np.flatnonzero(np.any(truth[1:] != truth[:-1], axis=1)) + 1)
    ends = changes[1:] + [times.size]
    result = []
    for start, end in zip(changes, ends):
        settled = identification_time(times[start:end], estimate[start:end],
                                      truth[start:end], tolerance)
        result.append(settled - float(times[start]))
    return result


def result_reidentification_times(
        result, tolerance: Sequence[float] = IDENTIFICATION_TOLERANCE) -> list:
    """Re-identification times of a :class:`SimulationResult`, one per payload change."""
    return reidentification_times(result['t'], result.theta_hat, true_theta_series(result),
                                  tolerance)


def result_identification_time(result,
                               tolerance: Sequence[float] = IDENTIFICATION_TOLERANCE) -> float:
    """Identification time of a :class:`SimulationResult` against its own true theta."""
    return identification_time(result['t'], result.theta_hat, true_theta_series(result),
                               tolerance)
