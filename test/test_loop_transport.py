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

"""The shared-memory ring of samples between a plant's loop and its host."""

import multiprocessing
from pathlib import Path

import numpy as np

from hasel_ros.loop_transport import RING_SAMPLES, SampleRing


def _write_in_child(name, count):
    ring = SampleRing.attach(name)
    for index in range(count):
        ring.write(index * 1_000_000, [index * 1e-6, -index * 1e-6], [0.1, 0.2],
                   [float(index), -float(index)])
    ring.close()


def test_a_sample_comes_back_as_it_was_written_and_only_once():
    ring = SampleRing.create(3)
    try:
        ring.write(123, [1.0, 2.0, 3.0], [4.0, 5.0, 6.0], [7.0, 8.0, 9.0])
        (sample,) = ring.read_new()
        assert sample.stamp_ns == 123
        assert sample.stroke.tolist() == [1.0, 2.0, 3.0]
        assert sample.velocity.tolist() == [4.0, 5.0, 6.0]
        assert sample.applied.tolist() == [7.0, 8.0, 9.0]
        assert ring.read_new() == []
    finally:
        ring.close()
        ring.unlink()


def test_a_reader_a_whole_ring_behind_loses_the_oldest_and_counts_them():
    ring = SampleRing.create(1)
    try:
        extra = 10
        for index in range(RING_SAMPLES + extra):
            ring.write(index, [index], [0.0], [0.0])
        samples = ring.read_new()
        assert ring.lost == extra
        assert [s.stamp_ns for s in samples] == list(range(extra, RING_SAMPLES + extra))
    finally:
        ring.close()
        ring.unlink()


def test_another_process_writes_what_this_one_reads_and_no_segment_is_left():
    ring = SampleRing.create(2)
    name = ring.name
    try:
        child = multiprocessing.get_context('spawn').Process(target=_write_in_child,
                                                             args=(name, 100))
        child.start()
        child.join(timeout=60)
        assert child.exitcode == 0
        samples = ring.read_new()
        assert [s.stamp_ns for s in samples] == [i * 1_000_000 for i in range(100)]
        assert np.allclose(samples[-1].applied, [99.0, -99.0])
        assert Path('/dev/shm', name.lstrip('/')).exists()
    finally:
        ring.close()
        ring.unlink()
    assert not Path('/dev/shm', name.lstrip('/')).exists()
