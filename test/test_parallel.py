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


"""hasel_ros.parallel: pieces in order whatever order they finish in, errors, spans."""

from concurrent.futures import ThreadPoolExecutor
import threading

import pytest

from hasel_ros.parallel import run_pieces, spans


def test_spans_cover_the_range_in_order():
    assert spans(7, 3) == [range(0, 3), range(3, 6), range(6, 7)]
    assert spans(0, 3) == []
    with pytest.raises(ValueError):
        spans(5, 0)


def backwards(gate, piece):
    """Return the piece's items; the first piece waits for ``gate``."""
    if piece[0] == 0:
        assert gate.wait(timeout=60.0)
    return list(piece)


def test_results_come_in_the_order_of_the_pieces():
    pieces = spans(9, 3)
    gate, finished = threading.Event(), []

    def done(index):
        finished.append(index)
        if len(finished) == 2:      # the others are in: let the first piece finish
            gate.set()

    with ThreadPoolExecutor(3) as pool:
        results = run_pieces(backwards, pieces, gate, executor=pool, done=done)
    assert results == [[0, 1, 2], [3, 4, 5], [6, 7, 8]]
    assert sorted(finished[:2]) == [1, 2] and finished[2] == 0     # the first came last
    assert run_pieces(backwards, pieces, gate) == results          # serially


def fails_on_four(piece):
    if 4 in piece:
        raise ArithmeticError(f'piece {piece[0]}')
    return len(piece)


@pytest.mark.parametrize('threads', [None, 2])
def test_an_error_is_raised_or_becomes_that_pieces_result(threads):
    pool = ThreadPoolExecutor(threads) if threads else None
    try:
        with pytest.raises(ArithmeticError, match='piece 3'):
            run_pieces(fails_on_four, spans(9, 3), executor=pool)
        results = run_pieces(fails_on_four, spans(9, 3), executor=pool,
                             on_error=lambda piece, error: f'{piece[0]}: {error}')
    finally:
        if pool:
            pool.shutdown()
    assert results == [3, '3: piece 3', 3]
