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
Rise and fall times of a sampled strain trace, by the paper's definitions.

- rise time t_R: from the voltage-on instant to the first time e >= 0.9 e_eq;
- fall time t_F: from the voltage-off instant to the first time e <= 0.1 e_eq.

Crossings are interpolated linearly between the two samples around them.
"""

import numpy as np

RISE_FRACTION = 0.9
FALL_FRACTION = 0.1


def first_crossing(times, values, start, level, rising):
    """
    Return the first time at or after ``start`` where ``values`` reach ``level``.

    ``rising`` selects ``values >= level`` (else ``values <= level``).  The
    instant is interpolated linearly between samples; None if never reached.
    """
    times = np.asarray(times, dtype=float)
    values = np.asarray(values, dtype=float)
    first = int(np.searchsorted(times, start, side='left'))
    window = values[first:]
    reached = window >= level if rising else window <= level
    hits = np.flatnonzero(reached)
    if hits.size == 0:
        return None
    k = first + int(hits[0])
    if k == first:
        return float(times[k])
    t0, t1, v0, v1 = times[k - 1], times[k], values[k - 1], values[k]
    return float(t0 + (level - v0) / (v1 - v0) * (t1 - t0))


def rise_time(times, strain, t_on, equilibrium_strain):
    """Time, s, from ``t_on`` until strain first reaches 0.9 e_eq; None if never."""
    crossing = first_crossing(times, strain, t_on, RISE_FRACTION * equilibrium_strain, True)
    return None if crossing is None else crossing - t_on


def fall_time(times, strain, t_off, equilibrium_strain):
    """Time, s, from ``t_off`` until strain first falls to 0.1 e_eq; None if never."""
    crossing = first_crossing(times, strain, t_off, FALL_FRACTION * equilibrium_strain, False)
    return None if crossing is None else crossing - t_off
