# The paper's experiment room (§6), as the simulator renders it. Units: metres, radians unless a
# key says _deg, colours BGR 0..255, times in seconds. Frame: `map` (origin at beacon A's floor
# point, +X toward beacon B, +Z up). Loaded by omni_sim.scene.load_scene (validated on load).

# The simulator's TRUE lens (what calibration must recover): equidistant r = f*omega plus odd
# radial terms, principal point off the image centre; r(92.5 deg) = 393 px stays inside 800x800.
camera:
  model: odd_polynomial_equidistant
  f: 236.0
  cx: 403.7
  cy: 396.2
  k: [0.018, -0.0021]
  width: 800
  height: 800
  max_incidence_deg: 92.5

lens_height: 0.88

# The paper's area is "about 30 m^2"; the room is symmetric about the AB line so the mirrored
# experiments (y -> -y) fit too: 4.5 m x 7.8 m = 35 m^2.
room:
  x_range: [-1.5, 3.0]
  y_range: [-3.9, 3.9]
  ceiling_height: 2.70
  wall_colour: [178, 186, 190]
  skirting_colour: [70, 75, 80]
  skirting_height: 0.10
  floor_colour: [110, 118, 122]

ceiling:
  tile_size: 0.60
  # Grid lines sit at tile_offset + k*tile_size: beacon A hangs under a tile centre.
  tile_offset: [0.30, 0.30]
  tile_colour: [196, 200, 203]
  grout_colour: [140, 142, 145]
  grout_width: 0.015
  # Light panels (rectangles [x0, y0, x1, y1] on the ceiling) are near-saturated white.
  panel_colour: [252, 252, 250]
  light_panels:
    - [0.30, 1.50, 0.90, 2.70]
    - [1.50, -2.70, 2.10, -1.50]
    - [-0.90, -2.70, -0.30, -1.50]
    - [-0.90, 2.10, -0.30, 3.30]
    - [2.10, 1.50, 2.70, 2.70]
    - [0.30, -1.50, 0.90, -0.30]
  # Round white downlights: the Hough detector's distractors (about a beacon's size).
  fixture_colour: [242, 244, 244]
  fixtures:
    - {position: [0.90, 0.60], radius: 0.09}
    - {position: [-0.60, 0.90], radius: 0.09}
    - {position: [2.70, 0.00], radius: 0.09}
    - {position: [1.20, -0.60], radius: 0.09}
    - {position: [1.20, 3.30], radius: 0.09}
    - {position: [-0.60, -3.00], radius: 0.09}
    - {position: [2.40, -3.00], radius: 0.09}
    - {position: [2.40, 3.00], radius: 0.09}
    - {position: [0.00, -1.20], radius: 0.09}

# Beacon order is the truth order [A, B] of /ground_truth/beacon_pixels.
beacons:
  - {name: a, position: [0.00, 0.00, 2.43], radius: 0.08, colour: [40, 40, 220]}
  - {name: b, position: [1.67, 0.00, 2.46], radius: 0.08, colour: [220, 90, 30]}

# Spheres of a beacon's hue that are NOT beacons (empty here; the decoy stress bag adds one).
decoys: []

# Horizontal discs (a carried board, a hand) moving piecewise-linearly through keyframes
# [t, x, y]; absent outside the keyframes' time span. Empty here; the occlusion stress adds one.
occluders: []

sensor:
  noise_sigma: 2.0            # grey levels, Gaussian, per channel
  vignetting: 0.30            # gain falls as 1 - vignetting*(omega/omega_max)^2
  exposure_time: 0.010        # s; motion blur integrates the pose over it
  motion_blur: true
  blur_step_px: 0.5           # one sub-frame per this much image motion
  max_blur_subframes: 9
  # Exposure gain schedule [[t, gain], ...], piecewise linear, held constant past the ends.
  exposure_gain: [[0.0, 1.0]]
  seed: 0
