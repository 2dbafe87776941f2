"""
The simulated crane on the sample grid, with its faults: what the simulator and the plant node run.

It imports no control law, so the plant node does not load them. Plain Python: it defines a
RuntimeError subclass (which mypyc does not compile), and its work per sample is small beside
the integrator it calls (:class:`CranePlant`, compiled).
"""

from collections import deque
from dataclasses import replace
import math
import random

from .config import CraneConfig, FaultParameters
from .model import CranePlant, Disturbance
from .transforms import State
from .units import satisfies_assumption_1


class SimulationDiverged(RuntimeError):
    """The closed loop left the crane's domain (|q2| >= pi/2, or the state overflowed)."""


class PlantSimulator:
    """
    The simulated crane on the sample grid t_k = t0 + k h, with the faults of ``config.faults``.

    ``advance(force)`` sends ``force`` to the drive and moves to sample k + 1: the drive applies
    the command of ``faults.input_delay`` ago (zero before), clipped to ``faults.actuator_limit``,
    held over [t_k, t_k + h). It raises :class:`SimulationDiverged` if the plant blows up or the
    payload swings past +-90 deg (Assumption 1). ``measurement()`` is what the sensors report
    at t_k: the state with ``faults.noise_std`` white noise on q1 and q2, or None during a
    dropout. The payload mass changes of ``FaultParameters.payload_steps`` take effect from the
    first sample at or after their time.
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
        # The crane is (re)set from the configuration first, so the steps already passed are
        # applied again at the next advance.
        self.payload_steps: tuple = faults.payload_steps
        self.steps_applied: int = 0

    def payload_step_due(self) -> bool:
        """Tell whether the next :meth:`advance` changes the payload mass."""
        steps = self.payload_steps
        return self.steps_applied < len(steps) and \
            self.time >= steps[self.steps_applied][0] - 1e-9 * self.period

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
        while self.payload_step_due():
            crane = self.plant.crane
            self.plant.crane = replace(
                crane, payload_mass=crane.payload_mass * self.payload_steps[self.steps_applied][1])
            self.steps_applied += 1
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
        if not satisfies_assumption_1(x[2]):
            raise SimulationDiverged(f'the payload swung past +-90 deg at t = {t + period:.3f} s')
        return x

    def retune(self, config: CraneConfig) -> None:
        """Take new crane, disturbance and fault parameters from the next step (same state)."""
        self.disturbance = Disturbance(config.disturbance, self.initial_time)
        self.plant.crane = config.crane
        self.plant.disturbance = self.disturbance
        self._set_faults(config.faults)
