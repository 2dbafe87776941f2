"""
What every executable shares: network defaults, the executor, the ``main()`` idiom.

Network defaults: DDS discovery stays on this machine (``ROS_AUTOMATIC_DISCOVERY_RANGE=
LOCALHOST``) in domain 42 unless the environment says otherwise. Set both explicitly to talk
to a crane on another host, e.g. ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET ROS_DOMAIN_ID=0``.
"""

import ctypes
import gc
import os
from pathlib import Path
import sys
import time
from typing import Callable, Optional, Sequence

from .signals import install_stop_signals, StopSignals

FASTDDS_PROFILES_VARIABLE = 'FASTRTPS_DEFAULT_PROFILES_FILE'  # Fast DDS 2.x (Jazzy)
FASTDDS_PROFILES = Path(__file__).with_name('fastdds_profiles.xml')
NETWORK_DEFAULTS = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_DOMAIN_ID': '42'}
EXECUTORS = ('events', 'single', 'multi')
DEFAULT_EXECUTOR = 'events'
SPIN_SLICE = 0.1  # s: the longest a stop signal waits to be seen by an idle spin
STOP_CHECK_PERIOD = 0.05  # s: the same for a spin that is never idle
QOS_DEPTH = 10  # the history depth of the subscriptions that take the newest sample
# Flow control of a recording (docs/ros.md, "Recording"). Every recorded topic's publisher and
# the recorder's subscriptions keep HISTORY_DEPTH samples (reliable, keep last): what a
# recorder that falls behind gets later instead of losing, 5 s of data at 100 Hz on the wall
# clock. In lockstep the plant never runs more than RECORDER_WINDOW steps ahead of the newest
# /clock the recorder reports (it reports every PROGRESS_EVERY), so that no history overflows
# (PROGRESS_EVERY < RECORDER_WINDOW < HISTORY_DEPTH).
HISTORY_DEPTH = 500
RECORDER_WINDOW = 100
PROGRESS_EVERY = 10
DESTROY_LIMIT = 2.0  # s: the longest run_nodes waits for rclpy to destroy the nodes
DELIVERY_LIMIT = 1.0  # s for the nodes' last samples to be acknowledged before the teardown
# s from the start of the teardown (executor shutdown, node destruction, rclpy shutdown) to the
# end of the process at the latest, with its own status, even if Python itself is stuck
TEARDOWN_LIMIT = 4.0


def apply_network_defaults() -> None:
    """
    Keep DDS on localhost in an explicit domain, unless the environment sets them.

    Also point Fast DDS at the package's profiles (a 50 ms heartbeat, so that the safe command
    is acknowledged within the controller's bound; fastdds_profiles.xml says why), unless the
    environment names a profiles file of its own.
    """
    for name, value in NETWORK_DEFAULTS.items():
        os.environ.setdefault(name, value)
    os.environ.setdefault(FASTDDS_PROFILES_VARIABLE, str(FASTDDS_PROFILES))


def make_executor(kind: str, context):
    """Build an executor: ``events`` (rclpy's EventsExecutor, fastest), ``single``, ``multi``."""
    from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    if kind == 'single':
        return SingleThreadedExecutor(context=context)
    if kind == 'multi':
        return MultiThreadedExecutor(context=context)
    raise ValueError(f'executor {kind!r} is not one of {list(EXECUTORS)}')


def quiet_garbage_collector() -> None:
    """
    Freeze what start-up allocated, so the cyclic collector's pauses stay short.

    Python's collector scans every tracked object in a full collection; the controller's
    worst update rose to 1.5-2.8 ms from it. Frozen objects are never scanned again.
    """
    gc.collect()
    gc.freeze()


def spin_until_shutdown(executor, context, until=None, timeout: Optional[float] = None,
                        stop: Optional[Callable[[], bool]] = None) -> None:
    """
    Spin until ``until`` is done, ``stop()`` holds, the context ends, or ``timeout`` s pass.

    ``until`` is a Future. In slices of SPIN_SLICE seconds, so that a stop signal (recorded
    by :mod:`.signals`, seen by ``stop``) ends the spin within one slice: the EventsExecutor's
    ``spin()`` would not return for it. An RCLError from a context shut down elsewhere surfaces as
    ExternalShutdownException.
    """
    from rclpy.executors import ExternalShutdownException
    from rclpy.impl.implementation_singleton import rclpy_implementation
    from rclpy.task import Future

    future = Future() if until is None else until
    deadline = None if timeout is None else time.monotonic() + timeout
    while context.ok() and not future.done() and not (stop is not None and stop()):
        remaining = SPIN_SLICE if deadline is None \
            else min(SPIN_SLICE, deadline - time.monotonic())
        if remaining <= 0.0:
            return
        try:
            executor.spin_until_future_complete(future, remaining)
        except rclpy_implementation.RCLError as error:
            if context.ok():
                raise
            raise ExternalShutdownException() from error


def until_done_or_stopped(node, signals: StopSignals, done=None):
    """
    Return a Future completed by ``done`` (with its result) or by a stop signal (with None).

    The signal is seen by a timer of ``node`` (STOP_CHECK_PERIOD, steady clock): a spin that is
    never idle (a lockstep simulation) does not return at its timeout, but it does run the
    timer, which completes the Future. (The EventsExecutor takes no guard conditions, and
    completing a Future from inside the signal handler would re-enter the executor.)
    """
    from rclpy.clock import Clock, ClockType
    from rclpy.task import Future

    until = Future()

    def complete(result) -> None:
        if not until.done():
            until.set_result(result)

    if done is not None:
        done.add_done_callback(lambda future: complete(future.result()))

    def check() -> None:
        if signals.requested:
            complete(None)

    node.create_timer(STOP_CHECK_PERIOD, check, clock=Clock(clock_type=ClockType.STEADY_TIME))
    check()
    return until


def init_rclpy(args: Optional[list] = None, signals: Optional[StopSignals] = None,
               context=None) -> StopSignals:
    """
    ``rclpy.init`` without rclpy's signal handlers; ours (:mod:`.signals`) record the stop.

    Returns the installed :class:`StopSignals`. Arguments rcl refuses raise ConfigError.
    """
    apply_network_defaults()
    stop = signals if signals is not None else install_stop_signals()
    import rclpy
    from rclpy.impl.implementation_singleton import rclpy_implementation
    from rclpy.signals import SignalHandlerOptions

    from ..core.config import ConfigError

    try:
        rclpy.init(args=args, context=context, signal_handler_options=SignalHandlerOptions.NO)
    except (rclpy_implementation.RCLInvalidROSArgsError, rclpy_implementation.RCLError) as error:
        raise ConfigError(f'cannot start rclpy: {rcl_message(error)}') from error
    return stop


def rcl_message(error) -> str:
    """Return rcl's error message on one line, without the C source location it ends with."""
    import re

    return re.sub(r',? at \S+:\d+', '', ' '.join(str(error).split())).strip()


def destroy_on_failure(init):
    """
    Wrap a node's ``__init__``: if it raises once the node exists, destroy the node, re-raise.

    A half-built node that is left to the garbage collector unregisters its name's /rosout
    publisher whenever it is collected, so that the logs of a later node of the same name
    (a controller started again in-process) silently stop reaching /rosout.
    """
    import functools

    @functools.wraps(init)
    def guarded(node, *arguments, **keywords):
        try:
            init(node, *arguments, **keywords)
        except BaseException:
            try:
                node.destroy_node()
            except Exception:  # the node did not get far enough to have anything to destroy
                pass
            raise

    return guarded


def quiet_after_shutdown(method):
    """
    Wrap a node method that publishes: after the context is shut down, drop its RCLError.

    On SIGINT/SIGTERM the context goes down while a callback may still be running; its
    publish then fails with "publisher's context is invalid", which the executor would log as
    a fatal callback exception. The message could not have been delivered anyway.
    """
    import functools

    from rclpy.impl.implementation_singleton import rclpy_implementation

    @functools.wraps(method)
    def guarded(node, *arguments, **keywords):
        try:
            return method(node, *arguments, **keywords)
        except rclpy_implementation.RCLError:
            if node.context.ok():
                raise
            return None

    return guarded


def take_over_clock(node):
    """
    Detach rclpy's TimeSource from ``node`` (the caller sets its clock); return the clock.

    rclpy's TimeSource deserializes every /clock message into Python objects: with three
    nodes on simulated time that was a third of the lockstep loop's cost. The clock keeps ROS
    time active; ``use_sim_time`` is then read once, at start-up.
    """
    node._time_source.detach_node()
    return node.get_clock()


def follow_clock(node, on_tick: Optional[Callable[[int], None]] = None):
    """
    Under ``use_sim_time``, drive ``node``'s clock from /clock (raw, reliable).

    ``on_tick(stamp_ns)`` runs after the clock is set. Returns the subscription, or None on
    the wall clock.
    """
    if not node.get_parameter('use_sim_time').value:
        return None
    from rclpy.clock_type import ClockType
    from rclpy.time import Time
    from rosgraph_msgs.msg import Clock

    from .messages import decode_clock

    clock = take_over_clock(node)

    def tick(data: bytes) -> None:
        stamp = decode_clock(data)
        clock.set_ros_time_override(Time(nanoseconds=stamp, clock_type=ClockType.ROS_TIME))
        if on_tick is not None:
            on_tick(stamp)
    return node.create_subscription(Clock, '/clock', tick, QOS_DEPTH, raw=True)


def run_nodes(factories: Sequence[Callable], args: Optional[list] = None,
              executor_kind: Optional[str] = None,
              signals: Optional[StopSignals] = None) -> int:
    """
    Run the ``main()`` idiom: init, build the nodes, spin until stopped, stop safely, clean up.

    It stops on SIGINT or SIGTERM (exit status 0), or when a node's ``done`` Future completes
    (status 0 if its result is true, else 1: the plant at the end of its simulation). Before the
    nodes are destroyed, each node's ``stop_safely(spin)`` (if it has one) runs with the
    executor still spinning: the controller sends its safe command there and waits for it to be
    delivered, and the recorder closes its file; then every publisher's last samples are
    awaited (:func:`await_delivery`, DELIVERY_LIMIT s at most). The teardown after it (DDS
    entities only) ends the process with its status within TEARDOWN_LIMIT s, whatever rclpy
    does meanwhile.
    A configuration error while building a node is reported on stderr with exit status 2.
    A node class whose callbacks take the message info (``TAKES_MESSAGE_INFO``, the recorder)
    is spun on a SingleThreadedExecutor where the EventsExecutor was asked for. Neither a
    signal nor a second one during the stop raises anywhere.
    """
    from ..core.config import ConfigError

    try:
        stop = init_rclpy(args, signals)
    except ConfigError as error:
        print(f'{program_name(args)}: {error}', file=sys.stderr)
        return 2
    import rclpy
    from rclpy.executors import ExternalShutdownException

    context = rclpy.get_default_context()
    kind = executor_kind or os.environ.get('CRANE_ADAPTIVE_EXECUTOR', DEFAULT_EXECUTOR)
    if kind == 'events' and any(getattr(factory, 'TAKES_MESSAGE_INFO', False)
                                for factory in factories):
        kind = 'single'  # Jazzy's EventsExecutor cannot pass the message info (SystemError)
    nodes = []
    status = 0
    executor = None
    try:
        executor = make_executor(kind, context)
        for factory in factories:
            if stop.requested:
                break
            node = factory()
            nodes.append(node)
            executor.add_node(node)
        quiet_garbage_collector()
        done = [node.done for node in nodes if getattr(node, 'done', None) is not None]
        if nodes:
            until = until_done_or_stopped(nodes[0], stop, done[0] if done else None)
            spin_until_shutdown(executor, context, until, stop=lambda: stop.requested)
        if done and done[0].done() and not stop.requested:
            status = 0 if done[0].result() else 1
    except ConfigError as error:
        print(f'{program_name(args)}: invalid parameters: {error}', file=sys.stderr)
        status = 2
    except ExternalShutdownException:
        pass
    finally:
        for node in nodes:
            if hasattr(node, 'stop_safely') and context.ok():
                node.stop_safely(lambda seconds: _spin_for(executor, context, seconds))
        if context.ok():
            await_delivery(nodes, DELIVERY_LIMIT)
        # The safe command is out and acknowledged, a recording is closed: from here on only
        # DDS entities are released, and a hang there must not keep the process (see below).
        sys.stdout.flush()
        sys.stderr.flush()
        disarm = end_process_after(TEARDOWN_LIMIT, status)
        try:
            # The executor lets go of the nodes before they are destroyed: destroying a node
            # that the EventsExecutor still holds could wait for ever on an entity's handle
            # (seen once in 100 trials, in rclpy's event_handler.__exit__).
            if executor is not None:
                for node in nodes:
                    executor.remove_node(node)
                executor.shutdown(timeout_sec=1.0)
            if not destroy_within(nodes, DESTROY_LIMIT):
                # rclpy's teardown can wait for ever on an entity still marked in use (1 trial
                # in about 200 of test_stop_processes, in Node.destroy_node).
                print(f'crane_adaptive: the nodes did not finish destroying their DDS entities '
                      f'within {DESTROY_LIMIT:g} s; ending the process without waiting',
                      file=sys.stderr, flush=True)
                sys.stdout.flush()
                os._exit(status)
            rclpy.try_shutdown()
        finally:
            disarm()
    return status


def await_delivery(nodes: Sequence, limit: float) -> bool:
    """
    Wait until every publisher of ``nodes`` has its samples acknowledged, ``limit`` s at most.

    A reliable publisher destroyed with samples not yet acknowledged loses them for its
    subscribers: a recorder stopped at the same time (a launch ends every process at once)
    would miss the last ones. Returns whether all were acknowledged in time.
    """
    from rclpy.duration import Duration

    deadline = time.monotonic() + limit
    for node in nodes:
        for publisher in node.publishers:
            remaining = deadline - time.monotonic()
            if remaining <= 0.0 or not publisher.wait_for_all_acked(
                    Duration(nanoseconds=int(remaining * 1e9))):
                return False
    return True


def program_name(args: Optional[list] = None) -> str:
    """Return the executable's name (``controller``), from ``args`` or sys.argv."""
    argv = sys.argv if args is None else args
    return Path(argv[0]).name if argv and argv[0] else 'crane_adaptive'


class _TimeSpec(ctypes.Structure):
    _fields_ = [('tv_sec', ctypes.c_long), ('tv_nsec', ctypes.c_long)]


class _TimerSpec(ctypes.Structure):  # struct itimerspec
    _fields_ = [('it_interval', _TimeSpec), ('it_value', _TimeSpec)]


class _SignalEvent(ctypes.Structure):  # struct sigevent (Linux, 64 bytes), SIGEV_THREAD members
    _fields_ = [('sigev_value', ctypes.c_void_p), ('sigev_signo', ctypes.c_int),
                ('sigev_notify', ctypes.c_int), ('sigev_notify_function', ctypes.c_void_p),
                ('sigev_notify_attributes', ctypes.c_void_p), ('padding', ctypes.c_byte * 32)]


_SIGEV_THREAD = 2
_CLOCK_MONOTONIC = 1


def end_process_after(seconds: float, status: int) -> Callable[[], None]:
    """
    End the process with ``status`` in ``seconds`` unless the returned function is called first.

    rclpy's ``Node.destroy_node`` can also block for ever in C++ *holding the GIL* (1 of about
    300 stop trials in test_stop_processes: the plant in ``destroy_when_not_in_use``, the main
    thread unable to return from destroy_within's join). Then no Python runs again, neither
    destroy_within's limit nor a ``threading.Timer``, and only faulthandler's last resort (exit
    status 1, after 15 s) ended the process. This timer needs no Python: a POSIX timer whose
    notification (SIGEV_THREAD) is libc's ``_exit`` itself, called by glibc on a thread of its
    own with ``status`` as argument. Where it cannot be armed (not glibc), nothing is armed.
    """
    try:
        libc = ctypes.CDLL(None)
        event = _SignalEvent(sigev_value=status, sigev_notify=_SIGEV_THREAD,
                             sigev_notify_function=ctypes.cast(libc._exit, ctypes.c_void_p))
        timer = ctypes.c_void_p()
        if libc.timer_create(_CLOCK_MONOTONIC, ctypes.byref(event), ctypes.byref(timer)):
            return lambda: None
        whole = int(seconds)
        expiry = _TimerSpec(it_value=_TimeSpec(whole, int((seconds - whole) * 1e9)))
        if libc.timer_settime(timer, 0, ctypes.byref(expiry), None):
            libc.timer_delete(timer)
            return lambda: None
    except (AttributeError, OSError):
        return lambda: None
    return lambda: libc.timer_delete(timer)


def destroy_within(nodes: Sequence, seconds: float) -> bool:
    """
    Destroy ``nodes`` in order on a thread of its own; return False if not done in ``seconds``.

    An exception from ``destroy_node`` is raised here, in the caller's thread.
    """
    import threading

    failure: list = []

    def destroy() -> None:
        try:
            for node in nodes:
                node.destroy_node()
        except BaseException as error:  # re-raised in the caller's thread
            failure.append(error)

    worker = threading.Thread(target=destroy, name='destroy_nodes', daemon=True)
    worker.start()
    worker.join(seconds)
    if worker.is_alive():
        return False
    if failure:
        raise failure[0]
    return True


def _spin_for(executor, context, seconds: float) -> None:
    """Spin ``executor`` up to ``seconds`` (0: handle what is ready), quietly after shutdown."""
    from rclpy.executors import ExternalShutdownException
    from rclpy.impl.implementation_singleton import rclpy_implementation
    from rclpy.task import Future

    if not context.ok():
        return
    try:
        executor.spin_until_future_complete(Future(), max(seconds, 0.0))
    except (ExternalShutdownException, rclpy_implementation.RCLError):
        pass
