"""
Issue 6 targets on the full experiment bags: the live graph as separate processes.

bag_eval starts the detector, two trackers and the localizer as node processes, replays the bag's
images in lockstep (each once the graph has finished the previous one, so the machine's load
cannot change the result; no frame may time out) and records /agv/pose.
Asserted: mean position error <= 1.5 cm, max <= 4 cm, mean heading error <= 0.5 deg, max <= 1.5
deg, and a pose for every replayed frame. bag_eval also counts the frames each tracker processed
(its per-frame status), so a frame lost on the way into the graph under load is reported as such
instead of being blamed on - or hidden by - the localizer.

The bags come from omni_sim's cache (rendered once per generator version). The generator is
deterministic, so their bytes are pinned in
src/omni_localizer/test/regression_bags/MANIFEST.sha256:
a changed renderer or scene shows up here as "bag differs from the pinned manifest" first, not as
a mysterious accuracy change. Re-pin deliberately (see that folder's README) after checking why.

The y < 0 comparison (experiment 1 reflected in the AB line) runs the same detector, tracker and
localizer cores offline, in this process, over both bags.
"""
import json
import math
import subprocess
from pathlib import Path

import numpy as np
import pytest

from omni_lab import bag_eval
from omni_sim.bag_library import bag_hashes, ensure_bag, read_manifest
from omni_testing.processes import find_executable

WORKSPACE = Path(__file__).resolve().parents[1]
MANIFEST_ROOT = WORKSPACE / 'src' / 'omni_lab' / 'test' / 'regression_bags'
TARGETS = {'position_error_mean_m': 0.015, 'position_error_max_m': 0.04,
           'heading_error_mean_deg': 0.5, 'heading_error_max_deg': 1.5}


@pytest.fixture(scope='module')
def pinned():
    return read_manifest(MANIFEST_ROOT)


def pinned_bag(name, pinned):
    """Return the cached bag (rendered if missing), checked byte for byte against the manifest."""
    path = Path(ensure_bag(name, progress=False))
    expected = {rel: digest for rel, digest in pinned.items() if rel.split('/')[0] == name}
    assert expected, 'no pinned hashes for %s in %s' % (name, MANIFEST_ROOT)
    actual = bag_hashes(path.parent, [name])
    changed = sorted(rel for rel in set(expected) | set(actual)
                     if expected.get(rel) != actual.get(rel))
    assert not changed, ('bag %s differs from the pinned manifest %s/MANIFEST.sha256 in %s: the '
                         'generator output changed' % (path, MANIFEST_ROOT, ', '.join(changed)))
    return str(path)


def assert_targets(summary, label):
    for key, limit in TARGETS.items():
        value = summary[key]
        assert value is not None and value <= limit, '%s: %s = %.4g > %.4g' % (
            label, key, value, limit)


@pytest.mark.parametrize('name', ['experiment1', 'experiment2'])
def test_live_graph_meets_the_targets_on_the_full_experiment(name, pinned, tmp_path):
    bag = pinned_bag(name, pinned)
    out_json, logs = tmp_path / 'summary.json', tmp_path / 'logs'
    result = subprocess.run([find_executable('omni_lab', 'bag_eval'), bag,
                             '--json', str(out_json), '--quiet', '--log-dir', str(logs)],
                            capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout + result.stderr
    summary = json.loads(out_json.read_text())
    frames = summary['frames']
    context = '%s\n(node logs in %s)' % (result.stdout, logs)
    assert summary['mode'] == 'live graph, lockstep' and frames > 200, context
    assert summary['lockstep_timeouts'] == 0, context
    # every replayed frame reached both trackers (none lost on the way in) ...
    assert summary['frames_received'] == frames, context
    # ... and every one of them got its pose, matched to the ground truth by stamp, but the
    # run's first: the integrity monitor holds it back until the next pose confirms it
    assert summary['poses'] == summary['matched_poses'] == frames - 1, context
    assert_targets(summary, name)
    assert summary['latency_mean_s'] > 0


def test_mirrored_trajectory_localizes_as_well_as_its_mirror_image(pinned):
    _, _, values = bag_eval.graph_setup()
    summaries = {}
    for name in ('experiment1', 'experiment1_mirrored'):
        bag = pinned_bag(name, pinned)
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
