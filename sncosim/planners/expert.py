"""The 'expert': SUMO's own driver model drives the ego (the log and the demonstrations).

The expert is not a closed-loop planner: ``sncosim.runner.episode.run_expert`` rolls it out. It
is in the planner registry so that 'expert' is a planner name in matrices and results.
"""

from __future__ import annotations

from sncosim.planners.base import PlannerInit, PlannerOutput
from sncosim.types import Observation

EXPERT_NAME = "expert"


class ExpertPlanner:
    """The registry's entry for the expert; it never plans (SUMO drives the ego)."""

    name = EXPERT_NAME

    def initialize(self, init: PlannerInit) -> None:
        pass

    def plan(self, observation: Observation) -> PlannerOutput:
        raise TypeError("the expert does not plan: SUMO drives the ego (roll it out with runner.episode.run_expert)")
