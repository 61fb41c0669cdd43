"""The fallback layer's settings: limit presets, check thresholds and which predictor to use."""

from __future__ import annotations

from dataclasses import dataclass, field

from sncosim.fallback.collision import CollisionConfig
from sncosim.fallback.legality import LegalityConfig
from sncosim.fallback.limits import COMFORT, PHYSICAL, FeasibilityLimits


@dataclass(frozen=True)
class FallbackConfig:
    """Everything the layer's checks use; ``predictor`` is 'ctrv' or 'lane' (prediction.PREDICTORS).

    ``feasibility`` checks the proposal and the first tier of candidates (the paper's "more
    conservative" bounds); ``physical`` the second tier.
    """

    feasibility: FeasibilityLimits = COMFORT
    physical: FeasibilityLimits = PHYSICAL
    legality: LegalityConfig = field(default_factory=LegalityConfig)
    collision: CollisionConfig = field(default_factory=CollisionConfig)
    predictor: str = "ctrv"


DEFAULT_CONFIG = FallbackConfig()
