"""Lane-keeping of a planner: heading creep and lateral offset on straight roads (pure metrics).

:func:`offsets` / :func:`lane_keeping` measure rear-axle states against a route centre line;
:func:`straight_scene` is the drift micro-test's scene (a one-lane ``netgenerate`` grid the model
never saw, its straight middle row). The closed-loop run is ``python scripts/ml_drift.py`` (it needs
the runner and the planners, which sncosim.ml must not import: DESIGN.md's package layering).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from sncosim.geometry import polyline_arclength, project_to_polyline, wrap_angle

STRAIGHT_WINDOW_M = 15.0  # m each side of the foot point over which the route must be straight
STRAIGHT_MAX_TURN_RAD = 0.02  # rad: route heading change over that window still counted as straight
# the straight middle row of a 3 x 3 netgenerate grid (sncosim.networks "grid"): 120 + 3 x 160 + 120 m
GRID_STRAIGHT_ROUTE = ("left1A1", "A1B1", "B1C1", "C1right1")


@dataclass(frozen=True)
class LaneKeeping:
    """Lateral offset (m, + = left of the route centre line) and heading error (rad) of the rear
    axle on the straight parts of the route, over ``steps`` steps of which ``straight`` counted."""

    steps: int
    straight: int
    offset_mean_m: float
    offset_abs_p95_m: float
    offset_abs_max_m: float
    heading_err_mean_rad: float
    heading_err_abs_max_rad: float
    final_offset_m: float
    final_heading_err_rad: float


def _route_heading(line: np.ndarray, arc: np.ndarray, s: np.ndarray) -> np.ndarray:
    seg = np.diff(line, axis=0)
    h = np.unwrap(np.arctan2(seg[:, 1], seg[:, 0]))
    k = np.clip(np.searchsorted(arc, s, side="right") - 1, 0, len(seg) - 1)
    return h[k], h


def offsets(ego: np.ndarray, route_centerline: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(lateral offset (m, + = left), heading error (rad), straight mask) of rear-axle states ``ego``
    (N, >= 3: x, y, theta) against a route centre line (R, 2). A step counts as straight when the
    route heading changes by at most STRAIGHT_MAX_TURN_RAD within STRAIGHT_WINDOW_M before and
    after its foot point."""
    line = np.asarray(route_centerline, dtype=float)
    arc = polyline_arclength(line)
    ego = np.asarray(ego, dtype=float)
    s, d, _ = project_to_polyline(ego[:, :2], line, arc)
    h_at, _ = _route_heading(line, arc, s)
    herr = wrap_angle(ego[:, 2] - h_at)
    lo, _ = _route_heading(line, arc, np.maximum(s - STRAIGHT_WINDOW_M, 0.0))
    hi, _ = _route_heading(line, arc, np.minimum(s + STRAIGHT_WINDOW_M, arc[-1]))
    straight = (np.abs(hi - h_at) <= STRAIGHT_MAX_TURN_RAD) & (np.abs(h_at - lo) <= STRAIGHT_MAX_TURN_RAD)
    return d, herr, straight


def lane_keeping(ego: np.ndarray, route_centerline: np.ndarray) -> LaneKeeping:
    """Lane-keeping figures of rear-axle states ``ego`` on a route centre line (see :func:`offsets`)."""
    d, herr, straight = offsets(ego, route_centerline)
    ds, hs = d[straight], herr[straight]
    nan = math.nan
    return LaneKeeping(
        steps=len(d),
        straight=int(straight.sum()),
        offset_mean_m=float(ds.mean()) if len(ds) else nan,
        offset_abs_p95_m=float(np.percentile(np.abs(ds), 95)) if len(ds) else nan,
        offset_abs_max_m=float(np.abs(ds).max()) if len(ds) else nan,
        heading_err_mean_rad=float(hs.mean()) if len(hs) else nan,
        heading_err_abs_max_rad=float(np.abs(hs).max()) if len(hs) else nan,
        final_offset_m=float(d[-1]) if len(d) else nan,
        final_heading_err_rad=float(herr[-1]) if len(herr) else nan,
    )


def straight_scene(out_dir: Path, speed: float, seed: int, duration_s: float, lanes: int = 1):
    """A generated one-lane grid (``sncosim.networks.generate``) and the Scene of its straight row."""
    from sncosim.networks import GeneratedSpec, generate
    from sncosim.scenario import load_scenes

    name = f"straight{seed}_{int(round(speed))}_{lanes}"
    scen = Path(out_dir) / f"{name}.toml"
    if not scen.is_file():
        scen = generate(GeneratedSpec(name=name, kind="grid", lanes=lanes, speed=speed, junctions="priority",
                                      seed=seed, period=6.0), Path(out_dir))
    scene = load_scenes(scen)[0]
    return replace(scene, ego_route=GRID_STRAIGHT_ROUTE, duration_s=duration_s, warmup_s=20.0)
