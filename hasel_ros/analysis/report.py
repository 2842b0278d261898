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
What a CycleAnalyzer has found, for people and diagnostics.

The statistics over the last cycles, the Health the observer publishes on
``/diagnostics``, and the per-cycle table, the model's numbers and the
summary that ``analyze`` and ``bringup --summary`` print.
"""

from collections import namedtuple

import numpy as np

from hasel_ros.analysis.cycle import (
    FLAG_FALL_NOT_FROM_EQUILIBRIUM,
    FLAG_RINGING,
    FLAG_RISE_NOT_FROM_REST,
    STATUS_INCOMPLETE,
    STATUS_NO_CONTRACTION,
    STATUS_OK,
)
from hasel_ros.model.prediction import OutsideModelRange, predict

Health = namedtuple('Health', 'level message values')
Health.__doc__ = """\
Summary for diagnostics: level 'OK', 'WARN' or 'ERROR', a message, and a dict
of string key-values."""


def e_eq_trend(cycles):
    """
    Return (trend, span) of e_eq / e_eq_model over ``cycles``; None below three settled ones.

    trend is the least-squares slope per cycle relative to the mean ratio,
    span the number of cycles from the first settled one to the last.
    """
    points = [(c.index, c.e_eq / c.e_eq_model) for c in cycles
              if c.e_eq is not None and c.e_eq_model]
    if len(points) < 3:
        return None
    index, ratio = np.array(points).T
    slope = np.polyfit(index, ratio, 1)[0]
    return float(slope / ratio.mean()), float(index[-1] - index[0])


def statistics(analyzer, last=None):
    """
    Summarise the analyzer's last ``last`` cycles (default: statistics_window).

    Returns a dict: 'cycles' (how many were looked at), and for each of
    't_rise', 't_fall', 'e_eq', 'eta_mu' a dict with 'count', 'mean', 'std'
    (sample standard deviation; None below two values), 'min', 'max' (s, -,
    Pa s); and 'e_eq_trend', the relative change of e_eq / e_eq_model per
    cycle (None below three settled cycles).
    """
    last = analyzer.settings.statistics_window if last is None else int(last)
    recent = analyzer.cycles[-last:] if last > 0 else []
    result = {'cycles': len(recent)}
    for key in ('t_rise', 't_fall', 'e_eq', 'eta_mu'):
        values = np.array([getattr(c, key) for c in recent if getattr(c, key) is not None])
        result[key] = {
            'count': int(values.size),
            'mean': float(values.mean()) if values.size else None,
            'std': float(values.std(ddof=1)) if values.size > 1 else None,
            'min': float(values.min()) if values.size else None,
            'max': float(values.max()) if values.size else None}
    trend = e_eq_trend(recent)
    result['e_eq_trend'] = None if trend is None else trend[0]
    return result


def health(analyzer):
    """
    Return a Health for diagnostics from the analyzer's latest cycle and input counts.

    The latest cycle is the one in progress as soon as its voltage has
    turned off (a missing contraction is an ERROR from then on).
    """
    current, cycles = analyzer.current, analyzer.cycles
    if current is not None and current.t_off is not None:
        latest = current
    else:
        latest = cycles[-1] if cycles else None
    values = {key.replace('_', ' '): str(value) for key, value in analyzer.counts.items()}
    values.update(state=analyzer.state, regime=analyzer.regime, cycles=str(len(cycles)))
    if latest is None:
        on, _ = analyzer.voltage_levels
        message = ('waiting for the voltage to turn off' if analyzer.state == 'waiting'
                   else f'no cycle yet (voltage on at |V| >= {on:g} V)')
        return Health('OK', message, values)
    for key, label in (('e_eq', 'e_eq'), ('t_rise', 't_rise (s)'), ('t_fall', 't_fall (s)'),
                       ('overshoot', 'overshoot')):
        value = getattr(latest, key)
        values[label] = 'n/a' if value is None else f'{value:.6g}'
    values.update(status=latest.status, flags=','.join(latest.flags) or 'none')
    if latest.status == STATUS_NO_CONTRACTION:
        return Health('ERROR', f'cycle {latest.index}: voltage applied but no contraction '
                               '(breakdown, leak or sensor fault?)', values)
    warnings = []
    if latest.status not in (STATUS_OK, STATUS_INCOMPLETE):
        warnings.append(latest.status.replace('_', ' '))
    warnings += [flag.replace('_', ' ') for flag in latest.flags
                 if flag not in (FLAG_RINGING, FLAG_RISE_NOT_FROM_REST,
                                 FLAG_FALL_NOT_FROM_EQUILIBRIUM)]
    if warnings:
        return Health('WARN', f'cycle {latest.index}: ' + ', '.join(warnings), values)
    return Health('OK', f'cycle {latest.index}: {latest.status}', values)


def _scaled(value, scale, width, digits):
    return f'{"n/a":>{width}}' if value is None else f'{value * scale:{width}.{digits}f}'


def format_table(cycles):
    """Return a readable per-cycle table."""
    lines = ['  cycle    t_on (s)  V (kV)  e_eq (%)  t_R (ms)  t_F (ms)  overshoot (%)  '
             'regime    status']
    for cycle in cycles:
        flags = f'  [{", ".join(cycle.flags)}]' if cycle.flags else ''
        lines.append(
            f'  {cycle.index:5d}  {cycle.t_on:10.4f}  {_scaled(cycle.voltage, 1e-3, 6, 2)}'
            f'  {_scaled(cycle.e_eq, 1e2, 8, 3)}  {_scaled(cycle.t_rise, 1e3, 8, 2)}'
            f'  {_scaled(cycle.t_fall, 1e3, 8, 2)}  {_scaled(cycle.overshoot, 1e2, 13, 1)}'
            f'  {cycle.regime or "n/a":<8}  {cycle.status}{flags}')
    return '\n'.join(lines)


def _ms(seconds):
    return 'n/a' if seconds is None else f'{seconds * 1e3:.2f} ms'


def format_model(actuator, voltage=None, rest_length=None):
    """
    Return the model's numbers at ``voltage`` (V; None: the amplitude) as one line.

    As the stroke sensor reports them, over ``rest_length`` (m; None: the pouch's).

    Outside the model's range that is 'n/a' and the reason.
    """
    try:
        model = predict(actuator, voltage, rest_length)
    except OutsideModelRange as refusal:
        return f'n/a ({refusal})'
    return (f'phi = {model.phi:.3g}, tau_v/tau_i = {model.tau_ratio:.3g} -> {model.regime}, '
            f'e_eq = {model.e_eq * 100:.3f} %, t_R = {_ms(model.t_rise)}, '
            f't_F = {_ms(model.t_fall)}')


def format_summary(analyzer, recording, joint='one pouch'):
    """
    Return the header line, the model's numbers and the statistics, as lines.

    ``joint`` says what the recording's stroke is of ('a stack of 14 pouches').
    """
    on, _ = analyzer.voltage_levels
    lines = [f'{recording.source}: {len(recording)} samples of {joint}, l0 = '
             f'{analyzer.rest_length * 1e3:.3f} mm, voltage on at |V| >= {on:g} V']
    voltages = [abs(c.voltage) for c in analyzer.cycles if c.voltage is not None]
    if voltages:
        voltage = float(np.median(voltages))
        lines.append(f'model at {voltage / 1e3:.3g} kV: '
                     + format_model(analyzer.actuator, voltage, analyzer.rest_length))
    stats = analyzer.statistics()
    for key, label, scale, unit in (('e_eq', 'e_eq', 1e2, '%'), ('t_rise', 't_R', 1e3, 'ms'),
                                    ('t_fall', 't_F', 1e3, 'ms'),
                                    ('eta_mu', 'eta*mu', 1.0, 'Pa s')):
        entry = stats[key]
        if entry['count']:
            spread = '' if entry['std'] is None else f' +- {entry["std"] * scale:.4g}'
            lines.append(f'last {stats["cycles"]} cycles: {label} = '
                         f'{entry["mean"] * scale:.4g}{spread} {unit} ({entry["count"]} values)')
    return lines
