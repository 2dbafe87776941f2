"""
``plant``: the simulated crane as a ROS node, a stand-in for a crane's ros2_control stack.

Subscribes ``effort_controller/commands`` (std_msgs/Float64MultiArray, data[0] = trolley
force [N], JointGroupEffortController's interface) and publishes ``joint_states``
(sensor_msgs/JointState: position and velocity of the two joints named by ``joints``, effort =
the trolley force applied over the step that ends at the stamp), ``plant/disturbance``
(std_msgs/Float64, the true tau_d at the stamp) and, with ``use_sim_time``, ``/clock``.

Clocks:

- ``use_sim_time`` and ``lockstep`` (deterministic): the plant is the time source. It publishes
  step k (/clock, then the joint state stamped t_k), waits for the command, integrates one
  period with it and publishes step k + 1. If no command comes within ``lockstep_timeout``
  seconds of wall time it publishes step k again (a late subscriber, a dropped sample). A
  controller that was only slow then answers step k twice (it gives a repeated step the same
  command again); the second answer, the same force, may arrive when the plant already waits
  for step k + 1's, and taking it for that would break the lockstep's determinism (seen once
  under load: the three-process run off the library's from step 2). So each step published
  again leaves one *stale* answer due: the next command equal to the last one applied is taken
  for it and dropped, and a different one (the stale answer did not come: the first
  publication never reached the controller) ends the wait. A genuine answer equal to the last
  costs one more ``lockstep_timeout``, not a wrong step: an answer dropped as stale is held,
  and when no other comes within ``lockstep_timeout`` it was the step's own (its stale twin
  was lost with the first publication) and the step goes on with it, without publishing the
  step again. Published again instead, the step's one answer would leave another stale answer
  due, and every later step with the same command (a hold, the force limit) would wait a
  ``lockstep_timeout`` in turn (seen under load: 0.43 s of simulated time not reached in 60 s).
  With a recorder that reports what it has recorded (the ``recorder``'s ``recorder/progress``)
  the plant also waits for it: it does not publish a step more than RECORDER_WINDOW steps
  after the newest /clock recorded, so that the recorder's histories never overflow and the
  recording is complete (docs/ros.md, "Recording"). A recorder that is gone is not waited for.
- ``use_sim_time`` without ``lockstep``: free-running simulated time at ``simulation.rate``
  steps per wall second, the last command held.
- wall clock: the same on the system clock, stamped with the node's time.

In every mode the first step waits for ``min_subscribers`` joint_states subscribers (the
controller, a recorder, the visualizer), so that a recorder started first records every step.

The integration is the library's :class:`PlantSimulator`, the one ``crane-adaptive simulate``
uses, so a lockstep run reproduces the library run, faults included (``faults.*``: noise on the
published positions, a sensor dropout, input delay, actuator saturation, a payload mass step),
and so is the crane's structure (``plant.*``: the rope's length and mass in links, a hook and
rigging, the drive's lag and rate limit, trolley friction, wind on the payload; docs/derivation.md
D22). The swing joint published is the rope's angle at the trolley, what a rope-angle sensor
measures, also when a hook or a heavy rope make the payload's own angle differ.
During a dropout no joint state is published; in lockstep the plant then advances one period
per ``lockstep_timeout / 100`` of wall time with the last command held, so that the controller,
on the published /clock, sees the input go stale.

A command that is not exactly one finite number (one effort joint) is ignored with a throttled
warning, and the last valid command is held.

The drive watchdog models a drive's safe torque off: once commands have come, ``command_timeout``
seconds (on the plant's clock) without a valid one set the force to zero with an ERROR log,
until commands come again. 0 disables it: the last command is held for ever, as ros2_control's
JointGroupEffortController does. In lockstep the plant does not advance without a command, so
the watchdog only acts during a sensor dropout, when the controller's own safe command comes
first (``safety.input_timeout`` < ``command_timeout``).

Run as its own process (``ros2 run crane_adaptive plant``), it exits once the simulation has
reached ``simulation.duration`` (with ``stop_at_duration``), status 0 (1 if it diverged), after
its last messages have been acknowledged: so a launch can end with the simulation.
"""

import math
import time
from typing import Callable

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.task import Future
from rclpy.time import Time
from rosgraph_msgs.msg import Clock as ClockMessage
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from .messages import (
    clock_encoder, decode_clock, decode_float64_array, float64_encoder, joint_state_encoder,
    split_stamp)
from .parameters import joint_names_check, NodeParameter, NodeParameters, positive_check
from .runtime import destroy_on_failure, HISTORY_DEPTH, QOS_DEPTH, quiet_after_shutdown
from .runtime import RECORDER_WINDOW, take_over_clock
from .. import topics
from ..core.config import Bound, CraneConfig, RETUNE_PLANT
from ..core.plant import PlantSimulator, SimulationDiverged
from ..core.units import NANOSECONDS


def plant_parameters() -> list:
    """Return the plant's own parameters (besides the library configuration)."""
    return [
        NodeParameter('joints', list(topics.JOINT_NAMES),
                      'Joint names published in joint_states: [trolley, payload swing].',
                      joint_names_check),
        NodeParameter('lockstep', False,
                      'With use_sim_time: advance one period only after the command for the '
                      'current step has arrived (deterministic runs).'),
        NodeParameter('lockstep_timeout', 1.0,
                      'Lockstep: wall seconds without a command before step k is published '
                      'again.', positive_check, Bound(low=0.0, low_inclusive=False)),
        NodeParameter('min_subscribers', 1,
                      'joint_states subscribers (the controller, recorders...) to wait for '
                      'before the first step, in lockstep and on the wall clock (so that a '
                      'recorder started first has every step).',
                      lambda count: None if isinstance(count, int) and count >= 1
                      else 'must be an integer >= 1', Bound(low=1.0)),
        NodeParameter('autostart', True,
                      'Lockstep: publish the first step as soon as a controller is connected '
                      '(false: wait for start()).'),
        NodeParameter('stop_at_duration', True,
                      'Stop advancing once simulation.duration of simulated time has passed '
                      '(run as its own process: then exit).'),
        NodeParameter('command_timeout', 1.0,
                      'Drive watchdog: seconds without a valid command before the force is '
                      'set to zero (safe torque off) and an ERROR is logged; 0 holds the last '
                      'command for ever, as ros2_control does.',
                      lambda value: None if isinstance(value, float) and 0.0 <= value < math.inf
                      else 'must be a finite number >= 0', Bound(low=0.0)),
    ]


class PlantNode(Node):
    """The simulated crane (see the module docstring)."""

    @destroy_on_failure
    def __init__(self, **kwargs) -> None:
        super().__init__('plant', **kwargs)
        self.parameters = NodeParameters(self, plant_parameters(), self._reconfigure)
        self.sim_time = bool(self.get_parameter('use_sim_time').value)
        if self.sim_time:
            # The plant is the time source: its clock is set from the simulation, not by a
            # subscription to the /clock it publishes itself.
            take_over_clock(self)
        self.lockstep = self.sim_time and bool(self.parameters.values['lockstep'])
        self.simulator = PlantSimulator(self.parameters.config,
                                        self.parameters.config.simulation.rate)
        self.command = 0.0
        self.finished = False
        self.done = Future()  # completed when the run ends (duration reached, or diverged)
        self.failed = ''
        self.started = False
        self.awaiting_command = False
        self.repeats = 0  # lockstep: how often the step awaiting its command was published again
        self.stale_answers = 0  # lockstep: answers still due to a step already taken (above)
        self.held_answer = False  # lockstep: an answer was dropped as stale for this step
        # lockstep with a recorder (recorder/progress): the newest /clock it has recorded [ns],
        # and whether the next step waits for it
        self.recorder_attached = False
        self.recorded_stamp: int | None = None
        self.awaiting_recorder = False
        self._published_at = 0.0
        self._first_published_at = 0.0  # time.monotonic() of the first step published
        self.steps_published = 0
        self.stamp = 0  # ns: under use_sim_time, the stamp of the last step published
        self.commands_received = 0
        self.commands_ignored = 0
        self.in_dropout = False
        self.last_command_time: float | None = None  # plant clock [s]; the watchdog is armed
        self.watchdog_tripped = False
        # Seams for tests and benchmarks: called at each free-running tick, and with each
        # valid command as soon as it is taken.
        self.tick_hook: Callable[[], None] | None = None
        self.command_hook: Callable[[float], None] | None = None

        self.joint_state_encoder = joint_state_encoder(self.parameters.values['joints'])
        self.clock_encoder = clock_encoder()
        self.float64_encoder = float64_encoder()
        self.joint_states_publisher = self.create_publisher(
            JointState, topics.relative(topics.JOINT_STATES), HISTORY_DEPTH)
        self.disturbance_publisher = self.create_publisher(
            Float64, topics.relative(topics.PLANT_DISTURBANCE), HISTORY_DEPTH)
        self.clock_publisher = self.create_publisher(
            ClockMessage, topics.CLOCK, HISTORY_DEPTH) if self.sim_time else None
        self.command_subscription = self.create_subscription(
            Float64MultiArray, topics.relative(topics.EFFORT_COMMANDS), self._on_command,
            QOS_DEPTH, raw=True)
        self.progress_subscription = self.create_subscription(
            ClockMessage, topics.relative(topics.RECORDER_PROGRESS), self._on_recorder_progress,
            QOS_DEPTH, raw=True) if self.lockstep else None
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        if self.lockstep:
            self.create_timer(0.01, self._lockstep_watchdog, clock=steady)
        else:
            self.create_timer(self.simulator.period, self._free_running_step,
                              clock=None if not self.sim_time else steady)

    # -- lockstep ----------------------------------------------------------------------
    def ready(self) -> bool:
        """Tell whether a controller subscribes joint_states and publishes commands."""
        return self._subscribed() and self.command_subscription.get_publisher_count() > 0

    def _subscribed(self) -> bool:
        """Tell whether joint_states has its min_subscribers subscribers."""
        return self.joint_states_publisher.get_subscription_count() \
            >= self.parameters.values['min_subscribers']

    def start(self) -> None:
        """Publish the first step (lockstep)."""
        if not self.started:
            self.started = True
            if self.progress_subscription is not None and \
                    self.progress_subscription.get_publisher_count() > 0:
                self.recorder_attached = True
            if self.recorded_stamp is None:
                self.recorded_stamp = int(round(self.simulator.time * NANOSECONDS))
            self._publish_step()

    # -- lockstep flow control: a recorder that falls behind makes the simulation wait -------
    def _on_recorder_progress(self, data: bytes) -> None:
        self.recorded_stamp = decode_clock(data)
        self.recorder_attached = True
        if self.awaiting_recorder and not self._recorder_behind():
            self.awaiting_recorder = False
            self._publish_step()

    def _recorder_behind(self) -> bool:
        """Tell whether the next step is more than RECORDER_WINDOW steps after the recorded."""
        if not self.recorder_attached or self.recorded_stamp is None:
            return False
        return int(round(self.simulator.time * NANOSECONDS)) - self.recorded_stamp > \
            RECORDER_WINDOW * self.simulator.period * NANOSECONDS

    def _publish_when_recorded(self) -> None:
        """Publish the next step now, or once the recorder has caught up (lockstep)."""
        if self._recorder_behind():
            self.awaiting_recorder = True
            self._published_at = time.monotonic()
            return
        self._publish_step()

    def _wait_for_recorder(self) -> None:
        """Run the lockstep watchdog while waiting: warn; do not wait for a recorder gone."""
        if self.progress_subscription.get_publisher_count() == 0:
            self.get_logger().warning('the recorder is gone: not waiting for it any more')
            self.recorder_attached = False
            self.awaiting_recorder = False
            self._publish_step()
        elif time.monotonic() - self._published_at > self.parameters.values['lockstep_timeout']:
            self.get_logger().warning(
                f'waiting for the recorder: it has recorded up to t = '
                f'{self.recorded_stamp / NANOSECONDS:.3f} s, the next step is t = '
                f'{self.simulator.time:.3f} s', throttle_duration_sec=5.0)

    def _lockstep_watchdog(self) -> None:
        if not self.started:
            if self.parameters.values['autostart'] and self.ready():
                self.start()
            return
        if self.awaiting_recorder:
            self._wait_for_recorder()
            return
        if self.in_dropout:
            if time.monotonic() - self._published_at > \
                    0.01 * self.parameters.values['lockstep_timeout']:
                self._advance()
                self._publish_when_recorded()
            return
        if self.awaiting_command and \
                time.monotonic() - self._published_at > self.parameters.values['lockstep_timeout']:
            if self.held_answer:  # the answer dropped as stale was this step's own
                self._take_command(self.command)
                return
            self.get_logger().warning(
                f'no command for t = {self.simulator.time:.3f} s within '
                f'{self.parameters.values["lockstep_timeout"]:g} s; publishing the step again',
                throttle_duration_sec=5.0)
            self.repeats += 1
            self._publish_step()

    def _on_command(self, data: bytes) -> None:
        try:
            values = decode_float64_array(data)
        except Exception as error:  # rclpy raises plain exceptions on malformed CDR
            values, problem = None, f'an undecodable command ({error})'
        if not (values is not None and len(values) == 1 and math.isfinite(values[0])):
            if values is not None:  # the message is built only for a refusal (hot path)
                problem = f'a command with data {values[:4]!r}'
            self.commands_ignored += 1
            self.get_logger().warning(
                f'ignored {problem}: need data = [trolley force in N], one finite number; '
                f'holding {self.command:g} N', throttle_duration_sec=1.0)
            return
        force = values[0]
        if self.lockstep and self.stale_answers:
            self.stale_answers -= 1
            if force == self.command:
                self.held_answer = self.awaiting_command  # or this step's (module docstring)
                return  # the repeated step's second answer
            self.stale_answers = 0  # in order: no earlier answer is still to come
        self._take_command(force)

    def _take_command(self, force: float) -> None:
        """Apply ``force`` from now on; in lockstep, end the step's wait with it."""
        self.held_answer = False
        if self.command_hook is not None:
            self.command_hook(force)
        self.command = force
        self.commands_received += 1
        self.last_command_time = self._plant_time()
        if self.watchdog_tripped:
            self.watchdog_tripped = False
            self.get_logger().info(f'commands are back: applying {force:g} N')
        if self.lockstep and self.awaiting_command:
            self.awaiting_command = False
            self.stale_answers, self.repeats = self.repeats, 0
            self._advance()
            self._publish_when_recorded()

    # -- free running ------------------------------------------------------------------
    def _free_running_step(self) -> None:
        if self.tick_hook is not None:
            self.tick_hook()
        if self.steps_published:
            self._advance()
        elif not self._subscribed():
            return  # the first step waits for its subscribers (a recorder started first)
        self._publish_step()

    # -- shared ------------------------------------------------------------------------
    def _plant_time(self) -> float:
        return self.simulator.time if self.sim_time else time.monotonic()

    def _watch_commands(self) -> None:
        """Run the drive watchdog (see the module docstring): zero force on a silent controller."""
        timeout = self.parameters.values['command_timeout']
        last = self.last_command_time
        if timeout <= 0.0 or last is None or self.watchdog_tripped:
            return
        silent = self._plant_time() - last
        if silent > timeout:
            self.watchdog_tripped = True
            self.get_logger().error(
                f'drive watchdog: no valid command for {silent:.3f} s (command_timeout = '
                f'{timeout:g} s): force {self.command:g} N -> 0 N (safe torque off)')
            self.command = 0.0

    def _advance(self) -> None:
        if self.finished:
            return
        self._watch_commands()
        try:
            self.simulator.advance(self.command)
        except SimulationDiverged as error:
            self.failed = str(error)
            self._finish()
            self.get_logger().error(f'simulation stopped: {error}')

    def _finish(self) -> None:
        self.finished = True
        if not self.done.done():
            self.done.set_result(not self.failed)

    @quiet_after_shutdown
    def _publish_step(self) -> None:
        if self.finished:
            return
        config = self.parameters.config
        simulator = self.simulator
        if self.parameters.values['stop_at_duration'] and \
                simulator.time > config.controller.initial_time + config.simulation.duration \
                + 0.5 * simulator.period:
            self._finish()
            wall = time.monotonic() - self._first_published_at
            self.get_logger().info(
                f'simulation finished: the last step was t = '
                f'{simulator.time - simulator.period:.3f} s ({self.steps_published} steps in '
                f'{wall:.2f} s of wall time, {self.steps_published / max(wall, 1e-9):.0f} '
                f'steps/s)')
            return
        if self.sim_time:
            self.stamp = stamp = int(round(simulator.time * NANOSECONDS))
            sec, nanosec = split_stamp(stamp)
            self.get_clock().set_ros_time_override(
                Time(nanoseconds=stamp, clock_type=ClockType.ROS_TIME))
            self.clock_publisher.publish(self.clock_encoder.encode((sec,), (nanosec,)))
        else:
            sec, nanosec = split_stamp(self.get_clock().now().nanoseconds)
        measured = simulator.measurement()
        self.in_dropout = measured is None
        if measured is not None:
            q1, dq1, q2, dq2 = measured
            self.joint_states_publisher.publish(self.joint_state_encoder.encode(
                (sec,), (nanosec,), (q1, q2), (dq1, dq2), (simulator.applied_force, 0.0)))
        self.disturbance_publisher.publish(
            self.float64_encoder.encode((simulator.disturbance_now(),)))
        if not self.steps_published:
            self._first_published_at = time.monotonic()
        self.steps_published += 1
        self.awaiting_command = self.lockstep and measured is not None
        self._published_at = time.monotonic()

    def _reconfigure(self, config: CraneConfig, names: set) -> None:
        """
        Apply crane, disturbance, fault and plant changes from the next step.

        A simulator: its crane changes at run time (the parameters that declare retune_plant),
        whatever the controller's state; the controller refuses its own while active.

        From the current state (:meth:`PlantSimulator.retune`: new links start as a rigid
        sway at the rope's angle at the trolley).
        """
        if 'joints' in names:
            self.joint_state_encoder = joint_state_encoder(self.parameters.values['joints'])
        at_run_time = self.parameters.at_run_time
        if any(RETUNE_PLANT in at_run_time.get(name, ()) for name in names):
            self.simulator.retune(config)
            self.get_logger().info('plant parameters changed; applied from the next step')


def main(args=None, signals=None) -> int:
    """``ros2 run crane_adaptive plant``."""
    from .runtime import run_nodes
    return run_nodes([PlantNode], args, signals=signals)
