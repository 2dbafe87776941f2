"""
The supervised sampling around a controller: stamped measurements and set-points in, commands out.

A ROS controller node receives joint states and set-points as separate, stamped messages, and a
real crane sends bad ones. :class:`ControlLoop` turns them into ``controller.update(x, x_1d,
dt)`` calls and decides what is safe to send (docs/robustness.md):

- one update per new measurement, with ``dt`` the time since the controller's last update
  (the nominal period for the first one, which has no predecessor);
- what it takes is what :class:`~.samples.SampleGate` lets through, the one place that
  validates a sample, orders the stamps and pairs a measurement with its set-point: the
  controller trusts what it is given. A refused input raises :class:`InvalidMeasurement` and
  changes nothing. The same stamp with the same values gets the same command again. A stamp
  older by ``safety.restart_jump`` or more is a restart of the time source: the controller
  starts afresh from theta_hat(t0).

Its :attr:`~ControlLoop.mode` is a :class:`~.modes.Mode`, changed only by
:meth:`ControlLoop._on`, which looks the next mode up in the table of :mod:`.modes` (mode x
event, the latches included) and records each change with its stamp and reason
(:attr:`~ControlLoop.changes`). When it cannot control it sends the safe command
(``safety.safe_command``: zero force, or a brake that decelerates the trolley to rest) and
:attr:`~ControlLoop.reason` says why:

- ``fault``: |q2| > ``safety.swing_limit``; it clears once |q2| < 0.9 swing_limit;
- ``stale``: no valid measurement for ``safety.input_timeout`` (see :meth:`on_silence`);
- ``fault`` too if the law fails numerically (only at settings pushed to their extremes): the
  controller restarts from theta_hat(t0) and the safe command goes out for that sample;
- ``runaway``: the law is losing the crane: the peak |q2| of ``safety.runaway_periods``
  pendulum periods in a row grew, each by ``runaway_growth`` or more, to ``runaway_swing`` or
  more, or a swing of 2 ``runaway_swing`` or more was not damped for twice as many periods,
  or the rope turned ``runaway_rate`` times faster than a rigid rope of the model can within
  the swing limit (a whip of its high modes) on 3 samples of a period
  (:class:`RunawayDetector`, docs/derivation.md D23). The safe command is latched: only
  :meth:`resume` (a lifecycle deactivate and activate: the operator) commands again;
- ``second_source``: an input has more publishers than it should, or its stamps interleave
  (:meth:`reject_source`, from the :class:`Supervisor`; :mod:`.sources`): latched like a
  runaway, until :meth:`resume`;
- ``stopping``: the controller was told to stop. The stop protocol is here, and only here
  (the supervisor and the node call it): :meth:`stop` begins it (a signal, a lifecycle
  deactivate) and with ``at_once`` ends it (cleanup, shutdown); every sample gets the stop's
  command (:class:`BrakeStop`) until :attr:`stopped`; :meth:`resume` ends a stop still braking
  and starts commanding again with fresh filters and the theta_hat it had.

The command filter of (3.22) is told the force actually sent, so the estimator stays consistent.
With ``safety.velocity_source = filtered_derivative`` the velocities are estimated from the
positions (the filtered derivative w_c s/(s + w_c), :class:`HighPassFilter`) and the measured
ones are ignored.
"""

from collections import deque
import math
from typing import Callable, Sequence

from .config import RESET_SOURCES, SafetyParameters
from .control import ControllerOutput, CraneController
from .filters import HighPassFilter
from .modes import COMMANDS, Event, LAW, Mode, ModeChange, STOP, transition
from .samples import InvalidMeasurement, REPEAT, SampleGate
from .units import NANOSECONDS


# The modes under the names their importers use (:class:`~.modes.Mode` is the definition).
RUNNING, FAULT, STALE, IDLE, STOPPING = (
    Mode.RUNNING, Mode.FAULT, Mode.STALE, Mode.IDLE, Mode.STOPPING)
RUNAWAY, SECOND_SOURCE = Mode.RUNAWAY, Mode.SECOND_SOURCE
FAULT_CLEAR_FRACTION = 0.9  # hysteresis: a swing fault clears below 0.9 swing_limit
MODE_HISTORY = 1000  # the mode changes a loop keeps (ControlLoop.changes), the newest last
# A growing window counts only from a swing of this fraction of safety.runaway_swing on:
# a move from rest (0.1 deg, 0.2 deg, then 10 deg) is not a runaway (D23)
RUNAWAY_ONSET = 0.25
# A swing this many times safety.runaway_swing (20 deg) that stays for 2 runaway_periods
# periods is a runaway too: the law no longer damps it (ZVD behind a 0.4-0.5 s drive lag swings
# 25-30 deg for 10 periods before it loses the crane), where every law damps a 45 deg initial
# sway below it within 4 periods (D23)
RUNAWAY_PERSISTENT = 2.0
# Samples of one window on which |dq2| exceeds the rope-rate bound that make a runaway: more
# than a spike of sensor noise, fewer than a whip of the rope's high modes gives (D23)
RUNAWAY_RATE_SAMPLES = 3
# A command at +-safety.max_effort on this fraction of a window, its sign reversed this many
# times in it (bang-bang at 3x the pendulum's frequency or faster), is a runaway at once: the
# loop is lost, chattering at the drive's limit (the heavy container crane behind its delay and
# lag: 8-36 reversals a period from the start, where no law reaches the limit on the paper's
# crane or its family; D23)
RUNAWAY_CHATTER_FRACTION = 0.5
RUNAWAY_CHATTER_REVERSALS = 6
# A braking stop ends once the brake is in its last step (|v| <= deceleration * period, where
# the brake's force is below m a), or after this long at the latest; then the force is zero.
BRAKE_STOP_LIMIT = 10.0  # s


class SafeCommand:
    """
    The command sent while the controller cannot control.

    zero: tau = 0. brake: tau = -(M_hat + m_hat) clip(v / h, -a, a), which brings the trolley
    velocity v to rest at the deceleration a (the last step exactly). While measurements come
    (a swing fault) v is the measured velocity; while they do not (stale input) v is predicted
    from the last valid one, v(t) = v0 - sign(v0) a (t - t_stale), open loop, t_stale being
    when the input went stale (input_timeout after the last valid measurement).
    """

    def __init__(self, safety: SafetyParameters, period: float) -> None:
        self.brake: bool = safety.safe_command == 'brake'
        self.deceleration: float = safety.brake_deceleration
        self.period: float = period

    def force(self, velocity: float, mass: float) -> float:
        """Return the safe force for the trolley velocity ``velocity`` and total mass."""
        if not self.brake:
            return 0.0
        wanted = velocity / self.period
        limit = self.deceleration
        return -mass * (limit if wanted > limit else -limit if wanted < -limit else wanted)

    def predicted_velocity(self, velocity: float, elapsed: float) -> float:
        """v0 decelerated at a for ``elapsed`` seconds (0 once at rest)."""
        remaining = abs(velocity) - self.deceleration * elapsed
        return 0.0 if remaining <= 0.0 else math.copysign(remaining, velocity)


class RunawayDetector:
    """
    Sees a loop that is losing the crane: a swing envelope that keeps growing (D23).

    Time is cut into windows of one pendulum period; a window's peak |q2| counts as growing
    when it is ``growth`` times the previous window's or more, and the previous one was at
    RUNAWAY_ONSET x ``swing`` or more. ``periods`` growing windows in a row, the last one's peak
    at ``swing`` or more, are a runaway; so are 2 ``periods`` windows in a row whose peaks are
    all RUNAWAY_PERSISTENT x ``swing`` or more (a large swing the law does not damp). A move
    swings up from rest within a period or two and then decays (from a crane at rest, its
    first windows are below the onset); a loop that has lost the crane (a drive lag beyond its
    margin) grows by 1.2-2.3 per period from a swing already there until the swing limit.

    The rope's rate is watched too: RUNAWAY_RATE_SAMPLES samples of one window with |dq2| above
    ``rate`` x :func:`rigid_rope_rate` (the bound on how fast a rigid rope of the model turns
    within the swing limit) are a runaway at once: the rope is whipping in modes the model does
    not have, too fast for the windows (the LQR on a heavy 19-link rope). So is a command that
    chatters at the drive's limit: at +-``max_effort`` for RUNAWAY_CHATTER_FRACTION of a window,
    its sign reversed RUNAWAY_CHATTER_REVERSALS times in it (a loop lost behind its delay and
    lag, whipping the rope long before the payload swings: the heavy container crane).
    """

    def __init__(self, safety: SafetyParameters, swing_period: float) -> None:
        self.periods: int = int(safety.runaway_periods) if swing_period > 0.0 else 0
        self.growth: float = safety.runaway_growth
        self.swing: float = safety.runaway_swing
        self.window: int = int(round(swing_period * NANOSECONDS))
        self.rate_limit: float = safety.runaway_rate * rigid_rope_rate(
            swing_period, safety.swing_limit) if swing_period > 0.0 else 0.0
        self.effort: float = safety.max_effort
        self.chatter_time: int = int(round(RUNAWAY_CHATTER_FRACTION * self.window))
        self.peaks: list[float] = []  # the peak |q2| of the last windows, the newest last
        self.clear()

    def clear(self) -> None:
        """Forget the swing seen so far (a restart, a resume)."""
        self.window_end: int | None = None
        self.peak: float = 0.0
        self.growing: int = 0
        self.high: int = 0  # windows in a row whose peak is RUNAWAY_PERSISTENT x swing or more
        self.fast: int = 0  # samples of this window with |dq2| above rate_limit
        self.saturated: int = 0  # ns of this window with the command at +-effort
        self.reversals: int = 0  # sign changes of the command at +-effort in this window
        self.limit_sign: float = 0.0  # the sign of the last command at +-effort
        self.last_stamp: int | None = None
        self.peaks = []

    def update(self, stamp: int, swing: float, rate: float = 0.0, command: float = 0.0) -> str:
        """
        Take q2, dq2 at ``stamp`` [ns]; return why it is a runaway, or '' while it is not.

        ``command`` is the force commanded over the interval that ends at ``stamp``.
        """
        if self.periods <= 0:
            return ''
        chatter = self._chatter(stamp, command)
        end = self.window_end
        if end is None:
            self.window_end = stamp + self.window
        elif stamp >= end:
            previous = self.peaks[-1] if self.peaks else math.inf
            self.growing = self.growing + 1 if self.peak >= self.growth * previous \
                and previous >= RUNAWAY_ONSET * self.swing else 0
            self.high = self.high + 1 if self.peak >= RUNAWAY_PERSISTENT * self.swing else 0
            self.peaks = (self.peaks + [self.peak])[-(self.periods + 1):]
            self.peak = 0.0
            self.fast = 0
            self.saturated = 0
            self.reversals = 0
            self.window_end = end + self.window * (1 + (stamp - end) // self.window)
            growth = ', '.join(f'{math.degrees(value):.1f}' for value in self.peaks)
            if self.growing >= self.periods and self.peaks[-1] >= self.swing:
                return (f'runaway: the peak swing grew {self.growing} pendulum periods in a '
                        f'row ({growth} deg), each by {self.growth:g}x or more')
            if self.high >= 2 * self.periods:
                return (f'runaway: the peak swing stayed above '
                        f'{math.degrees(RUNAWAY_PERSISTENT * self.swing):.0f} deg for '
                        f'{self.high} pendulum periods ({growth} deg in the last ones): not '
                        f'damped')
        if chatter:
            return chatter
        magnitude = abs(swing)
        if magnitude > self.peak:
            self.peak = magnitude
        limit = self.rate_limit
        if limit > 0.0 and abs(rate) > limit:
            self.fast += 1
            if self.fast >= RUNAWAY_RATE_SAMPLES:
                return (f'runaway: the rope turned at {abs(rate):.1f} rad/s, beyond the '
                        f'{limit:.1f} rad/s a rigid rope of the model reaches within '
                        f'safety.swing_limit ({self.fast} samples of one pendulum period): its '
                        f'high modes are whipping')
        return ''

    def _chatter(self, stamp: int, command: float) -> str:
        """Count the command's time and reversals at +-effort; the runaway once they suffice."""
        last = self.last_stamp
        self.last_stamp = stamp
        if last is None or not abs(command) >= self.effort:
            return ''
        self.saturated += stamp - last
        sign = math.copysign(1.0, command)
        if sign != self.limit_sign:
            if self.limit_sign != 0.0:
                self.reversals += 1
            self.limit_sign = sign
        if self.reversals >= RUNAWAY_CHATTER_REVERSALS and self.saturated >= self.chatter_time:
            return ('runaway: the command chattered at the limit of the drive '
                    f'(+-{self.effort:.0f} N on {self.saturated / self.window:.0%} of a '
                    f'pendulum period, {self.reversals} reversals): the loop is lost')
        return ''


def rigid_rope_rate(swing_period: float, swing_limit: float) -> float:
    """
    Return a bound on |dq2| [rad/s] of a rigid rope of the model that stays within the limit.

    Of (2.1): l q2'' = -a cos q2 - g sin q2, the trolley's acceleration |a| <= g (more than a
    crane's drive gives). Each half swing starts at rest at some |q2| <= A = ``swing_limit``;
    from -A the work l dq2^2 / 2 = int (a cos q - g sin q) dq is largest with a = g, at
    q = min(A, pi/4), where a cos q = g sin q: dq2^2 <= 2 omega^2 (sin A - cos A + sin q +
    cos q), omega = 2 pi / T the pendulum's frequency (D23). 5.8 rad/s for A = 1 rad, 1 m;
    the fastest bang-bang acceleration that also stops the rope within A reaches 87 % of it.
    """
    omega = 2.0 * math.pi / swing_period
    turn = min(swing_limit, 0.25 * math.pi)
    work = math.sin(swing_limit) - math.cos(swing_limit) + math.sin(turn) + math.cos(turn)
    return omega * math.sqrt(2.0 * work)


class BrakeStop:
    """
    A stop under way (docs/robustness.md, the safe stop): the safe command, then zero force.

    With the zero safe command it is complete at once. With the brake it brakes on the
    measured velocity, a brake command per sample, until the trolley is at rest (|v| <=
    deceleration * period, the brake's last step) or for BRAKE_STOP_LIMIT at the latest; a
    stop with nothing to brake on (no sample yet, no sample any more) ends with zero force.
    """

    def __init__(self, safe_command: SafeCommand, period: float, braking: bool) -> None:
        self.rest: float = safe_command.deceleration * period
        self.period: float = period
        self.samples: int = 0
        self.done: bool = not (safe_command.brake and braking)

    def velocity(self, velocity: float) -> float:
        """Return the velocity the safe command brakes on for this sample (0: the last one)."""
        if not self.done:
            self.samples += 1
            self.done = abs(velocity) <= self.rest or \
                self.samples * self.period >= BRAKE_STOP_LIMIT
        return 0.0 if self.done else velocity

    def end(self) -> None:
        """End the stop at once: the next command is zero force."""
        self.done = True


class ControlLoop:
    """Supervised ``controller.update`` calls (see the module docstring)."""

    def __init__(self, factory: Callable[[tuple[float, float] | None], CraneController],
                 nominal_period: float, *, reference_sync: bool = False,
                 safety: SafetyParameters | None = None, swing_period: float = 0.0) -> None:
        if not nominal_period > 0.0:
            raise ValueError(f'nominal period {nominal_period!r} must be positive')
        self.factory = factory  # factory(theta_0): theta_0 None is controller.initial_estimate
        self.controller: CraneController = factory(None)
        self.nominal_period: float = nominal_period
        limits = safety if safety is not None else SafetyParameters()
        self.safety: SafetyParameters = limits
        self.inputs = SampleGate(limits, reference_sync)
        self.reference_sync: bool = reference_sync
        self.estimate_velocity: bool = self.inputs.estimate_velocity
        self.swing_fault_threshold: float = limits.swing_limit
        self.timeout: int = int(round(limits.input_timeout * NANOSECONDS))
        self.trolley_velocity = HighPassFilter(limits.velocity_cutoff, nominal_period)
        self.swing_velocity = HighPassFilter(limits.velocity_cutoff, nominal_period)
        self.safe_command = SafeCommand(limits, nominal_period)
        # the pendulum's period 2 pi sqrt(l/g): the runaway detector's window (0: no detector)
        self.runaway = RunawayDetector(limits, swing_period)
        self.mode: Mode = Mode.IDLE
        self.reason: str = ''
        self.changes: deque[ModeChange] = deque(maxlen=MODE_HISTORY)
        self.restarts: int = 0
        self.resets: int = 0  # reset_estimate calls
        self.brake_stop: BrakeStop | None = None  # the stop under way (mode stopping)
        self._clear()

    def _clear(self) -> None:
        self.inputs.clear()
        self.last_update_stamp: int | None = None  # of the last controller update
        self.last_velocity: float = 0.0  # trolley velocity of the last accepted measurement
        self.last_output: ControllerOutput | None = None  # what was last sent
        self.trolley_velocity.clear()
        self.swing_velocity.clear()
        self.runaway.clear()

    # -- the mode ----------------------------------------------------------------------
    def _on(self, event: Event, reason: str | None = None, stamp: int | None = None) -> Mode:
        """
        Take ``event``: enter the mode the table gives (:func:`~.modes.transition`); return it.

        The one place the mode changes. A change is recorded in :attr:`changes` with its stamp
        (the sample's, else the last sample's) and reason; ``reason`` None (a sample's swing)
        keeps the last one, which says why the loop last left the law. Entering ``stopping``
        begins a :class:`BrakeStop`; leaving it drops it.
        """
        before = self.mode
        after = transition(before, event)
        if after is before:
            return after
        self.mode = after
        if reason is not None:
            self.reason = reason
        self.changes.append(ModeChange(self.last_stamp if stamp is None else stamp, before,
                                       after, event, self.reason))
        if COMMANDS[after] == STOP:
            self.brake_stop = BrakeStop(self.safe_command, self.nominal_period,
                                        self.last_stamp is not None)
        else:
            self.brake_stop = None
        return after

    @property
    def last_stamp(self) -> int | None:
        """Return the stamp [ns] of the last accepted measurement (None: none since a restart)."""
        return self.inputs.last_stamp

    @property
    def setpoint(self) -> float | None:
        """Return the set-point x_1d now (None before the first one or the first measurement)."""
        return self.inputs.setpoint

    @property
    def waiting(self) -> bool:
        """Tell whether a measurement waits for its set-point (reference_sync)."""
        return self.inputs.pending is not None

    @property
    def commanding_law(self) -> bool:
        """Tell whether the law commands (not the safe command, not a stop)."""
        return COMMANDS[self.mode] == LAW

    def restart(self, reason: str) -> None:
        """Start afresh: a new controller from theta_hat(t0), no history."""
        self.controller = self.factory(None)
        self.restarts += 1
        self._on(Event.RESTART, reason)
        self._clear()

    def fail(self, reason: str) -> ControllerOutput:
        """
        Handle a failure outside the law (a bug, an unforeseen input).

        The safe command now, and a restart from theta_hat(t0), since no state can be trusted
        after it; a stop ends here (nothing to brake on any more).
        """
        velocity = self.last_velocity
        self.restart(reason)
        self._on(Event.FAILURE, reason)
        stop = self.brake_stop
        if stop is not None:
            stop.end()
        return self._hold(velocity)

    def reject_source(self, reason: str) -> ControllerOutput:
        """
        Latch the safe command: an input comes from a second source (mode ``second_source``).

        Every sample gets the safe command until :meth:`resume`; during a stop the stop goes on.
        """
        self._on(Event.SECOND_SOURCE, reason)
        return self._hold(self.last_velocity)

    # -- the stop protocol -------------------------------------------------------------
    def stop(self, reason: str, at_once: bool = False) -> list[ControllerOutput]:
        """
        Stop commanding; return the commands to send now, in order.

        A stop that begins gives its first command (zero force, or the brake's first step);
        the brake goes on braking at each sample until :attr:`stopped`. ``at_once`` (a
        cleanup, a shutdown: no time to brake) ends it, with a last, zero-force command. A
        stop already under way gives nothing more, or with ``at_once`` its last command if it
        was still braking.
        """
        outputs = []
        if self.brake_stop is None:
            self._on(Event.STOP, f'stopping: {reason}')
            outputs.append(self._hold(self.last_velocity))
        stop = self.brake_stop
        if at_once and stop is not None and not stop.done:
            stop.end()
            outputs.append(self._hold(0.0))
        return outputs

    @property
    def stopping(self) -> bool:
        """Tell whether a stop has begun (and not been resumed from)."""
        return self.brake_stop is not None

    @property
    def stopped(self) -> bool:
        """Tell whether a stop is complete: its last command is zero force, the drive idle."""
        stop = self.brake_stop
        return stop is not None and stop.done

    def resume(self) -> list[ControllerOutput]:
        """
        Command again after a stop: fresh filters and history, the theta_hat of before.

        Returns the last command of a stop that was still braking (zero force), which ends
        first. The time of the stop is not integrated over (the filters restart from the next
        sample), and the estimate is neither lost nor reset to theta_hat(t0).
        """
        outputs = self.stop('resumed', at_once=True) if self.stopping else []
        self.controller = self.factory(self.current_theta_hat())
        self._on(Event.RESUME, '')
        self._clear()
        return outputs

    def current_theta_hat(self) -> tuple[float, float]:
        """Return the theta_hat last sent (the controller's own before anything was sent)."""
        return self.last_output.theta_hat if self.last_output is not None \
            else self.controller.theta_hat

    def reset_estimate(self, source: str = 'theta_hat') -> tuple[float, float]:
        """
        Restart the estimator for a new payload: fresh filters; return the theta_hat it starts at.

        ``source`` 'theta_hat': from the theta_hat last sent; 'initial_estimate': from
        ``controller.initial_estimate`` (``controller.reset_from``). The controller is rebuilt
        as by :meth:`resume` (the instrument filter (3.24), the window (3.25), the averaging
        (3.26) from F0 on a clock restarted at t0, the reference model from the next measured
        xi: docs/derivation.md, D15), except for the filters of (3.22) of the measured state
        and the applied force, which do not depend on theta and are kept
        (:meth:`CraneController.continue_regression`), so the command does not jump. The
        loop's own state (set-point, stamps, mode, a stop under way) is kept too.
        """
        if source not in RESET_SOURCES:
            raise ValueError(f'reset source {source!r} is not one of {list(RESET_SOURCES)}')
        old = self.controller
        fresh = self.factory(None if source == 'initial_estimate' else self.current_theta_hat())
        if old.time is not None:  # it ran: its (3.22) filters are those of the applied force
            fresh.continue_regression(old)
        self.controller = fresh
        self.resets += 1
        return fresh.theta_hat

    # -- inputs ------------------------------------------------------------------------
    def on_reference(self, value: float, stamp: int | None = None) -> ControllerOutput | None:
        """Take a set-point x_1d (stamped in ns, or not); return a command if one is now due."""
        pending = self.inputs.on_reference(value, stamp)
        return None if pending is None else self._compute(pending[0], pending[1])

    def on_measurement(self, stamp: int, x: Sequence[float]) -> ControllerOutput | None:
        """
        Take a measured x = [q1, q1', q2, q2'] stamped in ns; return the command, if due.

        With estimated velocities, x may hold anything (NaN) in the velocity entries.
        A refused measurement raises :class:`InvalidMeasurement` and changes nothing.
        """
        inputs = self.inputs
        values = inputs.check(x)
        order = inputs.order(stamp, values)
        if order:
            if order == REPEAT:
                return self.last_output
            self.restart(order)
        if not inputs.due(stamp, values):
            return None
        return self._compute(stamp, values)

    def on_silence(self, now: int) -> ControllerOutput | None:
        """
        Call while no measurement comes (``now`` in ns, on the stamps' clock).

        Returns the safe command once the last valid measurement is ``input_timeout`` old
        (mode ``stale``), None before (the actuator holds the last command) or if none has come.
        A stop under way ends: there is no velocity to brake on.
        """
        last = self.last_stamp
        if last is None or now - last < self.timeout:
            return None
        elapsed = (now - last) / NANOSECONDS
        self._on(Event.SILENCE, f'no valid measurement for {elapsed:.3f} s', now)
        stop = self.brake_stop
        if stop is not None:
            stop.end()
            return self._hold(0.0)
        # Until the timeout the actuator held the last command; the brake starts now.
        braking = elapsed - self.timeout / NANOSECONDS
        return self._hold(self.safe_command.predicted_velocity(self.last_velocity, braking))

    # -- internals ---------------------------------------------------------------------
    def _compute(self, stamp: int, values: tuple) -> ControllerOutput:
        last = self.last_stamp
        setpoint = self.inputs.accept(stamp, values)
        step = self.nominal_period if last is None else (stamp - last) / NANOSECONDS
        q1, dq1, q2, dq2 = values
        if self.estimate_velocity:
            dq1 = self.trolley_velocity.update(q1, step)
            dq2 = self.swing_velocity.update(q2, step)
        self.last_velocity = dq1
        threshold = self.swing_fault_threshold
        swing = abs(q2)
        if swing > threshold:
            mode = self._on(Event.SWING_BEYOND, f'swing fault: |q2| = {swing:.3f} rad beyond '
                                                f'safety.swing_limit = {threshold:g} rad', stamp)
        elif swing >= FAULT_CLEAR_FRACTION * threshold:
            mode = self._on(Event.SWING_NEAR, None, stamp)
        else:
            mode = self._on(Event.SWING_BELOW, None, stamp)
        if COMMANDS[mode] != LAW:
            return self._hold(dq1)
        sent = self.last_output
        runaway = self.runaway.update(stamp, q2, dq2, sent.force if sent is not None else 0.0)
        if runaway:
            self._on(Event.RUNAWAY, runaway, stamp)
            return self._hold(dq1)
        previous = self.last_update_stamp
        dt = self.nominal_period if previous is None else (stamp - previous) / NANOSECONDS
        try:
            output = self.controller.update((q1, dq1, q2, dq2), setpoint, dt)
        except InvalidMeasurement:
            raise  # refused before any change of state
        except (ArithmeticError, ValueError) as error:
            # The law failed part-way (e.g. a math domain error at settings pushed to their
            # extremes): its state is no longer trustworthy. Send the safe command now and
            # start afresh from theta_hat(t0) at the next sample.
            reason = f'the control law failed numerically ({error}); restarted'
            self.restart(reason)
            self._on(Event.FAILURE, reason, stamp)
            self.inputs.last_stamp, self.inputs.last_values = stamp, values
            return self._hold(dq1)
        self.last_update_stamp = stamp
        self.last_output = output
        return output

    def _hold(self, velocity: float) -> ControllerOutput:
        """Send what the mode gives instead of the law: the safe command, or the stop's."""
        stop = self.brake_stop
        if stop is not None:
            velocity = stop.velocity(velocity)
        return self._send_safe(velocity)

    def _send_safe(self, velocity: float) -> ControllerOutput:
        controller = self.controller
        reference = controller.last_output
        # Before the controller's first update (a fault on the first sample, after a restart)
        # its estimate is theta_hat(t0): the brake needs the mass, theta_hat is published.
        theta = reference.theta_hat if reference is not None else controller.theta_hat
        force = controller.saturate(self.safe_command.force(velocity, theta[0] + theta[1]))
        controller.hold_applied(force)
        # The diagnostics of the last update stay (zeros before the first one).
        output = ControllerOutput(force, theta, force) if reference is None \
            else reference.commanding(force, theta)
        self.last_output = output
        return output
