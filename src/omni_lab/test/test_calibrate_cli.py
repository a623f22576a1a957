"""The calibrate command end to end on rendered calibration images (the bag generator's)."""
import json
import os
import subprocess
import sys

import cv2
import numpy as np
import pytest
import yaml

from omni_calib.calibration_file import load_calibration


def run_calibrate(*args):
    return subprocess.run([sys.executable, '-m', 'omni_calib.calibrate', '--no-progress']
                          + [str(a) for a in args],
                          capture_output=True, text=True, timeout=300)


@pytest.fixture(scope='module')
def image_files(tmp_path_factory, cylinder_image, grid_image, true_lens):
    from omni_sim.calibration_scenes import render_checkerboard_views
    folder = tmp_path_factory.mktemp('calib_inputs')
    cv2.imwrite(str(folder / 'cylinder.png'), cylinder_image[0])
    cv2.imwrite(str(folder / 'grid.png'), grid_image[0])
    boards = folder / 'boards'
    boards.mkdir()
    for i, (image, _) in enumerate(render_checkerboard_views(true_lens, n_views=12,
                                                             seed=0, supersample=2)):
        cv2.imwrite(str(boards / ('view%02d.jpg' % i)), image, [cv2.IMWRITE_JPEG_QUALITY, 92])
    (folder / 'truth.yaml').write_text(yaml.safe_dump({'grid': grid_image[1]}))
    (boards / 'notes.txt').write_text('not an image')
    (boards / 'broken.png').write_bytes(b'\x89PNG garbage')
    return folder


def test_grid_and_cylinder_run(image_files, tmp_path, true_lens):
    out, summary, plots = tmp_path / 'lens.yaml', tmp_path / 'summary.json', tmp_path / 'plots'
    result = run_calibrate('--cylinder', image_files / 'cylinder.png', '--grid',
                           image_files / 'grid.png',
                           '--out', out, '--json', summary, '--plots', plots, '--quick',
                           '--truth', image_files / 'truth.yaml')
    assert result.returncode == 0, result.stderr
    for heading in ('lens centre', 'svr', 'opencv_fisheye', 'equidistant',
                    'radial_polynomial', 'exact RMS'):
        assert heading in result.stdout
    data = json.load(open(summary))
    assert data['rms_px'] <= 0.2 and data['views'][0]['name'] == 'grid'
    assert data['grid']['svr']['exact_rms_px'] <= 0.05
    assert abs(data['lens_centre']['cx'] - true_lens.cx) < 0.3
    calibration = load_calibration(str(out))
    assert calibration.svr is not None
    assert abs(calibration.camera_model.f - true_lens.f) < 0.5
    expected_plots = {'radius_vs_angle.png', 'incidence_map.png', 'grid_residuals.png'}
    assert expected_plots <= set(os.listdir(plots))
    # An existing --out is never replaced silently.
    before = open(out).read()
    again = run_calibrate('--grid', image_files / 'grid.png', '--out', out, '--quick')
    assert again.returncode != 0 and 'refusing to overwrite' in again.stderr
    assert 'Traceback' not in again.stderr and open(out).read() == before


def test_checkerboard_folder_run(image_files, tmp_path):
    out, summary = tmp_path / 'board.yaml', tmp_path / 'board.json'
    result = run_calibrate('--checkerboard', image_files / 'boards', '--board', '9x6', '--square',
                           '0.04',
                           '--out', out, '--json', summary)
    assert result.returncode == 0, result.stderr
    data = json.load(open(summary))
    assert data['rms_px'] <= 0.2
    names = {view['name']: view for view in data['views']}
    assert 'broken.png' in names and names['broken.png']['status'] != 'detected'
    assert sum(1 for v in data['views'] if v['rms_px'] is not None) >= 6   # per-view figures
    assert 'overall reprojection RMS' in result.stdout
    assert load_calibration(str(out)).svr is None
    # The JSON names the chosen model, its hold-out RMS and a reason for every dropped view.
    assert data['model'] in ('odd_polynomial_equidistant', 'double_sphere')
    assert data['model'] == load_calibration(str(out)).camera_model.to_dict()['model']
    assert 0 < data['holdout_rms_px'] <= 0.2
    assert 'broken.png' in data['dropped_views']
    assert all(data['dropped_views'].get(v['name']) for v in data['views']
               if v['status'] != 'detected' or v['rms_px'] is None)


@pytest.mark.parametrize('args, message', [
    (['--grid', '/nonexistent.png'], 'no such image file'),
    (['--checkerboard', '/nonexistent_folder'], 'expected a folder of images or a bag'),
    (['--checkerboard', '.', '--board', 'nine'], '--board must look like COLSxROWS'),
    ([], 'give --grid'),
    (['--grid', '/nonexistent.png', '--truth', '/nonexistent_truth.yaml'], 'no such image file'),
])
def test_bad_inputs_one_clear_line(tmp_path, args, message):
    result = run_calibrate(*(args + ['--out', tmp_path / 'x.yaml']))
    assert result.returncode != 0
    assert message in result.stderr and 'Traceback' not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert not (tmp_path / 'x.yaml').exists()


@pytest.mark.parametrize('content, message', [
    (None, 'cannot read: No such file'),
    ('grid: [1, 2\n', 'is not valid YAML'),
    ('bag: x\n', 'no grid section'),
    ('grid: {target_points: [[0, 0, 1]], image_points: [[1, 2]], ideal_points: [[1, 2]]}\n',
     'lacks or mangles'),
    ('grid: {target_points: [[0, 0]], image_points: [[1, 2]], ideal_points: [[1, 2]], '
     'ideal_reference: {f: 236, cx: 400, cy: 400}}\n', 'grid truth needs finite'),
])
def test_bad_truth_file_one_clear_line(image_files, tmp_path, content, message):
    truth = tmp_path / 'truth.yaml'
    if content is not None:
        truth.write_text(content)
    result = run_calibrate('--grid', image_files / 'grid.png', '--truth', truth, '--out',
                           tmp_path / 'x.yaml',
                           '--quick')
    assert result.returncode == 2 and message in result.stderr, result.stderr
    assert 'Traceback' not in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert not (tmp_path / 'x.yaml').exists()


def test_image_that_is_not_a_grid(tmp_path):
    noise = np.random.default_rng(0).integers(0, 255, (800, 800, 3), dtype=np.uint8)
    cv2.imwrite(str(tmp_path / 'noise.png'), noise)
    result = run_calibrate('--grid', tmp_path / 'noise.png', '--out',
                           tmp_path / 'x.yaml', '--quick')
    assert result.returncode != 0 and 'Traceback' not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def test_calibration_bag_run(image_files, tmp_path, cylinder_image):
    from builtin_interfaces.msg import Time

    from omni_common.bag_io import BagWriter
    from omni_common.image_codec import bgr_to_image
    bag = tmp_path / 'calib_bag'
    boards = sorted((image_files / 'boards').glob('*.jpg'))
    with BagWriter(str(bag)) as writer:
        writer.add_topic('/calib/cylinder/image_raw', 'sensor_msgs/msg/Image')
        writer.add_topic('/calib/checkerboard/image_raw', 'sensor_msgs/msg/Image')
        writer.write('/calib/cylinder/image_raw', 1,
                     bgr_to_image(cylinder_image[0], Time(sec=0), 'omni_camera_optical_frame'))
        for i, path in enumerate(boards):
            writer.write('/calib/checkerboard/image_raw', 10 + i,
                         bgr_to_image(cv2.imread(str(path)), Time(sec=i + 1),
                                      'omni_camera_optical_frame'))
    out, summary = tmp_path / 'bag.yaml', tmp_path / 'bag.json'
    result = run_calibrate('--bag', bag, '--out', out, '--json', summary)
    assert result.returncode == 0, result.stderr
    data = json.load(open(summary))
    assert data['rms_px'] <= 0.2 and data['rms_source'] == 'checkerboard reprojection'
    assert abs(data['lens_centre']['cx'] - 403.7) < 0.3
    assert len(data['checkerboard']['per_view']) == len(boards)
    not_a_bag = run_calibrate('--bag', image_files, '--out', tmp_path / 'y.yaml')
    assert not_a_bag.returncode != 0 and 'not a rosbag2 bag' in not_a_bag.stderr
