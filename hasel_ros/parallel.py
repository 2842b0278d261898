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
Work in pieces on a concurrent.futures.Executor, or here in order when there is none.

The library's batch functions (hasel_ros.model.ensemble.simulate_batch,
hasel_ros.analysis.campaign.identify_many, the sweep) take ``executor``: a
local process pool, a dask.distributed client's get_executor(), or None to
run serially in the calling process.  Each piece is one call of a top-level,
picklable task; the results come back in the order of the pieces whatever
order the pieces finish in, so a result does not depend on the executor.
Nothing here knows of dask: an executor is anything with submit().
"""

from concurrent.futures import as_completed
from functools import partial


def spans(count, size):
    """Return range objects that split range(count) into consecutive pieces of at most ``size``."""
    if size < 1:
        raise ValueError(f'a piece needs at least one item, got {size}')
    return [range(start, min(start + size, count)) for start in range(0, count, size)]


def run_pieces(task, pieces, *shared, executor=None, done=None, on_error=None):
    """
    Return [task(*shared, piece) for piece in pieces], in the order of ``pieces``.

    With an executor every piece is submitted at once and gathered with
    as_completed; without one they run here, one after the other.  ``done``,
    if given, is called with the index of each piece as it finishes (for a
    progress bar).  A task's exception is raised here, after the pieces not
    yet started are cancelled; with ``on_error``, on_error(piece, exception)
    is that piece's result instead and the others go on.
    """
    pieces = list(pieces)
    results = [None] * len(pieces)

    def finish(index, outcome):
        try:
            results[index] = outcome()
        except Exception as error:
            if on_error is None:
                raise
            results[index] = on_error(pieces[index], error)
        if done is not None:
            done(index)

    if executor is None:
        for index, piece in enumerate(pieces):
            finish(index, partial(task, *shared, piece))
        return results
    futures = {executor.submit(task, *shared, piece): index for index, piece in enumerate(pieces)}
    try:
        for future in as_completed(futures):
            finish(futures[future], future.result)
    finally:
        for future in futures:
            future.cancel()
    return results
