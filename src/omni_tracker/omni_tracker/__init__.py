"""Circular Hough beacon detection and colour-histogram particle-filter beacon tracking."""
