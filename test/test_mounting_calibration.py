"""
Issue 17: the mounting estimated from a short drive, and the evaluation path localized with it.

For each simulator mounting (1-3 deg tilt, 2-8 cm offset, an image yaw) calibrate_mounting runs
on the bag of its calibration drive (a turn in place, then a straight line) and writes the
graph's parameter file with the estimate. Its error against the simulator's truth (truth.yaml:
the renderer's own mounting, ray-traced through scipy's rotations, not the product's) must be
within 0.05 deg of tilt, 5 mm of offset and 0.1 deg of image yaw. Then paper experiment 1,
rendered with that mounting, is localized with the written file: as accurate as experiment 1
with an ideal mounting (means within 20%), with an honest covariance; once through the live
graph (separate node processes, lockstep, so the parameter file reaches every node). With the
mounting ignored, the integrity monitor must refuse the poses it cannot trust.

A mounting seen through a lens of another family (double sphere) is calibrated and localized
only with the lens `calibrate` learns from that lens's checkerboard views, and compared with the
same path through the same lens mounted ideally.
"""
import json
import subprocess

import pytest
import yaml

from omni_bringup import graph
from omni_bringup.offline_graph import graph_setup
from omni_lab import bag_eval
from omni_sim.bag_library import ensure_bag, MOUNTING_BASELINES, MOUNTING_LENSES, MOUNTINGS
from omni_testing.processes import find_executable

TARGETS = {'lens_offset_x': 0.005, 'lens_offset_y': 0.005, 'lens_roll_deg': 0.05,
           'lens_pitch_deg': 0.05, 'image_yaw_deg': 0.1}
MOUNTING_NAMES = tuple(TARGETS)


def _calibrate(bag, out, *extra):
    command = [find_executable('omni_bringup', 'calibrate_mounting'), bag, '--out', str(out),
               '--quiet'] + list(extra)
    return subprocess.run(command, capture_output=True, text=True, timeout=600)


@pytest.fixture(scope='module')
def lens_file(tmp_path_factory):
    """Calibrate the double sphere lens from its checkerboards alone, as a user would."""
    out = tmp_path_factory.mktemp('lens') / 'lens.yaml'
    command = [find_executable('omni_calib', 'calibrate'), '--bag',
               ensure_bag('calibration_integrity', progress=False), '--out', str(out),
               '--no-progress', '--quick']
    result = subprocess.run(command, capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, result.stdout + result.stderr
    return out


def _lens_arguments(mounting, lens_file):
    return ['--calibration', str(lens_file)] if mounting in MOUNTING_LENSES else []


@pytest.fixture(scope='module')
def calibrations(tmp_path_factory, lens_file):
    folder = tmp_path_factory.mktemp('mounting')
    runs = {}
    for mounting in MOUNTINGS:
        out = folder / ('%s.yaml' % mounting)
        report, plot = folder / ('%s.json' % mounting), folder / ('%s.png' % mounting)
        result = _calibrate(ensure_bag(mounting + '_drive', progress=False), out,
                            '--json', str(report), '--plot', str(plot),
                            *_lens_arguments(mounting, lens_file))
        assert result.returncode == 0, result.stdout + result.stderr
        runs[mounting] = {'out': out, 'plot': plot, 'stdout': result.stdout,
                          'report': json.loads(report.read_text())}
    return runs


def _offline(bag, values):
    truth = bag_eval.read_ground_truth(bag)
    estimates = bag_eval.run_offline(bag, values, progress=False)
    summary, _ = bag_eval.report(bag, truth, estimates, None, 'offline')
    return summary


@pytest.fixture(scope='module')
def ideal_mountings(lens_file):
    """Localize each mounting's evaluation path mounted ideally through its lens, offline."""
    summaries = {}
    for mounting, baseline in MOUNTING_BASELINES.items():
        if baseline not in summaries:
            calibration = str(lens_file) if mounting in MOUNTING_LENSES else None
            _, _, values = graph_setup(None, calibration)
            summaries[baseline] = _offline(ensure_bag(baseline, progress=False), values)
    return {mounting: summaries[baseline] for mounting, baseline in MOUNTING_BASELINES.items()}


@pytest.mark.parametrize('mounting', list(MOUNTINGS))
def test_the_drive_gives_the_mounting_within_the_targets(calibrations, mounting):
    run = calibrations[mounting]
    report = run['report']
    assert set(report['error']) == set(MOUNTING_NAMES), run['stdout']
    for name, target in TARGETS.items():
        assert abs(report['error'][name]) <= target, (name, report['error'], run['stdout'])
        assert 0.0 < report['std'][name] < target, (name, report['std'])
    assert report['outliers'] <= 0.02 * report['measurements']
    assert report['turn_deg'] > 300.0 and report['line_m'] > 1.0
    # the drive itself, localized with the estimate and with the mounting ignored
    drive = report['drive_pose_error']
    assert drive['estimated_mounting']['mean_m'] < 0.002, drive
    assert drive['mounting_ignored']['mean_m'] > 0.02, drive
    assert 'error' in run['stdout'] and 'mounting ignored' in run['stdout']
    assert run['plot'].stat().st_size > 10000


def test_the_written_file_is_the_graphs_own_with_the_mounting_set(calibrations):
    run = calibrations['mounting_a']
    written = yaml.safe_load(run['out'].read_text())
    default = yaml.safe_load(open(graph.default_params_file()).read())
    parameters = written['/**']['ros__parameters']
    for name in MOUNTING_NAMES:
        assert parameters[name] == pytest.approx(run['report']['mounting'][name])
    for section, content in default.items():
        if section != '/**':
            assert written[section] == content
    for name, value in default['/**']['ros__parameters'].items():
        if name not in MOUNTING_NAMES:
            assert parameters[name] == value
    # the lens the drive was tracked with goes in too: the file is what the graph runs with
    for mounting in MOUNTING_LENSES:
        written = yaml.safe_load(calibrations[mounting]['out'].read_text())
        assert written['/**']['ros__parameters']['calibration_file'].endswith('lens.yaml')
    # nothing recorded is overwritten without --force
    before = run['out'].read_text()
    again = _calibrate(ensure_bag('mounting_a_drive', progress=False), run['out'])
    assert again.returncode == 1 and 'Traceback' not in again.stderr
    assert len(again.stderr.strip().splitlines()) == 1 and '--force' in again.stderr
    assert run['out'].read_text() == before


def test_a_drive_without_a_turn_in_place_is_refused_in_one_line(tmp_path):
    out = tmp_path / 'never.yaml'
    result = _calibrate(ensure_bag('experiment1_waypoints', progress=False), out)
    assert result.returncode == 1, result.stdout + result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and 'turn in place' in lines[0] and 'Traceback' not in lines[0]
    assert not out.exists()


def _assert_as_accurate_as_ideal(summary, ideal, label):
    context = '%s: %s\nideal: %s' % (label, summary, ideal)
    assert summary['availability'] >= ideal['availability'] - 0.01, context
    for key in ('position_error_mean_m', 'heading_error_mean_deg'):
        assert summary[key] <= 1.2 * ideal[key], (key, context)
    assert summary['position_error_max_m'] <= 0.03, context
    assert 0.97 <= summary['nees_coverage'] <= 0.999, context
    assert summary['gross_errors'] == 0, context


@pytest.mark.parametrize('mounting', list(MOUNTINGS))
def test_the_evaluation_path_with_the_estimate_is_as_accurate_as_an_ideal_mounting(
        calibrations, ideal_mountings, mounting):
    bag = ensure_bag(mounting + '_experiment1', progress=False)
    _, _, values = graph_setup(str(calibrations[mounting]['out']))
    _assert_as_accurate_as_ideal(_offline(bag, values), ideal_mountings[mounting], mounting)


def test_the_live_graph_loads_the_estimate_from_the_written_file(calibrations, ideal_mountings,
                                                                 tmp_path):
    bag = ensure_bag('mounting_a_experiment1', progress=False)
    out = tmp_path / 'live.json'
    command = [find_executable('omni_lab', 'bag_eval'), bag, '--params',
               str(calibrations['mounting_a']['out']), '--json', str(out), '--quiet',
               '--log-dir', str(tmp_path / 'logs')]
    result = subprocess.run(command, capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, result.stdout + result.stderr
    summary = json.loads(out.read_text())
    assert summary['mode'] == 'live graph, lockstep' and summary['lockstep_timeouts'] == 0
    _assert_as_accurate_as_ideal(summary, ideal_mountings['mounting_a'], 'live mounting_a')


def test_with_the_mounting_ignored_the_monitor_refuses_the_poses():
    _, _, values = graph_setup()
    summary = _offline(ensure_bag('mounting_a_experiment1', progress=False), values)
    # the tilt and offset move the beacons' directions far beyond the tracks' covariance: the
    # map's consistency check rejects the frames instead of publishing poses centimetres off
    assert summary['availability'] < 0.5, summary
    assert summary['rejected'], summary
