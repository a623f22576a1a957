"""The calibration's parameter covariance: its fit, its file section, what it means at a pixel."""
import numpy as np
import pytest
import yaml

from omni_calib.calibration_file import CalibrationFileError, load_calibration, save_calibration
from omni_calib.calibration_uncertainty import (CovarianceGrid, PixelUncertainty,
                                                parameter_covariance)
from omni_calib.double_sphere import DoubleSphereModel
from omni_calib.fisheye_model import FisheyeModel

FISHEYE = FisheyeModel(f=236.0, cx=403.7, cy=396.2, k=[0.018, -0.0021])
DOUBLE_SPHERE = DoubleSphereModel(198.0, 198.5, 401.3, 398.6, -0.2, 0.59)


def random_covariance(n, seed, scale):
    rng = np.random.default_rng(seed)
    root = rng.normal(size=(n, n)) * scale[:, None]
    return root @ root.T / n


def test_the_least_squares_covariance_is_the_textbook_one():
    """A straight line fit: s^2 (X^T X)^-1 exactly (the problem is linear)."""
    rng = np.random.default_rng(3)
    x = np.linspace(0.0, 10.0, 50)
    y = 1.5 + 0.3 * x + rng.normal(0.0, 0.2, x.size)
    design = np.column_stack([np.ones_like(x), x])
    fit = np.linalg.lstsq(design, y, rcond=None)[0]
    residual = y - design @ fit
    expected = np.linalg.inv(design.T @ design) * (residual @ residual) / (x.size - 2)
    got = parameter_covariance(lambda p: design @ p - y, fit)
    np.testing.assert_allclose(got, expected, rtol=1e-6)


@pytest.mark.parametrize('model, scale', [
    (FISHEYE, np.array([0.03, 0.02, 0.02, 5e-4, 3e-4])),
    (DOUBLE_SPHERE, np.array([0.08, 0.08, 0.02, 0.02, 3e-4, 1e-4])),
])
def test_the_pixel_covariance_is_what_sampled_lenses_give(model, scale):
    """
    Sample lenses from the covariance, image each pixel's true ray through them.

    The spread of those pixels (Monte Carlo, no linearisation) is J S J^T within sampling noise.
    """
    uncertainty = PixelUncertainty(model, random_covariance(len(scale), 1, scale))
    pixels = np.array([[450.0, 380.0], [250.0, 520.0], [640.0, 610.0], [700.0, 400.0]])
    rays = model.pixel_to_ray(pixels)
    rng = np.random.default_rng(2)
    samples = rng.multivariate_normal(uncertainty.params, uncertainty.covariance, 4000)
    imaged = np.stack([uncertainty.family.project(p, rays) for p in samples])
    predicted = uncertainty.covariance_at(pixels)
    for i in range(len(pixels)):
        empirical = np.cov(imaged[:, i, :].T)
        np.testing.assert_allclose(empirical, predicted[i], rtol=0.1,
                                   atol=0.05 * np.abs(predicted[i]).max())


def test_the_grid_reads_the_covariance_between_its_nodes():
    uncertainty = PixelUncertainty(DOUBLE_SPHERE, random_covariance(
        6, 4, np.array([0.08, 0.08, 0.02, 0.02, 3e-4, 1e-4])))
    grid = CovarianceGrid(uncertainty, 800, 800)
    rng = np.random.default_rng(5)
    pixels = rng.uniform(150.0, 650.0, size=(20, 2))
    exact = uncertainty.covariance_at(pixels)
    for pixel, expected in zip(pixels, exact):
        np.testing.assert_allclose(grid.at(*pixel), expected, rtol=0.02,
                                   atol=0.01 * np.abs(expected).max())
    assert not grid.at(-5.0, 10.0).any() and not grid.at(float('nan'), 3.0).any()


def test_two_pixels_calibration_errors_are_correlated_as_sampled_lenses_give():
    """
    One parameter error moves every beacon's image: the covariance between two pixels.

    Sampled lenses image two rays; the empirical cross-covariance of the two pixels is what
    the grid's ``between`` says (Monte Carlo, no linearisation), and ``between(p, p)`` is
    ``at(p)``.
    """
    scale = np.array([0.08, 0.08, 0.02, 0.02, 3e-4, 1e-4])
    uncertainty = PixelUncertainty(DOUBLE_SPHERE, random_covariance(6, 4, scale))
    grid = CovarianceGrid(uncertainty, 800, 800)
    pairs = [([450.0, 380.0], [520.0, 300.0]), ([250.0, 520.0], [640.0, 610.0])]
    rng = np.random.default_rng(7)
    samples = rng.multivariate_normal(uncertainty.params, uncertainty.covariance, size=4000)
    for first, second in pairs:
        rays = DOUBLE_SPHERE.pixel_to_ray(np.array([first, second]))
        imaged = np.stack([uncertainty.family.project(p, rays) for p in samples])
        empirical = np.cov(np.hstack([imaged[:, 0], imaged[:, 1]]).T)[:2, 2:]
        predicted = grid.between(first, second)
        np.testing.assert_allclose(empirical, predicted, rtol=0.15,
                                   atol=0.05 * np.abs(predicted).max())
        np.testing.assert_allclose(grid.between(first, first), grid.at(*first))


@pytest.fixture
def saved(tmp_path):
    path = str(tmp_path / 'lens.yaml')
    covariance = random_covariance(6, 6, np.array([0.08, 0.08, 0.02, 0.02, 3e-4, 1e-4]))
    save_calibration(path, DOUBLE_SPHERE, covariance=covariance)
    return path, covariance


def test_the_covariance_round_trips_through_the_file(saved):
    path, covariance = saved
    uncertainty = load_calibration(path).uncertainty
    np.testing.assert_allclose(uncertainty.covariance, covariance, rtol=1e-12)
    assert list(uncertainty.parameter_std) == ['fx', 'fy', 'cx', 'cy', 'xi', 'alpha']
    save_calibration(path, DOUBLE_SPHERE, overwrite=True)
    assert load_calibration(path).uncertainty is None          # not known: none


def _set(key, value):
    return lambda section: section.update({key: value})


def _entry(row, col, value):
    def mutate(section):
        section['matrix'][row][col] = value
    return mutate


@pytest.mark.parametrize('mutate, message', [
    (_set('parameters', ['f', 'cx', 'cy', 'xi', 'alpha', 'fy']), 'parameters must be'),
    (_set('matrix', [[1.0]]), 'must be a 6x6 list'),
    (_entry(0, 1, 'x'), 'must be a 6x6 list of finite numbers'),
    (_entry(0, 1, float('inf')), 'finite numbers'),
    (_entry(0, 1, 1.0), 'symmetric'),
    (lambda s: s.update(matrix=(-np.eye(6)).tolist()), 'positive semi-definite'),
    (lambda s: s.clear(), 'parameters must be'),
])
def test_a_bad_covariance_section_is_refused_with_reason(saved, mutate, message):
    path, _ = saved
    document = yaml.safe_load(open(path))
    mutate(document['camera_model_covariance'])
    with open(path, 'w') as stream:
        yaml.safe_dump(document, stream)
    with pytest.raises(CalibrationFileError, match=message):
        load_calibration(path)
