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
Write test/data/fig3_baseline.npz: the Fig. 3 presets' strokes under a square wave.

    python tools/make_fig3_baseline.py

Run once at de82e85, before the model extensions of issue 24 (series
resistance, current limit, stiffness, leakage), so that
test/test_extensions.py holds the model with every extension off to the
trajectories of the paper's model as it was.
"""

from pathlib import Path

import numpy as np

from hasel_ros.config.paramfile import load_parameters, preset_path
from hasel_ros.model.actuator import Actuator
from hasel_ros.model.simulator import simulate

OUTPUT = Path(__file__).resolve().parent.parent / 'test' / 'data' / 'fig3_baseline.npz'


def main():
    """Simulate 4 s at 1 kHz, 6 kV on over [0.1, 2.1) s, for both presets; write the strokes."""
    times = np.arange(4001) * 1e-3
    voltages = np.where((times >= 0.1) & (times < 2.1), 6000.0, 0.0)
    strokes = {}
    for name in ('fig3_viscous', 'fig3_inertial'):
        actuator = Actuator.from_mapping(load_parameters(preset_path(name)))
        strokes[name] = simulate(actuator, times, voltages).stroke
    np.savez_compressed(OUTPUT, times=times, voltages=voltages, **strokes)


if __name__ == '__main__':
    main()
