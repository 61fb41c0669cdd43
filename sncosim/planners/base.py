"""The planner interface (nuPlan-style): one init input, one observation per step, a trajectory out."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from sncosim.types import Decision, Observation, Route, Trajectory, VehicleParams

PLAN_DT_S = 0.1  # s between trajectory states
PLAN_HORIZON_STEPS = 40  # 4.0 s horizon (the paper's ADE goes to 4 s)


@dataclass(frozen=True)
class PlannerInit:
    """Given once per scene, before the first step.

    ``roadmap`` is a ``sncosim.sumo.roadmap.RoadMap`` (pure data: lanes, connections, drivable area).
    """

    route: Route
    roadmap: object
    vehicle: VehicleParams
    dt: float
    seed: int


@dataclass(frozen=True)
class PlannerOutput:
    """What a planner returns each step: the trajectory to execute (T+1 states from the ego's
    current state at PLAN_DT_S) and, for planners wrapped in the fallback layer, its Decision."""

    trajectory: Trajectory
    decision: Decision | None = None


@runtime_checkable
class Planner(Protocol):
    """Every planner: ``initialize`` once, then ``plan`` every step."""

    name: str
    #: True when SUMO drives the ego itself (the 'expert' planner): the runner then skips control.
    sumo_drives_ego: bool

    def initialize(self, init: PlannerInit) -> None: ...

    def plan(self, observation: Observation) -> PlannerOutput: ...
