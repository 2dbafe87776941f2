"""
The simulated crane on the sample grid, with its faults: what the simulator and the plant node run.

It imports no control law, so the plant node does not load them. Plain Python: it defines a
RuntimeError subclass (which mypyc does not compile), and its work per sample is small beside
the integrator it calls: :class:`CranePlant` (compiled), the crane (2.1), or, when
``config.plant`` asks for more than (2.1) (a heavy rope, a hook, a lagging drive, friction,
wind), :class:`StructuredPlant` (core/rigging.py, docs/derivation.md D22).
"""

from collections import deque
from dataclasses import replace
import math
import random

from .config import CraneConfig, FaultParameters
from .model import CranePlant, Disturbance
from .rigging import is_paper_model, paper_crane, StructuredPlant
from .transforms import State
from .units import satisfies_assumption_1


PHYSICS = 'physics'  # SimulationDiverged.verdict: the finer step diverges too
NUMERICS = 'numerics'  # ... the finer step stays finite: the plant's step blew up


class SimulationDiverged(RuntimeError):
    """
    The closed loop left the crane's domain (|q2| >= pi/2, or the state overflowed).

    ``verdict`` is '' as raised by the plant, PHYSICS or NUMERICS once ``simulate`` has re-run
    the loop at a finer plant step (:func:`~crane_adaptive.core.simulator.divergence_verdict`).
    """

    def __init__(self, message: str, verdict: str = '') -> None:
        super().__init__(message)
        self.verdict = verdict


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

    The plant is ``config.plant``'s (:meth:`_plant_for`): with every part off,
    :class:`CranePlant` exactly as before (the paper's runs are bit-identical), else a
    :class:`StructuredPlant`, whose ``state`` is the rope's angle at the trolley and
    ``measurement()`` what ``plant.swing_sensor`` sees (that angle, or the payload's line);
    :attr:`payload_angle` is the payload's.
    """

    def __init__(self, config: CraneConfig, rate: float) -> None:
        if not rate > 0.0:
            raise ValueError(f'rate {rate!r} must be positive')
        self.period: float = 1.0 / rate
        self.initial_time: float = config.controller.initial_time
        self.step_index: int = 0
        self.disturbance = Disturbance(config.disturbance, self.initial_time)
        self.plant: CranePlant | StructuredPlant = self._plant_for(
            config, config.simulation.initial_state, self.initial_time, None)
        self.applied_force: float = 0.0
        self.noise = random.Random(int(config.faults.noise_seed))
        self._commands: deque[float] = deque()
        self._set_faults(config.faults)

    def _plant_for(self, config: CraneConfig, state: State, time: float,
                   current: CranePlant | StructuredPlant | None) -> CranePlant | StructuredPlant:
        """
        Return the plant of ``config`` at ``state``, ``current`` retuned if of the right kind.

        (2.1) (:func:`is_paper_model`) is :class:`CranePlant` with the plant's rope as its
        cable (``config.crane`` itself when the rope is crane.cable_length). A new plant takes
        over ``current``'s filtered disturbance w (and a new drive the force last applied).
        """
        simulation = config.simulation
        if is_paper_model(config.plant):
            crane = paper_crane(config.crane, config.plant)
            if isinstance(current, CranePlant):
                current.crane = crane
                return current
            plant: CranePlant | StructuredPlant = CranePlant(
                crane, self.disturbance, state, simulation.plant_max_step,
                config.controller.filter_gain, time)
        else:
            if isinstance(current, StructuredPlant):
                current.retune(config.crane, config.plant)
                return current
            plant = StructuredPlant(config.crane, config.plant, self.disturbance, state,
                                    simulation.plant_max_step, config.controller.filter_gain,
                                    time)
            if current is not None:  # the drive goes on from the force it applied
                plant.drive.force = self.applied_force
        if current is not None:
            plant.filtered_disturbance = current.filtered_disturbance
        return plant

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

    @property
    def payload_angle(self) -> float:
        """Return the payload's swing at t_k: the trolley-payload line's angle (q2 on (2.1))."""
        return self.plant.payload_angle

    def disturbance_now(self) -> float:
        """tau_d(t_k) (4.34)."""
        return self.disturbance(self.time)

    def measurement(self) -> State | None:
        """
        Return what the sensors report at t_k, None in a dropout.

        x with noise on q1, q2; on the structured plant q2 is ``plant.swing_sensor``'s angle.
        """
        faults = self.faults
        t = self.time
        if faults.dropout_duration > 0.0 and \
                faults.dropout_start <= t < faults.dropout_start + faults.dropout_duration:
            return None
        q1, dq1, q2, dq2 = self.plant.sensed_state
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
        self.applied_force = applied if isinstance(self.plant, CranePlant) \
            else self.plant.applied_force
        self.step_index += 1
        if not satisfies_assumption_1(x[2]):
            raise SimulationDiverged(f'the payload swung past +-90 deg at t = {t + period:.3f} s')
        return x

    def retune(self, config: CraneConfig) -> None:
        """
        Take new crane, disturbance, fault and plant parameters from the next step.

        From the same state: a plant of another kind (or with other links) starts from the
        trolley's state and the rope's angle and rate at the trolley, every link at that angle
        (:meth:`StructuredPlant.retune`).
        """
        self.disturbance = Disturbance(config.disturbance, self.initial_time)
        self.plant = self._plant_for(config, self.plant.state, self.time, self.plant)
        self.plant.disturbance = self.disturbance
        self._set_faults(config.faults)
