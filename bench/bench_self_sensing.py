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
Benchmark of capacitive self-sensing (issues 25, 35): accuracy, drift, contacts, closed loop, cost.

    python bench/bench_self_sensing.py [--seeds 3] [--first-seed 0] [--quick]
        [--parts accuracy,cost,...] [--model-errors] [--estimator model|charge]

The rig: the Fig. 3 actuators behind a series resistance of 20 MOhm (an
amplifier's output and its cable), their current monitor with a noise of
1 % of its full scale (the step's peak current, amplitude / R) and an offset
of 0.5 % of it, sampled at 1 kHz; self-sensing as the plant runs it
(hasel_ros.sensing.self_sensing), on simulated time, without ROS.  Prints:

- the capacitance's strain against the model's over square waves (the
  presets' frequencies, 4 cycles) and a 1 Hz sine (0 to the amplitude, 10 s):
  RMS over the samples with a strain, share of e_eq, and that share;
- t_R, t_F and e_eq of each cycle from the capacitance (through the
  observer's noise filter, 21 samples) against the stroke's;
- the drift of a 10-minute hold at the amplitude (from 10 s after the step);
- contacts: false alarms in 100 cycles of an unchanged load, and how many
  cycles after a 20 % heavier load the change is flagged;
- the plant's strain controller on capacitance feedback: a 3 % step from
  rest, overshoot and 2 % settling time of the model's strain;
- the cost per sample of self-sensing in the plant's loop against the
  simulated actuator's step, measured in the same run (the observer's cost
  with self_sensing on against off is bench/bench_observer.py's).

The square waves, the sines, the times and the closed loop run twice: without
a probe (the charge alone: today's design) and with the preset's probe of
PROBES through the joint's guard; and the probe's cost: e_eq (the mean
strain over the last 2 s of a 10 s hold at the amplitude) and the strain's
ripple (its standard deviation there) with it against without.

Goals: RMS <= 5 % of e_eq, t_R and t_F within 10 %, drift < 2 % of e_eq over
10 minutes, a 20 % load change flagged within 3 cycles and no false alarm
in 100, the viscous closed loop <= 5 % overshoot and settling <= 2 t_R;
with the probe: a strain on >= 95 % of the samples of the square waves, and
e_eq changed by <= 0.5 %.
"""

import argparse
import math
from pathlib import Path
import sys
import time

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from hasel_ros.analysis.cycle_analysis import AnalysisSettings, analyze  # noqa: E402
from hasel_ros.config.node_settings import PLANT_CONTROL_NAMES  # noqa: E402
from hasel_ros.config.paramfile import load_parameters, preset_path  # noqa: E402
from hasel_ros.control import waveforms  # noqa: E402
from hasel_ros.control.feedback import lagged_gains  # noqa: E402
from hasel_ros.control.joint_control import JointControl, Setpoints  # noqa: E402
from hasel_ros.hardware.backend import SimulatedBackend  # noqa: E402
from hasel_ros.hardware.sensor import CurrentMonitor  # noqa: E402
from hasel_ros.model.actuator import PouchStack  # noqa: E402
from hasel_ros.model.prediction import predict  # noqa: E402
from hasel_ros.plant_loop import PlantLoop, SimulatedTime  # noqa: E402
from hasel_ros.safety import GuardLimits, VoltageGuard  # noqa: E402
from hasel_ros.sensing.capacitance_map import Calibration  # noqa: E402
from hasel_ros.sensing.contact import ContactDetector  # noqa: E402
from hasel_ros.sensing.electrode import SensingElectrode  # noqa: E402
from hasel_ros.sensing.probe import Probe  # noqa: E402
from hasel_ros.sensing.self_sensing import JointSensing, SelfSensing  # noqa: E402

PRESETS = ('fig3_viscous', 'fig3_inertial')
RESISTANCE = 2e7
"""Ohm, the rig's series resistance."""

NOISE, OFFSET = 0.01, 0.005
"""The current monitor's noise and offset, shares of its full scale (amplitude / R)."""

PERIOD = 1e-3
PROBES = {'fig3_viscous': Probe(1000.0, 25.0, 0.08), 'fig3_inertial': Probe(300.0, 100.0, 0.04)}
"""
Each preset's probe (doc/self_sensing.md): the viscous pouch does not ring, so a
low frequency where the capacitance's current stands out of R's, at a tenth of
max_voltage; the inertial one rings at 18 Hz, so 100 Hz, and a smaller amplitude.
"""

STRIPS = {'fig3_viscous': (SensingElectrode(0.2), Probe(1000.0, 25.0, 0.08)),
          'fig3_inertial': (SensingElectrode(0.2), Probe(1000.0, 25.0, 0.08))}
"""
Each preset's separate sensing strip (a fifth of the electrodes' width, its
resistance R / 0.2, the drive pair's R C) and the probe on it: its force is a
fifth of the same probe's on the drive pair, so a tenth of max_voltage at
the frequency where the zipped strip's capacitance stands out of its R.
"""

SEPARATE_REST = 3.0
"""
s at 0 V before the signal with a strip: its monitor's offset and noise are measured
once the pouch rests (2 fall times, 1.3 s viscous), for 1 s.
"""

MAX_VOLTAGE = 10000.0
"""V, the presets' max_voltage: the guard's limit."""

FILTER = 21
"""Samples of the observer's noise filter (filter_window 21 ms) on the capacitance's strain."""

REST = 1.5
"""s at 0 V before the signal: the monitor's offset is measured there."""


MODEL_ERRORS = [(name, factor) for name in ('viscosity', 'load_mass', 'relative_permittivity')
                for factor in (0.8, 1.2)]
"""--model-errors: the plant's parameter and its factor against the model that senses."""

MODEL_ERROR = None
"""The plant's (parameter, factor) against the model of self-sensing and control (None: none)."""

OBSERVER = True
"""Whether self-sensing takes the drive pair's strain from its model observer (--estimator)."""


def model(preset):
    """Return the parameters of ``preset`` behind the rig's R: the model that senses."""
    return dict(load_parameters(preset_path(preset)), series_resistance=RESISTANCE)


def plant(preset):
    """Return the PouchStack of the plant: the model, MODEL_ERROR's parameter off by its factor."""
    values = model(preset)
    if MODEL_ERROR is not None:
        name, factor = MODEL_ERROR
        values[name] *= factor
    return PouchStack.from_mapping(values)


def rig(preset, seed, probe=None, electrode=None):
    """
    Return (the plant's stack, backend, SelfSensing) of ``preset`` behind the rig's R and monitor.

    ``electrode``: a SensingElectrode (None: the drive pair senses); its
    monitor carries the probe's current alone, so its full scale is the
    probe's amplitude over the strip's resistance.  Self-sensing has the
    model's stack, the backend the plant's (off by MODEL_ERROR).
    """
    stack, actual = PouchStack.from_mapping(model(preset)), plant(preset)
    full_scale = (stack.pouch.amplitude / RESISTANCE if electrode is None
                  else probe.amplitude / electrode.resistance_of(stack.pouch))
    monitor = CurrentMonitor(NOISE * full_scale, OFFSET * full_scale, seed=seed)
    backend = SimulatedBackend(actual.pouch, monitors=monitor, electrodes=[electrode])
    calibration = Calibration() if electrode is None else electrode.calibration()
    return actual, backend, SelfSensing(stack, PERIOD, calibration, probe=probe,
                                        electrode=electrode, observer=OBSERVER)


def signal(preset, kind, seconds=None, cycles=4, rest=REST):
    """
    Return (times s, voltages V) of a square wave at the preset's frequency or a 1 Hz sine.

    Both after ``rest`` s at 0 V.
    """
    values = load_parameters(preset_path(preset))
    amplitude = values['amplitude']
    if kind == 'square':
        seconds = rest + cycles / values['frequency']
        times = np.arange(round(seconds / PERIOD)) * PERIOD
        return times, waveforms.square(times, amplitude, values['frequency'], 0.5, True,
                                       start_delay=rest)
    if kind == 'sine':
        times = np.arange(round((rest + (seconds or 10.0)) / PERIOD)) * PERIOD
        return times, waveforms.sine(times, amplitude / 2, 1.0, amplitude / 2,
                                     start_delay=rest)
    times = np.arange(round((rest + seconds) / PERIOD)) * PERIOD
    return times, np.where(times >= rest, amplitude, 0.0)


def sense(preset, kind, seed, seconds=None, cycles=4, load_at=None, probe=None,
          electrode=None, rest=REST):
    """
    Run the rig; return (stack, times, voltages, true strain, sensed strain, capacitances).

    The voltages go through a VoltageGuard, which adds the ``probe`` (a Probe,
    or None); with a separate sensing pair (``electrode``) the probe is its
    strip's voltage, the rest the drive's.  The signal starts after ``rest`` s at 0 V.
    """
    stack, backend, sensing = rig(preset, seed, probe, electrode)
    times, voltages = signal(preset, kind, seconds, cycles, rest)
    guard = VoltageGuard(GuardLimits(MAX_VOLTAGE))
    true, sensed, capacitance = (np.full(len(times), np.nan) for _ in range(3))
    for k, (t, voltage) in enumerate(zip(times.tolist(), voltages.tolist())):
        if load_at is not None and k == round(load_at / PERIOD):
            backend.set_actuator(stack.pouch.with_values(load_mass=1.2 * stack.pouch.load_mass),
                                 reset=False)
        reading = backend.read(t)
        true[k] = reading.stroke / stack.rest_length
        result = sensing.measure(reading.current)
        if result.valid:
            sensed[k], capacitance[k] = result.strain, result.estimate.capacitance
        guard.command(voltage, t)
        applied = guard.update(t, probe.voltage(t) if probe is not None else 0.0)
        sensing.drive(applied, guard.probe)
        if electrode is None:
            backend.apply(applied)
        else:
            backend.apply(applied - guard.probe)
            backend.apply_sensing([guard.probe])
    return stack, times, voltages, true, sensed, capacitance


def accuracy(seeds):
    """Print the RMS of the sensed strain and its cycles' times against the model's."""
    print('strain from the capacitance against the model (RMS share of e_eq, goal <= 5 %, '
          'on >= 95 % of the samples with the probe)')
    for preset in PRESETS:
        for kind in ('square', 'sine'):
            for probe in (None, PROBES[preset]):
                rows = []
                for seed in seeds:
                    stack, times, voltages, true, sensed, _ = sense(preset, kind, seed,
                                                                    probe=probe)
                    e_eq = stack.pouch.equilibrium_strain()
                    valid = np.isfinite(sensed) & (times >= REST)
                    rms = np.sqrt(np.mean((sensed[valid] - true[valid]) ** 2)) / e_eq
                    rows.append((rms, valid.sum() / (times >= REST).sum()))
                    if kind == 'square':
                        times_report(preset, seed, stack, times, voltages, true, sensed, probe)
                print(f'  {preset:14s} {kind:6s} {_named(probe):14s}: RMS '
                      f'{", ".join(f"{r * 1e2:.2f}" for r, _ in rows)} % of e_eq over '
                      f'{", ".join(f"{v * 1e2:.1f}" for _, v in rows)} % of the samples')


def _named(probe):
    """Return a short name of ``probe`` (None: today's design, the charge alone)."""
    return 'no probe' if probe is None else f'probe {probe.amplitude:g} V {probe.frequency:g} Hz'


def probe_cost():
    """Print e_eq and the ripple (the last 2 s of a 10 s hold) with the probe and without."""
    print("the probe's cost in strain: e_eq with it against without (goal <= 0.5 %)")
    for preset in PRESETS:
        held = []
        for probe in (None, PROBES[preset]):
            _, times, _, true, _, _ = sense(preset, 'hold', 0, seconds=10.0, probe=probe)
            held.append(true[times >= times[-1] - 2.0])
        (without, ripple), (with_probe, probed) = ((h.mean(), h.std()) for h in held)
        print(f'  {preset}: e_eq {without * 1e2:.4f} % without, {with_probe * 1e2:.4f} % with '
              f'{_named(PROBES[preset])}: {(with_probe / without - 1.0) * 1e2:+.3f} %; ripple '
              f'{ripple / without * 1e2:.3f} % of e_eq without, {probed / without * 1e2:.3f} % '
              'with')


def times_report(preset, seed, stack, times, voltages, true, sensed, probe=None):
    """Print each cycle's t_R, t_F and e_eq from the capacitance against the stroke's."""
    settings = AnalysisSettings()
    length = stack.rest_length
    by_stroke = analyze(stack.model_pouch, times, voltages, true * length, settings, length)
    filtered = AnalysisSettings(filter_samples=FILTER)
    by_sensing = analyze(stack.model_pouch, times, voltages, sensed * length, filtered, length)
    for key in ('t_rise', 't_fall', 'e_eq'):
        ratios = [getattr(b, key) / getattr(a, key) - 1.0 for a, b in zip(by_stroke.cycles,
                                                                          by_sensing.cycles)
                  if getattr(a, key) and getattr(b, key)]
        missing = len(by_stroke.cycles) - len(ratios)
        print(f'    {preset} seed {seed} {_named(probe)} {key}: '
              + (', '.join(f'{r * 1e2:+.1f}' for r in ratios) or '-')
              + ' % against the stroke' + (f' ({missing} cycles without)' if missing else ''))


def electrode(seeds):
    """Print the separate sensing strip's strain, its cycles' times, and what it costs."""
    print('a separate sensing strip (F-HASEL): strain from its capacitance against the model '
          "(goals as above; RMS over the e_eq with the strip), the drive's e_eq with the strip "
          'against without')
    for preset in PRESETS:
        strip, probe = STRIPS[preset]
        held = [held_strain(preset, pair, own) for pair, own in ((None, None), (strip, None),
                                                                  (strip, probe))]
        without, driven, probed = (h.mean() for h in held)
        rows = []
        for seed in seeds:
            stack, times, voltages, true, sensed, _ = sense(
                preset, 'square', seed, probe=probe, electrode=strip, rest=SEPARATE_REST)
            after = times >= SEPARATE_REST
            valid = np.isfinite(sensed) & after
            e_eq = driven                   # the drive pair's, with the strip
            rows.append((np.sqrt(np.mean((sensed[valid] - true[valid]) ** 2)) / e_eq,
                         valid.sum() / after.sum()))
            times_report(preset, seed, stack, times, voltages, true, sensed, probe)
        print(f'  {preset:14s} square strip {strip.share:g}, {_named(probe)}: RMS '
              f'{", ".join(f"{r * 1e2:.2f}" for r, _ in rows)} % of e_eq over '
              f'{", ".join(f"{v * 1e2:.1f}" for _, v in rows)} % of the samples')
        print(f'    e_eq of a 10 s hold: {without * 1e2:.4f} % without a strip, '
              f'{driven * 1e2:.4f} % with it ({(driven / without - 1.0) * 1e2:+.2f} %: the drive '
              f"pair's share of the force); the probe on the strip "
              f'{(probed / driven - 1.0) * 1e2:+.3f} %, ripple {held[2].std() / driven * 1e2:.3f} '
              '% of e_eq')


def held_strain(preset, strip=None, probe=None, seconds=10.0):
    """Return the model's strain, the last 2 s of a hold at the amplitude (a probe on a strip)."""
    stack = plant(preset)
    backend = SimulatedBackend(stack.pouch, electrodes=[strip])
    backend.apply(stack.pouch.amplitude)
    strains = []
    for k in range(round(seconds / PERIOD)):
        strains.append(backend.read(k * PERIOD).stroke / stack.rest_length)
        if probe is not None:
            backend.apply_sensing([float(probe.voltage(k * PERIOD))])
    return np.array(strains[-round(2.0 / PERIOD):])


def drift(minutes=10.0):
    """Print the drift of the sensed strain over a hold at the amplitude."""
    print(f'drift of a {minutes:g}-minute hold (goal < 2 % of e_eq)')
    for preset in PRESETS:
        stack, times, _, true, sensed, _ = sense(preset, 'hold', 0, seconds=60.0 * minutes)
        e_eq = stack.pouch.equilibrium_strain()
        start = round((REST + 10.0) / PERIOD)
        error = (sensed - true) / e_eq
        print(f'  {preset}: error {error[start] * 1e2:+.2f} % at 10 s, '
              f'{np.nanmean(error[-1000:]) * 1e2:+.2f} % at the end: drift '
              f'{(np.nanmean(error[-1000:]) - error[start]) * 1e2:+.3f} % of e_eq; '
              f'{np.isfinite(sensed[start:]).mean() * 1e2:.1f} % of the samples with a strain')


def contacts(seeds, cycles):
    """Print the false alarms over ``cycles`` unchanged cycles, and the detection delay."""
    print('contacts (goal: none in 100 unchanged cycles; a 20 % load flagged within 3 cycles)')
    for preset in PRESETS:
        frequency = load_parameters(preset_path(preset))['frequency']
        for seed in seeds:
            alarms = len(detect(preset, seed, cycles, None))
            load_at = REST + 25.25 / frequency     # after the baseline's MIN_BASELINE holds
            events = detect(preset, seed, 32, load_at)
            delay = ('not flagged' if not events
                     else f'flagged {(events[0].time - load_at) * frequency:.2f} cycles after '
                     f'({events[0].change * 1e2:+.1f} %)')
            print(f'  {preset} seed {seed}: {alarms} false alarms in {cycles} cycles; '
                  f'20 % load at cycle 25.25: {delay}')


def detect(preset, seed, cycles, load_at):
    """Return the contact events of a square wave run (a heavier load from ``load_at`` s)."""
    _, times, voltages, _, _, capacitance = sense(preset, 'square', seed, cycles=cycles,
                                                  load_at=load_at)
    sensing = rig(preset, seed)[2]
    circuit = sensing.estimator.circuit
    detector = ContactDetector(circuit.settle_time + circuit.quiet_time)
    events = [detector.update(t, v, c) for t, v, c in zip(times, voltages, capacitance)]
    return [event for event in events if event is not None and event.contact]


def closed_loop(seeds):
    """Print the plant's controller on capacitance (and stroke) feedback: 3 % steps with a rest."""
    print('strain control in the plant: setpoint 3 % from rest for 2 s, 0 for 2 s, 3 % for 2 s '
          '(goal, each step: <= 5 % overshoot, 2 % settling <= 2 t_R); the largest departure '
          'from 3 % after 1 s of each step (the polarity reversals)')
    for preset in PRESETS:
        strip, on_strip = STRIPS[preset]
        for feedback, probe, pair in (('capacitance', None, None),
                                      ('capacitance', PROBES[preset], None),
                                      ('capacitance', on_strip, strip), ('stroke', None, None)):
            for seed in (seeds if feedback == 'capacitance' else seeds[:1]):
                strains, t_rise = step_on_capacitance(preset, seed, 0.03, feedback, probe, pair)
                parts = []
                for start in (0.0, 4.0):
                    step = strains[round(start / PERIOD):round((start + 2.0) / PERIOD)]
                    first = step[:round(1.0 / PERIOD)]
                    outside = np.flatnonzero(np.abs(first - 0.03) > 0.02 * 0.03)
                    settled = ((outside[-1] + 1) * PERIOD if outside.size < first.size
                               else math.nan)
                    after = np.abs(step[round(1.0 / PERIOD):] - 0.03).max() / 0.03
                    parts.append(f'overshoot {(first.max() - 0.03) / 0.03 * 1e2:.1f} %, within '
                                 f'2 % after {settled * 1e3:.0f} ms, then within '
                                 f'{after * 1e2:.1f} %')
                rest = strains[round(3.0 / PERIOD):round(4.0 / PERIOD)]
                print(f'  {preset} on {feedback} ({_named(probe)}'
                      f'{", on a strip" if pair else ""}), seed {seed}, t_R '
                      f'{t_rise * 1e3:.0f} ms: first step {parts[0]}; at 0 %: strain '
                      f'{rest.max() * 1e2:.3f} % at most in its second second; step after the '
                      f'rest {parts[1]}')


def step_on_capacitance(preset, seed, setpoint, feedback='capacitance', probe=None,
                        strip=None):
    """
    Return (the model's strain from the first step on, t_R) of the plant's loop on ``feedback``.

    The setpoint is ``setpoint`` for 2 s, 0 for 2 s, ``setpoint`` for 2 s,
    after REST s at rest (SEPARATE_REST with a ``strip``); the ``probe``
    (Probe or None) goes through the guard, onto the strip if there is one.
    """
    values = model(preset)
    stack = PouchStack.from_mapping(values)
    backend, sensing = rig(preset, seed, probe, strip)[1:]
    rest = REST if strip is None else SEPARATE_REST
    limits = GuardLimits(max_voltage=MAX_VOLTAGE, command_timeout=0.5, slew_rate=0.0)
    loop = PlantLoop(('j',), limits, round(PERIOD * 1e9), _Quiet(),
                     simulated=SimulatedTime(1.0, 1.0, 1.0))
    loop.configure(backend, limits.max_voltage)
    settings = dict({name: values[name] for name in PLANT_CONTROL_NAMES if name in values},
                    max_voltage=limits.max_voltage)
    t_rise = predict(stack.model_pouch).t_rise
    if strip is not None:               # the lock-in's lag sets the loop's bandwidth
        settings.update(lagged_gains(t_rise, sensing.lock_in.lag))
    loop.control = JointControl([stack], [settings], 0.5, PERIOD, [strip])
    loop.sensing = JointSensing([sensing], [feedback == 'capacitance'])
    loop.activate()
    strains = []
    for index in range(round((rest + 6.0) / PERIOD)):
        since = index * PERIOD - rest
        if since >= 0.0 and index % 50 == 0:
            loop.control.offer(Setpoints({0: 0.0 if 2.0 <= since < 4.0 else setpoint}))
        sample = loop.step(index)
        if since >= 0.0:
            strains.append(sample.readings.stroke[0] / stack.rest_length)
    return np.array(strains), t_rise


class _Quiet:
    """A PlantLoop log that drops its lines."""

    def info(self, message, throttle=False):
        """Drop a line."""

    warning = error = info


def cost():
    """Print self-sensing's cost per sample in the plant's loop against the model's step."""
    _, times, voltages, _, _, _ = sense('fig3_viscous', 'square', 0)
    stack, backend, _ = rig('fig3_viscous', 0)
    start = time.perf_counter()
    currents = []
    for t, voltage in zip(times, voltages):
        currents.append(backend.read(t).current)
        backend.apply(voltage)
    stepping = (time.perf_counter() - start) / len(times)
    for probe in (None, PROBES['fig3_viscous']):
        probes = np.zeros(len(times)) if probe is None else probe.voltage(times)
        best = math.inf
        for _ in range(3):
            sensing = SelfSensing(stack, PERIOD, probe=probe, observer=OBSERVER)
            start = time.perf_counter()
            for voltage, current, own in zip(voltages.tolist(), currents, probes.tolist()):
                sensing.update(voltage + own, current, own)
            best = min(best, (time.perf_counter() - start) / len(times))
        print(f'cost per sample in the plant ({_named(probe)}): self-sensing {best * 1e6:.2f} us '
              f"against the simulated actuator's step {stepping * 1e6:.2f} us "
              f'({best / stepping:.2f}x)')
    print("the observer's cost with self_sensing against without: bench/bench_observer.py")


PARTS = ('accuracy', 'probe_cost', 'electrode', 'drift', 'contacts', 'closed_loop', 'cost')
"""The parts of the benchmark, in the order they run."""


def main():
    """Run the parts; --quick: one seed, 30 unchanged contact cycles, a 1-minute hold."""
    global NOISE, MODEL_ERROR, OBSERVER
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seeds', type=int, default=3)
    parser.add_argument('--first-seed', type=int, default=0)
    parser.add_argument('--quick', action='store_true')
    parser.add_argument('--noise', type=float, default=NOISE,
                        help="the monitor's noise, share of its full scale (default 0.01)")
    parser.add_argument('--parts', default=','.join(PARTS),
                        help='the parts to run, comma-separated (default: all of '
                        f'{",".join(PARTS)})')
    parser.add_argument('--model-errors', action='store_true',
                        help='run the parts once per plant parameter off from the model by '
                        '+-20 %% (viscosity, load_mass, relative_permittivity)')
    parser.add_argument('--estimator', choices=('model', 'charge'), default='model',
                        help="the drive pair's strain: the model observer (default) or the "
                        "charge estimator's")
    args = parser.parse_args()
    parts = args.parts.split(',')
    unknown = sorted(set(parts) - set(PARTS))
    if unknown:
        parser.error(f'unknown parts {", ".join(unknown)}; choose from {", ".join(PARTS)}')
    NOISE, OBSERVER = args.noise, args.estimator == 'model'
    seeds = range(args.first_seed, args.first_seed + (1 if args.quick else args.seeds))
    runs = {'accuracy': lambda: accuracy(seeds), 'probe_cost': probe_cost,
            'electrode': lambda: electrode(seeds),
            'drift': lambda: drift(1.0 if args.quick else 10.0),
            'contacts': lambda: contacts(seeds, 30 if args.quick else 100),
            'closed_loop': lambda: closed_loop(seeds), 'cost': cost}
    for MODEL_ERROR in (MODEL_ERRORS if args.model_errors else [None]):
        if MODEL_ERROR is not None:
            print(f"--- the plant's {MODEL_ERROR[0]} x {MODEL_ERROR[1]:g} against the model")
        for part in PARTS:
            if part in parts:
                runs[part]()


if __name__ == '__main__':
    main()
