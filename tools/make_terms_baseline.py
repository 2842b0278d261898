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
Write test/data/terms_baseline.npz: the Fig. 3 presets' strokes with each model term on.

    python tools/make_terms_baseline.py

Run once at 2ed8d6c, before the model terms were declared in one registry
(hasel_ros.model.terms), so that test/test_terms.py holds the model with the
terms on to the trajectories it gave then (test/data/fig3_baseline.npz holds
the paper's model, every term off).
"""

from pathlib import Path

import numpy as np

from hasel_ros.config.paramfile import load_parameters, preset_path
from hasel_ros.model.actuator import Actuator, PouchStack
from hasel_ros.model.simulator import simulate

OUTPUT = Path(__file__).resolve().parent.parent / 'test' / 'data' / 'terms_baseline.npz'

CASES = {
    'stiffness': ({'stiffness': 300.0}, 1),
    'series_resistance': ({'series_resistance': 2e8}, 1),
    'current_limit': ({'current_limit': 2e-5}, 1),
    'leakage': ({'series_resistance': 1e8, 'leakage_resistance': 2e10}, 1),
    'liquid_layer': ({'liquid_layer': 2e-6, 'series_resistance': 1e7}, 1),
    'stack': ({'stiffness': 100.0, 'series_resistance': 5e7, 'current_limit': 1e-4}, 3),
}
"""Case name -> (terms on, units_in_series), each on both presets."""


def case_strokes(name, times, voltages):
    """Return {'<preset> <case>': the stack's stroke, m} of every case on preset ``name``."""
    parameters = load_parameters(preset_path(name))
    result = {}
    for case, (terms, units) in CASES.items():
        stack = PouchStack(Actuator.from_mapping({**parameters, **terms}), units)
        result[f'{name} {case}'] = stack.stroke(
            simulate(stack.model_pouch, times, voltages).stroke)
    return result


def history():
    """Return (times s, voltages V): 2 s at 500 Hz, 6 kV over [0.1, 1.1) s, -6 kV from 1.5 s."""
    times = np.arange(1001) * 2e-3
    voltages = np.where((times >= 0.1) & (times < 1.1), 6000.0,
                        np.where(times >= 1.5, -6000.0, 0.0))
    return times, voltages


def main():
    """Simulate every case on both presets; write the strokes."""
    times, voltages = history()
    strokes = {}
    for name in ('fig3_viscous', 'fig3_inertial'):
        strokes.update(case_strokes(name, times, voltages))
    np.savez_compressed(OUTPUT, times=times, voltages=voltages, **strokes)


if __name__ == '__main__':
    main()
