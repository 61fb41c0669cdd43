"""What the fallback layer builds once per episode (in the planner's ``initialize``).

``FallbackContext.build(roadmap, config)`` makes the stage objects ``decide`` calls every step:
the agent predictor (the one place it is chosen, from ``config.predictor``), the legality checks'
map geometry (drivable-area raster tiles, lane crossings), the eq. 6 selector and the emergency
stop. The raster tiles, lane crossings and lane-following paths fill in lazily within the
episode; nothing is shared between episodes.
"""

from __future__ import annotations

from dataclasses import dataclass

from sncosim.fallback.config import DEFAULT_CONFIG, FallbackConfig
from sncosim.fallback.emergency import LeastHarmfulStop
from sncosim.fallback.legality_map import LegalityMap
from sncosim.fallback.prediction import Predictor, make_predictor
from sncosim.fallback.selection import ClosestFeasibleSelector
from sncosim.roadmap import RoadMap


@dataclass(frozen=True)
class FallbackContext:
    """The layer's per-episode state; ``legality_map`` is None without a RoadMap."""

    config: FallbackConfig
    predictor: Predictor
    legality_map: LegalityMap | None
    selector: ClosestFeasibleSelector
    emergency: LeastHarmfulStop

    @staticmethod
    def build(roadmap: RoadMap | None = None, config: FallbackConfig = DEFAULT_CONFIG) -> FallbackContext:
        """The context for one episode on ``roadmap`` ('lane' prediction needs one)."""
        legality_map = None if roadmap is None else LegalityMap.build(roadmap, config.legality.off_drivable_tol)
        return FallbackContext(
            config=config,
            predictor=make_predictor(config.predictor, roadmap),
            legality_map=legality_map,
            selector=ClosestFeasibleSelector(),
            emergency=LeastHarmfulStop(),
        )
