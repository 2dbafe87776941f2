"""
Closed-loop simulation: set-point generator -> controller -> zero-order hold -> crane.

Every sample k at t_k = t0 + k h: the set-point x_1d(t_k) and the measured x(t_k) go to the
controller, whose force is held on the plant over [t_k, t_k + h). The log holds one row per
sample (:data:`LOG_COLUMNS`) in a float64 array, from which the summary, the recording and the
figures are made. q1..dq2 are the true state; 'force' is the command sent, 'applied_force' what
the drive applied over the step that follows (delay, saturation), 'mode' the loop's mode
(:data:`MODE_CODES`: 0 running, 1 swing fault, 2 stale input, 3 idle, 4 stopping, 5 runaway,
6 a second source of input, which only a node sees),
'safeguard' what the adaptive law's safeguards did (:data:`SAFEGUARD_CODES`: 0 adapting,
1 gated, 2 untrusted, 3 fallback). Beside the log, ``payload_swing`` holds the payload's
swing per sample (the angle of the trolley-payload line, :attr:`PlantSimulator.payload_angle`):
q2 itself on the crane (2.1), the payload's own angle on a plant with a hook or a heavy rope
(``config.plant``, where q2 is the rope's angle at the trolley, what the sensor measures), and
``mode_changes`` what the safety layer did: each change of the loop's mode, with its time and
the loop's reason (:class:`ModeRecord`).
"""

from array import array
from dataclasses import dataclass, field
import math
import time as wallclock
from typing import Callable

import numpy as np

from .config import CraneConfig
from .control import ControllerOutput, DIAGNOSTIC_LABELS, diagnostic_vector, SAFEGUARD_CODES
from .controllers import make_loop
from .loop import InvalidMeasurement
from .modes import COMMANDS, LAW, Mode
from .plant import NUMERICS, PHYSICS, PlantSimulator, SimulationDiverged
from .reference import SetpointGenerator
from .units import NANOSECONDS

LOG_COLUMNS = ('t', 'q1', 'dq1', 'q2', 'dq2', 'x1d', 'square_wave', 'force', 'M_hat', 'm_hat',
               'disturbance', 'filtered_disturbance', 'disturbance_estimate',
               *DIAGNOSTIC_LABELS, 'applied_force', 'mode', 'safeguard')


@dataclass(frozen=True)
class ModeRecord:
    """The loop's mode changed at ``time`` [s] to ``mode`` (MODE_CODES), for ``reason``."""

    time: float
    mode: Mode
    reason: str  # the loop's reason for the mode ('' where the law commands)


@dataclass
class SimulationResult:
    """
    The per-sample log of a run, one column per name in LOG_COLUMNS, and the payload's swing.

    ``payload_swing`` (one per sample) defaults to the q2 column, which it is on (2.1);
    ``mode_changes`` lists every change of the loop's mode, the first from idle at t0.
    """

    log: np.ndarray
    config: CraneConfig
    wall_time: float
    payload_swing: np.ndarray | None = None
    mode_changes: list[ModeRecord] = field(default_factory=list)

    def __post_init__(self) -> None:
        if self.payload_swing is None:
            self.payload_swing = self.log[:, LOG_COLUMNS.index('q2')].copy()

    def __getitem__(self, column: str) -> np.ndarray:
        return self.log[:, LOG_COLUMNS.index(column)]

    @property
    def theta_hat(self) -> np.ndarray:
        return self.log[:, [LOG_COLUMNS.index('M_hat'), LOG_COLUMNS.index('m_hat')]]


MODE_CODES: dict[str, float] = {
    Mode.RUNNING: 0.0, Mode.FAULT: 1.0, Mode.STALE: 2.0, Mode.IDLE: 3.0, Mode.STOPPING: 4.0,
    Mode.RUNAWAY: 5.0, Mode.SECOND_SOURCE: 6.0}
NO_ESTIMATE = (math.nan, math.nan)  # the log's theta_hat before anything was sent
NO_DIAGNOSTICS: tuple[float, ...] = (0.0,) * len(DIAGNOSTIC_LABELS)


def simulate(config: CraneConfig, duration: float | None = None, rate: float | None = None,
             controller_kind: str = 'adaptive',
             progress: Callable[[float], object] | None = None,
             verdict: bool = True) -> SimulationResult:
    """
    Run the closed loop; ``progress(fraction)`` is called about every 1 % of the run.

    The controller runs inside the same supervising :class:`ControlLoop` as the ROS node, so
    the faults of ``config.faults`` meet the same refusals, safe commands and restarts. A
    measurement the loop refuses (a trolley beyond ``safety.position_limit``) is dropped, as
    the node drops it: the loop goes stale after ``input_timeout``. A run that diverges raises
    :class:`SimulationDiverged` with the verdict of :func:`divergence_verdict` (``verdict``
    False: as the plant raised it, without the re-run).
    """
    length: float = config.simulation.duration if duration is None else duration
    frequency: float = config.simulation.rate if rate is None else rate
    if not (length > 0.0 and frequency > 0.0):
        raise ValueError(f'duration {length!r} and rate {frequency!r} must be positive')
    try:
        return _run(config, length, frequency, controller_kind, progress)
    except SimulationDiverged as error:
        if not verdict:
            raise
        judged, finer = divergence_verdict(config, length, frequency, controller_kind)
        step = config.simulation.plant_max_step / VERDICT_REFINEMENT
        if judged == PHYSICS:
            message = f'{error}: diverged (physics), at a plant step of {step:g} s too ({finer})'
        else:
            message = (f'{error}: numerical blow-up, finite over {length:g} s at a plant step '
                       f'of {step:g} s (simulation.plant_max_step)')
        raise SimulationDiverged(message, judged) from error


# A run that diverged is run again at plant_max_step / VERDICT_REFINEMENT (divergence_verdict)
VERDICT_REFINEMENT = 4.0


def divergence_verdict(config: CraneConfig, duration: float, rate: float,
                       controller_kind: str = 'adaptive') -> tuple[str, str]:
    """
    Tell whether a run that diverged did so by its physics or by the plant's numerics.

    The same run at simulation.plant_max_step / VERDICT_REFINEMENT: PHYSICS if it diverges
    too (the reason, second), NUMERICS if it stays finite to the end ('').
    """
    finer = config.with_parameters(simulation={
        'plant_max_step': config.simulation.plant_max_step / VERDICT_REFINEMENT})
    try:
        _run(finer, duration, rate, controller_kind, None)
    except SimulationDiverged as error:
        return PHYSICS, str(error)
    return NUMERICS, ''


def _run(config: CraneConfig, length: float, frequency: float, controller_kind: str,
         progress: Callable[[float], object] | None) -> SimulationResult:
    """Run the closed loop of :func:`simulate` (its arguments checked)."""
    dt = 1.0 / frequency
    steps = int(round(length * frequency)) + 1
    loop = make_loop(config, controller_kind, frequency)
    simulator = PlantSimulator(config, frequency)
    disturbance = simulator.disturbance
    setpoint = SetpointGenerator(config.reference, simulator.initial_time,
                                 config.simulation.initial_state[0])

    log = array('d')
    swing = array('d')
    progress_every = max(1, steps // 100)
    started = wallclock.perf_counter()
    x1d = setpoint.value
    force = 0.0
    # An operator who knows when the payload changes resets the estimate then (D15).
    reset_at_steps = config.simulation.estimate_reset == 'payload_steps'
    reset_source = config.controller.reset_from
    output: ControllerOutput | None = None
    changes: list[ModeRecord] = []
    mode = loop.mode
    for step in range(steps):
        t = simulator.time
        stamp = int(round(t * NANOSECONDS))
        loop.on_reference(x1d)
        if reset_at_steps and simulator.payload_step_due():
            loop.reset_estimate(reset_source)
        measured = simulator.measurement()
        sent = None
        if measured is not None:
            try:
                sent = loop.on_measurement(stamp, measured)
            except InvalidMeasurement:  # dropped, as the node drops it (e.g. off the rail)
                measured = None
        if measured is None:
            sent = loop.on_silence(stamp)
        if sent is not None:
            output = sent
            force = sent.force
        if loop.mode != mode:
            mode = loop.mode
            changes.append(ModeRecord(t, mode, '' if COMMANDS[mode] == LAW else loop.reason))
        q1, dq1, q2, dq2 = simulator.state
        if output is None:  # nothing sent yet (a dropout from t0)
            theta_hat, estimate, diagnostics = NO_ESTIMATE, 0.0, NO_DIAGNOSTICS
            safeguard = 0.0
        else:
            theta_hat, estimate = output.theta_hat, output.disturbance_estimate
            diagnostics = diagnostic_vector(output)
            safeguard = SAFEGUARD_CODES[output.safeguard]
        mass_estimate, payload_estimate = theta_hat
        log.extend((t, q1, dq1, q2, dq2, x1d, setpoint.target(t), force, mass_estimate,
                    payload_estimate, disturbance(t), simulator.plant.filtered_disturbance,
                    estimate))
        log.extend(diagnostics)
        log.append(0.0)  # applied_force, known once the step is taken
        log.append(MODE_CODES[loop.mode])
        log.append(safeguard)
        swing.append(simulator.payload_angle)
        if progress is not None and step % progress_every == 0:
            progress(step / steps)
        simulator.advance(force)
        log[-3] = simulator.applied_force
        x1d = setpoint.advance(dt)
    wall_time = wallclock.perf_counter() - started
    if progress is not None:
        progress(1.0)
    table = np.frombuffer(log, dtype=np.float64).reshape(steps, len(LOG_COLUMNS))
    return SimulationResult(log=table, config=config, wall_time=wall_time,
                            payload_swing=np.frombuffer(swing, dtype=np.float64).copy(),
                            mode_changes=changes)
