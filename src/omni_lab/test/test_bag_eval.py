"""bag_eval on the simulator's committed bags: geometry-only, offline and the live graph."""
import json
import subprocess

import pytest
import yaml

from omni_lab import bag_eval
from omni_testing.bags import committed_bag

bag = committed_bag


def test_geometry_only_on_the_waypoint_bag_is_exact(tmp_path, capsys):
    out_json, out_png = tmp_path / 'summary.json', tmp_path / 'plot.png'
    code = bag_eval.main([bag('experiment1_waypoints'), '--geometry-only', '--paper-experiment',
                          '1',
                          '--json', str(out_json), '--plot', str(out_png), '--quiet'])
    printed = capsys.readouterr().out
    assert code == 0
    assert 'Actual Coordinates' in printed and 'Paper localization' in printed
    assert '(1.31, 1.35, 45°)' in printed and '(1.47, 1.33, 43°)' in printed
    summary = json.loads(out_json.read_text())
    for key in ('position_error_mean_m', 'position_error_max_m', 'heading_error_mean_deg',
                'heading_error_max_deg', 'frames', 'poses'):
        assert key in summary
    assert summary['frames'] == summary['poses'] == 8
    assert summary['position_error_max_m'] < 1e-6 and summary['heading_error_max_deg'] < 1e-4
    assert len(summary['waypoints']) == 8
    assert out_png.read_bytes()[:4] == b'\x89PNG'
    # outputs are not replaced silently
    assert bag_eval.main([bag('experiment1_waypoints'), '--geometry-only', '--json',
                          str(out_json)]) == 1
    assert 'not overwriting' in capsys.readouterr().err


def test_offline_pipeline_on_the_occlusion_bag(capsys):
    code = bag_eval.main([bag('stress_occlusion_short'), '--offline', '--quiet'])
    printed = capsys.readouterr().out
    assert code == 0
    assert 'no waypoint marks' in printed and 'frames replayed 10' in printed
    ground_truth = bag_eval.read_ground_truth(bag('stress_occlusion_short'))
    _, _, values = bag_eval.graph_setup()
    estimates = bag_eval.run_offline(bag('stress_occlusion_short'), values, progress=False)
    summary, _ = bag_eval.report(bag('stress_occlusion_short'), ground_truth,
                                 estimates, None, 'offline')
    # beacon A is hidden for half of this excerpt: poses only where both are tracked, all accurate;
    # the integrity monitor holds back the first pose of each stretch until the next confirms it,
    # and as A slides behind the occluder its track is a particle filter's guess, not solved with
    assert summary['poses'] >= 2 and summary['rejected'].get('too_few_beacons', 0) >= 4
    assert summary['rejected'].get('unconfirmed', 0) <= 2
    assert summary['gross_errors'] == 0 and summary['availability'] >= 0.5
    assert summary['position_error_max_m'] < 0.03 and summary['heading_error_max_deg'] < 1.0


@pytest.mark.parametrize('mode', ['lockstep', 'realtime'])
def test_live_graph_on_the_occlusion_bag(tmp_path, mode):
    """bag_eval starts detector, trackers and localizer as separate processes and replays."""
    from omni_testing.processes import find_executable
    out_json = tmp_path / 'live.json'
    extra = ['--realtime', '--rate', '0.5'] if mode == 'realtime' else []
    result = subprocess.run([find_executable('omni_lab', 'bag_eval'),
                             bag('stress_occlusion_short'),
                             '--json', str(out_json), '--quiet', '--log-dir',
                             str(tmp_path / 'logs')]
                            + extra, capture_output=True, text=True, timeout=180)
    assert result.returncode == 0, result.stdout + result.stderr
    summary = json.loads(out_json.read_text())
    assert summary['mode'].startswith('live')
    assert summary['position_error_max_m'] < 0.03 and summary['heading_error_max_deg'] < 1.0
    assert summary['latency_mean_s'] > 0
    nodes = summary['nodes']
    assert sorted(nodes) == ['beacon_detector', 'beacon_tracker_a', 'beacon_tracker_b',
                             'localizer'], nodes
    for name, counts in nodes.items():
        assert None not in counts.values(), (name, counts, result.stdout)
    for name in ('beacon_detector', 'beacon_tracker_a', 'beacon_tracker_b'):
        # the nodes' own counters account for every frame sent: received or seen lost
        assert nodes[name]['received'] + nodes[name]['dropped'] <= summary['frames_published']
        assert nodes[name]['processed'] <= nodes[name]['received']
    assert 'beacon_tracker_a: frames received' in result.stdout
    if mode == 'lockstep':
        # nothing lost, nothing timed out: every frame reached every node and got its outcome
        assert summary['lockstep_timeouts'] == 0, result.stdout
        assert summary['frames'] == summary['frames_received'] == 10, result.stdout
        for name in ('beacon_detector', 'beacon_tracker_a', 'beacon_tracker_b'):
            assert nodes[name] == {'received': 10, 'processed': 10, 'dropped': 0}, nodes
        assert nodes['localizer']['processed'] == 10 and nodes['localizer']['dropped'] == 0
        # offline gives 2 poses here (beacon A hidden for the rest, its track a guess as it
        # goes; the integrity monitor holds back the first pose of each stretch until the next
        # confirms it)
        assert summary['poses'] >= 2, result.stdout
        # rejected by reason, from the localizer's own diagnostics, as offline
        assert summary['rejected'].get('too_few_beacons', 0) >= 4, summary['rejected']
    else:
        # a loaded machine may cost a frame or two in real time (and the integrity monitor holds
        # back the first pose of each stretch); the counters say where
        assert summary['frames'] == 10 and summary['poses'] >= 2, result.stdout


def test_bad_inputs_give_one_line_and_a_non_zero_exit(tmp_path):
    from omni_testing.processes import find_executable
    exe = find_executable('omni_lab', 'bag_eval')
    bad_params = tmp_path / 'graph.yaml'
    bad_params.write_text('localizer: [1, 2]\n')
    cases = [
        ([str(tmp_path / 'missing')], 'no such file'),
        ([str(tmp_path)], 'not a rosbag2 bag'),
        ([bag('experiment1_waypoints'), '--params', str(bad_params)], 'ros__parameters'),
        ([bag('experiment1_waypoints'), '--params', str(tmp_path / 'nope.yaml')], 'cannot read'),
        ([bag('experiment1_waypoints'), '--calibration', str(tmp_path / 'nope.yaml')],
         'cannot read'),
    ]
    for args, message in cases:
        result = subprocess.run([exe] + args + ['--geometry-only'], capture_output=True,
                                text=True, timeout=60)
        assert result.returncode == 1, (args, result.stdout, result.stderr)
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and message in lines[0], result.stderr
        assert 'Traceback' not in result.stderr, result.stderr


def test_graph_parameter_file_is_validated(tmp_path):
    path = tmp_path / 'graph.yaml'
    path.write_text(yaml.safe_dump({
        '/**': {'ros__parameters': {'lens_height': 0.9}},
        'localizer': {'ros__parameters': {'lens_height': 1, 'beacon_names': ['a', 'b']}},
        'beacon_detector': {'ros__parameters': {
            'beacon_colours': [1.0, 2.0, 250.0, 250.0, 2.0, 1.0]}}}))
    _, overrides, values = bag_eval.graph_setup(str(path), calibration='/x.yaml')
    assert values.localizer.lens_height == 1.0 and values.detector.lens_height == 0.9
    assert values.localizer.calibration_file == values.detector.calibration_file == '/x.yaml'
    # trackers the file says nothing about track their beacon in the detector's colour
    assert overrides['beacon_tracker_a'] == {'beacon_name': 'a',
                                             'beacon_colour': [1.0, 2.0, 250.0]}
    assert [(t.beacon_name, t.beacon_colour) for t in values.trackers] == [
        ('a', [1.0, 2.0, 250.0]), ('b', [250.0, 2.0, 1.0])]
    for section, message in (({'lens_height': -1.0}, 'below its minimum'),
                             ({'lens_height': 'high'}, 'must be a float')):
        path.write_text(yaml.safe_dump({'localizer': {'ros__parameters': section}}))
        with pytest.raises(ValueError, match=message):
            bag_eval.graph_setup(str(path))
    path.write_text(yaml.safe_dump({'beacon_detector': {'ros__parameters': {
        'beacon_names': ['a', 'c']}}}))
    with pytest.raises(ValueError, match='no colour'):
        bag_eval.graph_setup(str(path))
