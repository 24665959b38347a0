"""Scenario leo_tle_loss: the beacon lost mid-pass; program track carries the loss, ES re-peaks after."""
import numpy as np
import pytest
import yaml

from antenna_es.core.scenario import config_dir
from antenna_es.studies import leo_tle_item, leo_tle_scenario, outage_report

#: a shortened pass: 130 s after it rises past 10°, a 4 s loss once program + ES has peaked (6-10 s)
SHORT = {'source.start_utc': '2019-12-10T22:05:40Z', 'beacon.dropouts': [[6.0, 10.0]]}
DURATION = 16.0


@pytest.fixture(scope='module')
def runs():
    return {c: leo_tle_item(c, SHORT, duration=DURATION, scenario='leo_tle_loss') for c in ('program', 'program_es',
                                                                                           'es')}


def test_the_scenario_loses_the_beacon_for_30_s_mid_pass_with_policy_program():
    scn = leo_tle_scenario(name='leo_tle_loss')
    (a, b), = scn.beacon.dropouts
    assert b - a == 30.0 and 0.3 * scn.duration < a < b < 0.7 * scn.duration
    assert scn.power.floor_dbm < scn.es.p_min < scn.power.peak_dbm - 15 and scn.es.fade_time > 0
    raw = yaml.safe_load((config_dir() / 'scenarios' / 'leo_tle_loss.yaml').read_text())
    assert raw['modes']['loss_policy'] == 'program' and raw['modes']['enabled'] is True
    if hasattr(scn, 'modes'):                        # once the scenario loader reads the modes: section
        assert scn.modes.loss_policy == 'program'


def test_program_track_carries_the_loss_and_es_repeaks_after(runs):
    alone, both, es = runs['program'], runs['program_es'], runs['es']
    (lost_alone,), (lost_both,), (lost_es,) = alone['dropouts'], both['dropouts'], es['dropouts']
    # during the loss: the ephemeris plus the offset ES had found, far better than the ephemeris alone
    assert lost_both['max_loss_db'] < 0.25 * lost_alone['rms_loss_db']
    # after it: program + ES is back within 0.1 dB and stays there; program alone never was
    assert lost_both['recovered_s'] is not None and lost_both['recovered_s'] < 4.0
    assert lost_alone['recovered_s'] is None
    # ES alone coasted while the satellite moved on: not back within 0.1 dB by the end, far behind
    t = es['_series']['t']
    after = t >= SHORT['beacon.dropouts'][0][1]
    assert lost_es['recovered_s'] is None
    assert _rms(es['_series']['loss_db'][after]) > 3 * _rms(both['_series']['loss_db'][after])


def _rms(v):
    return float(np.sqrt(np.mean(np.square(v))))


def test_outage_report_on_a_synthetic_series():
    t = np.arange(0.0, 10.0, 0.5)
    loss = np.where((t >= 3) & (t < 5), 2.0, 0.05)
    loss[t == 5.5] = 0.3                            # one sample above the threshold after the loss
    (row,) = outage_report(t, loss, [(3.0, 5.0)])
    assert row['max_loss_db'] == 2.0 and row['rms_loss_db'] == 2.0 and row['recovered_s'] == 1.0
    loss[-1] = 0.2
    assert outage_report(t, loss, [(3.0, 5.0)])[0]['recovered_s'] is None   # above again at the end
