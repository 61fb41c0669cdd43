"""The fallback layer's settings: limit presets, check thresholds and which predictor to use."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from sncosim.fallback.collision import CollisionConfig
from sncosim.fallback.legality import LegalityConfig
from sncosim.fallback.limits import COMFORT, PHYSICAL, FeasibilityLimits

CHECK_FAMILIES = ("feasibility", "legality", "collision")  # the paper's three checks
CANDIDATE_FAMILIES = ("speed_keeping", "distance_keeping", "stopping", "comfort_stop", "curve_speed",
                      "off_lane_return", "proposal_path")
# curve_speed / off_lane_return: the speed-keeping targets at the curve speed and the off-lane lateral
# returns; proposal_path: slower candidates on the proposal's own path (candidates.py); the emergency
# stop (stage 6) cannot be switched off.
ABLATIONS = CHECK_FAMILIES + CANDIDATE_FAMILIES


@dataclass(frozen=True)
class FallbackConfig:
    """Everything the layer's checks use; ``predictor`` is a key of prediction.PREDICTORS.

    ``feasibility`` checks the proposal and the first tier of candidates (the paper's "more
    conservative" bounds); ``physical`` the second tier. ``off``: names from ABLATIONS switched off
    (a check family is then neither run on the proposal nor on the candidates; a candidate family is
    not generated): the ablation study, selected as ``<base>+fallback[no-legality,no-stopping]``.
    """

    feasibility: FeasibilityLimits = COMFORT
    physical: FeasibilityLimits = PHYSICAL
    legality: LegalityConfig = field(default_factory=LegalityConfig)
    collision: CollisionConfig = field(default_factory=CollisionConfig)
    predictor: str = "ctrv_junction"
    off: frozenset[str] = frozenset()

    def __post_init__(self) -> None:
        unknown = set(self.off) - set(ABLATIONS)
        if unknown:
            raise ValueError(f"unknown fallback ablation(s) {sorted(unknown)} (known: {', '.join(ABLATIONS)})")

    def uses(self, family: str) -> bool:
        """Whether the check or candidate family ``family`` is switched on."""
        return family not in self.off

    def without(self, *families: str) -> FallbackConfig:
        """This config with ``families`` switched off as well."""
        return replace(self, off=frozenset(self.off) | set(families))


DEFAULT_CONFIG = FallbackConfig()
