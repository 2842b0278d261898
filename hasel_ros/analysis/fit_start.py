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
Where a fit starts: the given values, the recording's plateau, then start grids.

start_point: fitted terms that are off at 0 start by their Fit.start rule
(START_RULES) from the recording, the strain scale from the plateau, then
the best points of grids over the strain and time scales (GRIDS) and over
each term in turn, simulated in batches on a thinned copy of the recording.
"""

import math

import numpy as np

from hasel_ros.analysis import cycle_analysis
from hasel_ros.analysis.fit_names import EXTENSION_BOUNDS, LINEAR, STATIC, TIMESCALE
from hasel_ros.analysis.fit_problem import cycle_means, plateau, Problem
from hasel_ros.model import charging, geometry
from hasel_ros.model.actuator import LIQUID_PERMITTIVITY, PouchStack, TERMS

GRIDS = (
    (10.0 ** np.linspace(-0.3, 0.3, 7), 10.0 ** np.linspace(-1.5, 1.5, 13)),
    (10.0 ** np.linspace(-0.12, 0.12, 9), 10.0 ** np.linspace(-0.25, 0.25, 5)),
)
"""
The start grids, coarse then fine about the coarse one's best: factors on
the strain-scale parameter (relative_permittivity, load_mass) and on the
time-scale parameter (viscosity, eta).
"""

GRID_SAMPLES = 2000
"""About the samples the start grid simulates: every k-th, and every voltage change."""


def _scale_step(actuator, name, ratio):
    """Return the step in log ``name`` (of STATIC) that multiplies phi by ``ratio``."""
    if name == 'load_mass':
        return -math.log(ratio)
    if name == 'relative_permittivity':
        return math.log(ratio)
    thickness = actuator.effective_thickness / ratio - actuator.film_thickness
    if thickness <= 0.0:
        return 0.0
    layer = thickness * 2.0 * LIQUID_PERMITTIVITY / actuator.relative_permittivity
    return math.log(layer / actuator.liquid_layer)


def _grid_points(problem, x, axes):
    """
    Return every combination of the axes' steps added to ``x``; ``axes``: [(index, factors)].

    Factors multiply a log-space name; a LINEAR name's axis gives shares of the range to add.
    """
    points = np.tile(x, (1, 1))
    for index, factors in axes:
        steps = factors if problem.names[index] in LINEAR else np.log(factors)
        points = np.repeat(points, len(factors), axis=0)
        points[:, index] += np.tile(steps, len(points) // len(factors))
    return np.unique(np.array([problem.clip(p) for p in points]), axis=0)

EXTENSION_FACTORS = 10.0 ** np.linspace(-1.5, 1.5, 7)
"""The start grid's factors on each fitted extension, one at a time, after the coarse grid."""

OFFSET_STEPS = np.linspace(-0.05, 0.05, 5)
"""The start grid's steps on a fitted stroke offset, shares of the stroke range."""


def _offset_start(problem, strokes):
    """Return the stroke before the first voltage-on (m): a fitted offset's start."""
    on, _ = cycle_analysis.CycleAnalyzer(problem.base).voltage_levels
    first = np.flatnonzero(np.abs(problem.voltages) >= on)
    before = problem.usable[:first[0]] if first.size else problem.usable[:0]
    return float(np.median(strokes[:first[0]][before])) if before.any() else 0.0

START_RULES = ('film', 'load', 'retention', 'rise', 'charging resistance', 'charging current')
"""
How a fitted term that is off at 0 starts (its Fit.start: rule, share): a
share of the film's thickness; a force at the plateau that share of the
load's weight; a time R C that share times the recording's length; that
share of the measured rise time; a charging time R C, or C V / limit, that
share of the rise.
"""


def _extension_start(problem, name, strain, voltage, strokes):
    """
    Return the start of extension ``name``, SI units.

    Its given value if on, else from the recording: the measured rise time,
    the plateau and the pouches' capacitance there.
    """
    base, units = problem.base, problem.units
    if getattr(base, name) > 0.0:
        return getattr(base, name)
    rule, share = TERMS[name].fit.start
    if rule == 'film':
        return share * base.film_thickness
    strain = strain if strain is not None and 0.0 < strain < geometry.MAX_STRAIN else \
        base.equilibrium_strain()
    voltage = voltage or base.amplitude
    stack = units * charging.pouch_capacitance(base, geometry.alpha_at_strain(strain))
    if rule == 'load':
        return share * base.load_mass * base.gravity / (
            units * strain * base.rest_length) ** TERMS[name].force_power
    if rule == 'retention':
        return share * float(np.ptp(problem.times)) / stack
    analyzed = cycle_means(cycle_analysis.analyze(base, problem.times, problem.voltages,
                                                   strokes, rest_length=units * base.rest_length))
    rise = analyzed['t_rise'] or base.tau_inertial * (1.0 + 24.0 * base.eta * base.tau_ratio)
    if rule == 'rise':
        return share * rise
    if rule == 'charging resistance':
        return share * rise / stack
    return stack * voltage / (share * rise)


def start_point(problem, strokes):
    """
    Return the log parameters to start from.

    Fitted extensions start from the recording (_extension_start); the
    strain scale (relative_permittivity or load_mass) is set from the
    plateau; then the best point of a grid over it and the time scale
    (viscosity or eta), simulated in one batch on a thinned copy of the
    recording (a ringing response fits only within a few per cent of its
    strain scale, so a local fit needs a start that close), then of a grid
    over each extension in turn, then of the fine grid.  Of a shared fit, on
    its first recording only: the grid costs as the simulated time does.
    """
    base, names = problem.base, problem.names
    strain, voltage = plateau(base, problem.voltages, strokes, problem.usable, problem.units)
    x = np.array([problem.coordinate(name, _offset_start(problem, strokes))
                  if name in LINEAR else math.log(
                      _extension_start(problem, name, strain, voltage, strokes)
                      if name in EXTENSION_BOUNDS else getattr(base, name))
                  for name in names], dtype=float)
    scale = [names.index(n) for n in STATIC if n in names]
    timescale = [names.index(n) for n in TIMESCALE if n in names]
    x = problem.clip(x)
    if scale and strain is not None and 0.0 < strain < geometry.MAX_STRAIN:
        start = PouchStack(problem.actuator(x), problem.units).model_pouch
        wanted = geometry.phi_for_strain(strain, start.elastic_ratio)
        now = start.phi(start.settled_voltage(voltage))
        if wanted > 0.0 and now > 0.0:
            x[scale[0]] += _scale_step(start, names[scale[0]], wanted / now)
    x = problem.clip(x)
    coarse = Problem(base, names, problem.units, [problem.recordings[0].thinned(GRID_SAMPLES)])
    extensions = [[(i, EXTENSION_FACTORS)] for i, name in enumerate(names)
                  if name in EXTENSION_BOUNDS]
    extensions += [[(i, OFFSET_STEPS)] for i, name in enumerate(names) if name in LINEAR]
    for number, (strain_factors, time_factors) in enumerate(GRIDS):
        grids = [[(i, strain_factors) for i in scale[:1]]
                 + [(i, time_factors) for i in timescale[:1]]]
        for axes in grids + (extensions if number == 0 else []):
            points = _grid_points(problem, x, axes)
            if len(points) > 1:
                costs = np.sum(coarse.residuals_of(coarse.strokes(points)) ** 2, axis=1)
                x = points[int(np.argmin(costs))]
    problem.evaluations += coarse.evaluations
    return x
