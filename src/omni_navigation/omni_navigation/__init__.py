"""Navigation for the omni-vision AGV: odometry/beacon pose fusion (EKF), path following, operation modes, obstacle stop, closed-loop simulation."""
