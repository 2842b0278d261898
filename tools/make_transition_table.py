#!/usr/bin/env python3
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
Compute hasel_ros/model/transition_table.npz from the model.

Run from the repository root: ``python tools/make_transition_table.py``.
The grid is log-spaced in phi and in the damping number eta * tau_v / tau_i;
every node is a direct, event-located simulation at a tight tolerance
(reference_transition_times, scipy's LSODA, Radau as the fallback), an
integrator independent of the package's compiled one; the tests load this
file to check the compiled integrator and the table against it.
"""

from multiprocessing import Pool
from pathlib import Path
import sys
import warnings

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from hasel_ros.model import dynamics, ensemble, geometry, prediction  # noqa: E402
from hasel_ros.model.transitions import FALL_FRACTION, RISE_FRACTION  # noqa: E402

PHI = np.geomspace(0.2, 10.0, 48)
DAMPING = np.geomspace(1e-7, 10.0, 97)

REFERENCE_RTOL = 1e-10
"""Relative tolerance of the reference simulations."""


def _first_passage(coefficients, alpha_start, alpha_level, rising, time_limit, rtol):
    """Time, in the unit of the coefficients, from rest at alpha_start to alpha_level."""
    from scipy.integrate import solve_ivp

    def rhs(_t, y):
        return [y[1], dynamics.acceleration(y[0], y[1], coefficients)]

    def reached(_t, y):
        return y[0] - alpha_level

    reached.terminal = True
    reached.direction = 1.0 if rising else -1.0
    for method in ('LSODA', 'Radau'):
        # LSODA is fast in both regimes; Radau is the fallback for the
        # stiffest cases (tau_v / tau_i >> 1), where LSODA can give up.
        with warnings.catch_warnings():
            warnings.simplefilter('ignore', UserWarning)
            solution = solve_ivp(rhs, (0.0, time_limit), [alpha_start, 0.0], method=method,
                                 rtol=rtol, atol=[1e-12, 1e-12], events=reached)
        if solution.status == 1:
            return float(solution.t_events[0][0])
    raise RuntimeError(f'the reference does not reach the level within {time_limit:g} '
                       f'(status {solution.status}: {solution.message})')


def reference_transition_times(phi, damping, rtol=REFERENCE_RTOL):
    """
    Return the reference (t_R / tau_i, t_F / tau_i): event-located scipy simulations.

    ``damping`` is eta * tau_v / tau_i (>= 0), phi above the zipping
    threshold.  The transitions of hasel_ros.model.ensemble.normalized_transition_times.
    """
    e_eq = float(geometry.equilibrium_strain(phi))
    limit = ensemble.TIME_LIMIT * (1.0 + 24.0 * damping)
    rise = _first_passage(dynamics.Coefficients(1.0, phi / 4.0, 24.0 * damping),
                          geometry.ALPHA_UNZIPPED, geometry.alpha_at_strain(RISE_FRACTION * e_eq),
                          True, limit, rtol)
    fall = _first_passage(dynamics.Coefficients(1.0, 0.0, 24.0 * damping),
                          geometry.equilibrium_alpha(phi),
                          geometry.alpha_at_strain(FALL_FRACTION * e_eq), False, limit, rtol)
    return rise, fall


def _node(point):
    return reference_transition_times(*point)


def main():
    """Compute every grid node on all cores and write the table."""
    points = [(phi, damping) for phi in PHI for damping in DAMPING]
    with Pool() as pool:
        times = np.array(pool.map(_node, points, chunksize=16))
    shape = (PHI.size, DAMPING.size)
    table = prediction.TransitionTable(PHI, DAMPING, times[:, 0].reshape(shape),
                                       times[:, 1].reshape(shape))
    table.save(prediction.TABLE_PATH)
    print(f'wrote {prediction.TABLE_PATH} ({PHI.size} x {DAMPING.size} nodes)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
