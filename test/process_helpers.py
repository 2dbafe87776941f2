"""
Helpers shared by the tests that run the installed executables as real OS processes.

The processes inherit the test run's network settings (conftest: localhost, a domain of its
own). :func:`finish` never lets a process outlive the test, and :func:`problems` is the one
definition of a clean exit: status 0 and none of :data:`BAD_OUTPUT` in what it printed.
"""

import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import pytest

BIN = Path(sys.executable).parent
# A traceback, a C++ abort (pybind11's KeyboardInterrupt), an executor's fatal callback log.
BAD_OUTPUT = ('Traceback', 'terminate called', '[FATAL]', 'Aborted', 'KeyboardInterrupt')


def executable(name: str) -> str:
    """Return the path of the installed executable ``name``; skip the test without it."""
    path = BIN / name
    if not path.exists():
        pytest.skip(f'{name} is not installed in {BIN} (make install)')
    return str(path)


def start(command: list, **kwargs) -> subprocess.Popen:
    """Start ``command`` with its output captured (text, stderr into stdout)."""
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'  # conftest
    return subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            stdin=subprocess.DEVNULL, text=True, **kwargs)


def finish(process: subprocess.Popen, timeout: float = 20.0) -> tuple:
    """Wait for ``process``; return (exit status, output); kill it if it does not end."""
    try:
        output, _ = process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        where = threads_of(process.pid)
        process.send_signal(signal.SIGUSR1)  # the executables dump every thread's stack on it
        time.sleep(0.5)
        process.kill()
        output, _ = process.communicate()
        return f'did not exit; its threads then:\n{where}', output
    return process.returncode, output


def threads_of(pid: int) -> str:
    """Describe each thread of ``pid``: name, scheduler state, and where it waits in the kernel."""
    lines = []
    for task in sorted(Path(f'/proc/{pid}/task').glob('*'), key=lambda path: int(path.name)):
        try:
            name = (task / 'comm').read_text().strip()
            state = next(line.split(None, 1)[1] for line in
                         (task / 'status').read_text().splitlines() if line.startswith('State:'))
            channel = (task / 'wchan').read_text().strip()
        except (OSError, StopIteration):
            continue
        lines.append(f'  {task.name} {name}: {state}, in {channel or "-"}')
    return '\n'.join(lines) or '  (no threads: the process had ended)'


def stop(process: subprocess.Popen, sig, timeout: float = 20.0) -> tuple:
    """Send ``sig`` (if the process still runs) and :func:`finish` it."""
    if process.poll() is None:
        process.send_signal(sig)
    return finish(process, timeout)


def problems(name: str, status, output: str) -> list:
    """List what is not a clean exit of process ``name``: a status other than 0, BAD_OUTPUT."""
    found = [f'{name}: exit status {status}'] if status != 0 else []
    found += [f'{name}: {marker!r} in its output' for marker in BAD_OUTPUT if marker in output]
    return [f'{problem}\n{output[-3000:]}' for problem in found]
