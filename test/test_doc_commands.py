# Copyright 2026 The hasel_ros authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
The shell blocks of README.md and doc/*.md run as written (doc/testing.md).

Each fenced ``bash``/``sh``/``console``/``shell`` block runs in a fresh
``bash -e`` with tools/env.sh sourced, in a temporary directory that links
the checkout's files (so ``config/...`` and ``tools/env.sh`` are where the
README says, and what a block writes stays there), on the test's own ROS
domain; the whole process group is stopped afterwards.  HTML comments
right before a block's fence change that:

- ``<!-- doc-test: skip (REASON) -->``: not run, for REASON;
- ``<!-- doc-test: in the checkout (REASON) -->``: run in the checkout itself;
- ``<!-- doc-test: prints "TEXT" -->``: its output must contain TEXT.

Every block, run or not, names the tools one way: ``"$HASEL_ROS_BIN"/predict``
where they run here, ``ros2 run hasel_ros predict`` on a full ROS install.
"""

from dataclasses import dataclass
import os
from pathlib import Path
import re
import shlex
import signal
import subprocess
import time

import pytest

REPO = Path(__file__).resolve().parent.parent
PAGES = [REPO / 'README.md', *sorted((REPO / 'doc').glob('*.md'))]
SHELLS = ('bash', 'sh', 'console', 'shell')
TOOLS = ('predict', 'simulate', 'analyze', 'sweep', 'identify', 'emulator', 'plant', 'command',
         'observer', 'bringup', 'record')
"""The executables of setup.py's console_scripts."""

MARK = re.compile(r'^<!-- doc-test: (?P<kind>skip|in the checkout|prints) (?P<argument>.*) -->$')
TOOL_PATH = re.compile(r'"\$HASEL_ROS_BIN"/(?:' + '|'.join(TOOLS) + r')\b')
HEREDOC = re.compile(r"<<-?\s*'?(\w+)'?")
COMMAND_START = {'&&', '||', '|', ';', '&', '(', '$(', 'then', 'do', 'else'}
WRAPPERS = {'time', 'timeout', 'chrt', 'nohup', 'env', 'exec', 'sudo', 'taskset', 'nice'}
"""Commands that run the command after their options (and numbers, signal names)."""
BLOCK_TIMEOUT = 120.0
"""s a block may take; the longest, ./run_demo.sh, takes about 25 s."""

STOP_TIMEOUT = 10.0
"""s the processes a block left running have after SIGINT before SIGKILL."""


@dataclass
class Block:
    """A fenced shell block: where it is, its text and its marks."""

    page: str
    line: int
    text: str
    marks: dict

    def __str__(self):
        return f'{self.page}:{self.line}'


def shell_blocks(path):
    """Return the fenced shell blocks of a markdown page, with the marks before each."""
    lines = path.read_text().splitlines()
    blocks, index = [], 0
    while index < len(lines):
        fence = re.match(r'^```(\w*)\s*$', lines[index])
        if not fence:
            index += 1
            continue
        end = next(k for k in range(index + 1, len(lines)) if lines[k].startswith('```'))
        if fence.group(1) in SHELLS:
            marks, above = {}, index - 1
            while above >= 0 and lines[above].startswith('<!-- doc-test:'):
                match = MARK.match(lines[above])
                assert match, f'{path.name}:{above + 1}: not a doc-test mark: {lines[above]}'
                marks.setdefault(match['kind'], []).append(match['argument'])
                above -= 1
            blocks.append(Block(str(path.relative_to(REPO)), index + 1,
                                '\n'.join(lines[index + 1:end]) + '\n', marks))
        index = end + 1
    return blocks


BLOCKS = [block for page in PAGES for block in shell_blocks(page)]


def command_lines(text):
    """Yield the command lines of a shell block: continuations joined, heredocs left out."""
    pending, heredoc = '', None
    for line in text.splitlines():
        if heredoc:
            heredoc = None if line.strip() == heredoc else heredoc
            continue
        if line.endswith('\\'):
            pending += line[:-1] + ' '
            continue
        line, pending = pending + line, ''
        opened = HEREDOC.search(line)
        heredoc = opened.group(1) if opened else None
        yield line


def command_words(line):
    """Return the words of a command line that start a command."""
    lexer = shlex.shlex(line, posix=True, punctuation_chars=';&|()')
    lexer.commenters = '#'
    lexer.wordchars += '$/.-=:{}*+%@,~[]'
    words, starts, wrapped = [], True, False
    for token in lexer:
        if token in COMMAND_START or set(token) <= set(';&|()'):
            starts, wrapped = True, False
            continue
        if wrapped and re.match(r'^(-.*|[0-9.,]+[smhd]?|[A-Z]+)$', token):
            continue
        if (starts or wrapped) and not re.match(r'^\w+=', token):
            words.append(token)
            wrapped = token in WRAPPERS
            starts = False
    return words


def without_comment(line):
    """Return a command line up to its comment (a # after a blank, outside quotes)."""
    quote = None
    for index, char in enumerate(line):
        if quote:
            quote = None if char == quote else quote
        elif char in '\'"':
            quote = char
        elif char == '#' and (index == 0 or line[index - 1].isspace()):
            return line[:index]
    return line


def reason(argument):
    """Return the text in the parentheses of a mark's argument ('' if there is none)."""
    match = re.fullmatch(r'\((.*)\)', argument.strip())
    return match.group(1).strip() if match else ''


def linked_checkout(directory):
    """Fill ``directory`` with links to the checkout's entries, and an empty doc/ for figures."""
    tracked = subprocess.run(['git', 'ls-files'], cwd=REPO, capture_output=True, text=True,
                             check=True).stdout.split()
    entries = {name.split('/')[0] for name in tracked} | {'install', '.venv'}
    for entry in sorted(entries - {'doc'}):
        if (REPO / entry).exists():
            (directory / entry).symlink_to(REPO / entry)
    (directory / 'doc').mkdir()


def stop_group(group):
    """SIGINT the processes of ``group`` still running, then SIGKILL those that stay."""
    for sig, patience in ((signal.SIGINT, STOP_TIMEOUT), (signal.SIGKILL, 5.0)):
        try:
            os.killpg(group, sig)
        except ProcessLookupError:
            return
        deadline = time.monotonic() + patience
        while time.monotonic() < deadline:
            try:
                os.killpg(group, 0)
            except ProcessLookupError:
                return
            time.sleep(0.1)


def test_the_pages_have_shell_blocks_and_well_formed_marks():
    assert len(BLOCKS) > 20
    for block in BLOCKS:
        for kind in ('skip', 'in the checkout'):
            for argument in block.marks.get(kind, ()):
                assert reason(argument), f'{block}: "{kind}" needs a reason in parentheses'
        for argument in block.marks.get('prints', ()):
            assert re.fullmatch(r'"[^"]+"', argument), f'{block}: prints needs "TEXT"'
        assert not ('skip' in block.marks and len(block.marks) > 1), (
            f'{block}: a skipped block has no other mark')
    for page in PAGES:
        lines = page.read_text().splitlines()
        for index, line in enumerate(lines):
            if line.startswith('<!-- doc-test:'):
                below = next(k for k in range(index, len(lines))
                             if not lines[k].startswith('<!-- doc-test:'))
                assert re.match(r'^```(' + '|'.join(SHELLS) + r')\s*$', lines[below]), (
                    f'{page.name}:{index + 1}: a doc-test mark stands right above a shell block')


@pytest.mark.parametrize('block', BLOCKS, ids=str)
def test_the_block_names_the_tools_one_way(block):
    for line in command_lines(block.text):
        for word in command_words(line):
            assert word not in TOOLS, (
                f'{block}: {word!r} by its bare name (not on PATH after tools/env.sh): '
                f'write "$HASEL_ROS_BIN"/{word}, or ros2 run hasel_ros {word}')
        for use in re.findall(r'\S*HASEL_ROS_BIN\S*', without_comment(line)):
            assert TOOL_PATH.match(use), (
                f'{block}: {use}: write a tool as "$HASEL_ROS_BIN"/<tool>, the one form')


@pytest.mark.parametrize('block', BLOCKS, ids=str)
def test_the_block_runs(block, hasel_domain, tmp_path):
    if 'skip' in block.marks:
        pytest.skip(f'{block}: {reason(block.marks["skip"][0])}')
    if 'in the checkout' in block.marks:
        directory = REPO
    else:
        directory = tmp_path / 'work'
        directory.mkdir()
        linked_checkout(directory)
    script = tmp_path / 'block.sh'
    script.write_text(f'source tools/env.sh\n{block.text}')
    output = tmp_path / 'output.txt'
    with output.open('w') as stream:
        process = subprocess.Popen(['bash', '-e', str(script)], cwd=directory, stdout=stream,
                                   stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                   start_new_session=True)
        try:
            status = process.wait(timeout=BLOCK_TIMEOUT)
        except subprocess.TimeoutExpired:
            status = None
        finally:
            stop_group(process.pid)
    printed = output.read_text()
    assert status == 0, f'{block}: exit status {status}\n{block.text}\n--- output:\n{printed}'
    for argument in block.marks.get('prints', ()):
        assert argument.strip('"') in printed, f'{block}: no {argument} in\n{printed}'
