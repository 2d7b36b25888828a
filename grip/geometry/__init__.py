"""Geometry helpers: rotations (6D, matrix, axis-angle)."""
