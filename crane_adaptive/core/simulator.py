"""
Closed-loop simulation: set-point generator -> controller -> zero-order hold -> crane.

Every sample k at t_k = t0 + k h: the set-point x_1d(t_k) and the measured x(t_k) go to the
controller, whose force is held on the plant over [t_k, t_k + h). The log holds one row per
sample (:data:`LOG_COLUMNS`) in a float64 array, from which the summary, the recording and the
figures are made. q1..dq2 are the true state; 'force' is the command sent, 'applied_force' what
the drive applied over the step that follows (delay, saturation), 'mode' the loop's mode
(:data:`MODE_CODES`: 0 running, 1 swing fault, 2 stale input, 3 idle).
"""

from array import array
from collections import deque
from dataclasses import dataclass, replace
import math
import random
import time as wallclock
from typing import Callable

import numpy as np

from .baselines import EnergyController, LqrController
from .config import CraneConfig, FaultParameters
from .control import (
    AdaptiveController, ControllerOutput, CraneController, DIAGNOSTIC_LABELS, diagnostic_vector,
    IdealController)
from .errors import SimulationDiverged
from .loop import ControlLoop, FAULT, IDLE, NANOSECONDS, RUNNING, STALE, STOPPING
from .model import CranePlant, Disturbance
from .reference import SetpointGenerator
from .transforms import State

LOG_COLUMNS = ('t', 'q1', 'dq1', 'q2', 'dq2', 'x1d', 'square_wave', 'force', 'M_hat', 'm_hat',
               'disturbance', 'filtered_disturbance', 'disturbance_estimate',
               *DIAGNOSTIC_LABELS, 'applied_force', 'mode')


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


class PlantSimulator:
    """
    The simulated crane on the sample grid t_k = t0 + k h, with the faults of ``config.faults``.

    Shared by :func:`simulate` and the plant node, so both integrate exactly the same way.

    ``advance(force)`` sends ``force`` to the drive and moves to sample k + 1: the drive applies
    the command of ``faults.input_delay`` ago (zero before), clipped to ``faults.actuator_limit``,
    held over [t_k, t_k + h). It raises :class:`SimulationDiverged` if the plant blows up or the
    payload swings past +-90 deg (Assumption 1). ``measurement()`` is what the sensors report
    at t_k: the state with ``faults.noise_std`` white noise on q1 and q2, or None during a
    dropout. At ``faults.payload_step_time`` the payload mass is multiplied by
    ``faults.payload_step_factor``.
    """

    def __init__(self, config: CraneConfig, rate: float) -> None:
        if not rate > 0.0:
            raise ValueError(f'rate {rate!r} must be positive')
        self.period: float = 1.0 / rate
        self.initial_time: float = config.controller.initial_time
        self.step_index: int = 0
        self.disturbance = Disturbance(config.disturbance, self.initial_time)
        self.plant = CranePlant(config.crane, self.disturbance, config.simulation.initial_state,
                                config.simulation.plant_max_step,
                                config.controller.filter_gain, self.initial_time)
        self.applied_force: float = 0.0
        self.noise = random.Random(int(config.faults.noise_seed))
        self._commands: deque[float] = deque()
        self._set_faults(config.faults)

    def _set_faults(self, faults: FaultParameters) -> None:
        self.faults = faults
        self.noise_std: tuple[float, float] = (faults.noise_std[0], faults.noise_std[1])
        self.delay_steps: int = int(round(faults.input_delay / self.period))
        commands = self._commands
        while len(commands) > self.delay_steps:
            commands.popleft()
        while len(commands) < self.delay_steps:
            commands.appendleft(commands[0] if commands else 0.0)
        self.actuator_limit: float = faults.actuator_limit if faults.actuator_limit > 0.0 \
            else math.inf
        # The crane is (re)set from the configuration first, so a step already passed is
        # applied again at the next advance.
        self.mass_stepped: bool = faults.payload_step_factor == 1.0

    @property
    def time(self) -> float:
        """t_k = t0 + k h (computed, not accumulated, so it does not drift)."""
        return self.initial_time + self.step_index * self.period

    @property
    def state(self) -> State:
        """Return the true state x(t_k)."""
        return self.plant.state

    def disturbance_now(self) -> float:
        """tau_d(t_k) (4.34)."""
        return self.disturbance(self.time)

    def measurement(self) -> State | None:
        """Return what the sensors report at t_k: x with noise on q1, q2; None in a dropout."""
        faults = self.faults
        t = self.time
        if faults.dropout_duration > 0.0 and \
                faults.dropout_start <= t < faults.dropout_start + faults.dropout_duration:
            return None
        q1, dq1, q2, dq2 = self.plant.state
        trolley_noise, swing_noise = self.noise_std
        if trolley_noise > 0.0:
            q1 += self.noise.gauss(0.0, trolley_noise)
        if swing_noise > 0.0:
            q2 += self.noise.gauss(0.0, swing_noise)
        return (q1, dq1, q2, dq2)

    def advance(self, force: float) -> State:
        """Send ``force`` to the drive, apply what the drive does over [t_k, t_k + h)."""
        t = self.time
        period = self.period
        if not self.mass_stepped and t >= self.faults.payload_step_time - 1e-9 * period:
            self.mass_stepped = True
            crane = self.plant.crane
            self.plant.crane = replace(
                crane, payload_mass=crane.payload_mass * self.faults.payload_step_factor)
        applied = force
        if self.delay_steps:
            self._commands.append(force)
            applied = self._commands.popleft()
        limit = self.actuator_limit
        applied = limit if applied > limit else -limit if applied < -limit else applied
        self.plant.time = t
        try:
            x = self.plant.step(applied, period)
        except (ValueError, OverflowError) as error:  # math domain error on inf/nan
            raise SimulationDiverged(f'the plant diverged during [{t:.3f}, {t + period:.3f}] s '
                                     f'({error})') from error
        self.applied_force = applied
        self.step_index += 1
        if not abs(x[2]) < 0.5 * math.pi:
            raise SimulationDiverged(f'the payload swung past +-90 deg at t = {t + period:.3f} s')
        return x

    def retune(self, config: CraneConfig) -> None:
        """Take new crane, disturbance and fault parameters from the next step (same state)."""
        self.disturbance = Disturbance(config.disturbance, self.initial_time)
        self.plant.crane = config.crane
        self.plant.disturbance = self.disturbance
        self._set_faults(config.faults)


MODE_CODES = {RUNNING: 0.0, FAULT: 1.0, STALE: 2.0, IDLE: 3.0, STOPPING: 4.0}
NO_ESTIMATE = (math.nan, math.nan)  # the log's theta_hat before anything was sent
NO_DIAGNOSTICS: tuple[float, ...] = (0.0,) * len(DIAGNOSTIC_LABELS)


def make_loop(config: CraneConfig, controller_kind: str = 'adaptive', rate: float | None = None,
              reference_sync: bool = False) -> ControlLoop:
    """Build the supervised loop around ``make_controller(controller_kind, config)``."""
    frequency = config.simulation.rate if rate is None else rate
    # ControlLoop builds its first controller at once, so an unknown kind fails here.

    def factory(theta_0: tuple[float, float] | None) -> CraneController:
        if theta_0 is None:
            return make_controller(controller_kind, config)
        kept = replace(config, controller=replace(config.controller, initial_estimate=theta_0))
        return make_controller(controller_kind, kept)
    return ControlLoop(factory, 1.0 / frequency, reference_sync, config.safety)


def simulate(config: CraneConfig, duration: float | None = None, rate: float | None = None,
             controller_kind: str = 'adaptive',
             progress: Callable[[float], object] | None = None) -> SimulationResult:
    """
    Run the closed loop; ``progress(fraction)`` is called about every 1 % of the run.

    The controller runs inside the same supervising :class:`ControlLoop` as the ROS node, so
    the faults of ``config.faults`` meet the same refusals, safe commands and restarts.
    """
    length: float = config.simulation.duration if duration is None else duration
    frequency: float = config.simulation.rate if rate is None else rate
    if not (length > 0.0 and frequency > 0.0):
        raise ValueError(f'duration {length!r} and rate {frequency!r} must be positive')
    dt = 1.0 / frequency
    steps = int(round(length * frequency)) + 1
    loop = make_loop(config, controller_kind, frequency)
    simulator = PlantSimulator(config, frequency)
    disturbance = simulator.disturbance
    setpoint = SetpointGenerator(config.reference, simulator.initial_time,
                                 config.simulation.initial_state[0])

    log = array('d')
    progress_every = max(1, steps // 100)
    started = wallclock.perf_counter()
    x1d = setpoint.value
    force = 0.0
    output: ControllerOutput | None = None
    for step in range(steps):
        t = simulator.time
        stamp = int(round(t * NANOSECONDS))
        loop.on_reference(x1d)
        measured = simulator.measurement()
        sent = loop.on_silence(stamp) if measured is None else \
            loop.on_measurement(stamp, measured)
        if sent is not None:
            output = sent
            force = sent.force
        q1, dq1, q2, dq2 = simulator.state
        if output is None:  # nothing sent yet (a dropout from t0)
            theta_hat, estimate, diagnostics = NO_ESTIMATE, 0.0, NO_DIAGNOSTICS
        else:
            theta_hat, estimate = output.theta_hat, output.disturbance_estimate
            diagnostics = diagnostic_vector(output)
        mass_estimate, payload_estimate = theta_hat
        log.extend((t, q1, dq1, q2, dq2, x1d, setpoint.target(t), force, mass_estimate,
                    payload_estimate, disturbance(t), simulator.plant.filtered_disturbance,
                    estimate))
        log.extend(diagnostics)
        log.append(0.0)  # applied_force, known once the step is taken
        log.append(MODE_CODES[loop.mode])
        if progress is not None and step % progress_every == 0:
            progress(step / steps)
        simulator.advance(force)
        log[-2] = simulator.applied_force
        x1d = setpoint.advance(dt)
    wall_time = wallclock.perf_counter() - started
    if progress is not None:
        progress(1.0)
    table = np.frombuffer(log, dtype=np.float64).reshape(steps, len(LOG_COLUMNS))
    return SimulationResult(log=table, config=config, wall_time=wall_time)


CONTROLLER_KINDS = ('adaptive', 'oracle', 'frozen', 'lqr', 'energy')
CONTROLLER_ALIASES = {'ideal': 'oracle'}  # the name before the baselines came


def make_controller(kind: str, config: CraneConfig) -> CraneController:
    """
    Build the controller named ``kind`` (one of CONTROLLER_KINDS) for ``config``.

    adaptive: (3.31)-(3.32); oracle: (3.23) with the true theta; frozen: (3.23) with
    theta_hat(t0); lqr and energy: the baselines of :mod:`.baselines`.
    """
    kind = CONTROLLER_ALIASES.get(kind, kind)
    crane, controller, safety = config.crane, config.controller, config.safety
    if kind == 'adaptive':
        return AdaptiveController(crane, controller, safety)
    if kind == 'oracle':
        return IdealController(crane, controller, safety)
    if kind == 'frozen':
        return IdealController(crane, controller, safety, controller.initial_estimate)
    if kind == 'lqr':
        return LqrController(crane, controller, safety)
    if kind == 'energy':
        return EnergyController(crane, controller, safety)
    raise ValueError(f'controller kind {kind!r} is not one of {list(CONTROLLER_KINDS)}')
