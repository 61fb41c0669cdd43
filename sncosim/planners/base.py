"""The planner interface (nuPlan-style): one init input, one observation per step, a trajectory out."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from sncosim.roadmap import RoadMap
from sncosim.types import PLAN_DT_S, PLAN_HORIZON_STEPS, Decision, Observation, Route, Trajectory, VehicleParams  # noqa: F401 (re-exported)


@dataclass(frozen=True)
class PlannerInit:
    """Given once per scene, before the first step (``dt`` in s)."""

    route: Route
    roadmap: RoadMap | None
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

    def initialize(self, init: PlannerInit) -> None: ...

    def plan(self, observation: Observation) -> PlannerOutput: ...
