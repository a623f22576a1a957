"""
Fisheye lens calibration and the rectifier node.

Lens centre, SVR mapping, radius-to-angle model, checkerboard.
"""
