"""Fisheye scene simulator of the paper's room and the bag library generator."""
