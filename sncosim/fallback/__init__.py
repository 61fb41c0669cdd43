"""SafetyNet's rule-based fallback layer: feasibility, legality, collision checks and Werling candidates."""

from sncosim.fallback.layer import ALL_CAUSES, FallbackConfig, FallbackPlanner, decide, evaluate
from sncosim.fallback.limits import COMFORT, PHYSICAL, FeasibilityLimits

__all__ = ["ALL_CAUSES", "COMFORT", "PHYSICAL", "FallbackConfig", "FallbackPlanner", "FeasibilityLimits", "decide",
           "evaluate"]
