r"""
Every command of the README's and the docs' code blocks runs as documented.

Each fenced code block of :data:`PAGES` is marked, on the line before its opening fence, with an
HTML comment (invisible on the rendered page) that says what the test does with it:

``<!-- doc-test: run [OPTION ...] -->``
    Its commands run, in order, as one bash script (``set -e``) in a fresh folder that holds
    links to the tree's ``.venv``, ``config``, ``launch`` ... (and the page's ``file`` blocks),
    with ``.venv/bin`` first on PATH, ``AMENT_PREFIX_PATH`` at the venv (as docs/ros.md sets
    it) and the test run's network settings: a ``ROS_DOMAIN_ID=N`` in a command is replaced
    by the test's domain. Every command must exit 0 and print no traceback. A ``sh`` block's
    commands are its lines (``\`` continues one); a ``console`` block's are its ``$`` lines
    (the rest is output); a ``python`` block is one script. Options (shell words):

    ``append=TEXT`` / ``append.N=TEXT``
        appended to every command / to command N (1-based): the short duration of a run that
        is long as documented (the last ``-p`` or option wins).
    ``skip.N=REASON``
        command N is not run, for the reason given (counted as not runnable).
    ``ready.N=SHELL``
        command N is a server: it runs in the background (so does a command ending in ``&``)
        until the block's end, when it gets SIGINT (Ctrl-C) and must exit 0; the block waits
        until the shell condition SHELL holds (its output is in ``doc-test-N.log``);
        ``node_listed NODE`` there holds once ``ros2 node list`` lists NODE.
    ``beside=CMD;CMD``
        processes the commands need running (a plant for a controller), started first and
        stopped like a server.
    ``nodes=NODE,NODE``
        before the first command, wait until ``ros2 node list`` lists these nodes.
    ``port=N``
        N in each command is replaced by a free port (one per command).
    ``writes=GLOB,GLOB``
        files the block must leave in its folder (non-empty; an ``.mcap`` one readable).
    ``stress``
        a long block: ``make stress`` runs it, ``make test`` does not.

``<!-- doc-test: skip REASON -->``
    Not run, with why (a real crane, a synopsis, the test suite itself).
``<!-- doc-test: file NAME -->``
    The block is the file NAME, written into the folder of every block of its page.
``<!-- doc-test: same-as PAGE -->``
    The block is the same text as a runnable block of PAGE (run there).

An unmarked block fails :func:`test_every_code_block_is_marked`.
"""

from dataclasses import dataclass, field
import os
from pathlib import Path
import re
import shlex
import signal
import socket
import subprocess
import sys
import textwrap
from typing import Optional

from mcap.reader import make_reader
from process_helpers import BAD_OUTPUT, BIN
import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = ('README.md', 'docs/usage.md', 'docs/ros.md', 'docs/hardware.md')
# What a block's folder links to from the tree (the venv, what the commands read, and what
# `make demo` checks its venv against); never docs/ or runs/, which the commands could write.
LINKED = ('.venv', 'config', 'launch', 'urdf', 'foxglove', 'crane_adaptive', 'Makefile',
          'requirements.txt', 'setup.py', 'setup.cfg', 'pyproject.toml', 'package.xml')
MARKER = re.compile(r'^\s*<!--\s*doc-test:\s*(.*?)\s*-->\s*$')
FENCE = re.compile(r'^(\s*)```(\w*)\s*$')
BLOCK_TIMEOUT = 600.0  # a guard against a hang only: a block takes seconds (minutes when loaded)
READY_TIMEOUT = 180.0  # a guard too: ros2 node list takes seconds on a loaded machine


@dataclass
class Block:
    """One fenced code block of a page and its doc-test marker."""

    page: str
    line: int
    language: str
    text: str
    marker: Optional[str]
    kind: str = ''
    argument: str = ''
    options: dict = field(default_factory=dict)

    @property
    def name(self) -> str:
        """Return ``page:line`` (the opening fence's line)."""
        return f'{self.page}:{self.line}'


def parse_marker(block: Block) -> None:
    """Read the block's marker into kind, argument (a reason, a name) and options."""
    if block.marker is None:
        return
    block.kind, _, rest = block.marker.partition(' ')
    if block.kind == 'run':  # shell words
        for word in shlex.split(rest):
            key, _, value = word.partition('=')
            block.options[key] = value
    else:  # a reason, a name: as written
        block.argument = rest.strip()


def blocks_of(page: str) -> list:
    """Return the fenced code blocks of ``page`` with their markers."""
    lines = (ROOT / page).read_text(encoding='utf-8').splitlines()
    blocks, index = [], 0
    while index < len(lines):
        opening = FENCE.match(lines[index])
        if not opening:
            index += 1
            continue
        indent, language = opening.groups()
        end = next(i for i in range(index + 1, len(lines)) if lines[i].strip() == '```')
        previous = next((lines[i] for i in range(index - 1, -1, -1) if lines[i].strip()), '')
        marker = MARKER.match(previous)
        text = textwrap.dedent('\n'.join(lines[index + 1:end])) + '\n'
        block = Block(page, index + 1, language, text, marker.group(1) if marker else None)
        parse_marker(block)
        blocks.append(block)
        index = end + 1
    return blocks


BLOCKS = [block for page in PAGES for block in blocks_of(page)]


def commands_of(block: Block) -> list:
    """Return the commands of a runnable block (see the module docstring)."""
    if block.language == 'python':
        return [f"python - <<'DOC_TEST_PYTHON'\n{block.text}DOC_TEST_PYTHON"]
    lines = block.text.splitlines()
    if block.language == 'console':
        joined, keep = [], False
        for line in lines:
            if line.startswith('$ '):
                joined.append(line[2:])
                keep = line.endswith('\\')
            elif keep:
                joined[-1] += '\n' + line
                keep = line.endswith('\\')
        lines = joined
    commands, current = [], ''
    for line in lines:
        current += line + '\n'
        if line.endswith('\\'):
            continue
        command = re.sub(r'\s+#\s.*$', '', current.strip())  # a trailing comment
        if command and not command.startswith('#'):
            commands.append(command)
        current = ''
    return commands


def free_port() -> int:
    """Return a TCP port free on localhost now."""
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        return probe.getsockname()[1]


def wait_until(condition: str, what: str, server: bool = False) -> str:
    """Return the bash loop that polls ``condition`` until it holds (fails at the deadline)."""
    alive = ' kill -0 "${servers[-1]}" || { echo "doc-test: ended before ' + what \
        + '"; exit 1; };' if server else ''
    return (f'deadline=$((SECONDS + {READY_TIMEOUT:.0f})); until {condition}; do'
            f' [ $SECONDS -lt $deadline ] || {{ echo {shlex.quote(f"doc-test: not {what}")};'
            f' exit 1; }};{alive} sleep 0.2; done')


def script_of(block: Block, domain: str) -> tuple:
    """Return the bash script that runs ``block`` and the number of commands it runs."""
    options = block.options
    lines = ['set -e -m -o pipefail', 'servers=()',
             'stop_servers() { for pid in "${servers[@]}"; do kill -INT -- "-$pid" 2>/dev/null'
             ' || true; done; }',
             'finish() { status=$?; stop_servers; for pid in "${servers[@]}"; do'
             ' wait "$pid" || { echo "doc-test: a server exited $?"; status=1; }; done;'
             ' for log in doc-test-*.log; do [ -e "$log" ] && { echo "== $log"; cat "$log"; };'
             ' done;' + (' ros2 daemon stop >/dev/null 2>&1;' if 'ros2 ' in block.text else '')
             + ' exit $status; }',
             'trap finish EXIT',
             # grep reads the whole list: `grep -q` would close the pipe on ros2 (BrokenPipeError)
             'node_listed() { ros2 node list 2>/dev/null | grep -x -- "$1" >/dev/null; }']
    background = [command for command in options.get('beside', '').split(';') if command.strip()]
    for number, command in enumerate(background, 1):
        lines.append(f'{command} > doc-test-beside-{number}.log 2>&1 &')
        lines.append('servers+=($!)')
    for node in (name for name in options.get('nodes', '').split(',') if name):
        lines.append(wait_until(f'node_listed {shlex.quote(node)}', node))
    ran = 0
    for number, command in enumerate(commands_of(block), 1):
        if f'skip.{number}' in options:
            continue
        ran += 1
        assert 'SUBNET' not in command, f'{block.name}: command {number} leaves localhost'
        command = re.sub(r'ROS_DOMAIN_ID=\d+', f'ROS_DOMAIN_ID={domain}', command)
        if 'port' in options:  # a port of its own: a server may still hold the last one
            command = command.replace(options['port'], str(free_port()))
        server = command.endswith('&') or f'ready.{number}' in options
        command = command.rstrip('&').rstrip()
        appended = (options.get('append', ''), options.get(f'append.{number}', ''))
        extra = ' '.join(text for text in appended if text)
        if extra:
            command += ' ' + extra
        lines.append(f'echo {shlex.quote(f"doc-test: [{number}] {command}")}')
        if server:
            lines.append(f'{command} > doc-test-{number}.log 2>&1 &')
            lines.append('servers+=($!)')
            condition = options.get(f'ready.{number}')
            if condition:
                lines.append(wait_until(condition, f'[{number}] ready', server=True))
        else:
            lines.append(command)
    return '\n'.join(lines) + '\n', ran


def folder_for(block: Block, path: Path) -> Path:
    """Make ``path`` the block's fresh folder: links to the tree, the page's files."""
    path.mkdir()
    for name in LINKED:
        (path / name).symlink_to(ROOT / name)
    for other in BLOCKS:
        if other.page == block.page and other.kind == 'file':
            (path / other.argument).write_text(other.text, encoding='utf-8')
    return path


def kill_session(session: int) -> None:
    """SIGKILL every process of ``session``, the script's (its servers: groups of their own)."""
    for stat in Path('/proc').glob('[0-9]*/stat'):
        try:
            fields = stat.read_text().rsplit(')', 1)[1].split()
        except OSError:
            continue
        if int(fields[3]) == session:  # the fields after the name: state, ppid, pgrp, session
            try:
                os.kill(int(stat.parent.name), signal.SIGKILL)
            except ProcessLookupError:
                pass


def check_written(folder: Path, pattern: str) -> list:
    """List what is wrong with the files ``pattern`` names in ``folder``."""
    found = sorted(folder.glob(pattern))
    if not found:
        return [f'{pattern}: no such file']
    problems = []
    for path in found:
        if path.stat().st_size == 0:
            problems.append(f'{path.relative_to(folder)}: empty')
        elif path.suffix == '.mcap':
            with path.open('rb') as stream:
                summary = make_reader(stream).get_summary()
            if summary is None or not summary.statistics.message_count:
                problems.append(f'{path.relative_to(folder)}: no messages in its summary')
    return problems


def test_every_code_block_is_marked():
    """Each code block says whether it runs, and why not if not; the counts are printed."""
    kinds = {'run', 'skip', 'file', 'same-as'}
    unmarked = [block.name for block in BLOCKS if block.kind not in kinds]
    assert not unmarked, f'code blocks without a <!-- doc-test: ... --> marker: {unmarked}'
    for block in BLOCKS:
        if block.kind == 'skip':
            assert block.argument, f'{block.name}: skip without a reason'
        if block.kind == 'run':
            numbers = range(1, len(commands_of(block)) + 1)
            for key, value in block.options.items():
                base, _, number = key.partition('.')
                assert base in ('append', 'skip', 'ready', 'beside', 'nodes', 'port',
                                'writes', 'stress'), f'{block.name}: unknown option {key}'
                assert not number or int(number) in numbers, f'{block.name}: no command {key}'
                assert base != 'skip' or value, f'{block.name}: {key} without a reason'
        if block.kind == 'same-as':
            assert any(other.page == block.argument and other.kind == 'run'
                       and other.text == block.text for other in BLOCKS), block.name
    run = sum(len(commands_of(block)) - sum(key.startswith('skip.') for key in block.options)
              for block in BLOCKS if block.kind == 'run')
    skipped = [f'{block.name}: {block.argument}' for block in BLOCKS if block.kind == 'skip']
    skipped += [f'{block.name} [{key[5:]}]: {value}' for block in BLOCKS
                if block.kind == 'run' for key, value in block.options.items()
                if key.startswith('skip.')]
    print(f'{run} documented commands run; not runnable:', *skipped, sep='\n  ')
    assert run > 0


RUNNABLE = [pytest.param(block, id=block.name,
                         marks=[pytest.mark.trials] if 'stress' in block.options else [])
            for block in BLOCKS if block.kind == 'run']


@pytest.mark.parametrize('block', RUNNABLE)
def test_the_documented_commands_run(block, tmp_path):
    """The block's commands exit 0 without a traceback and leave the files they say."""
    if 'stress' in block.options and not os.environ.get('CRANE_TRIALS'):
        pytest.skip('a long documented block: make stress runs it')
    assert (BIN / 'ros2').exists(), \
        f'the ros2 command line is not in {BIN}: make install (ROS2_TOOLS=DIR)'
    folder = folder_for(block, tmp_path / 'work')
    script, ran = script_of(block, os.environ['ROS_DOMAIN_ID'])
    assert ran > 0
    environment = dict(os.environ, PATH=f'{folder / ".venv" / "bin"}:{os.environ["PATH"]}',
                       AMENT_PREFIX_PATH=str(folder / '.venv'), PYTHONUNBUFFERED='1')
    for variable in ('MAKEFLAGS', 'MFLAGS', 'MAKELEVEL'):  # not a sub-make of make test
        environment.pop(variable, None)
    if any(command.startswith('make ') for command in commands_of(block)):
        # the folder's Makefile would rebuild the venv it links to: it must be up to date
        assert subprocess.run(['make', '-q', '.venv/.installed'], cwd=ROOT, env=environment,
                              capture_output=True).returncode == 0, \
            f'{block.name}: .venv is older than its sources: make install first'
    process = subprocess.Popen(['bash', '-c', script], cwd=folder, env=environment,
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                               start_new_session=True)
    try:
        output, _ = process.communicate(timeout=BLOCK_TIMEOUT)
    except subprocess.TimeoutExpired:
        kill_session(process.pid)
        output, _ = process.communicate()
        pytest.fail(f'{block.name}: still running after {BLOCK_TIMEOUT:g} s\n{output[-4000:]}')
    finally:
        kill_session(process.pid)  # anything the script left behind
    assert process.returncode == 0, f'{block.name}: exit status {process.returncode}\n' \
        f'{script}\n{output[-6000:]}'
    bad = [marker for marker in BAD_OUTPUT if marker in output]
    first = max(min((output.index(marker) for marker in bad), default=0) - 3000, 0)
    assert not bad, f'{block.name}: {bad} in the output:\n{output[first:first + 6000]}'
    problems = [problem for pattern in block.options.get('writes', '').split(',') if pattern
                for problem in check_written(folder, pattern)]
    assert not problems, f'{block.name}: {problems}\n{output[-3000:]}'


if __name__ == '__main__':  # print the scripts (python test/test_documented_commands.py)
    for runnable in BLOCKS:
        if runnable.kind == 'run':
            print(f'# {runnable.name}\n{script_of(runnable, "0")[0]}', file=sys.stdout)
