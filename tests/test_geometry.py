"""Geometry helpers: boxes, separating axes, projection onto polylines."""

from __future__ import annotations

import numpy as np

from sncosim.geometry import boxes_overlap, interpolate_polyline, polyline_arclength, project_to_polyline


def test_projection_signs_and_collinear_points_beyond_the_ends():
    line = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])
    s, d, _ = project_to_polyline(np.array([[5.0, 2.0], [5.0, -2.0], [-4.9, 0.0], [10.0, 14.0]]), line)
    assert np.allclose(s, [5.0, 5.0, 0.0, 20.0])
    assert np.allclose(d, [2.0, -2.0, 4.9, 4.0])  # collinear beyond an end: the true distance, not 0


def test_interpolation_extrapolates_straight():
    line = np.array([[0.0, 0.0], [10.0, 0.0]])
    pts, heading = interpolate_polyline(line, polyline_arclength(line), np.array([5.0, 12.0]))
    assert np.allclose(pts, [[5.0, 0.0], [12.0, 0.0]]) and np.allclose(heading, 0.0)


def test_box_overlap_with_rotation_and_margin():
    a = (0.0, 0.0, 0.0, 2.0, 1.0)  # centre x, y, heading, half length, half width
    assert boxes_overlap(*a, 3.9, 0.0, 0.0, 2.0, 1.0)
    assert not boxes_overlap(*a, 4.1, 0.0, 0.0, 2.0, 1.0)
    assert boxes_overlap(*a, 4.1, 0.0, 0.0, 2.0, 1.0, margin=0.2)
    # a box rotated by 45 degrees whose corner pokes into the other
    assert boxes_overlap(*a, 2.0 + np.sqrt(2) - 0.1, 0.0, np.pi / 4, 1.0, 1.0)
    assert not boxes_overlap(*a, 2.0 + np.sqrt(2) + 0.1, 0.0, np.pi / 4, 1.0, 1.0)
