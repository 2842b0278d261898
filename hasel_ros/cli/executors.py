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
Where a tool's batch work runs: --workers N, --scheduler ADDRESS, and its progress bar.

--workers N is a local process pool of N processes; --scheduler ADDRESS a
dask.distributed scheduler (doc/distributed.md), reached with a short
connect timeout before any work, so that an address with nothing behind it
is one line of error and exit status 2.  Without either the work runs in
the tool's own process.  distributed is imported here only, and only with
--scheduler; tqdm only for a progress bar on a terminal.
"""

from contextlib import contextmanager
import logging
import sys

CONNECT_TIMEOUT = 5.0
"""How long a --scheduler has to answer, s."""

PROGRESS_DELAY = 2.0
"""How long the work runs before the progress bar appears, s."""


def _workers(text):
    """Return --workers as a positive int (argparse type)."""
    import argparse
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f'must be a whole number >= 1, got {text!r}')
    return value


def add_executor_arguments(parser):
    """Add --workers and --scheduler (one or the other) to ``parser``."""
    where = parser.add_mutually_exclusive_group()
    where.add_argument('--workers', metavar='N', type=_workers,
                       help='run the work in N local processes (default: this one)')
    where.add_argument('--scheduler', metavar='ADDRESS',
                       help='run the work on a dask.distributed cluster '
                            '(tcp://HOST:8786; doc/distributed.md)')


@contextmanager
def executor(args):
    """
    Yield the concurrent.futures.Executor that --workers/--scheduler ask for, or None.

    An unreachable scheduler, or --scheduler without dask.distributed
    installed, raises ValueError (exit status 2) before anything else runs.
    """
    if args.workers:
        from concurrent.futures import ProcessPoolExecutor
        import multiprocessing
        with ProcessPoolExecutor(args.workers,
                                 mp_context=multiprocessing.get_context('spawn')) as pool:
            yield pool
    elif args.scheduler:
        with _client(args.scheduler) as client:
            yield client.get_executor(pure=False)
    else:
        yield None


def _client(address):
    """Return a distributed.Client connected to ``address``; ValueError if it cannot be."""
    try:
        import distributed
    except ImportError:
        raise ValueError('--scheduler needs dask.distributed, which is not installed '
                         '(pip install "hasel_ros[distributed]")') from None
    _probe(address)
    return distributed.Client(address, timeout=CONNECT_TIMEOUT, set_as_default=False)


def _probe(address):
    """
    Raise ValueError unless a dask scheduler at ``address`` answers its handshake.

    Tried with a bare connection first: a Client that fails to connect
    leaves a closing thread behind that prints and waits at exit.
    """
    import asyncio

    from distributed.comm import connect

    async def handshake():
        comm = await connect(address, timeout=CONNECT_TIMEOUT)
        await comm.close()

    # distributed logs each failed attempt to connect: the one line is ours.
    logger = logging.getLogger('distributed')
    level = logger.level
    logger.setLevel(logging.CRITICAL)
    try:
        asyncio.run(handshake())
    except OSError:             # refused, unreachable, timed out
        raise ValueError(f'--scheduler {address}: no dask scheduler answered within '
                         f'{CONNECT_TIMEOUT:g} s') from None
    except Exception as error:  # a bad address, or something else answered
        raise ValueError(f'--scheduler {address}: not the address of a dask scheduler '
                         f'({type(error).__name__})') from None
    finally:
        logger.setLevel(level)


@contextmanager
def progress_bar(description, total):
    """
    Yield a progress(done, total) callback: a bar on a terminal, nothing otherwise.

    The bar (tqdm, on stderr) shows only after PROGRESS_DELAY s of work and
    only when stderr is a terminal: pipes, files and CI see nothing.
    """
    tqdm = None
    if sys.stderr.isatty():
        try:
            from tqdm import tqdm
        except ImportError:     # the bar is a convenience: the work goes on without
            pass
    if tqdm is None:
        yield None
        return
    with tqdm(total=total, desc=description, delay=PROGRESS_DELAY, leave=False,
              file=sys.stderr) as bar:
        def update(done, total):
            bar.total = total
            bar.update(done - bar.n)
        yield update
