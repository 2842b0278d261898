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
Model predictions of rise and fall times and of the dynamic regime.

In units of tau_i the model depends only on phi and on the damping number
``eta * tau_v / tau_i`` (the viscous coefficient is 24 times it), so one
table over (phi, damping), computed once from the model by
tools/make_transition_table.py (with an event-located scipy reference
solver, at high accuracy), serves every actuator.  Outside the table the
times come from direct simulation with the package's compiled integrator
(hasel_ros.model.ensemble.normalized_transition_times), within the model's range
(PHI_MAX, DAMPING_MAX) and a bound on simulated time (hasel_ros.model.ensemble.TIME_LIMIT,
which bounds the run time too: a few ms); beyond them predict() refuses with
OutsideModelRange rather than integrate for ever.

scipy and the compiled kernels are imported by the first prediction, not with
the module, so that a tool that only checks the range (check_model_range) does
not wait for them.

The regime boundary is where the model's two fall-time asymptotes meet:
t_F -> C_i(phi) tau_i as tau_v / tau_i -> 0 and t_F -> C_v(phi) tau_v as
tau_v / tau_i -> infinity, so the boundary is tau_v / tau_i = C_i / C_v.
"""

from dataclasses import asdict, dataclass, replace
from functools import lru_cache
import math
from pathlib import Path

import numpy as np

from hasel_ros.model import geometry
from hasel_ros.model.transitions import FALL_FRACTION, RISE_FRACTION

TABLE_PATH = Path(__file__).with_name('transition_table.npz')
"""The shipped table of normalized transition times."""

PHI_MAX = 1e3
"""
Largest dimensionless voltage phi that predict() accepts.

At phi = 1000 the strain is saturated (e_eq is within 0.5 % of the fully
zipped strain), and 1000 is 300 times the Fig. 3 actuators' phi at the
10 kV that the amplifiers allow (3.1); the equation of motion stiffens with
phi, and far beyond (phi ~ 1e12) its integration no longer finishes.  The
shipped table ends at phi = 10.
"""

DAMPING_MAX = 1e6
"""
Largest damping number eta * tau_v / tau_i that predict() accepts.

At 1e6 the transitions last about 1e6 tau_i (50 minutes or more for any
actuator within the parameter bounds, where tau_i >= 3 ms) and inertia is
a 1e-6 correction of the inertia-free limit.  The shipped table ends at 10;
below its low end (1e-7) the model is the undamped one and the simulation
is quick, so there is no lower bound.
"""


class BelowZippingThreshold(ValueError):
    """phi is below the zipping threshold: the actuator does not move."""


class OutsideModelRange(ValueError):
    """The operating point lies outside the range in which the model is predicted."""


def check_model_range(phi, damping):
    """
    Raise OutsideModelRange unless phi (finite, <= PHI_MAX) and damping are in range.

    ``damping`` is eta * tau_v / tau_i, in [0, DAMPING_MAX].  A phi at or
    below the zipping threshold is in range: the actuator then does not move.
    """
    if not math.isfinite(phi) or phi > PHI_MAX:
        raise OutsideModelRange(
            f"phi = {phi:.4g} is outside the model's range: the dimensionless voltage must "
            f'be finite and at most {PHI_MAX:g} (where the strain saturates); lower the '
            'voltage or raise the load')
    if not (math.isfinite(damping) and 0.0 <= damping <= DAMPING_MAX):
        raise OutsideModelRange(
            f"the damping number eta * tau_v / tau_i = {damping:.4g} is outside the model's "
            f'range [0, {DAMPING_MAX:g}]')


def check_charging(actuator, voltage=None):
    """
    Raise OutsideModelRange if ``actuator`` charges more slowly than the model simulates.

    The charging time (hasel_ros.model.charging.charging_time, at ``voltage`` V,
    default: amplitude) may be at most hasel_ros.model.charging.MAX_RC_RATIO tau_i.
    """
    from hasel_ros.model import charging
    if not actuator.charging:
        return
    ratio = charging.charging_time(actuator, voltage) / actuator.tau_inertial
    if ratio > charging.MAX_RC_RATIO:
        raise OutsideModelRange(
            f'the charging time (series resistance x capacitance, and capacitance x voltage / '
            f'current limit) is {ratio:.3g} tau_i, more than the {charging.MAX_RC_RATIO:g} '
            'tau_i whose transitions are simulated: lower series_resistance or raise '
            'current_limit')


def _check_phi(phi):
    if not phi > geometry.PHI_ZIPPING_THRESHOLD:
        raise BelowZippingThreshold(
            f'phi = {phi:.4g} is below the zipping threshold '
            f'{geometry.PHI_ZIPPING_THRESHOLD:.4f}: the electrodes do not zip')


def normalized_transition_times(phi, damping, rtol=None):
    """
    Return (t_R / tau_i, t_F / tau_i) by direct simulation, floats.

    ``damping`` is eta * tau_v / tau_i (>= 0).  The rise starts from rest,
    unzipped; the fall from rest at the zipped equilibrium.  The compiled
    integrator's (hasel_ros.model.ensemble.normalized_transition_times, local error
    ``rtol``, default hasel_ros.model.integrator.RTOL).  Raises OutsideModelRange
    when a transition is not over within hasel_ros.model.ensemble.TIME_LIMIT
    (1 + 24 damping) tau_i of simulated time.
    """
    _check_phi(phi)
    from hasel_ros.model import ensemble  # the compiled kernels: loaded by the first simulation
    options = {} if rtol is None else {'rtol': rtol}
    rise, fall = (float(t) for t in ensemble.normalized_transition_times(phi, damping, **options))
    if not (math.isfinite(rise) and math.isfinite(fall)):
        raise OutsideModelRange(
            f'the simulation at phi = {phi:.4g}, eta * tau_v / tau_i = {damping:.4g} did not '
            f'finish the {"rise" if not math.isfinite(rise) else "fall"} within '
            f'{ensemble.TIME_LIMIT * (1.0 + 24.0 * damping):.4g} tau_i of simulated time')
    return rise, fall


@lru_cache(maxsize=256)
def inertial_limit(phi):
    """Return (t_R / tau_i, t_F / tau_i) of the undamped model (tau_v / tau_i -> 0)."""
    return normalized_transition_times(phi, 0.0)


@lru_cache(maxsize=256)
def viscous_limit(phi, eta):
    """
    Return (t_R / tau_v, t_F / tau_v) of the inertia-free model (tau_v / tau_i -> infinity).

    Without inertia the equation of motion is first order,
    24 eta r s Z'^2 alpha_T = (phi/4) Z' - X', so each time is a quadrature.
    """
    from scipy.integrate import quad
    _check_phi(phi)
    e_eq = float(geometry.equilibrium_strain(phi))

    def integrand(alpha, phi_now):
        x1, _, z1 = geometry.derivatives(alpha)
        s = float(geometry.dissipation_shape(alpha))
        return s * z1 * z1 / abs(phi_now / 4.0 * z1 - x1)

    alpha_rise = geometry.alpha_at_strain(RISE_FRACTION * e_eq)
    alpha_fall = geometry.alpha_at_strain(FALL_FRACTION * e_eq)
    rise, _ = quad(integrand, geometry.ALPHA_UNZIPPED, alpha_rise, args=(phi,),
                   epsabs=0.0, epsrel=1e-11, limit=200)
    fall, _ = quad(integrand, alpha_fall, geometry.equilibrium_alpha(phi), args=(0.0,),
                   epsabs=0.0, epsrel=1e-11, limit=200)
    return 24.0 * eta * rise, 24.0 * eta * fall


def regime_boundary(phi, eta):
    """Return the tau_v / tau_i at which the fall-time asymptotes meet."""
    return inertial_limit(phi)[1] / viscous_limit(phi, eta)[1]


class TransitionTable:
    """Cubic-spline lookup of log t_R/tau_i and log t_F/tau_i over (log phi, log damping)."""

    def __init__(self, phi, damping, rise, fall):
        """Build from the grid axes and the tabulated normalized times (2-D, phi first)."""
        from scipy.interpolate import RectBivariateSpline
        self.phi = np.asarray(phi, dtype=float)
        self.damping = np.asarray(damping, dtype=float)
        self.rise = np.asarray(rise, dtype=float)
        self.fall = np.asarray(fall, dtype=float)
        log_phi, log_damping = np.log(self.phi), np.log(self.damping)
        self._rise = RectBivariateSpline(log_phi, log_damping, np.log(self.rise))
        self._fall = RectBivariateSpline(log_phi, log_damping, np.log(self.fall))

    @classmethod
    def load(cls, path=TABLE_PATH):
        """Read a table written by save()."""
        with np.load(path) as data:
            return cls(data['phi'], data['damping'], data['rise'], data['fall'])

    def save(self, path):
        """Write the table as a compressed .npz file."""
        np.savez_compressed(path, phi=self.phi, damping=self.damping, rise=self.rise,
                            fall=self.fall)

    def covers(self, phi, damping):
        """Whether (phi, damping) lies inside the tabulated rectangle."""
        return (self.phi[0] <= phi <= self.phi[-1]
                and self.damping[0] <= damping <= self.damping[-1])

    def lookup(self, phi, damping):
        """Return interpolated (t_R / tau_i, t_F / tau_i); the point must be covered."""
        if not self.covers(phi, damping):
            raise ValueError(f'(phi = {phi:g}, damping = {damping:g}) is outside the table')
        log_phi, log_damping = math.log(phi), math.log(damping)
        return (math.exp(self._rise(log_phi, log_damping, grid=False)),
                math.exp(self._fall(log_phi, log_damping, grid=False)))


@lru_cache(maxsize=1)
def shipped_table():
    """Return the table that ships with the package (loaded once)."""
    return TransitionTable.load()


@dataclass(frozen=True)
class Prediction:
    """The model's numbers for one actuator at one voltage (SI units)."""

    phi: float
    """Dimensionless voltage Phi^2 eps0 eps_r w / (M g h) (eq. 1)."""

    tau_i: float
    """Inertial timescale sqrt(L / g), s."""

    tau_v: float
    """Viscous timescale mu w L / (M g), s."""

    tau_ratio: float
    """Timescale ratio tau_v / tau_i, dimensionless."""

    regime: str
    """'inertial', 'viscous', or 'unknown' below the zipping threshold."""

    regime_boundary: float
    """The tau_v / tau_i at which the regimes meet at this phi; None below the threshold."""

    e_eq: float
    """Equilibrium strain, dimensionless."""

    t_rise: float
    """Rise time t_R from rest to 0.9 e_eq, s; None when the actuator does not zip."""

    t_fall: float
    """Fall time t_F from e_eq to 0.1 e_eq, s; None when the actuator does not zip."""

    source: str
    """
    Where t_rise and t_fall come from: 'table', 'simulation', 'sensor chain' (a
    simulated step seen through the measurement chain), or None (no zipping).
    """

    def as_dict(self):
        """Return the fields as a plain dict (``predict --json``; SI units)."""
        return asdict(self)


def predict(actuator, voltage=None, rest_length=None):
    """
    Return the model's Prediction for ``actuator`` at ``voltage`` (V, default: amplitude).

    With the model's extensions (hasel_ros.model.actuator.EXTENSIONS) phi is the
    pouch's settled voltage's, e_eq honours the stiffness, and the times come
    from direct simulation (hasel_ros.model.ensemble.transition_times).  With a
    measurement chain (hasel_ros.model.actuator.MEASUREMENT_CHAIN) t_rise,
    t_fall and e_eq are those the sensor would report: of a simulated step
    through the chain, the offset as a strain over ``rest_length`` (m; None:
    the pouch's l0).  Raises
    OutsideModelRange when phi exceeds PHI_MAX or is not finite, when
    eta * tau_v / tau_i exceeds DAMPING_MAX, or when the direct simulation
    outside the table does not finish within hasel_ros.model.ensemble.TIME_LIMIT;
    hasel_ros.model.charging.CannotMove when the extensions hold the actuator still.
    """
    from hasel_ros.model.actuator import EXTENSIONS
    voltage = actuator.amplitude if voltage is None else voltage
    phi = actuator.phi(actuator.settled_voltage(voltage))
    tau_i, ratio = actuator.tau_inertial, actuator.tau_ratio
    damping = actuator.eta * ratio
    check_model_range(phi, damping)
    result = Prediction(phi=phi, tau_i=tau_i, tau_v=actuator.tau_viscous, tau_ratio=ratio,
                        regime='unknown', regime_boundary=None,
                        e_eq=float(actuator.equilibrium_strain(voltage)), t_rise=None,
                        t_fall=None, source=None)
    extended = any(getattr(actuator, name) for name in EXTENSIONS)
    if extended:
        from hasel_ros.model import charging
        charging.check_can_move(actuator, voltage)
        check_charging(actuator, voltage)
    if phi <= geometry.PHI_ZIPPING_THRESHOLD:
        return result
    boundary = regime_boundary(phi, actuator.eta)
    result = _actuator_times(actuator, voltage, result, ratio, boundary, extended, damping)
    from hasel_ros.model.actuator import MEASUREMENT_CHAIN
    if any(getattr(actuator, name) for name in MEASUREMENT_CHAIN):
        return _through_sensor(actuator, voltage, result,
                               actuator.rest_length if rest_length is None else rest_length)
    return result


def _actuator_times(actuator, voltage, result, ratio, boundary, extended, damping):
    """Return ``result`` with the actuator's own t_rise, t_fall, regime and their source."""
    tau_i = actuator.tau_inertial
    phi = result.phi
    if extended:
        from hasel_ros.model import ensemble
        rise, fall = (float(t[0]) for t in ensemble.transition_times([actuator], [voltage]))
        if not (math.isfinite(rise) and math.isfinite(fall)):
            raise OutsideModelRange(f'the simulation of {actuator.describe_extensions()} did '
                                    'not finish its transitions within its time limit')
        return replace(result, regime='viscous' if ratio > boundary else 'inertial',
                       regime_boundary=boundary, t_rise=rise, t_fall=fall, source='simulation')
    table = shipped_table()
    if table.covers(phi, damping):
        rise, fall = table.lookup(phi, damping)
        source = 'table'
    else:
        rise, fall = normalized_transition_times(phi, damping)
        source = 'simulation'
    return replace(result, regime='viscous' if ratio > boundary else 'inertial',
                   regime_boundary=boundary, t_rise=rise * tau_i, t_fall=fall * tau_i,
                   source=source)


SENSOR_STEP_SAMPLES = 100
"""Samples per shortest time (t_R, t_F, the window, the lag) of the step seen by the sensor."""

MAX_SENSOR_SAMPLES = 200_000
"""Most samples of that step (a coarser grid beyond)."""


def _through_sensor(actuator, voltage, result, rest_length):
    """
    Return ``result`` with t_rise, t_fall and e_eq as the measurement chain reports them.

    A step from rest to ``voltage`` held until the actuator and the chain have
    settled, then to 0 V, simulated and passed through the chain
    (hasel_ros.model.sensor_chain); the offset adds stroke_offset / rest_length.
    """
    from hasel_ros.model import sensor_chain, transitions
    from hasel_ros.model.simulator import simulate
    terms = sensor_chain.ChainTerms.of(actuator)
    own = max(result.t_rise, result.t_fall)
    hold = 10.0 * own + 2.0 * terms.lookback + 10.0 * terms.time_constant
    shortest = min(t for t in (result.t_rise, result.t_fall, terms.window or math.inf,
                               terms.time_constant or math.inf))
    step = max(shortest / SENSOR_STEP_SAMPLES, 2.0 * hold / MAX_SENSOR_SAMPLES)
    times = np.arange(int(math.ceil(2.0 * hold / step))) * step
    voltages = np.where(times < hold, voltage, 0.0)
    strain = simulate(actuator, times, voltages).strain
    offset = terms.offset / rest_length
    seen = sensor_chain.reported(replace(terms, offset=0.0), times, strain) + offset
    e_eq = result.e_eq + offset
    rise = transitions.rise_time(times, seen, 0.0, e_eq)
    fall = transitions.fall_time(times, seen, float(times[voltages == 0.0][0]), e_eq)
    return replace(result, e_eq=e_eq, t_rise=None if rise is None else float(rise),
                   t_fall=None if fall is None else float(fall), source='sensor chain')
