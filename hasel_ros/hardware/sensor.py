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

"""A stroke sensor model: seeded Gaussian noise, then quantization."""

import math

import numpy as np


class StrokeSensor:
    """Turns the true stroke (m) into what a displacement sensor would report."""

    def __init__(self, noise_stddev=0.0, resolution=0.0, seed=0):
        """
        Noise standard deviation and quantization step in m (0 = none), and the seed.

        The same seed gives the same noise sequence.
        """
        for name, value in (('noise_stddev', noise_stddev), ('resolution', resolution)):
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f'{name} must be finite and >= 0 m, got {value!r}')
        self.noise_stddev = float(noise_stddev)
        self.resolution = float(resolution)
        self._random = np.random.default_rng(seed)

    @property
    def ideal(self):
        """Whether it reports the true stroke (no noise, no quantization)."""
        return self.noise_stddev == 0.0 and self.resolution == 0.0

    def measure(self, stroke):
        """Return the reported stroke, m."""
        if self.noise_stddev > 0.0:
            stroke += self.noise_stddev * float(self._random.standard_normal())
        if self.resolution > 0.0:
            stroke = self.resolution * round(stroke / self.resolution)
        return stroke


class CurrentMonitor:
    """Turns the true current (A) into what an amplifier's current monitor would report."""

    def __init__(self, noise_stddev=0.0, offset=0.0, full_scale=math.inf, seed=0,
                 bandwidth=0.0):
        """
        Model a first-order low-pass, Gaussian noise (A, std), an offset (A), saturation.

        ``bandwidth`` (Hz, 0: none) is the monitor's -3 dB frequency, applied
        to the samples given with their time (a discrete first-order filter
        of each sample interval).  A current beyond ``full_scale`` (A) reads
        as +-full_scale, as a saturated monitor does; the same seed gives the
        same noise sequence.
        """
        if not (math.isfinite(bandwidth) and bandwidth >= 0.0):
            raise ValueError(f'current_bandwidth must be finite and >= 0 Hz, got {bandwidth!r}')
        for name, value in (('current_noise', noise_stddev), ('current_full_scale', full_scale)):
            if math.isnan(value) or value < 0.0 or (name == 'current_noise'
                                                    and not math.isfinite(value)):
                raise ValueError(f'{name} must be >= 0 A, got {value!r}')
        if not math.isfinite(offset):
            raise ValueError(f'current_offset must be finite, got {offset!r} A')
        if full_scale == 0.0:
            raise ValueError('current_full_scale must be > 0 A (inf: none)')
        self.noise_stddev = float(noise_stddev)
        self.offset = float(offset)
        self.full_scale = float(full_scale)
        self.bandwidth = float(bandwidth)
        self._random = np.random.default_rng(seed)
        self._filtered = None           # (time s, low-passed current A) of the last sample

    @property
    def ideal(self):
        """Whether it reports the true current."""
        return (self.noise_stddev == 0.0 and self.offset == 0.0 and self.full_scale == math.inf
                and self.bandwidth == 0.0)

    def measure(self, current, time=None):
        """Return the reported current, A (NaN stays NaN), of the sample at ``time`` s."""
        if self.bandwidth > 0.0 and time is not None and math.isfinite(current):
            if self._filtered is not None and time > self._filtered[0]:
                share = 1.0 - math.exp(-2.0 * math.pi * self.bandwidth
                                       * (time - self._filtered[0]))
                current = self._filtered[1] + share * (current - self._filtered[1])
            self._filtered = (time, current)
        current += self.offset
        if self.noise_stddev > 0.0:
            current += self.noise_stddev * float(self._random.standard_normal())
        return min(max(current, -self.full_scale), self.full_scale)
