"""The '<base>+fallback' wrapper on micro-scenes: it wraps any planner and remembers full stops."""

from sncosim.planners.base import Planner, PlannerInit, PlannerOutput
from sncosim.planners.fallback import FallbackPlanner, StopMemory
from sncosim.planners.registry import make_planner
from sncosim.types import Observation
from tests import junction_microscenes as ms

RM = ms.roadmap()


class _Constant:
    """A base planner that always drives straight on at constant speed."""

    name = "const"

    def initialize(self, init: PlannerInit) -> None:
        self.init = init

    def plan(self, observation: Observation) -> PlannerOutput:
        return PlannerOutput(trajectory=ms.constant(observation))


def test_fallback_planner_wraps_any_planner():
    fp = FallbackPlanner(_Constant())
    assert isinstance(fp, Planner) and fp.name == "const+fallback"
    fp.initialize(PlannerInit(route=ms.route(), roadmap=RM, vehicle=ms.VehicleParams(), dt=0.1, seed=0))
    assert fp.base.init.roadmap is RM and fp.context.legality_map.roadmap is RM
    out = fp.plan(ms.observation(v=10))
    assert out.decision.label == "feasible" and out.trajectory is out.decision.executed
    out = fp.plan(ms.with_stop_line(ms.observation(v=10), "r", 30.0))
    assert out.decision.label in ("fallback", "emergency") and "red_light" in out.decision.failed_checks


def test_fallback_planner_remembers_a_full_stop_at_a_stop_sign():
    fp = FallbackPlanner(_Constant())
    fp.initialize(PlannerInit(route=ms.route(), roadmap=RM, vehicle=ms.VehicleParams(), dt=0.1, seed=0))
    front = ms.VehicleParams().front_from_rear_axle
    stopped = ms.with_stop_line(ms.observation(v=0.0, x=20.0, history_v=0.0), "s", 20.0 + front + 1.0)
    fp.plan(stopped)
    assert fp.stop_memory.lanes == {"e_0"}
    rolling = ms.with_stop_line(ms.observation(v=2.0, x=20.5), "s", 20.0 + front + 1.0)
    out = fp.plan(rolling)
    assert "stop_sign" not in out.decision.failed_checks
    fp.plan(ms.observation(v=5.0, x=40.0))  # past the junction: memory cleared
    assert fp.stop_memory.lanes == frozenset()


def test_registry_builds_the_wrapper_around_the_base():
    fp = make_planner("idm+fallback")
    assert isinstance(fp, FallbackPlanner) and fp.name == "idm+fallback" and fp.base.name == "idm"


def test_stop_memory_forgets_links_no_longer_ahead():
    front = ms.VehicleParams().front_from_rear_axle
    stopped = ms.with_stop_line(ms.observation(v=0.0, x=20.0, history_v=0.0), "s", 20.0 + front + 1.0)
    memory = StopMemory().after(stopped, stop_zone=5.0)
    assert memory.lanes == {"e_0"}
    assert memory.after(ms.observation(v=5.0, x=40.0), stop_zone=5.0).lanes == frozenset()
