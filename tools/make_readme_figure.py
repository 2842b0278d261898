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
Draw the README's figure: one square-wave cycle of each Fig. 3 actuator.

    python tools/make_readme_figure.py [--output doc/response_fig3.png]

Simulates the paper's two Fig. 3 actuators (config/fig3_viscous.yaml,
config/fig3_inertial.yaml) with hasel_ros.model.simulator.simulate at 1 kHz, the
plant's default sample rate, under one cycle of each preset's square wave
(its start_delay at 0 V, then 6 kV and 0 V for half a period each: 2 s for
the viscous one at 0.25 Hz, 10 s for the inertial one at 0.05 Hz, which
rings for seconds), analyses the response with
hasel_ros.analysis.cycle_analysis.CycleAnalyzer (the observer's code) and draws the strain
with the measured e_eq, t_R and t_F beside the model's prediction
(hasel_ros.model.prediction.predict).  Needs matplotlib and the environment of
tools/env.sh (source it first); no ROS.
"""

import argparse
from pathlib import Path
import sys

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from hasel_ros.analysis.cycle_analysis import CycleAnalyzer  # noqa: E402
from hasel_ros.config.paramfile import load_parameters, preset_path  # noqa: E402
from hasel_ros.model.actuator import Actuator  # noqa: E402
from hasel_ros.model.prediction import predict  # noqa: E402
from hasel_ros.model.simulator import simulate  # noqa: E402

RATE = 1000.0
"""Hz: the plant's default sample_rate."""

PRESETS = ('fig3_viscous', 'fig3_inertial')

OUTPUT = Path(__file__).resolve().parent.parent / 'doc' / 'response_fig3.png'


def one_cycle(preset):
    """Return (actuator, trajectory, measured cycle, prediction) of ``preset``."""
    parameters = load_parameters(preset_path(preset))
    actuator = Actuator.from_mapping(parameters)
    delay, period = parameters['start_delay'], 1.0 / parameters['frequency']
    on = parameters['duty_cycle'] * period
    times = np.arange(round((delay + period) * RATE)) / RATE
    voltages = np.where((times >= delay) & (times < delay + on), actuator.amplitude, 0.0)
    trajectory = simulate(actuator, times, voltages)
    analyzer = CycleAnalyzer(actuator)
    analyzer.feed_all(trajectory.time, trajectory.voltage, trajectory.stroke)
    analyzer.finish()
    return actuator, trajectory, analyzer.cycles[0], predict(actuator)


def _milliseconds(seconds):
    return f'{seconds * 1e3:.2f} ms' if seconds is not None else 'n/a'


def draw(axes, trajectory, cycle, model, window=None):
    """Plot the strain (%) over ``window`` (s, s) with the measured and predicted marks."""
    time, strain = trajectory.time, trajectory.strain * 100.0
    if window is not None:
        keep = (time >= window[0]) & (time <= window[1])
        time, strain = time[keep], strain[keep]
    axes.plot(time, strain, color='tab:blue', lw=1.2, label='simulated response')
    axes.axhline(cycle.e_eq * 100.0, color='tab:blue', lw=0.8, ls=':',
                 label='e_eq measured')
    axes.axhline(model.e_eq * 100.0, color='tab:red', lw=0.8, ls='--', label='e_eq model')
    marks = ((cycle.t_on, cycle.t_rise, model.t_rise, 0.9, 't_R'),
             (cycle.t_off, cycle.t_fall, model.t_fall, 0.1, 't_F'))
    for start, measured, predicted, level, name in marks:
        if measured is not None:
            axes.plot(start + measured, level * cycle.e_eq * 100.0, 'o', ms=5,
                      color='tab:blue', zorder=3)
        if predicted is not None:
            axes.axvline(start + predicted, color='tab:red', lw=0.8, ls='--')
        axes.axvline(start, color='0.6', lw=0.6)
    if window is not None:
        axes.set_xlim(*window)
    axes.grid(alpha=0.3)


def main(argv=None):
    """Write the figure."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--output', type=Path, default=OUTPUT, help='PNG file to write')
    args = parser.parse_args(argv)
    figure, grid = plt.subplots(2, 3, figsize=(10.0, 5.6), dpi=90,
                                gridspec_kw={'width_ratios': (2.2, 1.0, 1.0)})
    for row, preset in zip(grid, PRESETS):
        actuator, trajectory, cycle, model = one_cycle(preset)
        draw(row[0], trajectory, cycle, model)
        row[0].set_title(f'{preset}: mu = {actuator.viscosity:g} Pa s, one '
                         f'{actuator.amplitude / 1e3:g} kV cycle', fontsize=9)
        row[0].set_ylabel('strain (%)')
        span_rise = 2.5 * max(cycle.t_rise, model.t_rise)
        span_fall = 2.5 * max(cycle.t_fall, model.t_fall)
        draw(row[1], trajectory, cycle, model, (cycle.t_on - 0.1 * span_rise,
                                                cycle.t_on + span_rise))
        row[1].set_title(f't_R: {_milliseconds(cycle.t_rise)} (model '
                         f'{_milliseconds(model.t_rise)})', fontsize=9)
        draw(row[2], trajectory, cycle, model, (cycle.t_off - 0.1 * span_fall,
                                                cycle.t_off + span_fall))
        row[2].set_title(f't_F: {_milliseconds(cycle.t_fall)} (model '
                         f'{_milliseconds(model.t_fall)})', fontsize=9)
        row[0].text(0.99, 0.95, f'e_eq: {cycle.e_eq * 100:.3f} % (model '
                    f'{model.e_eq * 100:.3f} %)\nregime: {cycle.regime} (model '
                    f'{model.regime})', transform=row[0].transAxes, ha='right', va='top',
                    fontsize=8, bbox={'facecolor': 'white', 'edgecolor': '0.8'})
    for axes in grid[1]:
        axes.set_xlabel('time (s)')
    handles, labels = grid[0][0].get_legend_handles_labels()
    handles += [plt.Line2D([], [], color='tab:blue', marker='o', ls=''),
                plt.Line2D([], [], color='tab:red', ls='--', lw=0.8)]
    labels += ['t_R, t_F measured (at 0.9 and 0.1 e_eq)', 't_R, t_F model']
    figure.legend(handles, labels, loc='lower center', ncol=5, fontsize=8, frameon=False)
    figure.tight_layout(rect=(0, 0.05, 1, 1))
    args.output.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(args.output, pil_kwargs={'optimize': True})
    print(f'wrote {args.output}')


if __name__ == '__main__':
    main()
