"""Calibration file: round trip, no silent overwrite, clear refusal of malformed/hostile files."""
import os

import numpy as np
import pytest
import yaml

from omni_calib.calibration_file import (CalibrationFileError, load_calibration, load_camera_model,
                                         npz_path_for, save_calibration)
from omni_calib.fisheye_model import FisheyeModel
from omni_calib.svr_mapping import SvrDirection, SvrMapping

LENS = FisheyeModel(f=236.0, cx=403.7, cy=396.2, k=[0.018, -0.0021])


def small_svr(seed=0):
    rng = np.random.default_rng(seed)

    def direction():
        return SvrDirection([rng.normal(size=(5, 2)), rng.normal(size=(6, 2))],
                            [rng.normal(size=5), rng.normal(size=6)], rng.normal(size=2),
                            np.array([0.5, 1.0]), np.array([400.0, 400.0]), 390.0)
    return SvrMapping(direction(), direction(), 236.0, np.array([403.7, 396.2]))


@pytest.fixture
def saved(tmp_path):
    path = str(tmp_path / 'lens.yaml')
    save_calibration(path, LENS, svr=small_svr(), lens_centre={'cx': 403.7, 'cy': 396.2},
                     figures={'rms_px': np.float64(0.07)})
    return path


def test_round_trip(saved):
    calibration = load_calibration(saved)
    assert calibration.camera_model.to_dict() == LENS.to_dict()
    points = np.array([[100.0, 200.0], [403.7, 396.2], [700.0, 390.0]])
    np.testing.assert_allclose(calibration.svr.to_ideal(points), small_svr().to_ideal(points))
    np.testing.assert_allclose(calibration.svr.to_fisheye(points), small_svr().to_fisheye(points))
    assert calibration.figures['rms_px'] == 0.07
    model = load_camera_model(saved)
    rays = model.pixel_to_ray(points)
    np.testing.assert_allclose(model.ray_to_pixel(rays), points, atol=1e-9)
    text = open(saved).read()
    assert 'schema_version: 3' in text and 'camera_model' in text   # human-readable


def test_residual_form_round_trip(tmp_path):
    """
    A mapping that learned the radial model's residual keeps its base model in the arrays.

    Files without one (the displacement form) still load as before (test_round_trip).
    """
    residual = small_svr()
    residual.base = FisheyeModel(f=236.2, cx=403.6, cy=396.3, k=[0.017, -0.002])
    path = str(tmp_path / 'lens.yaml')
    save_calibration(path, LENS, svr=residual)
    loaded = load_calibration(path).svr
    assert loaded.base is not None and loaded.base.to_dict() == residual.base.to_dict()
    points = np.array([[100.0, 200.0], [403.7, 396.2], [700.0, 390.0]])
    np.testing.assert_allclose(loaded.to_ideal(points), residual.to_ideal(points))
    np.testing.assert_allclose(loaded.to_fisheye(points), residual.to_fisheye(points))
    # The base model really is applied: without it the same SVR arrays map elsewhere.
    assert np.abs(loaded.to_ideal(points) - small_svr().to_ideal(points)).max() > 0.1
    npz = npz_path_for(path)
    np.savez(npz, **dict(np.load(npz), base_model=np.array([236.0, 403.7])))
    with pytest.raises(CalibrationFileError, match='base_model must be'):
        load_calibration(path)


def test_refuses_to_overwrite(saved):
    with pytest.raises(FileExistsError, match='refusing to overwrite'):
        save_calibration(saved, LENS)
    save_calibration(saved, LENS, overwrite=True)
    assert load_calibration(saved).svr is None


def rewrite(path, mutate):
    document = yaml.safe_load(open(path))
    mutate(document)
    with open(path, 'w') as stream:
        yaml.safe_dump(document, stream)


@pytest.mark.parametrize('mutate, message', [
    (lambda d: d.update(schema_version=7), 'schema_version must be one of 1, 2, 3'),
    (lambda d: d.pop('camera_model'), 'missing section camera_model'),
    (lambda d: d['camera_model'].pop('f'), "missing field 'f'"),
    (lambda d: d['camera_model'].update(f='wide'), 'camera_model.f must be a number'),
    (lambda d: d['camera_model'].update(cx=5000.0), r'camera_model.cx = 5000.0 is outside'),
    (lambda d: d['camera_model'].update(f=float('nan')), 'camera_model.f = nan is outside'),
    (lambda d: d['camera_model'].update(k=[-0.5]), 'non-monotonic'),
    (lambda d: d['camera_model'].update(k='abc'), 'camera_model.k must be a list'),
    (lambda d: d['camera_model'].update(model='pinhole'), 'camera_model.model must be'),
    (lambda d: d['svr'].update(arrays='../../etc/passwd'), 'bare .npz file name'),
    (lambda d: d['svr'].update(f_ideal=-3), 'svr.f_ideal = -3 is outside'),
])
def test_malformed_yaml_is_refused_with_reason(saved, mutate, message):
    rewrite(saved, mutate)
    with pytest.raises(CalibrationFileError, match=message):
        load_calibration(saved)


def test_hostile_yaml_never_executes(tmp_path):
    marker = tmp_path / 'pwned'
    path = tmp_path / 'evil.yaml'
    path.write_text(
        'schema_version: 1\ncamera_model: !!python/object/apply:os.system ["touch %s"]\n' % marker)
    with pytest.raises(CalibrationFileError, match='not valid YAML'):
        load_calibration(str(path))
    assert not marker.exists()
    path.write_text('- just\n- a list\n')
    with pytest.raises(CalibrationFileError, match='top level must be a mapping'):
        load_camera_model(str(path))
    path.write_bytes(b'\x00\xff\xfe garbage')
    with pytest.raises(CalibrationFileError):
        load_calibration(str(path))
    with pytest.raises(CalibrationFileError, match='cannot read'):
        load_calibration(str(tmp_path / 'missing.yaml'))


def test_bad_npz_is_refused(saved):
    npz = npz_path_for(saved)
    arrays = dict(np.load(npz))
    # Pickled object array: np.load(allow_pickle=False) refuses it.
    np.savez(npz, **dict(arrays, forward_gamma=np.array([{'x': 1}], dtype=object)))
    with pytest.raises(CalibrationFileError, match='unreadable or holds non-numeric'):
        load_calibration(saved)
    np.savez(npz, **dict(arrays, forward_dual_coef_x=np.ones(3)))
    with pytest.raises(CalibrationFileError, match='dual_coef_x has 3 entries for 5'):
        load_calibration(saved)
    np.savez(npz, **dict(arrays, inverse_support_vectors_y=np.ones((6, 3))))
    with pytest.raises(CalibrationFileError, match=r'must be \(n, 2\)'):
        load_calibration(saved)
    np.savez(npz, **dict(arrays, inverse_intercept=np.array([np.nan, 0.0])))
    with pytest.raises(CalibrationFileError, match='finite'):
        load_calibration(saved)
    reduced = dict(arrays)
    reduced.pop('forward_support_vectors_x')
    np.savez(npz, **reduced)
    with pytest.raises(CalibrationFileError, match='lacks forward_support_vectors_x'):
        load_calibration(saved)
    os.remove(npz)
    with pytest.raises(CalibrationFileError, match='SVR arrays file .* cannot read'):
        load_calibration(saved)
    # The camera model alone does not need the SVR arrays.
    assert load_camera_model(saved).f == 236.0
