# The closed-loop test path: a 2 m x 1.5 m rectangle in the paper's room, counter-clockwise,
# starting and ending at (-0.2, 0.6) heading +X (beacon A at the origin, B at (1.67, 0)).
frame_id: map
closed: true
waypoints:
  - [-0.2, 0.6]
  - [1.8, 0.6]
  - [1.8, 2.1]
  - [-0.2, 2.1]
