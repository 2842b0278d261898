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
A campaign of recordings: one fit each (identification.identify), their spread and drift.

identify_many() fits every recording of a fatigue test or of the actuators
of a gripper, one task per recording (hasel_ros.parallel: serially, or on a
concurrent.futures.Executor); the task reads the recording itself, so on
several machines the workers need the same paths.  A recording that cannot
be read or fitted is a CampaignFit with status 'failed' and the reason, a
poor fit one with 'poor': neither ends the campaign.  summary() gives each
fitted parameter's mean, standard deviation and trend over the recordings'
start times (their first sample's time: a bag's header stamps are wall-clock
times) over the good fits.  See doc/identify.md.
"""

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hasel_ros.analysis import identification
from hasel_ros.analysis.recording import BAG_FILE_SUFFIXES, DEFAULT_TOPIC, read_recording
from hasel_ros.parallel import run_pieces

RECORDING_SUFFIXES = ('.csv',) + BAG_FILE_SUFFIXES
"""Files of a directory that recordings_in() takes (and subdirectories that are bags)."""

STATUSES = ('ok', 'poor', 'failed')
"""A CampaignFit's status: a good fit, a poor one (some phase misfits), or none."""


@dataclass(frozen=True)
class CampaignFit:
    """The fit of one recording of a campaign."""

    recording: str
    """The recording's path, as given."""

    status: str
    """One of STATUSES."""

    reason: str
    """Why the fit is poor or failed ('' for a good one)."""

    start_time: float = None
    """The recording's first sample time, s (None: not read)."""

    samples: int = 0
    """Samples in the recording."""

    identification: object = None
    """The identification.Identification (None: failed)."""


def recordings_in(directory):
    """
    Return the recordings in ``directory``, sorted by name, as paths.

    Files ending in RECORDING_SUFFIXES and subdirectories that are rosbag2
    bags (with a metadata.yaml); ValueError if there is none.
    """
    directory = Path(directory)
    found = sorted(path for path in directory.iterdir()
                   if path.suffix in RECORDING_SUFFIXES and path.is_file()
                   or path.is_dir() and (path / 'metadata.yaml').is_file())
    if not found:
        raise ValueError(f'{directory}: no recordings (files ending in '
                         f'{", ".join(RECORDING_SUFFIXES)} or rosbag2 bag directories)')
    return [str(path) for path in found]


def _fit_recording(actuator, options, path):
    """Read and fit the recording at ``path``: a CampaignFit.  The task of identify_many()."""
    try:
        recording = read_recording(path, topic=options['topic'], joint_name=options['joint'])
    except (ValueError, OSError) as error:
        return failed(path, error)
    start = float(recording.time[0]) if len(recording) else None
    try:
        result = identification.identify(
            actuator, recording.time, recording.voltage, recording.stroke, fit=options['fit'],
            units_in_series=options['units_in_series'], rest_length=options['rest_length'])
    except Exception as error:  # a bad recording ends its own row only
        return failed(path, error, start, len(recording))
    reason = ('the model cannot follow the ' + ', '.join(result.misfit_phases)
              if result.poor else '')
    return CampaignFit(path, 'poor' if result.poor else 'ok', reason, start, len(recording),
                       result)


def failed(path, error, start_time=None, samples=0):
    """Return the CampaignFit of a recording that could not be fitted because of ``error``."""
    reason = str(error) or type(error).__name__
    return CampaignFit(str(path), 'failed', reason.splitlines()[0], start_time, samples)


def identify_many(paths, actuator, fit=identification.DEFAULT_FIT, units_in_series=1,
                  rest_length=0.0, topic=DEFAULT_TOPIC, joint_name=None, executor=None,
                  done=None):
    """
    Fit each recording at ``paths``; return one CampaignFit each, in the order of ``paths``.

    The arguments after ``paths`` are identify()'s and read_recording()'s.
    ``executor``: a concurrent.futures.Executor, or None to fit here one
    after the other; the fits are the same to the bit.  ``done``, if given,
    is called with the index of each recording as its fit finishes.  A task
    lost with its worker is a failed CampaignFit too.
    """
    names = identification.check_fit_names(fit)
    options = {'fit': names, 'units_in_series': units_in_series, 'rest_length': rest_length,
               'topic': topic, 'joint': joint_name}
    return run_pieces(_fit_recording, [str(path) for path in paths], actuator,
                      options, executor=executor, done=done, on_error=failed)


def summary(fits):
    """
    Return {name: {'count', 'mean', 'sd', 'trend'}} over the good fits of ``fits``.

    SI units; 'sd' is the sample standard deviation (None for fewer than two
    fits), 'trend' the least-squares slope against the start time, unit/s
    (None for fewer than two fits or a single start time).
    """
    good = [fit for fit in fits if fit.status == 'ok']
    names = list(dict.fromkeys(name for fit in good for name in fit.identification.fitted))
    result = {}
    for name in names:
        pairs = [(fit.start_time, fit.identification.fitted[name]) for fit in good
                 if name in fit.identification.fitted]
        times = np.array([time for time, _ in pairs], dtype=float)
        values = np.array([value for _, value in pairs], dtype=float)
        spread = len(pairs) > 1 and np.ptp(times) > 0.0
        result[name] = {
            'count': len(pairs), 'mean': float(np.mean(values)),
            'sd': float(np.std(values, ddof=1)) if len(pairs) > 1 else None,
            'trend': float(np.polyfit(times - times.mean(), values, 1)[0]) if spread else None}
    return result
