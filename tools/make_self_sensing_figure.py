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
Draw doc/self_sensing.md's figure: stroke-based against capacitance-based strain.

    python tools/make_self_sensing_figure.py [--output doc/self_sensing.png]

Runs bench/bench_self_sensing.py's rig (a Fig. 3 actuator behind 20 MOhm,
its current monitor at 1 % noise and 0.5 % offset of its full scale, 1 kHz)
over two cycles of the viscous preset's square wave and 4 s of a 1 Hz sine
(0 to 6 kV) on the inertial one, and draws the model's strain beside
self-sensing's (hasel_ros.sensing.self_sensing.SelfSensing: the model
observer's); gaps are the samples without a strain (before the monitor's
offset and noise are measured at the first rest).  Needs
matplotlib and the environment of tools/env.sh; no ROS.
"""

import argparse
from pathlib import Path
import sys

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / 'bench'))

from bench_self_sensing import REST, sense  # noqa: E402

OUTPUT = ROOT / 'doc' / 'self_sensing.png'


def main():
    """Simulate, sense and draw."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--output', type=Path, default=OUTPUT)
    args = parser.parse_args()
    figure, axes = plt.subplots(2, 1, figsize=(9, 6.5), constrained_layout=True)
    for axis, (preset, kind, cycles, seconds, title) in zip(axes, (
            ('fig3_viscous', 'square', 2, None, 'viscous, 0.25 Hz square wave'),
            ('fig3_inertial', 'sine', 0, 4.0, 'inertial, 1 Hz sine 0-6 kV'))):
        stack, times, voltages, true, sensed, _ = sense(preset, kind, 1, seconds=seconds,
                                                        cycles=cycles)
        shown = times >= REST - 0.2
        axis.plot(times[shown], 1e2 * true[shown], color='0.6', linewidth=3.0,
                  label='model (stroke sensor)')
        axis.plot(times[shown], 1e2 * sensed[shown], color='tab:blue', linewidth=0.8,
                  label='self-sensed (model observer)')
        twin = axis.twinx()
        twin.plot(times[shown], 1e-3 * voltages[shown], color='tab:orange', linewidth=0.8)
        twin.set_ylabel('voltage (kV)', color='tab:orange')
        axis.set_title(f'{title}, 20 MOhm, current monitor noise 1 % of full scale')
        axis.set_ylabel('strain (%)')
        axis.legend(loc='upper right')
    axes[-1].set_xlabel('time (s)')
    figure.savefig(args.output, dpi=110)
    print(f'wrote {args.output}')


if __name__ == '__main__':
    main()
