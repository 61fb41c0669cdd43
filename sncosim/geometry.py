"""Geometry helpers: angles, oriented boxes, separating-axis overlap, polylines/Frenet frames.

All functions are pure and vectorised over leading dimensions where stated. Units: m, rad.
"""

from __future__ import annotations

import numpy as np


def wrap_angle(theta: np.ndarray | float) -> np.ndarray | float:
    """Wrap angles to (-pi, pi]."""
    return np.arctan2(np.sin(theta), np.cos(theta))


def box_corners(x, y, theta, length, width) -> np.ndarray:
    """Corners of oriented boxes centred at (x, y), shape (..., 4, 2), counter-clockwise.

    Inputs broadcast against each other.
    """
    arrays = (np.asarray(v, dtype=float) for v in (x, y, theta, length, width))
    x, y, theta, length, width = np.broadcast_arrays(*arrays)
    c, s = np.cos(theta), np.sin(theta)
    hl, hw = length / 2.0, width / 2.0
    local = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], dtype=float)  # (4, 2) in (l, w) units
    lx = local[:, 0] * hl[..., None]
    ly = local[:, 1] * hw[..., None]
    cx = x[..., None] + lx * c[..., None] - ly * s[..., None]
    cy = y[..., None] + lx * s[..., None] + ly * c[..., None]
    return np.stack([cx, cy], axis=-1)


def rear_axle_to_center(x, y, theta, center_offset: float):
    """Shift rear-axle poses forward by ``center_offset`` (m) to the box centre."""
    return x + center_offset * np.cos(theta), y + center_offset * np.sin(theta)


def boxes_overlap(ax, ay, ath, a_half_length, a_half_width, bx, by, bth, b_half_length, b_half_width,
                  margin: float = 0.0) -> np.ndarray:
    """Separating-axis test for oriented boxes A and B given by centre (m), heading (rad) and half
    extents (m); arrays that broadcast. Boxes closer than ``margin`` (m) along every one of the four
    axes count as overlapping (a conservative, axis-wise inflation). Returns a boolean array."""
    dx, dy = bx - ax, by - ay
    ca, sa, cb, sb = np.cos(ath), np.sin(ath), np.cos(bth), np.sin(bth)
    c_ab = np.abs(ca * cb + sa * sb)  # |u_a·u_b| = |v_a·v_b|
    s_ab = np.abs(ca * sb - sa * cb)  # |u_a·v_b| = |v_a·u_b|
    al, aw, bl, bw = a_half_length, a_half_width, b_half_length, b_half_width
    sep = np.abs(dx * ca + dy * sa) > al + bl * c_ab + bw * s_ab + margin
    sep |= np.abs(-dx * sa + dy * ca) > aw + bl * s_ab + bw * c_ab + margin
    sep |= np.abs(dx * cb + dy * sb) > bl + al * c_ab + aw * s_ab + margin
    sep |= np.abs(-dx * sb + dy * cb) > bw + al * s_ab + aw * c_ab + margin
    return ~sep


def polyline_arclength(points: np.ndarray) -> np.ndarray:
    """Cumulative arc length (N,) of a (N, 2) polyline, starting at 0."""
    if len(points) == 0:
        return np.zeros(0)
    seg = np.hypot(*np.diff(points, axis=0).T)
    return np.concatenate([[0.0], np.cumsum(seg)])


def project_to_polyline(points: np.ndarray, line: np.ndarray, arclength: np.ndarray | None = None):
    """Project points (M, 2) onto a polyline (N, 2).

    Returns (s, d, seg_index): arc length of the foot point (M,), signed lateral offset
    (M,, positive to the left of the direction of travel) and the segment index (M,).
    """
    points = np.atleast_2d(np.asarray(points, dtype=float))
    line = np.asarray(line, dtype=float)
    if arclength is None:
        arclength = polyline_arclength(line)
    if len(line) < 2:
        diff = points - line[0]
        return np.zeros(len(points)), np.hypot(diff[:, 0], diff[:, 1]), np.zeros(len(points), dtype=int)
    p0 = line[:-1]
    seg = line[1:] - p0  # (N-1, 2)
    seg_len2 = np.maximum((seg**2).sum(-1), 1e-12)
    rel = points[:, None, :] - p0[None]  # (M, N-1, 2)
    u = np.clip((rel * seg[None]).sum(-1) / seg_len2[None], 0.0, 1.0)
    foot = p0[None] + u[..., None] * seg[None]
    dist2 = ((points[:, None, :] - foot) ** 2).sum(-1)
    k = np.argmin(dist2, axis=1)
    idx = np.arange(len(points))
    s = arclength[k] + u[idx, k] * np.sqrt(seg_len2[k])
    cross = seg[k, 0] * rel[idx, k, 1] - seg[k, 1] * rel[idx, k, 0]
    d = np.where(cross >= 0.0, 1.0, -1.0) * np.sqrt(dist2[idx, k])  # collinear (beyond an end): + side
    return s, d, k


def project_to_extended_polyline(points: np.ndarray, line: np.ndarray, arclength: np.ndarray | None = None):
    """project_to_polyline on the polyline extended straight beyond both ends: a point whose foot
    falls before the first vertex (after the last) is measured along the first (last) segment, s < 0
    (s > length) and d its perpendicular offset, not the distance to the end point. Returns (s, d, k)."""
    points = np.atleast_2d(np.asarray(points, dtype=float))
    line = np.asarray(line, dtype=float)
    if arclength is None:
        arclength = polyline_arclength(line)
    s, d, k = project_to_polyline(points, line, arclength)
    if len(line) < 2:
        return s, d, k
    for end, (a, b, k_end, s_end) in enumerate(((line[0], line[1], 0, 0.0),
                                                (line[-2], line[-1], len(line) - 2, float(arclength[-1])))):
        seg = b - a
        length = float(np.hypot(*seg))
        if length < 1e-9:
            continue
        ux, uy = seg / length
        rel = points - (a if end == 0 else b)
        along = rel[:, 0] * ux + rel[:, 1] * uy
        beyond = (along < 0.0) & (s <= s_end + 1e-9) if end == 0 else (along > 0.0) & (s >= s_end - 1e-9)
        if beyond.any():
            s = np.where(beyond, s_end + along, s)
            d = np.where(beyond, ux * rel[:, 1] - uy * rel[:, 0], d)
            k = np.where(beyond, k_end, k)
    return s, d, k


def interpolate_polyline(line: np.ndarray, arclength: np.ndarray, s: np.ndarray):
    """Points (M, 2) and headings (M,) at arc lengths ``s`` along a polyline (clamped to its ends,
    extrapolated straight beyond them)."""
    s = np.asarray(s, dtype=float)
    seg = np.diff(line, axis=0)
    headings = np.arctan2(seg[:, 1], seg[:, 0])
    k = np.clip(np.searchsorted(arclength, s, side="right") - 1, 0, len(seg) - 1)
    ds = s - arclength[k]
    hx, hy = np.cos(headings[k]), np.sin(headings[k])
    pts = line[k] + np.stack([hx * ds, hy * ds], axis=-1)
    return pts, headings[k]
