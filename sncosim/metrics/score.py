"""One episode's results row: its events (through the metric registry), distance driven, time on
the fallback and the runner's bookkeeping. Column meanings: docs/results.md."""

from __future__ import annotations

import math

from sncosim.metrics.distance import miles
from sncosim.metrics.fallback_usage import fallback_usage
from sncosim.metrics.registry import score_events
from sncosim.types import EpisodeLog


def route_completion(route_progress_m: float, route_length_m: float) -> float:
    """Share of the route driven, in [0, 1] (progress and length in m)."""
    return min(route_progress_m / max(route_length_m, 1e-9), 1.0)


def score_episode(
    log: EpisodeLog, *, route_progress_m: float, route_length_m: float, end_reason: str, wall_s: float
) -> dict:
    """The results row of an episode without the scene identity.

    Columns, in this order: miles, duration_s (s), one bool per registered event,
    fallback_fraction, route_completion, end_reason, sumo_collision, wall_s (s), then per event
    ``<name>_time`` (s of its first step, NaN if it did not fire) and ``<name>_detail``, then
    ``cause_<check>`` (steps that failed the check) in name order. ``log.reference_ego`` must
    already be aligned to the log's steps (passiveness reads it).
    """
    events = score_events(log)
    usage = fallback_usage(log.decisions)
    row = {
        "miles": miles(log),
        "duration_s": float(len(log.times) * log.dt),
        **{name: bool(result.fired) for name, result in events.items()},
        "fallback_fraction": usage.fraction,
        "route_completion": route_completion(route_progress_m, route_length_m),
        "end_reason": end_reason,
        "sumo_collision": bool(log.sumo_collisions),
        "wall_s": wall_s,
    }
    for name, result in events.items():
        row[f"{name}_time"] = result.first_time if result.first_time is not None else math.nan
        row[f"{name}_detail"] = result.detail
    for cause, count in sorted(usage.causes.items()):
        row[f"cause_{cause}"] = count
    return row
