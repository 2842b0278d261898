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

"""The voltage histories of the integrator's tests and benchmarks (V at times in s)."""

import numpy as np

from hasel_ros.control import waveforms
from hasel_ros.model.actuator import compose, FILMS, SHELLS

NAMES = ('square', 'sine', 'chirp', 'random')
"""The histories that history() makes."""


def history(name, duration, rate, seed=0):
    """
    Return (times s, voltages V) of one history, sampled at ``rate`` Hz over ``duration`` s.

    square: 6 kV, 0.25 Hz with polarity reversal after 0.5 s (the Fig. 3
    presets'); sine: 3000 + 6000 sin(2 pi 0.1 t) V; chirp: 3 + 3 sin kV swept
    from 0.5 to 20 Hz over the duration; random: a new uniform 0-8 kV value
    at every sample (seeded).
    """
    times = np.arange(int(round(duration * rate)) + 1) / rate
    if name == 'square':
        voltages = waveforms.square(times, 6000.0, 0.25, start_delay=0.5)
    elif name == 'sine':
        voltages = 3000.0 + 6000.0 * np.sin(2.0 * np.pi * 0.1 * times)
    elif name == 'chirp':
        voltages = waveforms.chirp(times, 3000.0, 0.5, 20.0, duration, offset=3000.0)
    elif name == 'random':
        voltages = np.random.default_rng(seed).uniform(0.0, 8000.0, times.size)
    else:
        raise ValueError(f'unknown history {name!r}; one of {", ".join(NAMES)}')
    return times, voltages


def random_actuators(count, seed=0):
    """Random film, shell, oil (4.6 mPa s - 9.5 Pa s), load (0.05-2 kg) and voltage."""
    rng = np.random.default_rng(seed)
    return [compose(rng.choice(sorted(FILMS)), rng.choice(sorted(SHELLS)), '0.96Pas',
                    load_mass=float(rng.uniform(0.05, 2.0)),
                    amplitude=float(rng.uniform(500.0, 10000.0))).with_values(
                        viscosity=float(np.exp(rng.uniform(np.log(4.6e-3), np.log(9.5)))))
            for _ in range(count)]
