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

"""The streaming cycle analysis: accuracy against the model, robustness, statistics."""

from functools import lru_cache
import math

import numpy as np
import pytest
from scipy.optimize import brentq
from transition_reference import reference_transition_times

from hasel_ros.analysis import cycle_analysis, sample_input
from hasel_ros.analysis.cycle import (
    FLAG_DUPLICATE,
    FLAG_E_EQ_DRIFT,
    FLAG_GAP,
    FLAG_GAP_AT_TRANSITION,
    FLAG_LOST,
    FLAG_NAN,
    FLAG_OUT_OF_ORDER,
    FLAG_RINGING,
    FLAG_RISE_NOT_FROM_REST,
    FLAG_TIME_JUMP,
    STATUS_BELOW_ZIPPING,
    STATUS_INCOMPLETE,
    STATUS_NO_CONTRACTION,
    STATUS_NO_FALL,
    STATUS_NOT_SETTLED,
    STATUS_OK,
    STATUS_TOO_LONG,
)
from hasel_ros.config.paramfile import load_parameters, preset_path
from hasel_ros.control import waveforms
from hasel_ros.model import geometry, prediction, transitions
from hasel_ros.model.actuator import Actuator
from hasel_ros.model.simulator import simulate

LN10 = math.log(10.0)
CONTRACT_KEYS = {'t_on', 't_off', 'e_eq', 't_rise', 't_fall', 'overshoot', 'regime',
                 'status', 'flags', 'ring_frequency', 'settling_time', 'eta_mu'}
"""Keys of a cycle that ``analyze --json`` promises (README.md, Executables)."""
DELAY = 0.1
"""s of 0 V before the first cycle."""
FIG3 = Actuator.from_mapping(load_parameters(preset_path('fig3_viscous')))
"""The paper's Fig. 3 actuator, from config/fig3_viscous.yaml."""


def fig3(viscosity, phi=None):
    """Return the Fig. 3 actuator with oil ``viscosity`` (Pa s), driven at ``phi`` if given."""
    actuator = FIG3.with_values(viscosity=viscosity)
    return actuator if phi is None else actuator.with_values(
        amplitude=actuator.voltage_for_phi(phi))


@lru_cache(maxsize=None)
def square_response(actuator, rate, on_time, off_time, cycles=1):
    """Simulate the paper's square wave (polarity reversed); return (times, voltages, strokes)."""
    period = on_time + off_time
    times = np.arange(int(round((DELAY + cycles * period) * rate)) + 1) / rate
    voltages = waveforms.square(times, actuator.amplitude, 1.0 / period,
                                duty_cycle=on_time / period, cycles=cycles, start_delay=DELAY)
    return times, voltages, simulate(actuator, times, voltages).stroke


def model_times(actuator):
    """(t_R, t_F), s, of the model by event-located direct simulation (the reference)."""
    rise, fall = reference_transition_times(actuator.phi(), actuator.eta * actuator.tau_ratio)
    return rise * actuator.tau_inertial, fall * actuator.tau_inertial


def first_order(levels, tau, rate, on_time=None, off_time=None, voltage=6000.0):
    """
    Return samples (times, voltages, strains) of a first-order response, a cycle per level.

    Strain relaxes exponentially with time constant ``tau`` towards the level
    while the voltage is on and towards 0 while it is off, so t_R = t_F =
    tau ln 10 exactly.  Polarity alternates.
    """
    on_samples = int(round((on_time or 20 * tau) * rate))
    off_samples = int(round((off_time or 20 * tau) * rate))
    delay = int(round(DELAY * rate))
    count = delay + len(levels) * (on_samples + off_samples) + 1
    times = np.arange(count) / rate
    voltages = np.zeros(count)
    strain = np.zeros(count)
    start, value = delay, 0.0
    for k, level in enumerate(levels):
        for samples, target, volts in ((on_samples, level, voltage * (-1) ** k),
                                       (off_samples, 0.0, 0.0)):
            stop = start + samples
            elapsed = times[start:stop + 1] - times[start]
            strain[start:stop + 1] = target + (value - target) * np.exp(-elapsed / tau)
            voltages[start:stop] = volts
            start, value = stop, strain[stop]
    return times, voltages, strain


def run(actuator, times, voltages, strain, **settings):
    """Analyse strain samples (converted to stroke) offline; return the analyzer."""
    return cycle_analysis.analyze(actuator, times, voltages,
                                  np.asarray(strain) * actuator.rest_length,
                                  settings=cycle_analysis.AnalysisSettings(**settings))


# --- accuracy on the model's own responses ---------------------------------

CASES = {
    # name: (actuator, on-phase s, off-phase s)
    'viscous phi 0.5': (fig3(0.96, 0.5), 4.5, 2.6),
    'viscous phi 1.12': (fig3(0.96), 2.5, 1.9),
    'viscous phi 1.5': (fig3(0.96, 1.5), 2.0, 1.5),
    'viscous oil, phi 4 (rings)': (fig3(0.96, 4.0), 1.5, 0.9),
    'inertial phi 0.5': (fig3(0.02, 0.5), 2.5, 0.3),
    'inertial phi 1.12': (fig3(0.02), 2.5, 0.3),
    'Fig. 3 inertial (225 % overshoot)': (fig3(4.6e-3), 8.0, 0.3),
}


@pytest.mark.parametrize('rate', [1000.0, 10000.0])
@pytest.mark.parametrize('case', list(CASES))
def test_recovers_the_models_transition_times_within_one_sample(case, rate):
    actuator, on_time, off_time = CASES[case]
    times, voltages, strokes = square_response(actuator, rate, on_time, off_time)
    # The regime the response shows: monotone, or overshooting by far more than 5 %.
    peak = strokes.max() / actuator.rest_length
    trace_overshoot = peak / actuator.equilibrium_strain() - 1.0
    assert trace_overshoot < 1e-6 or trace_overshoot > 0.2
    expected_regime = 'viscous' if trace_overshoot < 1e-6 else 'inertial'
    analyzer = cycle_analysis.analyze(actuator, times, voltages, strokes)
    (cycle,) = analyzer.cycles
    rise, fall = model_times(actuator)
    assert cycle.status == STATUS_OK
    assert abs(cycle.t_rise - rise) < 1.0 / rate
    assert abs(cycle.t_fall - fall) < 1.0 / rate
    assert cycle.e_eq == pytest.approx(actuator.equilibrium_strain(), rel=1e-3)
    assert cycle.t_on == pytest.approx(DELAY) and cycle.t_off == pytest.approx(DELAY + on_time)
    assert cycle.regime == expected_regime
    assert cycle.overshoot == pytest.approx(peak / cycle.e_eq - 1.0, abs=1e-9)
    if expected_regime == 'inertial':
        assert cycle.overshoot > 0.2 and cycle.ring_frequency > 0.0
    else:
        assert cycle.overshoot < 1e-6 and cycle.ring_frequency is None


def test_the_regime_is_the_responses_not_the_predictions():
    # At phi = 4 the model's rise overshoots and rings even with the 0.96 Pa s oil,
    # although its fall-time boundary calls the actuator viscous.
    actuator, on_time, off_time = CASES['viscous oil, phi 4 (rings)']
    assert prediction.predict(actuator).regime == 'viscous'
    times, voltages, strokes = square_response(actuator, 1000.0, on_time, off_time)
    (cycle,) = cycle_analysis.analyze(actuator, times, voltages, strokes).cycles
    assert cycle.regime == 'inertial' and cycle.overshoot > 0.3 and cycle.eta_mu is None


def test_the_model_fig3_inertial_overshoot_and_ringing_are_measured():
    actuator, on_time, off_time = CASES['Fig. 3 inertial (225 % overshoot)']
    times, voltages, strokes = square_response(actuator, 1000.0, on_time, off_time)
    (cycle,) = cycle_analysis.analyze(actuator, times, voltages, strokes).cycles
    assert cycle.overshoot > 2.0
    # Independent check of the ringing frequency: the spectrum of the last seconds on.
    window = (times > 3.0) & (times < DELAY + on_time)
    tail = strokes[window] - strokes[window].mean()
    spectrum = np.abs(np.fft.rfft(tail * np.hanning(tail.size)))
    peak = np.fft.rfftfreq(tail.size, 1e-3)[np.argmax(spectrum)]
    assert cycle.ring_frequency == pytest.approx(peak, abs=2.0 / (tail.size * 1e-3))
    # Settling time: after it the strain stays within 2 % of e_eq, just before it not.
    after = times >= cycle.t_on + cycle.settling_time
    on = times < cycle.t_off
    strain = strokes / actuator.rest_length
    assert np.all(np.abs(strain[after & on] - cycle.e_eq) <= 0.02 * cycle.e_eq)
    before = (times >= cycle.t_on + cycle.settling_time - 0.1) & ~after
    assert np.any(np.abs(strain[before] - cycle.e_eq) > 0.02 * cycle.e_eq)


def test_a_response_still_ringing_is_measured_about_its_mean_and_flagged():
    # 1.5 s on: the Fig. 3 inertial model still rings by about a third of e_eq.
    actuator, rate = fig3(4.6e-3), 2000.0
    times, voltages, strokes = square_response(actuator, rate, 1.5, 0.3)
    (cycle,) = cycle_analysis.analyze(actuator, times, voltages, strokes).cycles
    assert cycle.status == STATUS_OK and FLAG_RINGING in cycle.flags
    strain = strokes / actuator.rest_length
    tail = strain[(times >= DELAY + 1.125) & (times < DELAY + 1.5)]   # the last quarter on
    assert tail.max() - tail.min() > 0.5 * actuator.equilibrium_strain()
    # The mean over whole periods, found here from the upward crossings of the tail's mean.
    ups = np.flatnonzero((tail[:-1] < tail.mean()) & (tail[1:] >= tail.mean()))
    level = tail[ups[0]:ups[-1]].mean()
    assert cycle.e_eq == pytest.approx(level, rel=2e-3)
    assert cycle.t_rise == pytest.approx(transitions.rise_time(times, strain, DELAY, level),
                                         abs=1.0 / rate)
    assert cycle.ring_frequency == pytest.approx((ups.size - 1) * rate / (ups[-1] - ups[0]),
                                                 rel=0.01)


@pytest.mark.parametrize('rate', [1000.0, 10000.0])
@pytest.mark.parametrize('case, window', [('viscous phi 1.12', 0.1),
                                          ('inertial phi 1.12', 0.008)])
def test_the_filter_does_not_bias_transition_times(case, window, rate):
    actuator, on_time, off_time = CASES[case]
    times, voltages, strokes = square_response(actuator, rate, on_time, off_time)
    (raw,) = cycle_analysis.analyze(actuator, times, voltages, strokes).cycles
    samples = cycle_analysis.filter_window_samples(window, 1.0 / rate)
    assert samples >= 7
    settings = cycle_analysis.AnalysisSettings(filter_samples=samples)
    (filtered,) = cycle_analysis.analyze(actuator, times, voltages, strokes, settings).cycles
    assert abs(filtered.t_rise - raw.t_rise) < 1.0 / rate
    assert abs(filtered.t_fall - raw.t_fall) < 1.0 / rate
    assert filtered.regime == raw.regime


@pytest.mark.parametrize('case, window', [('viscous phi 1.12', 0.15),
                                          ('inertial phi 1.12', 0.006)])
def test_noise_of_one_percent_of_e_eq_at_5_khz_within_two_percent(case, window):
    rate = 5000.0
    actuator, on_time, off_time = CASES[case]
    times, voltages, strokes = square_response(actuator, rate, on_time, off_time)
    rise, fall = model_times(actuator)
    sigma = 0.01 * actuator.equilibrium_strain() * actuator.rest_length
    settings = cycle_analysis.AnalysisSettings(
        filter_samples=cycle_analysis.filter_window_samples(window, 1.0 / rate))
    unfiltered_errors = []
    for seed in range(4):
        noisy = strokes + np.random.default_rng(seed).normal(0.0, sigma, strokes.size)
        (cycle,) = cycle_analysis.analyze(actuator, times, voltages, noisy, settings).cycles
        assert cycle.status == STATUS_OK
        assert cycle.t_rise == pytest.approx(rise, rel=0.02)
        assert cycle.t_fall == pytest.approx(fall, rel=0.02)
        assert cycle.e_eq == pytest.approx(actuator.equilibrium_strain(), rel=0.005)
        assert cycle.regime == ('viscous' if case.startswith('viscous') else 'inertial')
        (unfiltered,) = cycle_analysis.analyze(actuator, times, voltages, noisy).cycles
        unfiltered_errors.append(abs(unfiltered.t_fall / fall - 1.0))
    if case.startswith('viscous'):
        # The slow viscous fall needs the filter: without it noise advances t_F.
        assert max(unfiltered_errors) > 0.02


def test_eta_mu_is_recovered_from_viscous_cycles():
    for viscosity, on_time, off_time in ((0.96, 2.5, 1.9), (0.3, 1.5, 1.0)):
        actuator = fig3(viscosity)
        times, voltages, strokes = square_response(actuator, 1000.0, on_time, off_time, 2)
        analyzer = cycle_analysis.analyze(actuator, times, voltages, strokes)
        stats = analyzer.statistics()['eta_mu']
        assert stats['count'] == 2
        assert stats['mean'] == pytest.approx(actuator.eta * viscosity, rel=0.01)
        assert stats['std'] < 1e-3 * stats['mean']
    # A measured actuator slower than the model: the estimate follows the data.
    actuator = fig3(0.96)
    times, voltages, strokes = square_response(fig3(1.5), 1000.0, 3.5, 2.5)
    (cycle,) = cycle_analysis.analyze(actuator, times, voltages, strokes).cycles
    assert cycle.eta_mu == pytest.approx(2.85 * 1.5, rel=0.01)


def test_inertial_cycles_give_no_eta_mu():
    actuator, on_time, off_time = CASES['inertial phi 1.12']
    times, voltages, strokes = square_response(actuator, 1000.0, on_time, off_time)
    (cycle,) = cycle_analysis.analyze(actuator, times, voltages, strokes).cycles
    assert cycle.regime == 'inertial' and cycle.eta_mu is None


def test_damping_inversion_round_trips_through_the_table():
    table = prediction.shipped_table()
    for phi, damping in ((0.7, 0.02), (1.5, 0.3), (3.0, 5.0)):
        for which in (0, 1):
            time = table.lookup(phi, damping)[which]
            assert cycle_analysis.damping_for_time(phi, time, which) == pytest.approx(damping,
                                                                                      rel=1e-6)
    # Beyond the table's viscous end the inertia-free limit takes over.
    limit = prediction.viscous_limit(1.0, 1.0)[1]
    assert cycle_analysis.damping_for_time(1.0, 100.0 * limit, 1) == pytest.approx(100.0)
    assert cycle_analysis.damping_for_time(20.0, 1.0, 0) is None          # phi outside the table
    assert cycle_analysis.damping_for_time(1.0, 1e-6, 0) is None          # faster than undamped


# --- exact answers on analytic responses ----------------------------------

def test_first_order_response_gives_tau_ln10_and_the_settling_time():
    actuator = fig3(0.96)
    tau = 0.05
    level = actuator.equilibrium_strain()
    times, voltages, strain = first_order([level, level], tau, 1000.0)
    analyzer = run(actuator, times, voltages, strain)
    assert [c.status for c in analyzer.cycles] == ['ok', 'ok']
    for cycle in analyzer.cycles:
        assert cycle.t_rise == pytest.approx(tau * LN10, abs=1e-5)
        assert cycle.t_fall == pytest.approx(tau * LN10, abs=1e-5)
        assert cycle.e_eq == pytest.approx(level, rel=1e-6)
        assert cycle.settling_time == pytest.approx(tau * math.log(50.0), abs=1e-5)
        assert cycle.regime == 'viscous'
    assert [c.voltage for c in analyzer.cycles] == [6000.0, -6000.0]


def underdamped(times, level, decay, frequency):
    """Strain of an underdamped second-order step response from rest (times >= 0)."""
    omega = 2.0 * math.pi * frequency
    return level * (1.0 - np.exp(-times / decay)
                    * (np.cos(omega * times) + np.sin(omega * times) / (omega * decay)))


def test_underdamped_response_frequency_overshoot_and_rise_time():
    actuator = fig3(4.6e-3)
    level, decay, frequency, rate = actuator.equilibrium_strain(), 0.4, 15.0, 2000.0
    times = np.arange(int(2.0 * rate)) / rate
    on = (times >= DELAY) & (times < DELAY + 1.2)
    strain = np.where(on, underdamped(times - DELAY, level, decay, frequency), 0.0)
    strain[times >= DELAY + 1.2] = 0.0
    voltages = np.where(on, 6000.0, 0.0)
    (cycle,) = run(actuator, times, voltages, strain).cycles
    assert cycle.regime == 'inertial'
    assert FLAG_RINGING in cycle.flags
    assert cycle.ring_frequency == pytest.approx(frequency, rel=5e-3)
    assert cycle.e_eq == pytest.approx(level, rel=2e-3)
    overshoot = math.exp(-math.pi / (2.0 * math.pi * frequency * decay))
    assert cycle.overshoot == pytest.approx(overshoot, rel=0.01)
    rise = brentq(lambda t: underdamped(np.array(t), 1.0, decay, frequency) - 0.9, 1e-6,
                  0.5 / frequency)
    assert cycle.t_rise == pytest.approx(rise, abs=1.0 / rate)


def test_a_single_overshoot_without_ringing_is_unknown():
    actuator = fig3(0.96)
    level, rate = actuator.equilibrium_strain(), 1000.0
    times = np.arange(int(3.0 * rate)) / rate
    elapsed = times - DELAY
    bump = np.where(elapsed > 0, elapsed / 0.1 * np.exp(1.0 - elapsed / 0.1), 0.0)
    strain = np.where(elapsed >= 0, level * (1.0 - np.exp(-elapsed / 0.05)) + 0.3 * level * bump,
                      0.0)
    on = (elapsed >= 0) & (elapsed < 2.0)
    strain[~on & (elapsed > 0)] = 0.0
    (cycle,) = run(actuator, times, np.where(on, 6000.0, 0.0), strain).cycles
    assert cycle.overshoot > 0.2 and cycle.regime == 'unknown'


def test_level_crossings_of_a_sine():
    times = np.linspace(0.0, 1.0, 1001)
    ups, downs = cycle_analysis.level_crossings(times, np.sin(2 * math.pi * 5 * times + 0.3),
                                                0.0, 0.5)
    expected_ups = (np.arange(1, 5) - 0.3 / (2 * math.pi)) / 5
    np.testing.assert_allclose(ups, expected_ups, atol=1e-5)
    assert downs.size == 5
    # Noise inside the band is no crossing.
    assert cycle_analysis.level_crossings(times, 0.1 * np.sin(200 * times), 0.0, 0.5)[0].size == 0


# --- robustness -------------------------------------------------------------

@pytest.fixture
def clean():
    """Two first-order cycles at 1 kHz: actuator, (times, voltages, strain), tau."""
    actuator = fig3(0.96)
    tau = 0.05
    level = actuator.equilibrium_strain()
    return actuator, first_order([level, level], tau, 1000.0), tau


def test_nan_duplicate_and_out_of_order_samples_are_dropped_and_flagged(clean):
    actuator, (times, voltages, strain), tau = clean
    times, voltages, strain = times.copy(), voltages.copy(), strain.copy()
    strain[[150, 400]] = np.nan          # on the rise, on the plateau
    voltages[1300] = np.nan
    times[2600] = np.inf
    order = np.arange(times.size)
    order[[3200, 3201]] = [3201, 3200]   # one swapped pair: the later-stamped one goes first
    order = np.insert(order, 3500, 3499)   # a repeated sample
    analyzer = run(actuator, times[order], voltages[order], strain[order])
    first, second = analyzer.cycles
    assert analyzer.counts['nan'] == 4 and analyzer.counts['duplicate'] == 1
    assert analyzer.counts['out_of_order'] == 1
    assert {FLAG_NAN} <= set(first.flags)
    assert {FLAG_NAN, FLAG_OUT_OF_ORDER,
            FLAG_DUPLICATE} <= set(second.flags)
    for cycle in (first, second):
        assert cycle.status == STATUS_OK
        assert cycle.t_rise == pytest.approx(tau * LN10, abs=1e-3)
        assert cycle.t_fall == pytest.approx(tau * LN10, abs=1e-3)


def test_samples_missing_from_short_holes_are_lost_and_flag_their_cycle(clean):
    actuator, (times, voltages, strain), tau = clean
    keep = np.ones(times.size, bool)
    keep[[2700, 2900, 3100]] = False                     # the second cycle loses one, one,
    keep[3300:3303] = False                              # then three samples
    strain = strain.copy()
    strain[3400] = np.nan                                # dropped (NaN), not lost
    analyzer = run(actuator, times[keep], voltages[keep], strain[keep])
    first, second = analyzer.cycles
    assert analyzer.counts['lost'] == 6 and analyzer.counts['gaps'] == 0
    assert analyzer.counts['nan'] == 1
    assert FLAG_LOST not in first.flags and FLAG_LOST in second.flags
    assert second.status == STATUS_OK and second.t_rise == pytest.approx(first.t_rise)


def test_a_gap_over_a_crossing_is_no_transition_time(clean):
    actuator, (times, voltages, strain), tau = clean
    rise_sample = int(round((DELAY + tau * LN10) * 1000))
    keep = np.ones(times.size, bool)
    keep[rise_sample - 20:rise_sample + 20] = False      # 40 ms lost across the first t_R
    keep[1500:1550] = False                                # and 50 ms of the first plateau
    analyzer = run(actuator, times[keep], voltages[keep], strain[keep])
    first, second = analyzer.cycles
    assert first.t_rise is None and FLAG_GAP_AT_TRANSITION in first.flags
    assert first.t_fall == pytest.approx(tau * LN10, abs=1e-5)
    assert first.e_eq == pytest.approx(second.e_eq)
    assert FLAG_GAP not in second.flags and second.t_rise is not None
    assert analyzer.counts['gaps'] == 2


def test_a_gap_over_the_voltage_off_edge_is_no_fall_time(clean):
    actuator, (times, voltages, strain), tau = clean
    off = int(round((DELAY + 20 * tau) * 1000))
    keep = np.ones(times.size, bool)
    keep[off - 30:off + 5] = False
    first, _ = run(actuator, times[keep], voltages[keep], strain[keep]).cycles
    assert first.t_rise == pytest.approx(tau * LN10, abs=1e-5)
    assert first.t_fall is None and FLAG_GAP_AT_TRANSITION in first.flags



def test_a_strain_missing_at_the_edges_keeps_their_instants(clean):
    # A stroke sensor, or a capacitance, with no value at the edges: the
    # voltage still says when each phase began, and t_R and t_F count from it.
    actuator, (times, voltages, strain), tau = clean
    on, off = round(DELAY * 1000), round((DELAY + 20 * tau) * 1000)
    strain = strain.copy()
    strain[on:on + 10] = np.nan             # the rise's first 10 ms
    strain[off:off + 10] = np.nan           # the fall's
    first, second = run(actuator, times, voltages, strain).cycles
    assert (first.t_on, first.t_off) == (times[on], times[off])
    assert first.t_rise == pytest.approx(tau * LN10, abs=1e-5)
    assert first.t_fall == pytest.approx(tau * LN10, abs=1e-5)
    assert FLAG_NAN in first.flags and FLAG_NAN not in second.flags


def test_an_off_phase_without_a_strain_still_ends_its_cycle(clean):
    actuator, (times, voltages, strain), tau = clean
    off, on = round((DELAY + 20 * tau) * 1000), round((DELAY + 40 * tau) * 1000)
    strain = strain.copy()
    strain[off - 20:on + 10] = np.nan       # from the plateau's end into the next rise
    first, second = run(actuator, times, voltages, strain).cycles
    assert (first.t_off, second.t_on) == (times[off], times[on])
    assert first.t_fall is None and first.e_eq == pytest.approx(second.e_eq, rel=1e-3)
    assert second.t_rise == pytest.approx(tau * LN10, abs=1e-5)


def test_a_fall_first_seen_below_its_level_has_no_fall_time(clean):
    actuator, (times, voltages, strain), tau = clean
    off = round((DELAY + 20 * tau) * 1000)
    strain = strain.copy()
    strain[off:off + 200] = np.nan          # 0.1 e_eq comes at 115 ms
    first, _ = run(actuator, times, voltages, strain).cycles
    assert first.t_off == times[off] and first.t_fall is None
    assert first.t_rise == pytest.approx(tau * LN10, abs=1e-5)

def test_no_voltage_edge_gives_no_cycle():
    actuator = fig3(0.96)
    times = np.arange(3000) / 1000.0
    analyzer = cycle_analysis.CycleAnalyzer(actuator)
    assert analyzer.feed_all(times, np.zeros(times.size), np.zeros(times.size)) == []
    assert analyzer.finish() == [] and analyzer.cycles == []
    assert analyzer.state == 'idle' and analyzer.regime == 'unknown'
    assert analyzer.health().level == 'OK' and 'no cycle' in analyzer.health().message
    # Voltage on from the first sample: its on-instant is unknown, so no cycle either.
    started = cycle_analysis.CycleAnalyzer(actuator)
    started.feed_all(times, np.full(times.size, 6000.0), np.zeros(times.size))
    assert started.state == 'waiting' and started.finish() == [] and started.cycles == []


def test_a_recording_that_starts_with_the_voltage_on_skips_that_cycle(clean):
    actuator, (times, voltages, strain), tau = clean
    start = int(round((DELAY + 0.5) * 1000))       # mid first on-phase
    analyzer = run(actuator, times[start:], voltages[start:], strain[start:])
    (cycle,) = analyzer.cycles
    assert cycle.index == 1 and cycle.t_on == pytest.approx(DELAY + 40 * tau)
    assert cycle.t_rise == pytest.approx(tau * LN10, abs=1e-5)


def test_below_the_zipping_threshold_there_is_no_contraction_and_no_claim():
    actuator = fig3(0.96, 0.9 * geometry.PHI_ZIPPING_THRESHOLD)
    times, voltages, strokes = square_response(actuator, 1000.0, 1.0, 0.5)
    assert np.all(strokes == 0.0) and np.abs(voltages).max() > 0.0
    analyzer = cycle_analysis.analyze(actuator, times, voltages, strokes)
    (cycle,) = analyzer.cycles
    assert cycle.status == STATUS_BELOW_ZIPPING
    assert cycle.t_rise is cycle.t_fall is cycle.e_eq is cycle.regime is None
    assert cycle.phi < geometry.PHI_ZIPPING_THRESHOLD
    assert analyzer.health().level == 'WARN'


def test_voltage_without_contraction_is_an_error_for_diagnostics(clean):
    actuator, (times, voltages, _), _ = clean
    noise = np.random.default_rng(3).normal(0.0, 2e-5, times.size)    # a dead sensor's noise
    analyzer = run(actuator, times, voltages, noise)
    assert [c.status for c in analyzer.cycles] == [STATUS_NO_CONTRACTION] * 2
    assert all(c.t_rise is None and c.t_fall is None for c in analyzer.cycles)
    health = analyzer.health()
    assert health.level == 'ERROR' and 'no contraction' in health.message


def test_an_on_phase_too_short_for_a_viscous_actuator_is_not_settled():
    actuator = fig3(0.96)
    times, voltages, strokes = square_response(actuator, 1000.0, 0.45, 2.0)
    (cycle,) = cycle_analysis.analyze(actuator, times, voltages, strokes).cycles
    assert cycle.status == STATUS_NOT_SETTLED
    assert cycle.t_rise is None and cycle.t_fall is None and cycle.e_eq is None
    assert cycle.peak_strain > 0.5 * actuator.equilibrium_strain()


def test_a_load_that_never_settles_gets_no_rise_time(clean):
    actuator, (times, voltages, strain), _ = clean
    creeping = strain + np.where(voltages != 0.0, 0.02 * times, 0.0)   # creeps 2 % strain / s
    analyzer = run(actuator, times, voltages, creeping)
    assert [c.status for c in analyzer.cycles] == [STATUS_NOT_SETTLED] * 2
    assert all(c.t_rise is None for c in analyzer.cycles)
    assert analyzer.health().level == 'WARN'


def test_a_strain_that_does_not_fall_is_no_fall():
    actuator = fig3(0.96)
    level, tau = actuator.equilibrium_strain(), 0.05
    # Off for one tau only: the strain falls to 1/e of e_eq before the next cycle.
    first, second, third = run(actuator, *first_order([level] * 3, tau, 1000.0,
                                                      off_time=tau)).cycles
    assert first.status == STATUS_NO_FALL and first.t_fall is None
    assert first.t_rise == pytest.approx(tau * LN10, abs=1e-5)
    assert FLAG_RISE_NOT_FROM_REST in second.flags
    start = math.exp(-1.0) * (1.0 - math.exp(-20.0))
    assert second.t_rise == pytest.approx(tau * math.log((1.0 - start) / 0.1), abs=1e-5)
    # Held zipped after the voltage is off, up to the next voltage-on: no rise time then.
    times, voltages, strain = first_order([level] * 2, tau, 1000.0)
    off, second_on = (int(round((DELAY + k * 20 * tau) * 1000)) for k in (1, 2))
    strain[off:second_on + 50] = strain[off - 1]
    first, second = run(actuator, times, voltages, strain).cycles
    assert first.status == STATUS_NO_FALL
    assert FLAG_RISE_NOT_FROM_REST in second.flags and second.t_rise is None


def test_e_eq_drift_over_cycles_is_flagged():
    actuator = fig3(0.96)
    level = actuator.equilibrium_strain()
    drifting = [level * (1.0 - 0.01 * k) for k in range(8)]
    times, voltages, strain = first_order(drifting, 0.02, 1000.0)
    analyzer = run(actuator, times, voltages, strain, statistics_window=5, drift_tolerance=0.035)
    # About 1 % per cycle: beyond 3.5 % once the window spans four cycles.
    flagged = [FLAG_E_EQ_DRIFT in c.flags for c in analyzer.cycles]
    assert flagged == [False] * 4 + [True] * 4
    assert analyzer.statistics()['e_eq_trend'] == pytest.approx(-0.01 / 0.95, rel=0.05)
    steady = run(actuator, *first_order([level] * 8, 0.02, 1000.0), statistics_window=5,
                 drift_tolerance=0.035)
    assert not any(FLAG_E_EQ_DRIFT in c.flags for c in steady.cycles)
    assert abs(steady.statistics()['e_eq_trend']) < 1e-6


def test_statistics_over_the_last_cycles_and_reset():
    actuator = fig3(0.96)
    level = actuator.equilibrium_strain()
    taus = [0.02, 0.03, 0.025, 0.04, 0.035]
    pieces = [first_order([level], tau, 1000.0, on_time=1.0, off_time=1.0) for tau in taus]
    analyzer = cycle_analysis.CycleAnalyzer(
        actuator, cycle_analysis.AnalysisSettings(statistics_window=3))
    offset = 0.0
    for times, voltages, strain in pieces:
        analyzer.feed_all(times + offset, voltages, strain * actuator.rest_length)
        offset += times[-1] + 1e-3
    analyzer.finish()
    assert len(analyzer.cycles) == 5
    expected = np.array(taus[-3:]) * LN10
    stats = analyzer.statistics()
    assert stats['cycles'] == 3 and stats['t_rise']['count'] == 3
    assert stats['t_rise']['mean'] == pytest.approx(expected.mean(), abs=1e-5)
    assert stats['t_rise']['std'] == pytest.approx(expected.std(ddof=1), abs=1e-5)
    assert stats['t_fall']['max'] == pytest.approx(expected.max(), abs=1e-5)
    assert analyzer.statistics(last=5)['t_rise']['min'] == pytest.approx(0.02 * LN10, abs=1e-5)
    assert analyzer.health().level == 'OK' and analyzer.health().values['status'] == 'ok'
    analyzer.reset()
    assert analyzer.cycles == [] and analyzer.statistics()['t_rise']['count'] == 0
    assert analyzer.counts['accepted'] == 0 and analyzer.state == 'idle'


def test_a_clock_that_jumps_back_restarts_the_analysis(clean):
    actuator, (times, voltages, strain), tau = clean
    half = int(round((DELAY + 30 * tau) * 1000))      # in the first off-phase
    joined = [np.concatenate((part[:half], part)) for part in (times, voltages, strain)]
    analyzer = run(actuator, *joined)
    assert analyzer.counts['time_jumps'] == 1
    first, *again = analyzer.cycles
    assert first.status == STATUS_OK
    assert first.t_end == pytest.approx(times[half - 1])
    assert [c.index for c in again] == [2, 3] and FLAG_TIME_JUMP in again[0].flags
    assert [c.status for c in again] == [STATUS_OK] * 2
    assert all(c.t_rise == pytest.approx(tau * LN10, abs=1e-5) for c in analyzer.cycles)


def test_the_input_stage_names_its_samples_and_marks_a_clock_restart():
    stage = sample_input.SampleInput(rest_length=0.04, on_level=1000.0, off_level=500.0)
    assert stage.push(0.0, 0.0, 0.0) == [sample_input.StrainSample(
        time=0.0, voltage=0.0, strain=0.0, on=False, gap=False, flags=frozenset())]
    assert stage.push(0.0, 2000.0, 1e-3) == [] and stage.push(math.nan, 0.0, 0.0) == []
    (on,) = stage.push(1e-3, -2000.0, 2e-3)
    assert on.on and on.voltage == -2000.0 and on.strain == pytest.approx(0.05)
    assert on.flags == {FLAG_DUPLICATE, FLAG_NAN}
    (held,) = stage.push(2e-3, 600.0, 2e-3)          # below the on-level, above the off-level
    assert held.on and held.flags == frozenset()
    pushed = [stage.push(-k * 1e-3, 0.0, 0.0) for k in range(1, 33)]
    assert pushed[:-1] == [[]] * 31
    restart, first = pushed[-1]
    assert restart is sample_input.CLOCK_RESTART and first.time == -0.032 and not first.on
    assert first.flags == {FLAG_TIME_JUMP}
    assert stage.counts == {'accepted': 4, 'nan': 1, 'duplicate': 1, 'out_of_order': 31,
                            'lost': 0, 'gaps': 0, 'time_jumps': 1}



def test_the_input_stage_passes_an_edge_without_a_strain():
    stage = sample_input.SampleInput(rest_length=0.04, on_level=1000.0, off_level=500.0)
    assert stage.push(0.0, 0.0, math.nan) == []             # no state yet: nothing to edge
    stage.push(1e-3, 0.0, 0.0)
    assert stage.push(2e-3, 0.0, math.nan) == []            # no edge: only dropped
    (edge,) = stage.push(3e-3, 2000.0, math.nan)
    assert edge.on and math.isnan(edge.strain) and edge.time == 3e-3
    assert edge.flags == {FLAG_NAN} and not edge.gap
    assert stage.push(3e-3, 2000.0, 1e-3) == []              # its stamp again: a duplicate
    (after,) = stage.push(4e-3, 2000.0, 1e-3)
    assert after.on and after.strain == pytest.approx(0.025)
    assert stage.counts['nan'] == 3 and stage.counts['duplicate'] == 1

def test_an_overlong_on_phase_is_not_measured(clean):
    actuator, (times, voltages, strain), _ = clean
    analyzer = run(actuator, times, voltages, strain, max_phase_samples=500)
    assert [c.status for c in analyzer.cycles] == [STATUS_TOO_LONG] * 2
    assert all(c.t_rise is None and c.e_eq is None for c in analyzer.cycles)


def test_the_end_of_the_samples_leaves_an_incomplete_cycle(clean):
    actuator, (times, voltages, strain), tau = clean
    end = int(round((DELAY + 16 * tau) * 1000))     # in the first on-phase, settled
    (cycle,) = run(actuator, times[:end], voltages[:end], strain[:end]).cycles
    assert cycle.status == STATUS_INCOMPLETE and cycle.t_off is None
    assert cycle.t_rise == pytest.approx(tau * LN10, abs=1e-5) and cycle.t_fall is None


# --- streaming: online and offline agree ------------------------------------

@pytest.mark.parametrize('filter_samples', [0, 21])
def test_sample_by_sample_events_agree_with_the_offline_result(filter_samples):
    actuator, on_time, off_time = CASES['viscous phi 1.5']
    times, voltages, strokes = square_response(actuator, 1000.0, on_time, off_time, 2)
    settings = cycle_analysis.AnalysisSettings(filter_samples=filter_samples)
    offline = cycle_analysis.analyze(actuator, times, voltages, strokes, settings).cycles
    online = cycle_analysis.CycleAnalyzer(actuator, settings)
    events = []
    for sample in zip(times, voltages, strokes):
        events += [(event.kind, event.cycle) for event in online.feed(*sample)]
    events += [(event.kind, event.cycle) for event in online.finish()]
    assert online.cycles == offline and len(offline) == 2
    assert [kind for kind, _ in events] == ['rise', 'fall', 'cycle'] * 2
    for k, cycle in enumerate(offline):
        rise, fall, complete = (c for _, c in events[3 * k:3 * k + 3])
        assert rise.t_rise == cycle.t_rise and rise.t_fall is None
        assert fall.t_fall == cycle.t_fall and complete == cycle
    # The fall event comes with the sample that crossed 0.1 e_eq (plus the filter's lag).
    online.reset()
    lag = filter_samples // 2
    for k, sample in enumerate(zip(times, voltages, strokes)):
        if any(event.kind == 'fall' for event in online.feed(*sample)):
            break
    assert times[k - lag] == pytest.approx(offline[0].t_off + offline[0].t_fall, abs=1e-3)
    assert online.strain[0] == times[k - lag]


def test_settings_are_checked():
    for bad in ({'filter_samples': 6}, {'filter_samples': 3}, {'hysteresis': 0.0},
                {'settle_fraction': 1.5}, {'voltage_threshold': -1.0},
                {'voltage_threshold': math.nan}, {'statistics_window': 1},
                {'max_gap': 0.0}, {'ringing_tolerance': True}, {'filter_samples': 1003},
                {'max_cycles': 2.0}):
        name = next(iter(bad))
        with pytest.raises(cycle_analysis.AnalysisError, match=name):
            cycle_analysis.AnalysisSettings(**bad)
    with pytest.raises(cycle_analysis.AnalysisError,
                       match=r'hysteresis must be a finite number in \(0, 1\], got 1\.5'):
        cycle_analysis.AnalysisSettings(hysteresis=1.5)
    assert (cycle_analysis.ANALYSIS_SETTINGS['voltage_threshold'].allowed
            == 'None or a finite number > 0 V')
    converted = cycle_analysis.AnalysisSettings(hysteresis=1, max_gap=None, voltage_threshold=300)
    assert (converted.hysteresis, converted.max_gap) == (1.0, None)
    assert isinstance(converted.voltage_threshold, float)
    with pytest.raises(cycle_analysis.AnalysisError, match='rest length'):
        cycle_analysis.CycleAnalyzer(fig3(0.96), rest_length=-0.04)
    assert cycle_analysis.filter_window_samples(0.0104, 1e-3) == 11
    assert cycle_analysis.filter_window_samples(0.0058, 1e-3) == 0
    assert cycle_analysis.filter_window_samples(1.001, 1e-3) == cycle_analysis.MAX_FILTER_SAMPLES
    with pytest.raises(cycle_analysis.AnalysisError, match='1e\\+03 samples of 0.001 s, more than '
                       'the limit of 1001'):
        cycle_analysis.filter_window_samples(1.002, 1e-3)


def test_feed_all_feeds_in_chunks_what_feed_would(monkeypatch):
    actuator, on_time, off_time = CASES['viscous phi 1.5']
    times, voltages, strokes = square_response(actuator, 1000.0, on_time, off_time, 2)
    one_by_one = cycle_analysis.CycleAnalyzer(actuator)
    expected = [event for sample in zip(times, voltages, strokes)
                for event in one_by_one.feed(*sample)]
    monkeypatch.setattr(cycle_analysis, 'FEED_CHUNK', 7)
    chunked = cycle_analysis.CycleAnalyzer(actuator)
    assert chunked.feed_all(times, voltages, strokes) == expected
    assert [event.kind for event in expected][:3] == ['rise', 'fall', 'cycle']


def test_voltage_hysteresis_and_a_measured_rest_length(clean):
    actuator, (times, voltages, strain), tau = clean
    # Ripple that dips below the on-level but stays above the off-level is no edge.
    rippled = np.where(voltages != 0.0, voltages * (1.0 - 0.95 * (np.arange(times.size) % 7 == 0)),
                       0.0)
    analyzer = cycle_analysis.CycleAnalyzer(actuator, cycle_analysis.AnalysisSettings(
        voltage_threshold=1000.0, hysteresis=0.2), rest_length=0.05)
    assert analyzer.voltage_levels == (1000.0, 200.0)
    analyzer.feed_all(times, rippled, strain * 0.05)
    analyzer.finish()
    assert len(analyzer.cycles) == 2
    assert analyzer.cycles[0].e_eq == pytest.approx(actuator.equilibrium_strain(), rel=1e-6)
    strict = run(actuator, times, rippled, strain, voltage_threshold=1000.0, hysteresis=1.0)
    assert len(strict.cycles) > 2


def test_garbage_never_crashes_nor_claims_a_time_without_e_eq():
    actuator = fig3(0.96)
    rng = np.random.default_rng(2026)
    steps = [1e-3, 0.0, -1e-3, 0.05, 2e-3]
    for _ in range(30):
        count = int(rng.integers(1, 3000))
        times = np.cumsum(rng.choice(steps, size=count, p=[0.85, 0.04, 0.04, 0.02, 0.05]))
        voltages = np.repeat(rng.choice([0.0, 6000.0, -6000.0, 300.0, np.nan], size=count),
                             50)[:count]
        strokes = np.cumsum(rng.normal(0.0, 1e-5, count)) + rng.choice([0.0, 1e-3], size=count)
        strokes[rng.random(count) < 0.02] = np.nan
        settings = cycle_analysis.AnalysisSettings(
            filter_samples=int(rng.choice([0, 7, 21])),
            max_phase_samples=int(rng.choice([64, 100_000])))
        analyzer = cycle_analysis.analyze(actuator, times, voltages, strokes, settings)
        cycles = analyzer.cycles
        assert analyzer.statistics()['cycles'] == min(len(cycles), settings.statistics_window)
        health = analyzer.health()
        if cycles:
            assert health.message.startswith(f'cycle {cycles[-1].index}: ')
        assert (health.level == 'ERROR') == (
            bool(cycles) and cycles[-1].status == STATUS_NO_CONTRACTION)
        for cycle in cycles:
            for key in ('t_rise', 't_fall'):
                value = getattr(cycle, key)
                assert value is None or (value >= 0.0 and cycle.e_eq is not None)
            assert CONTRACT_KEYS <= set(cycle.as_dict())
