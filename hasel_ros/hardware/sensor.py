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
