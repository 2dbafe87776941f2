"""Closed-loop simulation: set-point generator -> controller -> zero-order hold -> crane.

Every sample k at t_k = t0 + k h: the set-point x_1d(t_k) and the measured x(t_k) go to the
controller, whose force is held on the plant over [t_k, t_k + h). The log holds one row per
sample (:data:`LOG_COLUMNS`) in a float64 array, from which the summary, the recording and the
figures are made.
"""

from array import array
from dataclasses import dataclass
import math
import time as wallclock
from typing import Callable

import numpy as np

from .config import CraneConfig
from .control import (
    AdaptiveController, CraneController, DIAGNOSTIC_LABELS, diagnostic_vector, IdealController)
from .errors import SimulationDiverged
from .model import CranePlant, Disturbance
from .reference import SetpointGenerator

LOG_COLUMNS = ('t', 'q1', 'dq1', 'q2', 'dq2', 'x1d', 'square_wave', 'force', 'M_hat', 'm_hat',
               'disturbance', 'filtered_disturbance', 'disturbance_estimate',
               *DIAGNOSTIC_LABELS)


@dataclass
class SimulationResult:
    """The per-sample log of a run, one column per name in LOG_COLUMNS."""

    log: np.ndarray
    config: CraneConfig
    wall_time: float

    def __getitem__(self, column: str) -> np.ndarray:
        return self.log[:, LOG_COLUMNS.index(column)]

    @property
    def theta_hat(self) -> np.ndarray:
        return self.log[:, [LOG_COLUMNS.index('M_hat'), LOG_COLUMNS.index('m_hat')]]


def simulate(config: CraneConfig, duration: float | None = None, rate: float | None = None,
             controller_kind: str = 'adaptive',
             progress: Callable[[float], object] | None = None) -> SimulationResult:
    """Run the closed loop; ``progress(fraction)`` is called about every 1 % of the run."""
    length: float = config.simulation.duration if duration is None else duration
    frequency: float = config.simulation.rate if rate is None else rate
    if not (length > 0.0 and frequency > 0.0):
        raise ValueError(f'duration {length!r} and rate {frequency!r} must be positive')
    dt = 1.0 / frequency
    steps = int(round(length * frequency)) + 1
    t0: float = config.controller.initial_time
    controllers: dict[str, type[CraneController]] = {'adaptive': AdaptiveController,
                                                     'ideal': IdealController}
    if controller_kind not in controllers:
        raise ValueError(f'controller_kind must be one of {sorted(controllers)}')
    controller = controllers[controller_kind](config.crane, config.controller)
    disturbance = Disturbance(config.disturbance, t0)
    plant = CranePlant(config.crane, disturbance, config.simulation.initial_state,
                       config.simulation.plant_max_step, config.controller.filter_gain, t0)
    setpoint = SetpointGenerator(config.reference, t0, config.simulation.initial_state[0])

    log = array('d')
    progress_every = max(1, steps // 100)
    started = wallclock.perf_counter()
    x = plant.state
    x1d = setpoint.value
    for step in range(steps):
        t = t0 + step * dt
        output = controller.update(x, x1d, dt)
        q1, dq1, q2, dq2 = x
        mass_estimate, payload_estimate = output.theta_hat
        log.extend((t, q1, dq1, q2, dq2, x1d, setpoint.square_wave(t), output.force,
                    mass_estimate, payload_estimate, disturbance(t), plant.filtered_disturbance,
                    output.disturbance_estimate))
        log.extend(diagnostic_vector(output))
        if progress is not None and step % progress_every == 0:
            progress(step / steps)
        plant.time = t
        try:
            x = plant.step(output.force, dt)
        except (ValueError, OverflowError) as error:  # math domain error on inf/nan
            raise SimulationDiverged(f'the plant diverged during [{t:.3f}, {t + dt:.3f}] s '
                                     f'({error})') from error
        x1d = setpoint.advance(dt)
        if not abs(x[2]) < 0.5 * math.pi:
            raise SimulationDiverged(f'the payload swung past +-90 deg at t = {t + dt:.3f} s')
    wall_time = wallclock.perf_counter() - started
    if progress is not None:
        progress(1.0)
    table = np.frombuffer(log, dtype=np.float64).reshape(steps, len(LOG_COLUMNS))
    return SimulationResult(log=table, config=config, wall_time=wall_time)
