"""core.program_track on a shortened leo_tle: program track, and ES peaking on top of it."""
import numpy as np
import pytest

from antenna_es.core.program_track import ProgramParams, controller_ephemeris, make_program_controller
from antenna_es.core.scenario import load_scenario
from antenna_es.errors import ConfigError
from antenna_es.studies import leo_tle_item, leo_tle_scenario

#: 10 s of the pass, 130 s after it rises past 10°: the aged TLE's pointing error is large there
NEAR_PEAK = {'source.start_utc': '2019-12-10T22:05:40Z'}
DURATION = 10.0


@pytest.fixture(scope='module')
def aged_runs():
    """Program alone, program + ES, and program + ES with the ES torque only summed, on the aged TLE."""
    aged = {**NEAR_PEAK, 'program.along_track_s': 2.0}
    return {'alone': leo_tle_item('program', aged, duration=DURATION),
            'both': leo_tle_item('program_es', aged, duration=DURATION),
            'summed': leo_tle_item('program_es', {**aged, 'program.offset_gain': [0.0, 0.0]}, duration=DURATION)}


def _late(row, t_from):
    t, loss = row['_series']['t'], row['_series']['loss_db']
    return loss[t >= t_from]


def test_program_track_on_the_true_orbit_keeps_the_peak():
    row = leo_tle_item('program', {**NEAR_PEAK, 'program.along_track_s': 0.0}, duration=DURATION / 2)
    assert row['max_loss_db'] < 0.01


def test_program_and_es_beats_program_alone_with_an_aged_tle(aged_runs):
    alone, both = aged_runs['alone'], aged_runs['both']
    assert alone['rms_loss_db'] > 1.0                                 # the aged TLE's error is there ...
    assert both['_series']['loss_db'][0] == pytest.approx(alone['_series']['loss_db'][0], rel=1e-3)
    late_alone, late_both = _late(alone, DURATION / 2), _late(both, DURATION / 2)
    assert np.max(late_both) < 0.1 * np.min(late_alone)               # ... and ES has peaked it away
    assert both['rms_loss_db'] < 0.5 * alone['rms_loss_db']


def test_adding_the_es_torque_to_a_stiff_servo_is_not_enough(aged_runs):
    shifted, summed = aged_runs['both'], aged_runs['summed']
    # without the target offset the servo holds the dish near the ephemeris against the ES force
    assert np.min(_late(summed, DURATION / 2)) > 10 * np.max(_late(shifted, DURATION / 2))


def test_the_comparison_starts_on_the_aged_ephemeris():
    scn = leo_tle_scenario(NEAR_PEAK, duration=3.0)
    th0, rate0, _ = controller_ephemeris(scn).track(0.0)
    assert np.allclose(scn.initial_position, th0) and np.allclose(scn.initial_velocity, rate0)
    assert scn.duration == 3.0
    truth = scn.source.angles_at(0.0)
    assert np.linalg.norm(truth - th0) > 0.2 * scn.power.beamwidth    # the aged TLE points elsewhere


def test_program_needs_a_tle_source_and_valid_params():
    with pytest.raises(ConfigError, match="needs the site and start of a tle source: scenario 'ku_1m2'"):
        make_program_controller('program', load_scenario('ku_1m2'))
    with pytest.raises(ConfigError, match="controller 'step' is unknown; allowed: program, program_es"):
        make_program_controller('step', load_scenario('leo_tle'))
    with pytest.raises(ConfigError, match='program.offset_gain must be two finite numbers >= 0'):
        ProgramParams(offset_gain=(1.0, -1.0))
    with pytest.raises(ConfigError, match='program: bandwidth must be a finite number > 0'):
        load_scenario('leo_tle', {'program.bandwidth': 0})
    with pytest.raises(ConfigError, match="unknown key.*bandwith.*in 'program'"):
        load_scenario('leo_tle', {'program.bandwith': 5})


@pytest.mark.slow
def test_program_and_es_is_below_each_alone_over_the_whole_pass():
    """Issue 16's acceptance on leo_tle, RMS loss per 1 s block (antenna-es study leo_tle computes the same):
    program + ES below program track alone in every block and below ES alone in at least 99 %; the blocks
    left (docs/program_track.md) are late in the pass, where ES alone's error swings through zero and its
    block dips below 0.02 dB while program + ES stays at its noise floor, below 0.05 dB."""
    from antenna_es.study_report import below_both
    rows = {c: leo_tle_item(c) for c in ('program', 'program_es', 'es')}
    got = below_both(list(rows.values()))
    assert got['fraction_blocks_below_both'] >= 0.99, got['blocks_not_below']
    for miss in got['blocks_not_below']:
        assert miss['start_s'] > 300.0 and miss['best_other_db'] < 0.02 and miss['program_es_db'] < 0.05, miss
    ours, alone = (rows[c]['_series']['loss_db'] for c in ('program_es', 'program'))
    t = rows['program']['_series']['t']
    assert np.all(ours[t >= 1.0] < alone[t >= 1.0])                    # program alone: beaten at every sample
