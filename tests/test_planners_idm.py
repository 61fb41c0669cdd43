"""The in-house IDM planner on hand-built micro-scenes."""

from __future__ import annotations

import numpy as np
import pytest
from microscenes import car, observation, red_light, straight_route

from sncosim.planners.base import PLAN_HORIZON_STEPS, PlannerInit
from sncosim.planners.idm import IDMParams, IDMPlanner
from sncosim.planners.registry import UnknownPlannerError, make_planner, planner_names
from sncosim.types import VehicleParams


def planner(**params) -> IDMPlanner:
    p = IDMPlanner(IDMParams(**params))
    p.initialize(PlannerInit(straight_route(), None, VehicleParams(), 0.1, 0))
    return p


def test_free_road_accelerates_towards_the_limit_and_starts_at_the_ego():
    traj = planner().plan(observation(v=5.0)).trajectory
    assert traj.states.shape == (PLAN_HORIZON_STEPS + 1, 7)
    assert np.allclose(traj.states[0, :4], [10.0, 0.0, 0.0, 5.0])
    assert traj.states[-1, 3] > 7.0 and traj.states[:, 3].max() <= 13.89 + 1e-6
    assert np.all(np.diff(traj.states[:, 0]) >= 0) and np.allclose(traj.states[:, 1], 0.0)


def test_red_light_stops_before_the_line():
    obs = observation(v=10.0, links=[red_light(40.0)])
    traj = planner().plan(obs).trajectory
    front = traj.states[:, 0] + VehicleParams().front_from_rear_axle
    line_x = obs.links_ahead[0].stop_line[0, 0]
    assert traj.states[-1, 3] < 6.0 and np.all(np.diff(traj.states[:, 3]) <= 1e-9)
    assert front.max() < line_x
    near_obs = observation(v=6.0, links=[red_light(12.0)])
    near = planner().plan(near_obs).trajectory
    near_line = near_obs.links_ahead[0].stop_line[0, 0]
    assert near.states[-1, 3] < 0.5 and near.states[:, 0].max() + VehicleParams().front_from_rear_axle < near_line


def test_green_light_drives_through_and_ignoring_signals_runs_the_red():
    green = planner().plan(observation(v=10.0, links=[red_light(20.0, "G")])).trajectory
    assert green.states[-1, 3] > 9.0
    runner = planner(obey_signals=False).plan(observation(v=10.0, links=[red_light(20.0)])).trajectory
    assert runner.states[-1, 3] > 9.0


@pytest.mark.parametrize("distance, stops", [(40.0, True), (5.0, False)])
def test_yellow_stops_only_when_a_comfortable_stop_is_possible(distance, stops):
    traj = planner().plan(observation(v=12.0, links=[red_light(distance, "y")])).trajectory
    assert (traj.states[-1, 3] < 8.0) == stops


def test_stop_sign_requires_a_full_stop_then_goes():
    p = planner()
    approaching = p.plan(observation(v=8.0, links=[red_light(25.0, "s")])).trajectory
    assert approaching.states[-1, 3] < 3.0 and np.all(np.diff(approaching.states[:, 3]) <= 1e-9)
    p.plan(observation(v=0.0, links=[red_light(1.5, "s")], time=10.0))  # stopped at the line
    going = p.plan(observation(v=0.0, links=[red_light(1.5, "s")], time=11.5)).trajectory
    assert going.states[-1, 3] > 2.0
    blocked = p.plan(observation(v=0.0, links=[red_light(1.5, "s", foes=("x",))], time=12.0)).trajectory
    assert blocked.states[-1, 3] < 0.5


def test_follows_a_slower_leader_and_ignores_the_neighbour_lane():
    lead = car("lead", x=40.0, v=5.0)
    traj = planner().plan(observation(v=10.0, agents=[lead])).trajectory
    gap_end = (40.0 + 5.0 * 4.0 - 2.25) - (traj.states[-1, 0] + VehicleParams().front_from_rear_axle)
    assert gap_end > 2.5 and traj.states[-1, 3] < 8.0
    beside = car("beside", x=30.0, y=3.2, v=0.0)
    free = planner().plan(observation(v=10.0, agents=[beside])).trajectory
    assert free.states[-1, 3] > 10.0


def test_comfortable_braking_is_jerk_limited_emergencies_are_not():
    mild = planner().plan(observation(v=10.0, agents=[car("l", x=60.0, v=6.0)])).trajectory
    assert np.all(np.abs(np.diff(mild.states[:, 4])) <= 2.5 * 0.1 + 1e-9)
    stopped_close = planner().plan(observation(v=12.0, agents=[car("l", x=30.0, v=0.0)])).trajectory
    assert stopped_close.states[1:5, 4].min() < -4.0


def test_registry():
    assert {"expert", "idm", "idm+fallback"} <= set(planner_names())
    assert "expert+fallback" not in planner_names()
    with pytest.raises(UnknownPlannerError, match="unknown planner 'nope'"):
        make_planner("nope")
    with pytest.raises(UnknownPlannerError):
        make_planner("expert+fallback")
