"""
Issue 6 targets on the full experiment bags: the live graph as separate processes.

bag_eval starts the detector, two trackers and the localizer as node processes, replays the bag's
images in lockstep (each once the graph has finished the previous one, so the machine's load
cannot change the result; no frame may time out) and records /agv/pose. Both experiments run
at once, as two robots in one DDS domain (``--namespace /agv1``, ``/agv2``): each robot's nodes
see only its own frames. Asserted: mean position error <= 1.5 cm, max <= 4 cm, mean heading
error <= 0.5 deg, max <= 1.5 deg, and a pose for every replayed frame. bag_eval also counts the
frames each tracker processed (its per-frame status), so a frame lost on the way into the graph
under load is reported as such instead of being blamed on - or hidden by - the localizer.

The bags come from omni_sim's cache (rendered once per generator version). Their content is
pinned by fingerprints in src/omni_lab/test/regression_bags/<bag>.npz (omni_sim.bag_fingerprint:
stamps, every ground-truth field within 1e-9, image block means and noise signatures; another
CPU's last-bit rounding passes, any real change does not): a changed renderer or scene shows up
here as "bag differs from its pinned fingerprint" first, not as a mysterious accuracy change.
Re-pin deliberately (see that folder's README) after checking why.

The y < 0 comparison (experiment 1 reflected in the AB line) runs the same detector, tracker and
localizer cores offline, in this process, over both bags.
"""
import json
import math
import subprocess
from pathlib import Path

import numpy as np

from omni_lab import bag_eval
from omni_sim.bag_fingerprint import (bag_fingerprint, compare_fingerprints, load_fingerprint,
                                      restrict, summary_line)
from omni_sim.bag_library import bags_root, ensure_bag
from omni_testing.processes import find_executable

WORKSPACE = Path(__file__).resolve().parents[1]
PINS = WORKSPACE / 'src' / 'omni_lab' / 'test' / 'regression_bags'
TARGETS = {'position_error_mean_m': 0.015, 'position_error_max_m': 0.04,
           'heading_error_mean_deg': 0.5, 'heading_error_max_deg': 1.5}
_CHECKED = {}


def pinned_bag(name):
    """Return the cached bag (rendered if missing), checked against its pinned fingerprint."""
    if name not in _CHECKED:
        path = Path(ensure_bag(name, progress=False))
        pin = PINS / (name + '.npz')
        assert pin.is_file(), 'no pinned fingerprint %s' % pin
        differences = compare_fingerprints(load_fingerprint(pin), bag_fingerprint(path))
        assert not differences, ('bag %s differs from its pinned fingerprint %s: the generator '
                                 'output changed: %s' % (path, pin, summary_line(differences)))
        _CHECKED[name] = str(path)
    return _CHECKED[name]


def test_experiment1_pin_agrees_with_the_committed_waypoint_frames():
    # the committed excerpt was rendered elsewhere: its frames are experiment 1's (shared seed)
    committed = bags_root() / 'experiment1_waypoints'
    excerpt = bag_fingerprint(committed)
    stamps = excerpt['topics']['/omni/image_raw']['stamps']
    pin = restrict(load_fingerprint(PINS / 'experiment1.npz'), stamps)
    assert compare_fingerprints(restrict(excerpt, stamps), pin) == []


def assert_targets(summary, label):
    for key, limit in TARGETS.items():
        value = summary[key]
        assert value is not None and value <= limit, '%s: %s = %.4g > %.4g' % (
            label, key, value, limit)


def test_two_robots_in_one_domain_each_meet_the_targets_on_their_own_bag(tmp_path):
    # Two robots' graphs at once in one DDS domain, namespaced (/agv1: experiment 1, /agv2:
    # experiment 2, of different lengths): each must localize its own bag, and every node must
    # have received exactly its own robot's frames (one message across would show in the counts).
    robots = {'/agv1': 'experiment1', '/agv2': 'experiment2'}
    runs = {}
    for namespace, name in robots.items():
        out = tmp_path / namespace.strip('/')
        out.mkdir()
        command = [find_executable('omni_lab', 'bag_eval'), pinned_bag(name), '--namespace',
                   namespace, '--json', str(out / 'summary.json'), '--quiet',
                   '--log-dir', str(out / 'logs')]
        runs[namespace] = (out, subprocess.Popen(command, stdout=subprocess.PIPE,
                                                 stderr=subprocess.STDOUT, text=True))
    outputs = {namespace: popen.communicate(timeout=900)[0]
               for namespace, (_, popen) in runs.items()}
    for namespace, (out, popen) in runs.items():
        name = robots[namespace]
        context = '%s %s\n%s\n(node logs in %s)' % (
            namespace, name, outputs[namespace], out / 'logs')
        assert popen.returncode == 0, context
        summary = json.loads((out / 'summary.json').read_text())
        frames = summary['frames']
        assert summary['mode'] == 'live graph, lockstep' and frames > 200, context
        assert summary['lockstep_timeouts'] == 0, context
        # every replayed frame reached both trackers (none lost on the way in), and no node
        # saw a frame of the other robot's
        assert summary['frames_received'] == frames, context
        for node, counts in summary['nodes'].items():
            assert counts['received'] == counts['processed'] == frames, (node, counts, context)
        # every frame got its pose, matched to the ground truth by stamp, but the run's first:
        # the integrity monitor holds it back until the next pose confirms it
        assert summary['poses'] == summary['matched_poses'] == frames - 1, context
        assert_targets(summary, name)
        assert summary['latency_mean_s'] > 0
    assert len({json.loads((out / 'summary.json').read_text())['frames']
                for out, _ in runs.values()}) == 2      # the bags differ in length


def test_mirrored_trajectory_localizes_as_well_as_its_mirror_image():
    _, _, values = bag_eval.graph_setup()
    summaries = {}
    for name in ('experiment1', 'experiment1_mirrored'):
        bag = pinned_bag(name)
        truth = bag_eval.read_ground_truth(bag)
        estimates = bag_eval.run_offline(bag, values, progress=False)
        summaries[name], _ = bag_eval.report(bag, truth, estimates, None, 'offline')
        summaries[name]['truth_y'] = truth.truth[:, 1]
    original, mirrored = summaries['experiment1'], summaries['experiment1_mirrored']
    assert np.all(mirrored['truth_y'] < 0) and np.all(original['truth_y'] > 0)
    for summary in (original, mirrored):
        # all but the first frame, held back until the second confirms it (integrity monitor)
        assert summary['poses'] == summary['matched_poses'] == summary['frames'] - 1
        assert summary['rejected'] == {'unconfirmed': 1}
    assert_targets(mirrored, 'experiment1_mirrored')
    # as well as the original: the images' noise differs (seeded per run), the geometry does not
    for key in TARGETS:
        assert mirrored[key] <= 1.5 * original[key] + (0.001 if key.endswith('_m') else 0.02), (
            key, mirrored[key], original[key])
    assert math.isclose(mirrored['frames'], original['frames'])
