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
Voltage waveforms, V, as functions of time, s (numpy-vectorized).

Every waveform is zero before ``start_delay`` and, when ``cycles`` > 0,
after that many periods.
"""

import numpy as np


def square(times, amplitude, frequency, duty_cycle=0.5, polarity_reversal=True,
           cycles=0, start_delay=0.0):
    """
    Square wave: ``amplitude`` for the first ``duty_cycle`` of each period, then 0 V.

    With ``polarity_reversal`` (the paper's protocol against charge build-up)
    the sign alternates from cycle to cycle, starting positive.
    """
    if not frequency > 0.0:
        raise ValueError(f'frequency must be positive, got {frequency!r} Hz')
    if not 0.0 < duty_cycle < 1.0:
        raise ValueError(f'duty_cycle must lie in (0, 1), got {duty_cycle!r}')
    elapsed = (np.asarray(times, dtype=float) - start_delay) * frequency
    cycle = np.floor(elapsed)
    running = elapsed >= 0.0
    if cycles > 0:
        running &= cycle < cycles
    on = running & (elapsed - cycle < duty_cycle)
    sign = np.where(polarity_reversal & (cycle % 2 == 1), -1.0, 1.0)
    return np.where(on, amplitude * sign, 0.0)
