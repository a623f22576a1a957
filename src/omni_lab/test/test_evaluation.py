import json
import math

import numpy as np
import pytest

from omni_lab import evaluation as ev


def _trajectory(count=200, seed=0):
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 2 * math.pi, count)
    truth = np.stack([1.0 + 1.5 * np.cos(t), 1.5 + np.sin(t), ev.np.unwrap(t + math.pi / 2)], -1)
    truth[:, 2] = (truth[:, 2] + math.pi) % (2 * math.pi) - math.pi
    stamps = 1_000_000_000 + np.arange(count, dtype=np.int64) * 100_000_000
    noise = np.stack([rng.normal(0, 0.01, count), rng.normal(0, 0.01, count),
                      rng.normal(0, math.radians(0.5), count)], -1)
    return stamps, truth, truth + noise


def test_match_by_stamp_exact_and_tolerant():
    est, truth = ev.match_by_stamp([30, 10, 25, 40], [10, 20, 30, 40])
    assert est.tolist() == [0, 1, 3] and truth.tolist() == [2, 0, 3]
    est, truth = ev.match_by_stamp([30, 10, 26, 99], [40, 10, 20, 30], tolerance_ns=5)
    assert est.tolist() == [0, 1, 2] and truth.tolist() == [3, 1, 3]
    assert ev.match_by_stamp([], [1])[0].size == 0 and ev.match_by_stamp([1], [])[0].size == 0


def test_pose_errors_wrap_heading():
    position, heading = ev.pose_errors([[1.0, 1.0, math.radians(179)]],
                                       [[1.3, 1.4, math.radians(-179)]])
    assert position[0] == pytest.approx(0.5) and heading[0] == pytest.approx(2.0)


def test_summary_statistics_against_known_errors():
    stamps, truth, estimate = _trajectory()
    keep = np.ones(len(stamps), dtype=bool)
    keep[::10] = False                                   # 10 % of the frames without a pose
    summary = ev.summarize(stamps[keep], estimate[keep], stamps, truth, frames=len(stamps),
                           latencies_s=np.full(keep.sum(), 0.02))
    position, heading = ev.pose_errors(estimate[keep], truth[keep])
    assert summary['frames'] == 200 and summary['poses'] == 180 and summary['matched_poses'] == 180
    assert summary['pose_fraction'] == pytest.approx(0.9)
    assert summary['position_error_mean_m'] == pytest.approx(position.mean())
    assert summary['position_error_max_m'] == pytest.approx(position.max())
    assert summary['position_error_rms_m'] == pytest.approx(math.sqrt(np.mean(position ** 2)))
    assert summary['heading_error_mean_deg'] == pytest.approx(heading.mean())
    # 2-D Gaussian of sigma 1 cm: mean distance sigma*sqrt(pi/2)
    assert summary['position_error_mean_m'] == pytest.approx(0.01 * math.sqrt(math.pi / 2),
                                                             rel=0.15)
    assert summary['latency_mean_s'] == pytest.approx(0.02)
    text = ev.format_summary(summary)
    assert 'poses published 180 (90.0 %)' in text and 'latency' in text
    empty = ev.summarize([], np.zeros((0, 3)), stamps, truth, frames=5)
    assert empty['position_error_mean_m'] is None and 'n/a' in ev.format_summary(empty)


def test_paper_table_layout_and_waypoint_rows():
    table = ev.PAPER_TABLES[1]
    actual = np.array(table['actual'], dtype=float)
    actual_rad = actual.copy()
    actual_rad[:, 2] = np.radians(actual[:, 2])
    stamps = np.arange(8) * 10
    estimates = actual_rad[[0, 1, 2, 4, 5, 6, 7]] + [0.01, -0.01, 0.0]
    rows_actual, rows_localized = ev.waypoint_rows(stamps, actual_rad,
                                                   stamps[[0, 1, 2, 4, 5, 6, 7]],
                                                   estimates)
    np.testing.assert_allclose(rows_actual, actual, atol=1e-9)
    assert np.all(np.isnan(rows_localized[3]))
    np.testing.assert_allclose(rows_localized[0], [1.32, 1.34, 45.0], atol=1e-9)
    text = ev.format_paper_table(rows_actual, rows_localized, 'Experiment 1',
                                 extra_rows=[('Paper localization', table['localized'])])
    lines = text.splitlines()
    assert lines[0] == 'Experiment 1'
    assert '(1.31, 1.35, 45°)' in text and '(1.32, 1.34, 45°)' in text and '(no pose)' in text
    assert '(0.66, 3.00, 271°)' in text and '(-0.88, 1.29, 135°)' in text
    assert sum(line.startswith('Actual Coordinates') for line in lines) == 2
    assert sum(line.startswith('Paper localization') for line in lines) == 2


def test_paper_tables_reproduce_the_published_error_figures():
    for experiment, mean_cm, max_cm in ((1, 12.7, 32.4), (2, 6.0, 11.0)):
        table = ev.PAPER_TABLES[experiment]
        actual, localized = np.array(table['actual'], float), np.array(table['localized'], float)
        position, _ = ev.pose_errors(np.c_[localized[:, :2], np.radians(localized[:, 2])],
                                     np.c_[actual[:, :2], np.radians(actual[:, 2])])
        assert 100 * position.max() == pytest.approx(max_cm, abs=0.5)
        assert 100 * position.mean() == pytest.approx(mean_cm, abs=1.0)


def test_write_json_atomic_and_refusing(tmp_path):
    path = tmp_path / 'summary.json'
    ev.write_json(str(path), {'frames': 3, 'position_error_mean_m': 0.01})
    assert json.loads(path.read_text())['frames'] == 3
    with pytest.raises(FileExistsError):
        ev.write_json(str(path), {'frames': 4}, overwrite=False)
    with pytest.raises(ValueError):
        ev.write_json(str(path), {'bad': float('nan')})
    assert json.loads(path.read_text())['frames'] == 3
    assert [p.name for p in tmp_path.iterdir()] == ['summary.json']


def test_plot_trajectory_writes_a_png(tmp_path):
    stamps, truth, estimate = _trajectory(120)
    path = tmp_path / 'trajectory.png'
    ev.plot_trajectory(str(path), truth, estimate, [[0, 0, 2.43], [1.67, 0, 2.46]],
                       waypoints=truth[::30], title='synthetic', truth_stamps=stamps,
                       estimate_stamps=stamps)
    assert path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and path.stat().st_size > 20000


def test_demo_comparison_table():
    from omni_lab.demo import comparison_table
    summary = {'position_error_mean_m': 0.004, 'position_error_max_m': 0.012,
               'heading_error_mean_deg': 0.1,
               'heading_error_max_deg': 0.4, 'poses': 320, 'frames': 320,
               'waypoint_position_error_mean_m': 0.003, 'waypoint_position_error_max_m': 0.005,
               'waypoint_heading_error_mean_deg': 0.05, 'waypoint_heading_error_max_deg': 0.1}
    text = comparison_table([(1, summary), (2, dict(summary, position_error_mean_m=None))])
    assert '0.40 cm / 12.7 cm' in text and '1.20 cm / 32.4 cm' in text and '320/320' in text
    assert 'n/a / 6.0 cm' in text and '0.400° / 5.0°' in text
    assert 'experiment 1 at its 8 waypoints only' in text
