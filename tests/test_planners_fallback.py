"""The '<base>+fallback' wrapper on micro-scenes: it wraps any planner and remembers full stops."""

from sncosim.fallback import FallbackConfig
from sncosim.planners.base import Planner, PlannerInit, PlannerOutput
from sncosim.planners.fallback import FallbackPlanner, StopMemory, split_fallback_name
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


def test_ablation_names_round_trip_and_switch_families_off():
    import pytest

    from sncosim.fallback.config import ABLATIONS
    from sncosim.planners.registry import UnknownPlannerError, is_planner_name

    p = make_planner("idm+fallback[no-legality,no-stopping]")
    assert p.name == "idm+fallback[no-legality,no-stopping]" and p.config.off == {"legality", "stopping"}
    assert make_planner("idm+fallback").config.off == frozenset()
    for family in ABLATIONS:
        assert is_planner_name(f"ml+fallback[no-{family}]")
    for bad in ("ml+fallback[no-nothing]", "ml[no-legality]", "expert+fallback[no-legality]", "ml+fallback[legality]"):
        assert not is_planner_name(bad)
        with pytest.raises(UnknownPlannerError):
            make_planner(bad)
    # a red light: with legality off the proposal runs; with it on the layer stops
    obs = ms.with_stop_line(ms.observation(v=10), "r", 40.0)
    for name, label in (("const+fallback", "fallback"), ("const+fallback[no-legality]", "feasible")):
        fp = FallbackPlanner(_Constant(), FallbackConfig(off=split_fallback_name(name)[2]))
        fp.initialize(PlannerInit(route=ms.route(), roadmap=RM, vehicle=ms.VehicleParams(), dt=0.1, seed=0))
        assert fp.name == name and fp.plan(obs).decision.label == label


def test_a_matrix_selects_ablations_by_planner_name(tmp_path):
    from sncosim.runner.spec import parse_matrix, planner_takes_model

    (tmp_path / "grid.toml").write_text("")  # the loader checks the file exists; spec does not read it
    raw = {"name": "abl", "scenarios": ["grid.toml"], "planners": ["ml+fallback", "ml+fallback[no-collision]"]}
    spec = parse_matrix(raw, tmp_path / "m.toml", tmp_path)
    assert spec.planners == ("ml+fallback", "ml+fallback[no-collision]")
    assert planner_takes_model("ml+fallback[no-collision]", ("ml",))


def test_fallback_planner_confirms_harsh_braking_once_and_then_brakes():
    """Stage 7 defers a change to harsh braking by one step, never two: the wrapper remembers that
    the previous step wanted it (a stopped car 30 m ahead at 15 m/s, the same observation twice)."""
    fp = FallbackPlanner(_Constant())
    fp.initialize(PlannerInit(route=ms.route(), roadmap=RM, vehicle=ms.VehicleParams(), dt=0.1, seed=0))
    obs = ms.observation(v=15.0, agents=[ms.agent("S", ms.VehicleParams().front_from_rear_axle + 32.25, 0.0)])
    first, second = fp.plan(obs), fp.plan(obs)
    assert first.decision.confirming and first.decision.candidate_family == "comfort_stop"
    assert not second.decision.confirming and second.trajectory.states[:, 4].min() < -4.05
