"""
bag_eval over a folder of bags (omni_lab.fleet_eval): a row per bag, the totals, one command.

Two bags (the cached decoy clip, linked; the committed short occlusion clip) and a bag that
cannot be evaluated (its recording cut short) sit in one folder: offline, every good bag
gets its row with the figures its own bag_eval gives, the bad one a row with its error and the
exit code 1; live with ``--jobs 2``, both good bags run at once, each graph in a namespace of
its own, and give the offline rows' poses (lockstep: the same poses as offline).
"""
import json
import shutil
import subprocess

import pytest

from omni_lab import fleet_eval
from omni_sim.bag_library import bags_root, ensure_bag
from omni_testing.processes import find_executable

BAGS = ('stress_decoy', 'stress_occlusion_short')
SAME = ('frames', 'poses', 'matched_poses', 'availability', 'gross_errors')


@pytest.fixture(scope='module')
def fleet(tmp_path_factory):
    folder = tmp_path_factory.mktemp('fleet')
    (folder / 'site_a').mkdir()
    (folder / 'site_a' / BAGS[0]).symlink_to(ensure_bag(BAGS[0], progress=False))
    shutil.copytree(bags_root() / BAGS[1], folder / 'site_a' / BAGS[1])
    broken = folder / 'site_b' / 'cut_short'
    shutil.copytree(bags_root() / BAGS[1], broken)
    (recording,) = broken.glob('*.mcap')
    recording.write_bytes(recording.read_bytes()[:recording.stat().st_size // 2])
    return folder


def bag_eval(*args):
    return subprocess.run([find_executable('omni_lab', 'bag_eval')] + [str(a) for a in args],
                          capture_output=True, text=True, timeout=900)


def test_bags_are_found_in_path_order_and_never_inside_a_bag(fleet):
    found = [str(p) for p in fleet_eval.find_bags(str(fleet))]
    assert found == [str(fleet / 'site_a' / BAGS[0]), str(fleet / 'site_a' / BAGS[1]),
                     str(fleet / 'site_b' / 'cut_short')]


def test_offline_every_bag_gets_its_row_and_a_failure_is_reported(fleet, tmp_path):
    out, table = tmp_path / 'fleet.json', tmp_path / 'fleet.md'
    result = bag_eval(fleet, '--offline', '--json', out, '--markdown', table, '--quiet')
    assert result.returncode == 1, result.stdout + result.stderr     # one bag failed
    summary = json.loads(out.read_text())
    rows = {row['bag']: row for row in summary['bags']}
    assert list(rows) == ['site_a/%s' % BAGS[0], 'site_a/%s' % BAGS[1], 'site_b/cut_short']
    assert 'error' in rows['site_b/cut_short']['error']
    for name in BAGS:       # the row is what bag_eval says of that bag alone
        alone = tmp_path / ('%s.json' % name)
        single = bag_eval(fleet / 'site_a' / name, '--offline', '--json', alone, '--quiet')
        assert single.returncode == 0, single.stdout + single.stderr
        expected = json.loads(alone.read_text())
        for key in SAME + ('position_error_mean_m', 'nees_coverage'):
            assert rows['site_a/%s' % name][key] == expected[key], key
    totals = summary['totals']
    good = [rows['site_a/%s' % name] for name in BAGS]
    assert (totals['bags'], totals['failed']) == (3, 1)
    assert totals['frames'] == sum(r['frames'] for r in good)
    assert totals['poses'] == sum(r['poses'] for r in good)
    weights = [r['matched_poses'] for r in good]
    assert totals['position_error_mean_m'] == pytest.approx(
        sum(w * r['position_error_mean_m'] for w, r in zip(weights, good)) / sum(weights))
    assert totals['position_error_max_m'] == max(r['position_error_max_m'] for r in good)
    # availability pooled over the frames with every beacon in view, as each bag counts it
    visible = [r['frames_all_beacons_visible'] for r in good]
    assert totals['availability'] == pytest.approx(
        sum(n * r['availability'] for n, r in zip(visible, good)) / sum(visible))
    text = table.read_text()
    assert text == result.stdout.split('summary:')[0]
    assert text.count('\n') == 2 + 3 + 1 and '| site_b/cut_short | failed: ' in text
    assert '**all 3 bags, 1 failed**' in text


def test_live_jobs_run_at_once_in_namespaces_of_their_own(fleet, tmp_path):
    good = fleet / 'site_a'
    offline, live = tmp_path / 'offline.json', tmp_path / 'live.json'
    assert bag_eval(good, '--offline', '--json', offline, '--quiet').returncode == 0
    result = bag_eval(good, '--jobs', '2', '--json', live, '--quiet')
    assert result.returncode == 0, result.stdout + result.stderr
    expected = {row['bag']: row for row in json.loads(offline.read_text())['bags']}
    for row in json.loads(live.read_text())['bags']:
        assert row['mode'] == 'live graph, lockstep' and row['lockstep_timeouts'] == 0
        # every node saw exactly its own bag's frames: no message crossed between the graphs
        for counts in row['nodes'].values():
            assert counts['received'] == row['frames'], (row['bag'], row['nodes'])
        for key in SAME:
            assert row[key] == expected[row['bag']][key], (row['bag'], key)
        assert row['position_error_mean_m'] == pytest.approx(
            expected[row['bag']]['position_error_mean_m'], abs=1e-9)
