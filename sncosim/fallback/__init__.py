"""SafetyNet's rule-based fallback layer: feasibility, legality, collision checks and Werling candidates.

``decide`` (decide.py) reads as the paper's Fig. 1 in numbered stages over a ``FallbackContext``
built once per episode. The ``<base>+fallback`` planner wrapper lives in ``sncosim.planners.fallback``.
"""

from sncosim.fallback.checks import ALL_CAUSES, failed_checks
from sncosim.fallback.config import FallbackConfig
from sncosim.fallback.context import FallbackContext
from sncosim.fallback.decide import decide
from sncosim.fallback.limits import COMFORT, PHYSICAL, FeasibilityLimits

__all__ = ["ALL_CAUSES", "COMFORT", "PHYSICAL", "FallbackConfig", "FallbackContext", "FeasibilityLimits", "decide",
           "failed_checks"]
