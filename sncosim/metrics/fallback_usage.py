"""How much an episode ran on the fallback, and why (the paper's Fig. 6: causes of fallback)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from sncosim.types import Decision


@dataclass(frozen=True)
class FallbackUsage:
    """``fraction``: share of the episode's steps whose proposal was replaced (label other than
    'feasible'), NaN for a planner without a fallback layer; ``causes``: failed check -> number of
    steps that failed it (one step can fail several checks)."""

    fraction: float
    causes: dict[str, int] = field(default_factory=dict)


def fallback_usage(decisions: tuple[Decision | None, ...]) -> FallbackUsage:
    """The usage over one episode's per-step decisions (None: no fallback decision that step)."""
    real = [d for d in decisions if d is not None]
    if not real:
        return FallbackUsage(math.nan)
    on_fallback = sum(1 for d in real if d.label != "feasible")
    causes: dict[str, int] = {}
    for d in real:
        for check in d.failed_checks:
            causes[check] = causes.get(check, 0) + 1
    return FallbackUsage(on_fallback / len(decisions), causes)
