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
Strain trajectories: the reference a StrainController follows through timed points.

``check_points(times, strains, reachable)`` validates a trajectory's points
(as trajectory_msgs/JointTrajectory gives them, converted to strain);
``StrainTrajectory.plan`` turns them into the controller's reference: a
C1 cubic of the shell's half-angle alpha through the points (monotone
between them, so never beyond the points' range: Fritsch-Carlson slopes,
scipy's PchipInterpolator), starting from where the reference is, with
its rate, and coming to rest at the last point, where it then stays.  It
has the interface of hasel_ros.control.strain_control.Move: ``at(t)``
gives (alpha, its rate, its acceleration), from which the controller's
feedforward inverts the model.
"""

from dataclasses import dataclass
import functools
import math

import numpy as np

from hasel_ros.model import geometry

MAX_POINTS = 10000
"""Points of one trajectory at most (10 s at 1 kHz); a longer one is refused."""


def check_points(times, strains, reachable):
    """
    Return (times s, strains) as float arrays; ValueError with the reason if not a trajectory.

    ``times`` (s from the trajectory's start) must be finite, >= 0 and
    increasing; ``strains`` finite and within [0, ``reachable``]; at most
    MAX_POINTS of them.
    """
    times = np.asarray(times, dtype=float)
    strains = np.asarray(strains, dtype=float)
    if times.ndim != 1 or not 1 <= times.size <= MAX_POINTS:
        raise ValueError(f'a trajectory has 1 to {MAX_POINTS} points, not {times.size}')
    if strains.shape != times.shape:
        raise ValueError(f'{strains.size} positions for {times.size} points')
    if not (np.all(np.isfinite(times)) and np.all(np.isfinite(strains))):
        raise ValueError('non-finite time_from_start or position')
    if times[0] < 0.0 or np.any(np.diff(times) <= 0.0):
        raise ValueError('time_from_start must be >= 0 and increase from point to point')
    outside = strains[(strains < 0.0) | (strains > reachable)]
    if outside.size:
        raise ValueError(f'a point at strain {outside[0]:.4g} is outside the reachable '
                         f'[0, {reachable:.4g}]')
    return times, strains


@functools.lru_cache(maxsize=1)
def scipy_interpolate():
    """Return scipy.interpolate, imported on first use (0.2 s: not at the plant's import)."""
    import scipy.interpolate
    return scipy.interpolate


@dataclass(frozen=True)
class StrainTrajectory:
    """
    The reference through a trajectory's points: alpha(t) over [start, start + duration] (s).

    ``spline`` is the cubic of alpha (rad) in time (s); ``target`` the
    half-angle of the largest strain (the scale of the controller's feedback
    authority and integral action), ``final_strain`` the last point's.
    """

    start: float
    duration: float
    spline: object
    target: float
    final_strain: float

    @classmethod
    def plan(cls, now, alpha, alpha_rate, times, strains):
        """
        Return the reference from (``alpha`` rad, ``alpha_rate`` rad/s) at ``now`` (s).

        ``times`` (s, absolute, increasing, as check_points returns them
        plus the start) and ``strains`` are the points; those not after
        ``now`` have passed and are dropped (at least the last must be after it).
        """
        ahead = times > now
        knots = np.concatenate(([now], times[ahead]))
        angles = np.array([alpha] + [geometry.alpha_at_strain(s) if s > 0.0
                                     else geometry.ALPHA_UNZIPPED for s in strains[ahead]])
        interpolate = scipy_interpolate()
        slopes = (interpolate.PchipInterpolator(knots, angles)(knots, 1) if knots.size > 2
                  else np.zeros(2))
        slopes[0], slopes[-1] = alpha_rate, 0.0
        spline = interpolate.CubicHermiteSpline(knots, angles, slopes)
        return cls(float(now), float(knots[-1] - now), spline,
                   float(geometry.alpha_at_strain(strains.max())) if strains.max() > 0.0
                   else geometry.ALPHA_UNZIPPED, float(strains[-1]))

    def at(self, t):
        """Return (alpha rad, rad/s, rad/s^2) at ``t`` (s): the last point's at rest after it."""
        t = float(t)
        end = self.start + self.duration
        if t >= end:
            return float(self.spline(end)), 0.0, 0.0
        t = max(t, self.start)
        return (float(self.spline(t)), float(self.spline(t, 1)), float(self.spline(t, 2)))


def reachable_strain(actuator, max_voltage):
    """
    Return the largest strain that ``actuator`` holds at ``max_voltage`` (V), its e_eq there.

    The model's equilibrium with every static term (Actuator.equilibrium_strain).
    """
    strain = float(actuator.equilibrium_strain(max_voltage))
    return strain if math.isfinite(strain) else 0.0
