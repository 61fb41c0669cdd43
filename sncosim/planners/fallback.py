"""``<base>+fallback``: any planner whose every trajectory passes through the fallback layer.

The wrapper builds the layer's ``FallbackContext`` once per episode in ``initialize`` and keeps
the two pieces of state the layer needs across steps: where the ego has already made its full
stop at a stop sign (the observation holds only 1 s of history), and whether the previous step
braked hard or wanted to (decide's stage 7 confirms a change to harsh braking).
"""

from __future__ import annotations

from dataclasses import dataclass

from sncosim.fallback import FallbackConfig, FallbackContext, decide
from sncosim.fallback.config import DEFAULT_CONFIG
from sncosim.fallback.legality import FULL_STOP_SPEED, STOP_STATES
from sncosim.fallback.selection import gentle
from sncosim.planners.base import Planner, PlannerInit, PlannerOutput
from sncosim.types import Observation

FALLBACK_SUFFIX = "+fallback"
ABLATION_PREFIX = "no-"  # '<base>+fallback[no-legality,no-stopping]': families switched off (FallbackConfig.off)


def split_fallback_name(name: str) -> tuple[str, bool, frozenset[str]]:
    """(base planner, wrapped in the fallback?, families switched off) of a planner name such as
    'ml', 'ml+fallback' or 'ml+fallback[no-legality,no-stopping]'; ValueError on a malformed one."""
    off: frozenset[str] = frozenset()
    if name.endswith("]") and "[" in name:
        head, _, inner = name[:-1].partition("[")
        items = [item.strip() for item in inner.split(",")]
        if not head.endswith(FALLBACK_SUFFIX) or not all(i.startswith(ABLATION_PREFIX) for i in items):
            raise ValueError(f"'{name}': ablations go as '<base>{FALLBACK_SUFFIX}[{ABLATION_PREFIX}family,...]'")
        off = frozenset(i[len(ABLATION_PREFIX):] for i in items)
        FallbackConfig(off=off)  # raises on an unknown family
        name = head
    if name.endswith(FALLBACK_SUFFIX):
        return name[: -len(FALLBACK_SUFFIX)], True, off
    return name, False, off


@dataclass(frozen=True)
class StopMemory:
    """From-lanes of the stop links ahead where the ego has made its full stop."""

    lanes: frozenset[str] = frozenset()

    def after(self, observation: Observation, stop_zone: float) -> StopMemory:
        """The memory after ``observation``: links no longer ahead are forgotten; a stop (speed
        below FULL_STOP_SPEED) within ``stop_zone`` m of a stop link's line is remembered."""
        links = observation.links_ahead
        lanes = self.lanes & {link.from_lane for link in links}
        if observation.ego.v < FULL_STOP_SPEED:
            lanes |= {link.from_lane for link in links
                      if link.state in STOP_STATES and 0 <= link.distance <= stop_zone}
        return StopMemory(frozenset(lanes))


class FallbackPlanner:
    """Wraps any Planner: its trajectory goes through ``fallback.decide`` every step."""

    def __init__(self, base: Planner, config: FallbackConfig = DEFAULT_CONFIG) -> None:
        self.base = base
        self.config = config
        ablated = ",".join(ABLATION_PREFIX + f for f in sorted(config.off))
        self.name = f"{base.name}{FALLBACK_SUFFIX}" + (f"[{ablated}]" if ablated else "")
        self.context: FallbackContext | None = None
        self.stop_memory = StopMemory()
        self.harsh_before = False

    def initialize(self, init: PlannerInit) -> None:
        self.base.initialize(init)
        self.context = FallbackContext.build(init.roadmap, self.config)
        self.stop_memory = StopMemory()
        self.harsh_before = False

    def plan(self, observation: Observation) -> PlannerOutput:
        out = self.base.plan(observation)
        self.stop_memory = self.stop_memory.after(observation, self.config.legality.stop_zone)
        decision = decide(observation, out.trajectory, self.context, stopped_at=self.stop_memory.lanes,
                          harsh_before=self.harsh_before)
        # what braked hard, or wanted to and waits for confirmation (decide's stage 7)
        self.harsh_before = decision.confirming or not gentle(decision.executed.states[None])[0]
        return PlannerOutput(trajectory=decision.executed, decision=decision)
