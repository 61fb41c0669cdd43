"""Distance driven in an episode: the exposure the event rates are normalised by."""

from __future__ import annotations

import numpy as np

from sncosim.types import EpisodeLog, X, Y

METERS_PER_MILE = 1609.344  # m per statute mile (international mile, exact)


def ego_distance_m(log: EpisodeLog) -> float:
    """Path length (m) driven by the ego's rear axle (sum of step displacements, NaN rows skipped)."""
    xy = np.asarray(log.ego, dtype=float)[:, [X, Y]]
    xy = xy[~np.isnan(xy).any(axis=1)]
    if len(xy) < 2:
        return 0.0
    return float(np.hypot(*np.diff(xy, axis=0).T).sum())


def miles(log: EpisodeLog) -> float:
    """Path length driven, in statute miles."""
    return ego_distance_m(log) / METERS_PER_MILE
