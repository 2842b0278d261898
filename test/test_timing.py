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

"""The sampler's timing (hasel_ros.hardware.timing) on made-up clocks, without ROS."""

import subprocess
import sys

import pytest

from hasel_ros.hardware.timing import (
    ClockSchedule,
    MISSED_SHARE_WARN,
    RealTimeSchedule,
    scheduling,
    SimulatedSchedule,
    TimingWindow,
)

MS = 1_000_000


def test_real_time_takes_each_deadline_and_counts_the_skipped_ones():
    schedule = RealTimeSchedule(MS, start_ns=10 * MS)
    assert schedule.wait_ns(9 * MS) == MS
    first = schedule.take(10 * MS + 200_000)
    assert (first.index, first.missed, first.lag_ns) == (0, 0, 200_000)
    assert schedule.wait_ns(10 * MS + 300_000) == 700_000
    late = schedule.take(14 * MS + 50_000)       # deadlines 1, 2 and 3 passed unseen
    assert (late.index, late.missed, late.lag_ns) == (4, 3, 50_000)
    early = schedule.take(14 * MS + 60_000)      # never the same index twice
    assert early.index == 5 and early.missed == 0


def test_a_non_positive_period_is_refused():
    with pytest.raises(ValueError):
        RealTimeSchedule(0, 0)


def test_an_outside_clock_takes_every_sample_it_passes_from_its_first_time():
    schedule = ClockSchedule(MS, most_ns=10 * MS)
    assert schedule.take() == (range(0), 0)         # no time heard yet
    schedule.hear(1000 * MS + 300_000)
    assert schedule.take() == (range(0, 1), 0)      # sample 0 at the clock's first time
    schedule.hear(1003 * MS + 300_000)              # a step of 3 periods: every sample
    assert schedule.take() == (range(1, 4), 0)
    assert schedule.stamp_ns(3) == 1003 * MS + 300_000
    schedule.hear(1003 * MS + 900_000)              # not a period further: none
    assert schedule.take() == (range(0), 0) and schedule.index == 3


def test_an_outside_clock_that_stands_takes_nothing_and_a_jump_is_one_sample():
    schedule = ClockSchedule(MS, most_ns=10 * MS)
    schedule.hear(0)
    schedule.take()
    for _ in range(3):                              # a paused clock repeats its time
        schedule.hear(0)
        assert not schedule.take()[0]
    schedule.hear(60 * MS)                          # 60 periods > most: the last, 59 missed
    assert schedule.take() == (range(60, 61), 59)


def test_an_outside_clock_that_goes_back_moves_the_origin_not_the_count():
    schedule = ClockSchedule(MS, most_ns=10 * MS)
    schedule.hear(5000 * MS)
    schedule.hear(5002 * MS)
    assert schedule.take() == (range(0, 3), 0)
    assert schedule.hear(10 * MS)                   # a replay starts again, say
    assert schedule.take() == (range(3, 4), 0)
    assert schedule.stamp_ns(3) == 10 * MS and schedule.stamp_ns(4) == 11 * MS
    assert not schedule.hear(11 * MS)


class FakeClock:
    """A monotonic clock, ns, that advances ``step_ns`` at every reading."""

    def __init__(self, now_ns, step_ns=0):
        self.now_ns, self.step_ns = now_ns, step_ns

    def __call__(self):
        """Return the time after one more step, ns."""
        self.now_ns += self.step_ns
        return self.now_ns


def indices(runs):
    """Return the sample indices of a batch's runs, a list."""
    return [index for run in runs for index in run]


def test_simulated_batches_follow_the_time_scale_and_catch_up_gradually():
    schedule = SimulatedSchedule(MS, start_ns=0, budget_ns=5 * MS, catch_up_ns=4 * MS,
                                 wait_ns=MS)
    # 1x: 11 samples are due after 10 ms, but a batch catches up at most 4 ms' worth.
    assert indices(schedule.batch(FakeClock(10 * MS), scale=1.0, most=1000)) == [0, 1, 2, 3]
    # 10x: 100 samples are due, 40 taken (4 ms' worth), and at most ``most``.
    assert len(indices(schedule.batch(FakeClock(10 * MS), scale=10.0, most=1000))) == 40
    assert schedule.index == 43
    assert indices(schedule.batch(FakeClock(10 * MS), scale=10.0, most=7)) == list(range(44, 51))
    assert indices(schedule.batch(FakeClock(0), scale=10.0, most=1000)) == []   # nothing due


def test_as_fast_as_possible_a_batch_runs_until_its_real_time_budget():
    schedule = SimulatedSchedule(MS, start_ns=0, budget_ns=5 * MS, catch_up_ns=4 * MS,
                                 wait_ns=MS)
    # 0.1 ms of real time per sample: 50 samples use up the 5 ms budget.
    clock = FakeClock(0, step_ns=100_000)
    assert len(indices(schedule.batch(clock, scale=0.0, most=1000))) == 50
    assert schedule.ended_ns == clock.now_ns
    assert len(indices(schedule.batch(FakeClock(0), scale=0.0, most=30))) == 30
    # A batch over its budget at the first sample still takes that sample.
    assert indices(schedule.batch(FakeClock(0, step_ns=10 * MS), scale=0.0, most=30)) == [80]


def test_a_batch_comes_in_runs_and_looks_at_its_budget_between_them():
    schedule = SimulatedSchedule(MS, start_ns=0, budget_ns=5 * MS, catch_up_ns=4 * MS,
                                 wait_ns=MS)
    runs = list(schedule.batch(FakeClock(0), scale=0.0, most=250, longest=100))
    assert runs == [range(0, 100), range(100, 200), range(200, 250)]
    # 3 ms of real time a run: the budget is used up after the second.
    runs = list(schedule.batch(FakeClock(0, step_ns=3 * MS), scale=0.0, most=250, longest=100))
    assert runs == [range(250, 350), range(350, 450)] and schedule.index == 449


def test_the_next_batch_waits_for_a_command_or_the_wait():
    schedule = SimulatedSchedule(MS, start_ns=0, budget_ns=5 * MS, catch_up_ns=4 * MS,
                                 wait_ns=MS)
    assert schedule.ready(0, commanded=False)         # nothing simulated yet: start
    indices(schedule.batch(FakeClock(0), scale=0.0, most=10))
    ended = schedule.ended_ns
    assert not schedule.ready(ended + MS // 2, commanded=False)
    assert schedule.ready(ended + MS // 2, commanded=True)
    assert schedule.ready(ended + MS, commanded=False)
    indices(schedule.batch(FakeClock(0), scale=10.0, most=10))   # nothing due: no batch end
    assert schedule.ended_ns == ended


def test_the_window_warns_above_the_missed_share_and_restarts():
    window = TimingWindow(start_ns=0)
    window.count(990, missed=10, lag_ns=100_000)
    warn, message, values = window.close(now_ns=1000 * MS, period_ns=MS)
    assert 10 / 1000 <= MISSED_SHARE_WARN and not warn and message == 'on time'
    assert values['missed share, last period'] == pytest.approx(0.01)
    assert values['lag p99 (s)'] == pytest.approx(1e-4)
    window.count(980, missed=20)
    warn, message, values = window.close(now_ns=2000 * MS, period_ns=MS)
    assert warn and '20 of 1000 deadlines missed' in message
    assert values['missed deadlines'] == 30 and values['samples'] == 1970
    assert values['achieved rate (samples/s of real time)'] == pytest.approx(980.0)


def test_a_time_scale_not_reached_is_a_warning_with_both_numbers():
    window = TimingWindow(start_ns=0)
    window.count(4200)                            # 4.2 simulated s in 1 real s
    warn, message, values = window.close(now_ns=1000 * MS, period_ns=MS, scale=5.0)
    assert warn and '4.2' in message and '5' in message
    assert values['time scale (simulated s per real s)'] == pytest.approx(4.2)
    window.count(4900)
    assert not window.close(now_ns=2000 * MS, period_ns=MS, scale=5.0)[0]


def test_scheduling_names_the_policy_of_the_thread():
    assert scheduling() == 'SCHED_OTHER'
    code = 'from hasel_ros.hardware.timing import scheduling; print(scheduling())'
    try:
        output = subprocess.run(['chrt', '--fifo', '7', sys.executable, '-c', code], check=True,
                                capture_output=True, text=True).stdout
    except (OSError, subprocess.CalledProcessError) as error:
        pytest.skip(f'no real-time scheduling here: {error}')
    assert output.strip() == 'SCHED_FIFO 7'
