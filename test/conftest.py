"""
Test-wide set-up: keep any DDS traffic on this machine, share simulations between tests.

The network rule: every process that imports rclpy runs with discovery limited to localhost
and an explicit domain. These are set here, before any test module can import rclpy, and the
node processes the tests start inherit them. The domain is reserved for this pytest process by
ROS 2's domain_coordinator (what launch_testing uses: it holds a port per domain for as long as
the run lasts), so no other test run on the machine shares it; the search starts at a random
domain, so a ros2 daemon or another participant left in a low domain is not met either.
"""

from contextlib import ExitStack
import os
import random

from crane_adaptive.nodes.runtime import FASTDDS_PROFILES, FASTDDS_PROFILES_VARIABLE
from domain_coordinator import domain_id


class _RandomStart:
    """domain_coordinator's selector, from a random domain on: 1..100, each once."""

    def __init__(self) -> None:
        self.value = random.randrange(100)

    def __call__(self) -> int:
        self.value += 1
        return self.value % 100 + 1


_RESERVATION = ExitStack()  # held until the interpreter exits
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ['ROS_DOMAIN_ID'] = str(_RESERVATION.enter_context(domain_id(_RandomStart())))
os.environ.setdefault('MPLBACKEND', 'Agg')
# The Fast DDS profile of the package's executables (a 50 ms heartbeat, so that a reliable
# sample is acknowledged in ms, not in up to 3 s), for the nodes run in-process here too.
os.environ.setdefault(FASTDDS_PROFILES_VARIABLE, str(FASTDDS_PROFILES))

from crane_adaptive.core.config import CraneConfig  # noqa: E402, I100 (after the domain)
from crane_adaptive.core.simulator import simulate  # noqa: E402
import pytest  # noqa: E402


@pytest.fixture(scope='session')
def paper_config() -> CraneConfig:
    return CraneConfig()


@pytest.fixture(scope='session')
def paper_run_200s(paper_config):
    """Run the paper scenario for 200 s at 100 Hz (shared by several tests)."""
    return simulate(paper_config, duration=200.0, rate=100.0)


@pytest.fixture(scope='session')
def paper_run_2000s(paper_config):
    """Run the paper scenario for 2000 s at 100 Hz (about 10 s of wall time)."""
    return simulate(paper_config, duration=2000.0, rate=100.0)


@pytest.fixture
def ros_context():
    """Give one test an rclpy Context of its own, initialised and shut down around it."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context)
    yield context
    rclpy.try_shutdown(context=context)


def pytest_terminal_summary(terminalreporter):
    """
    Sum up what the tests recorded.

    ``record_property('fuzz', counts)`` and ``record_property('trials', (pattern, trials,
    failures))`` (the signal trials).
    """
    totals = {'cases': 0, 'messages': 0, 'commands': 0}
    recorded = False
    trials = []
    for reports in terminalreporter.stats.values():
        for report in reports:
            if getattr(report, 'when', None) != 'call':
                continue
            for name, counts in getattr(report, 'user_properties', ()):
                if name == 'fuzz':
                    recorded = True
                    for key in totals:
                        totals[key] += counts.get(key, 0)
                elif name == 'trials':
                    trials.append(counts)
    if recorded:
        terminalreporter.write_line(
            f'fuzz: {totals["cases"]} cases, {totals["messages"]} messages, '
            f'{totals["commands"]} commands published')
    for pattern, count, failures in sorted(trials):
        terminalreporter.write_line(f'signal trials: {pattern}: {count} trials, '
                                    f'{failures} failures')
