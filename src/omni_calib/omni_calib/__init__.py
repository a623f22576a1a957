"""Fisheye lens calibration (lens centre, SVR mapping, radius-to-angle model, checkerboard) and the rectifier node."""
