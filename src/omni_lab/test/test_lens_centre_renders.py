"""The lens centre on cylinder images rendered for an off-centre lens, JPEG-compressed."""
import numpy as np

from omni_calib.fisheye_model import FisheyeModel
from omni_calib.lens_centre import estimate_lens_centre


def test_off_centre_lens_and_jpeg():
    from omni_sim.calibration_scenes import render_cylinder
    lens = FisheyeModel(f=230.0, cx=391.3, cy=409.8, k=[0.01], width=800, height=800)
    image, truth = render_cylinder(lens, seed=5, supersample=2, jpeg_quality=85,
                                   rig={'n_lines': 12})
    result = estimate_lens_centre(image)
    assert np.linalg.norm(result.centre - truth['principal_point']) < 0.3
