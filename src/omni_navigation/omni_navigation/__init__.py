"""
Navigation for the omni-vision AGV.

Odometry/beacon pose fusion (EKF), path following, operation modes, obstacle stop, closed-loop
simulation.
"""
