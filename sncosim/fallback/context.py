"""What the fallback layer builds once per episode (in the planner's ``initialize``).

``FallbackContext.build(roadmap, config)`` makes the stage objects ``decide`` calls every step:
the agent predictor (the one place it is chosen, from ``config.predictor``), the legality checks'
map geometry (drivable-area raster tiles, lane crossings), the eq. 6 selector and the emergency
stop. The raster tiles, lane crossings and lane-following paths fill in lazily, and they depend on
the RoadMap alone: the map geometry and the predictor are built once per RoadMap object while it
stays among the process's SHARED_ENTRIES (``shared``), and every later episode on that network reads
the tiles the earlier ones built (the same values whoever built them, and each tile's exact geometry
is found by its key, so a decision does not depend on what ran before it in the worker, an episode
that failed halfway through a tile included).
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

from sncosim.fallback.config import DEFAULT_CONFIG, FallbackConfig
from sncosim.fallback.emergency import LeastHarmfulStop
from sncosim.fallback.legality_map import LegalityMap
from sncosim.fallback.prediction import Predictor, make_predictor
from sncosim.fallback.selection import ClosestFeasibleSelector
from sncosim.roadmap import RoadMap

# (RoadMap, what) pairs a process keeps: with one predictor and tolerance, a map and a predictor for each
# of 4 networks (a matrix runs its cells network by network; a predictor ablation adds an entry per
# network); the least recently used pair goes first. The tiles grow with the area
# the episodes visit: 35 MiB after 16 Monaco stress scenes in one process (11 MiB after the first),
# and a worker is replaced after MAX_TASKS_PER_CHILD cells anyway
SHARED_ENTRIES = 8
_shared: OrderedDict[tuple, tuple[RoadMap, object]] = OrderedDict()
_T = TypeVar("_T")


def shared(roadmap: RoadMap, what: tuple, make: Callable[[], _T]) -> _T:
    """``make()`` once per ``roadmap`` (the object, not an equal one) and key ``what`` in this process,
    then the same object again."""
    key = (id(roadmap), *what)
    hit = _shared.get(key)
    if hit is not None and hit[0] is roadmap:  # the RoadMap is kept with it, so its id is not reused
        _shared.move_to_end(key)
        return hit[1]  # type: ignore[return-value]
    value = make()
    _shared[key] = (roadmap, value)
    while len(_shared) > SHARED_ENTRIES:
        _shared.popitem(last=False)
    return value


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
        """The context for one episode on ``roadmap`` ('lane' prediction needs one); its map geometry and
        predictor are the ones earlier episodes on the same RoadMap object used (``shared``)."""
        tol = config.legality.off_drivable_tol
        if roadmap is None:
            legality_map, predictor = None, make_predictor(config.predictor, None)
        else:
            legality_map = shared(roadmap, ("legality_map", tol), lambda: LegalityMap.build(roadmap, tol))
            predictor = shared(roadmap, ("predictor", config.predictor),
                               lambda: make_predictor(config.predictor, roadmap))
        return FallbackContext(
            config=config,
            predictor=predictor,
            legality_map=legality_map,
            selector=ClosestFeasibleSelector(),
            emergency=LeastHarmfulStop(),
        )
