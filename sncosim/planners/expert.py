"""The 'expert' planner: SUMO drives the ego (the demonstration and the log)."""

from __future__ import annotations

import numpy as np

from sncosim.planners.base import PlannerInit, PlannerOutput
from sncosim.types import Observation, Trajectory


class ExpertPlanner:
    """SUMO's own driver model moves the ego; ``plan`` only reports the current state."""

    name = "expert"
    sumo_drives_ego = True

    def initialize(self, init: PlannerInit) -> None:
        self._dt = init.dt

    def plan(self, observation: Observation) -> PlannerOutput:
        return PlannerOutput(Trajectory(observation.time, self._dt, observation.ego.as_row()[None, :].copy()))


__all__ = ["ExpertPlanner", "np"]
