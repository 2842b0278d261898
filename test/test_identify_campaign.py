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


"""identify over a campaign: the summary over the good fits, the table, JSON and the inputs."""

from dataclasses import replace
import json

import pytest

from hasel_ros.analysis import campaign
from hasel_ros.analysis.campaign import CampaignFit
from hasel_ros.cli import identify, identify_campaign


class Fitted:
    """The parts of an identification.Identification that the campaign reads."""

    def __init__(self, viscosity, error=0.01):
        self.fitted = {'viscosity': viscosity, 'relative_permittivity': 3.2}
        self.standard_error = {'viscosity': error, 'relative_permittivity': float('inf')}
        self.rms_residual = 0.009

    def as_dict(self):
        """Return what identify --json prints of a fit (a part of it)."""
        return {'fitted': self.fitted, 'standard_error': self.standard_error}


FITS = [CampaignFit('a.csv', 'ok', '', 0.0, 100, Fitted(1.0)),
        CampaignFit('b.csv', 'poor', 'the model cannot follow the rise', 1800.0, 100,
                    Fitted(9.0)),
        CampaignFit('c.csv', 'ok', '', 3600.0, 100, Fitted(1.2)),
        CampaignFit('d.csv', 'failed', 'no voltage edge', 5400.0, 100),
        CampaignFit('e.csv', 'ok', '', 7200.0, 100, Fitted(1.4))]
"""Three good fits, 0.2 Pa s an hour apart, a poor one far off and a failed one."""


def test_the_summary_is_over_the_good_fits():
    summary = campaign.summary(FITS)
    viscosity = summary['viscosity']
    assert viscosity['count'] == 3 and viscosity['mean'] == pytest.approx(1.2)
    assert viscosity['sd'] == pytest.approx(0.2)
    assert viscosity['trend'] == pytest.approx(0.2 / 3600.0)
    assert summary['relative_permittivity']['trend'] == pytest.approx(0.0, abs=1e-15)


@pytest.mark.parametrize('fits', [FITS[:1], [FITS[0], FITS[0]]])
def test_one_fit_or_one_start_time_has_no_trend(fits):
    viscosity = campaign.summary(fits)['viscosity']
    assert viscosity['trend'] is None
    assert (viscosity['sd'] is None) == (len(fits) == 1)


def test_the_table_has_a_row_per_recording_and_the_campaign():
    names = ['viscosity', 'relative_permittivity']
    lines = identify_campaign.format_table(FITS, names, campaign.summary(FITS)).splitlines()
    assert lines[0] == '5 recordings: 3 good fits, 1 poor, 1 failed'
    assert 'viscosity (Pa s)' in lines[1] and 'relative_permittivity' in lines[1]
    assert lines[3].split()[:4] == ['b.csv', 'poor', '1800', '9']
    assert lines[3].endswith('the model cannot follow the rise')
    assert lines[5].split() == ['d.csv', 'failed', '5400', 'no', 'voltage', 'edge']
    assert [line.split()[0] for line in lines[7:]] == ['mean', 'SD', 'trend']
    assert lines[9].split()[2] == '0.2'             # Pa s per hour


def test_json_is_strict_and_has_every_row():
    text = json.dumps(identify_campaign.json_object(FITS, campaign.summary(FITS)),
                      allow_nan=False)
    result = json.loads(text)
    assert [row['status'] for row in result['recordings']] == ['ok', 'poor', 'ok', 'failed',
                                                               'ok']
    assert result['recordings'][0]['fit']['standard_error']['relative_permittivity'] is None
    assert result['recordings'][3]['fit'] is None
    assert result['campaign']['viscosity']['mean'] == pytest.approx(1.2)


def test_a_directory_gives_its_recordings_sorted(tmp_path):
    for name in ('b.csv', 'a.mcap', 'notes.txt'):
        (tmp_path / name).write_text('')
    (tmp_path / 'bag').mkdir()
    (tmp_path / 'bag' / 'metadata.yaml').write_text('')
    (tmp_path / 'other').mkdir()
    assert campaign.recordings_in(tmp_path) == [str(tmp_path / name)
                                                for name in ('a.mcap', 'b.csv', 'bag')]


@pytest.mark.parametrize('make, argv, message', [
    (lambda path: None, [], 'no recordings'),
    (lambda path: (path / 'a.csv').write_text(''), ['--output', 'x.yaml'],
     '--output takes one recording'),
    (lambda path: [(path / name).write_text('') for name in ('a.csv', 'a.mcap')],
     ['--output-dir', 'fits'], 'would both be written'),
])
def test_bad_campaigns_exit_2_before_any_fit(tmp_path, capsys, monkeypatch, make, argv,
                                             message):
    def no_work(*args, **kwargs):
        raise AssertionError('a fit started')
    monkeypatch.setattr(campaign, 'identify_many', no_work)
    monkeypatch.chdir(tmp_path)
    directory = tmp_path / 'runs'
    directory.mkdir()
    make(directory)
    assert identify.main([str(directory), '--preset', 'fig3_viscous', *argv]) == 2
    captured = capsys.readouterr()
    assert captured.out == '' and message in captured.err


@pytest.mark.parametrize('output_dir', [False, True])
def test_the_cli_prints_every_row_and_writes_the_good_fits(tmp_path, capsys, monkeypatch,
                                                           output_dir):
    def fitted(paths, *args, **kwargs):
        return [replace(fit, recording=path) for fit, path in zip(FITS, paths)]
    monkeypatch.setattr(campaign, 'identify_many', fitted)
    for name in 'abcde':
        (tmp_path / f'{name}.csv').write_text('')
    fits = tmp_path / 'fits'
    status = identify.main([str(tmp_path / f'{name}.csv') for name in 'abcde']
                           + ['--preset', 'fig3_viscous', '--json']
                           + (['--output-dir', str(fits)] if output_dir else []))
    result = json.loads(capsys.readouterr().out)
    assert status == 1 and len(result['recordings']) == 5
    written = sorted(path.name for path in fits.iterdir()) if output_dir else []
    assert written == (['a.yaml', 'c.yaml', 'e.yaml'] if output_dir else [])
