bag: stress_occlusion_short
beacons:
- colour_bgr: [40.0, 40.0, 220.0]
  name: a
  position: [0.0, 0.0, 2.43]
  radius: 0.08
- colour_bgr: [220.0, 90.0, 30.0]
  name: b
  position: [1.67, 0.0, 2.46]
  radius: 0.08
camera:
  cx: 403.7
  cy: 396.2
  f: 236.0
  height: 800
  k: [0.018, -0.0021]
  max_incidence_deg: 92.5
  model: odd_polynomial_equidistant
  width: 800
dropped_frames: []
frames: {count: 10, first: 28, last: 37}
fully_hidden: [3.0, 3.5]
lens_height: 0.88
occluded_beacon: a
purpose: '1 s excerpt (2.8-3.7 s): beacon A hidden for 0.5 s (3.0-3.5 s), sliding in/out over 0.2 s'
rate_hz: 10.0
scene:
  beacons:
  - colour: [40, 40, 220]
    name: a
    position: [0.0, 0.0, 2.43]
    radius: 0.08
  - colour: [220, 90, 30]
    name: b
    position: [1.67, 0.0, 2.46]
    radius: 0.08
  camera:
    cx: 403.7
    cy: 396.2
    f: 236.0
    height: 800
    k: [0.018, -0.0021]
    max_incidence_deg: 92.5
    model: odd_polynomial_equidistant
    width: 800
  ceiling:
    fixture_colour: [242, 244, 244]
    fixtures:
    - position: [0.9, 0.6]
      radius: 0.09
    - position: [-0.6, 0.9]
      radius: 0.09
    - position: [2.7, 0.0]
      radius: 0.09
    - position: [1.2, -0.6]
      radius: 0.09
    - position: [1.2, 3.3]
      radius: 0.09
    - position: [-0.6, -3.0]
      radius: 0.09
    - position: [2.4, -3.0]
      radius: 0.09
    - position: [2.4, 3.0]
      radius: 0.09
    - position: [0.0, -1.2]
      radius: 0.09
    grout_colour: [140, 142, 145]
    grout_width: 0.015
    light_panels:
    - [0.3, 1.5, 0.9, 2.7]
    - [1.5, -2.7, 2.1, -1.5]
    - [-0.9, -2.7, -0.3, -1.5]
    - [-0.9, 2.1, -0.3, 3.3]
    - [2.1, 1.5, 2.7, 2.7]
    - [0.3, -1.5, 0.9, -0.3]
    panel_colour: [252, 252, 250]
    tile_colour: [196, 200, 203]
    tile_offset: [0.3, 0.3]
    tile_size: 0.6
  decoys: []
  lens_height: 0.88
  occluders:
  - colour: [58, 60, 64]
    height: 1.9
    keyframes:
    - [2.8, 0.837629, 0.189522]
    - [2.9, 0.687691, 0.35559]
    - [3.0, 0.53795, 0.521857]
    - [3.1, 0.545666, 0.527417]
    - [3.2, 0.553538, 0.533158]
    - [3.3, 0.561545, 0.539072]
    - [3.4, 0.569666, 0.54515]
    - [3.5, 0.577881, 0.551385]
    - [3.6, 0.428888, 0.718664]
    - [3.7, 0.279948, 0.886082]
    radius: 0.15
  room:
    ceiling_height: 2.7
    floor_colour: [110, 118, 122]
    skirting_colour: [70, 75, 80]
    skirting_height: 0.1
    wall_colour: [178, 186, 190]
    x_range: [-1.5, 3.0]
    y_range: [-3.9, 3.9]
  sensor:
    blur_step_px: 0.5
    exposure_gain:
    - [0.0, 1.0]
    exposure_time: 0.01
    max_blur_subframes: 9
    motion_blur: true
    noise_sigma: 2.0
    seed: 769952967
    vignetting: 0.3
stamp_origin_ns: 1700000000000000000
waypoints:
- {frame: 10, heading_deg: 45.0, in_bag: false, index: 1, stamp_ns: 1700000001000000000, x: 1.31, y: 1.35}
- {frame: 48, heading_deg: 68.0, in_bag: false, index: 2, stamp_ns: 1700000004800000000, x: 2.0, y: 1.88}
- {frame: 88, heading_deg: 74.0, in_bag: false, index: 3, stamp_ns: 1700000008800000000, x: 2.46, y: 2.67}
- {frame: 115, heading_deg: 144.0, in_bag: false, index: 4, stamp_ns: 1700000011500000000, x: 2.34, y: 2.93}
- {frame: 164, heading_deg: 162.0, in_bag: false, index: 5, stamp_ns: 1700000016400000000, x: 1.35, y: 3.45}
- {frame: 206, heading_deg: 271.0, in_bag: false, index: 6, stamp_ns: 1700000020600000000, x: 0.66, y: 3.0}
- {frame: 261, heading_deg: 135.0, in_bag: false, index: 7, stamp_ns: 1700000026100000000, x: 0.0, y: 1.94}
- {frame: 309, heading_deg: 137.0, in_bag: false, index: 8, stamp_ns: 1700000030900000000, x: -0.92, y: 1.33}
