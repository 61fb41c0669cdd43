"""decide() on micro-scenes: feasible, fallback (eq. 6), emergency."""

import numpy as np

from sncosim.fallback import ALL_CAUSES, FallbackConfig, FallbackContext, decide, failed_checks
from sncosim.fallback.prediction import ConstantVelocityTurnRate
from tests import junction_microscenes as ms

RM = ms.roadmap()
CONTEXT = FallbackContext.build(RM)


def _passes(obs, traj):
    pred = ConstantVelocityTurnRate().predict(obs.agents, len(traj) - 1, traj.dt)
    fails = failed_checks(traj.states[None], traj.dt, obs, pred, CONTEXT.config, CONTEXT.legality_map)
    return [k for k, v in fails.items() if v[0]]


def test_feasible_proposal_runs_unchanged():
    obs = ms.observation(v=10)
    p = ms.constant(obs)
    d = decide(obs, p, CONTEXT)
    assert d.label == "feasible" and d.failed_checks == () and d.executed is p and d.candidate_family == ""


def test_red_light_proposal_is_replaced_by_a_legal_candidate():
    obs = ms.with_stop_line(ms.observation(v=10), "r", 40.0)
    p = ms.constant(obs)
    d = decide(obs, p, CONTEXT)
    assert d.label == "fallback" and d.failed_checks == ("red_light",)
    assert d.candidate_family in ("stopping", "speed_keeping")
    assert d.executed.states.shape == p.states.shape
    assert _passes(obs, d.executed) == [] or set(_passes(obs, d.executed)) <= {"infeasible_jerk", "infeasible_accel"}


def test_selected_candidate_is_the_closest_feasible_one():
    obs = ms.observation(v=10)
    p = ms.constant(obs, a0=2.8)  # too hard an acceleration for comfort
    d = decide(obs, p, CONTEXT)
    assert d.label == "fallback" and "infeasible_accel" in d.failed_checks
    assert d.candidate_family == "speed_keeping"
    assert d.executed.states[-1, 3] > 12.0  # the fastest comfortable speed-keeping, not a stop


def test_emergency_when_nothing_is_feasible():
    wrong_way = ms.agent("W", 14.0, 0.0, theta=np.pi, v=12.0)
    obs = ms.observation(v=10, agents=(wrong_way,))
    d = decide(obs, ms.constant(obs), CONTEXT)
    assert d.label == "emergency" and d.candidate_family == "emergency_stop"
    assert "collision_agent" in d.failed_checks
    assert d.executed.states[:, 4].min() < -4.05  # physical, not comfortable, braking
    assert set(d.failed_checks) <= set(ALL_CAUSES)


def test_lane_predictor_config():
    obs = ms.observation(v=10, agents=(ms.agent("L", 25.0, 0.0, v=3.0),))
    d = decide(obs, ms.constant(obs), FallbackContext.build(RM, FallbackConfig(predictor="lane")))
    assert d.label == "fallback" and "collision_agent" in d.failed_checks


def test_context_chooses_the_predictor_from_the_config():
    assert CONTEXT.predictor.name == "ctrv_junction" and CONTEXT.legality_map.roadmap is RM
    assert FallbackContext.build(RM, FallbackConfig(predictor="lane")).predictor.name == "lane"
    assert FallbackContext.build(None).legality_map is None


def _in_turn(s_along: float, v: float, radius: float = 6.0):
    """The ego at arc length ``s_along`` (m from the route start) of a right turn of ``radius`` m (turn at 140 m)."""
    r = ms.turn_route(radius=radius)
    p = np.array([np.interp(s_along + d, r.arclength, r.centerline[:, k]) for d in (0.0, 0.5) for k in (0, 1)])
    heading = float(np.arctan2(p[3] - p[1], p[2] - p[0]))
    kappa = -1.0 / radius if 140.0 < s_along < 140.0 + np.pi / 2 * radius else 0.0
    return ms.observation(v=v, x=float(p[0]), y=float(p[1]), theta=heading, route_=r, kappa=kappa, history_v=v)


def _following_the_route(obs, v_end: float, T: float = 3.0):
    """A proposal that follows the route centre line to ``v_end`` but has one jerk spike (10 m/s³)."""
    from sncosim.fallback.candidates import generate_candidates, quartic_speed
    from sncosim.types import Trajectory

    cands, ref = generate_candidates(obs, 40, 0.1)
    t = 0.1 * np.arange(41)
    s, sd, sdd, sddd = quartic_speed(cands.s0, obs.ego.v, 0.0, v_end, T, t)
    zero = np.zeros_like(s)
    from sncosim.fallback.candidates import frenet_to_states

    states = frenet_to_states(ref, s, sd, sdd, sddd, zero, zero, zero)[0]
    states[20, 4] += 1.0  # one 1 m/s² bump: |jerk| 10 m/s³ > the comfort 4.13
    return Trajectory(t0=0.0, dt=0.1, states=states)


def test_frozen_in_a_turn_drives_on_at_the_curve_speed():
    """Hole 1: only dynamic feasibility fails; a route-following candidate at the curve speed wins over stopping,
    also from rest in the turn (the 0.3 m/s creep of the issue) and before it."""
    context = FallbackContext.build()
    for s_along, v in ((144.0, 0.0), (146.0, 0.3), (143.0, 4.0), (130.0, 8.0)):
        obs = _in_turn(s_along, v)
        d = decide(obs, _following_the_route(obs, v_end=3.0), context)
        assert d.label == "fallback" and set(d.failed_checks) <= {"infeasible_jerk", "infeasible_curvature_rate",
                                                                   "infeasible_steering_jerk"}, d.failed_checks
        assert d.candidate_family == "speed_keeping"
        assert d.executed.states[-1, 3] >= 1.5, (s_along, v, d.executed.states[-1, 3])


def test_curve_speed_respects_the_comfort_limits():
    from sncosim.fallback.candidates import curve_speed, generate_candidates
    from sncosim.fallback.limits import COMFORT

    obs = _in_turn(130.0, 8.0)
    _, ref = generate_candidates(obs, 40, 0.1)
    v = curve_speed(ref, 130.0, 4.0, 13.89)
    assert 1.0 <= v < np.sqrt(COMFORT.max_lat_accel * 6.0)  # slower than the lateral-acceleration bound alone
    straight = ms.observation(v=8.0)
    _, ref = generate_candidates(straight, 40, 0.1)
    assert curve_speed(ref, 100.0, 4.0, 13.89) == 13.89


def test_off_lane_pose_returns_to_the_route_lane():
    """Hole 3: the ego 2.6-3.2 m to the left in the oncoming lane, heading further away; the lane-aligned
    returns over 8-16 m are too sharp, the off-lane returns sized to the comfort curvature bring it back."""
    for y, heading, v in ((3.2, 0.15, 4.0), (2.6, 0.2, 3.0)):
        obs = ms.observation(v=v, y=y, theta=heading)
        d = decide(obs, ms.constant(obs), CONTEXT)
        assert d.label == "fallback" and d.candidate_family == "speed_keeping", (y, d.label)
        assert d.executed.states[-1, 3] > 0.5 * v  # keeps driving
        assert abs(d.executed.states[-1, 1]) < 1.0  # back in its own lane (|y| < 1 m from the centre)


def test_a_close_call_candidate_beats_an_emergency_stop_but_a_collision_does_not():
    """Hole 5: when every feasible legal candidate fails a collision-likelihood cause, the closest one
    that only fails TTC / headway (boxes clear, RSS distance kept) is taken; one that collides never is."""
    from sncosim.fallback.collision import LazyCollisionCheck
    from sncosim.fallback.filters import CandidateScreen
    from sncosim.fallback.selection import ClosestFeasibleSelector

    obs = ms.observation(v=10)
    proposal = ms.constant(obs)
    states = np.stack([ms.constant(obs, a0=a).states for a in (0.0, -1.0, -2.0)])  # closest first
    ok = np.ones(3, bool)
    screen = CandidateScreen(comfort_ok=ok, physical_ok=ok, legal_ok=ok, failure_count=np.zeros(3, int))

    class _Verdicts(LazyCollisionCheck):
        """The real lazy check with fixed verdicts: candidate 0 collides, 1 and 2 are close calls."""

        def check(self, indices):
            self.checked[indices] = True
            self.collides[indices] = True
            self.unsafe[indices] = indices == 0

    check = _Verdicts(states, obs.vehicle, None, CONTEXT.config.collision)
    assert ClosestFeasibleSelector().select(proposal.states, screen, check) == 1
    check.unsafe[:] = True  # every candidate would collide: a real emergency
    check.check = lambda indices: None
    assert ClosestFeasibleSelector().select(proposal.states, screen, check) is None


def test_a_gentle_candidate_goes_before_a_closer_one_that_brakes_in_hard():
    """Within a tier, candidates that never plan a jerk below -GENTLE_JERK are tried first: the closest
    one brakes in at 4 m/s³ (comfort-feasible, but about 6 m/s³ when executed: discomfort braking)."""
    from sncosim.fallback.collision import LazyCollisionCheck
    from sncosim.fallback.filters import CandidateScreen
    from sncosim.fallback.selection import GENTLE_JERK, ClosestFeasibleSelector

    obs = ms.observation(v=10)
    proposal = ms.constant(obs)
    states = np.stack([ms.constant(obs, a0=a).states for a in (0.0, -1.0, -2.0)])  # closest first
    states[0, 1:5, 6] = -4.0  # the closest brakes in hard
    states[1, 1:5, 6] = -GENTLE_JERK  # the next exactly at the bound
    ok = np.ones(3, bool)
    screen = CandidateScreen(comfort_ok=ok, physical_ok=ok, legal_ok=ok, failure_count=np.zeros(3, int))
    check = LazyCollisionCheck(states, obs.vehicle, None, CONTEXT.config.collision, enabled=False)
    assert ClosestFeasibleSelector().select(proposal.states, screen, check) == 1
    states[1, 1:5, 6] = -GENTLE_JERK - 0.5  # none gentle but 2: it wins though farthest
    assert ClosestFeasibleSelector().select(proposal.states, screen, check) == 2
    states[2, 1:5, 6] = -5.0  # none gentle: closest first again
    assert ClosestFeasibleSelector().select(proposal.states, screen, check) == 0


def test_queue_at_walking_pace_is_a_comfortable_stop_not_an_emergency():
    """s16: 2.5 m/s with 4 m to a stopped car. Old: the jerk-limited maximum-braking stop (-9.5 m/s³,
    discomfort braking when executed) because a comfortable stop's TTC dips to 1.45 s on the way;
    now a comfortable stop that keeps the boxes clear and the RSS distance wins."""
    from sncosim.fallback.candidates import COMFORT_STOP_JERK
    from sncosim.types import VehicleParams

    ctx = FallbackContext.build(ms.roadmap(), FallbackConfig())
    gap = 4.0
    obs = ms.observation(v=2.5, agents=[ms.agent("S", VehicleParams().front_from_rear_axle + gap + 2.25, 0.0)])
    d = decide(obs, ms.constant(obs), ctx)
    a = d.executed.states[:, 4]
    assert d.label == "fallback" and d.candidate_family != "emergency_stop"
    assert (np.diff(a) / 0.1).min() >= -COMFORT_STOP_JERK - 1e-6
    assert d.executed.states[-1, 3] < 0.1  # it stops


def _drifting_right(obs, y_end: float):
    """A proposal at the ego's speed that drifts from y = 0 to ``y_end`` over 3 s (quintic, exact heading)."""
    from sncosim.types import Trajectory

    t = 0.1 * np.arange(41)
    w = np.clip(t / 3.0, 0, 1)
    blend = 10 * w**3 - 15 * w**4 + 6 * w**5
    dblend = np.where(w < 1, (30 * w**2 - 60 * w**3 + 30 * w**4) / 3.0, 0.0)
    s = np.zeros((41, 7))
    s[:, 0] = obs.ego.v * t
    s[:, 1] = y_end * blend
    s[:, 2] = np.arctan2(y_end * dblend, obs.ego.v)
    s[:, 3] = obs.ego.v
    return Trajectory(0.0, 0.1, s)


def test_kerb_buffer_takes_over_only_with_a_comfortable_candidate():
    """A proposal drifting to 12 cm from the kerb passes off_drivable (5 cm) but enters the proposal's
    10 cm kerb buffer: a comfortable candidate back to the lane centre replaces it. With only the
    emergency stop left (every other family switched off) the proposal runs: the buffer is a
    preference, not a rule, and never causes a hard stop."""
    import dataclasses

    rm = dataclasses.replace(RM, road_surface=RM.drivable_area)  # the micro road's right kerb at y = -1.6 m
    context = FallbackContext.build(rm)
    obs = ms.observation(v=10.0)
    near = _drifting_right(obs, -0.53)  # right side 12 cm from the kerb at the end
    pred = ConstantVelocityTurnRate().predict(obs.agents, 40, 0.1)
    assert not failed_checks(near.states[None], 0.1, obs, pred, context.config, context.legality_map)["off_drivable"][0]
    d = decide(obs, near, context)
    assert d.label == "fallback" and d.failed_checks == ("kerb_buffer",)
    assert d.executed.states[:, 1].min() > -0.3  # stays near the centre
    far = _drifting_right(obs, -0.3)  # 35 cm from the kerb: outside the buffer
    assert decide(obs, far, context).label == "feasible"
    from sncosim.fallback.config import CANDIDATE_FAMILIES

    only_emergency = FallbackContext.build(rm, FallbackConfig(off=frozenset(CANDIDATE_FAMILIES)))
    assert decide(obs, near, only_emergency).label == "feasible"
    assert decide(obs, near, FallbackContext.build(rm, FallbackConfig(off=frozenset({"legality"})))).label == "feasible"


def test_the_kerb_buffer_widens_with_speed():
    """s24: at 14 m/s through intersection's W->E lane shift the ML proposal promised 0.2-0.45 m from
    the exit's kerb corner and re-planned a tighter line every step; inside 15 cm no candidate could
    get clear any more (all 5 of ml+fallback's kerb grazes in session 23's held-out run). The buffer
    is now 10 cm below 3.3 m/s and grows 5 cm per 3.3 m/s to 30 cm at 13.3 m/s (at most 35 cm)."""
    import dataclasses

    from sncosim.fallback.legality_map import proposal_kerb_buffer_m

    widths = [proposal_kerb_buffer_m(v) for v in (0.0, 3.0, 3.4, 6.7, 10.0, 13.3, 14.0, 17.0, 40.0)]
    assert widths == [0.10, 0.10, 0.15, 0.20, 0.25, 0.25, 0.30, 0.35, 0.35]
    rm = dataclasses.replace(RM, road_surface=RM.drivable_area)  # the micro road's right kerb at y = -1.6 m
    context = FallbackContext.build(rm)
    # the right side comes within 24 cm (14 m/s, y_end -0.4) and 22.5 cm (3 m/s, -0.3) of the kerb
    for v, y_end, label in ((14.0, -0.40, "fallback"), (3.0, -0.30, "feasible")):
        obs = ms.observation(v=v)
        near = _drifting_right(obs, y_end)
        d = decide(obs, near, context)
        assert d.label == label, v
        if label == "fallback":
            assert d.failed_checks == ("kerb_buffer",) and d.executed.states[:, 1].min() > -0.3
    assert 0.3 in context.legality_map.wider_kerb_buffers  # one raster per width used, built on first use


def test_a_candidate_that_keeps_out_of_the_kerb_buffer_beats_a_closer_one_that_enters_it():
    """s20, Monaco: a corner-cutting proposal failed for its braking alone; the closest candidate was
    its own path re-timed (proposal_path), which came within the kerb buffer, and a step later no
    candidate could get clear of the kerb. Within a tier, a collision-free candidate that keeps out
    of the buffer now goes first: here one back towards the lane centre."""
    import dataclasses

    rm = dataclasses.replace(RM, road_surface=RM.drivable_area)  # the micro road's right kerb at y = -1.6 m
    context = FallbackContext.build(rm)
    obs = ms.observation(v=10.0)
    near = _drifting_right(obs, -0.53)  # right side 12 cm from the kerb at the end
    s = near.states.copy()
    t = 0.1 * np.arange(len(s))
    s[:, 4] = np.where(t > 0, -1.0, 0.0)  # a step to -1 m/s²: the jerk fails the comfort preset
    s[:, 3] = obs.ego.v - 1.0 * t
    s[:, 0] = np.concatenate([[0.0], np.cumsum((s[1:, 3] + s[:-1, 3]) / 2 * 0.1)])
    braking = dataclasses.replace(near, states=s)
    d = decide(obs, braking, context)
    assert d.label == "fallback" and "infeasible_jerk" in d.failed_checks
    assert "kerb_buffer" not in d.failed_checks and "off_drivable" not in d.failed_checks
    assert d.candidate_family != "proposal_path"  # the old choice: its own path, to 12 cm from the kerb
    assert d.executed.states[:, 1].min() > -0.3  # keeps well clear of the kerb


def test_a_leader_braking_hard_is_predicted_to_stop_and_the_base_plans_hard_braking_is_not_softened():
    """s20, intersection stress scene: the leader 8 m ahead brakes at 7.2 m/s² from 13.6 m/s; the base
    planner brakes hard too (fails the comfort preset only). With constant-speed prediction a comfortable
    stop looked collision-free, replaced the hard braking and hit the leader. The braking leader is now
    predicted to brake to rest (prediction.BRAKING_PREDICT_MPS2): the layer keeps a stop that ends clear
    of where the leader really stops."""
    from sncosim.types import VehicleParams

    veh = VehicleParams()
    gap0, v_lead, b_lead = 8.0, 13.6, 7.2
    x_lead = veh.front_from_rear_axle + gap0 + 2.25  # the leader's box centre (4.5 m long)
    obs = ms.observation(v=13.2, agents=[ms.agent("L", x_lead, 0.0, v=v_lead, a=-b_lead)])
    proposal = ms.constant(obs, a0=-6.5)  # the base's hard braking at -6.5 m/s² (comfort's 4.05 fails)
    d = decide(obs, proposal, CONTEXT)
    assert d.label in ("fallback", "emergency") and "infeasible_accel" in d.failed_checks
    stop_lead = x_lead + v_lead**2 / (2 * b_lead)  # where the leader comes to rest
    front_end = d.executed.states[:, 0].max() + veh.front_from_rear_axle
    assert front_end < stop_lead - 2.25, (d.candidate_family, front_end, stop_lead - 2.25)


def test_nothing_feasible_and_nothing_in_the_way_is_a_comfortable_stop():
    """Every candidate fails a path check (the ego turning off the road at 10 m/s) and no agent is
    near: the least-harmful stop is a comfortable one (jerk 3 m/s^3), not maximum braking, which
    avoids nothing and is itself discomfort braking (< -5 m/s^3)."""
    obs = ms.observation(v=10, kappa=0.05)
    d = decide(obs, ms.constant(obs, kappa=0.05), CONTEXT)
    assert d.label == "emergency" and "off_drivable" in d.failed_checks
    assert d.candidate_family == "comfort_stop"
    assert d.executed.states[:, 6].min() > -5.0 and d.executed.states[:, 4].min() < -3.0
    # with a car in the way the hardest braking still wins: test_emergency_when_nothing_is_feasible


def test_physically_infeasible_stops_are_still_legality_checked_so_stage_6_can_compare_them():
    """Stage 6 ranks the stops by the checks they fail. Legality used to be checked only on the
    physically feasible candidates and the emergency stop; a physically infeasible comfortable stop
    then counted every legality cause as failed and always lost to maximum braking (held-out
    evaluation: an ML left turn at 5.5 m/s where every candidate broke the curvature rate)."""
    from dataclasses import replace

    from sncosim.fallback import FallbackConfig
    from sncosim.fallback.collision import LazyCollisionCheck
    from sncosim.fallback.decide import candidate_set
    from sncosim.fallback.emergency import LeastHarmfulStop
    from sncosim.fallback.filters import screen_candidates
    from sncosim.fallback.limits import PHYSICAL

    strict = FallbackConfig(physical=replace(PHYSICAL, max_decel=0.5))  # no stop is physically feasible
    ctx = FallbackContext.build(RM, strict)
    obs = ms.observation(v=8)
    p = ms.constant(obs)
    cands = candidate_set(obs, p, strict, path_ok=True)
    screen = screen_candidates(cands, p.dt, obs, strict, ctx.legality_map)
    stops = np.isin(cands.family, ["comfort_stop", "emergency_stop"])
    assert not screen.physical_ok[stops].any()
    assert screen.legal_ok[stops].all()  # checked, and legal on an empty straight road
    assert (screen.failure_count[stops] <= 2).all()  # the deceleration (and jerk) only
    pred = ctx.predictor.predict(obs.agents, len(p) - 1, p.dt)
    collisions = LazyCollisionCheck(cands.states, obs.vehicle, pred, strict.collision)
    chosen = LeastHarmfulStop().choose(cands, screen, collisions)
    assert cands.family[chosen] == "comfort_stop"


def _stopped_car_ahead(gap: float, v: float = 15.0):
    from sncosim.types import VehicleParams

    return ms.observation(v=v, agents=[ms.agent("S", VehicleParams().front_from_rear_axle + gap + 2.25, 0.0)])


def test_harsh_braking_waits_one_step_when_the_threat_is_not_imminent():
    """Stage 7: 15 m/s, a stopped car 30 m ahead. A comfortable stop would touch it ~2.5 s from now,
    maximum braking stops short. Right after gentle driving the firmest comfortable stop runs for one
    step (confirming); a step later (harsh_before) the harsh choice stands."""
    from sncosim.fallback.selection import GENTLE_JERK

    obs = _stopped_car_ahead(30.0)
    now = decide(obs, ms.constant(obs), CONTEXT, harsh_before=False)
    assert now.confirming and now.candidate_family == "comfort_stop"
    assert (np.diff(now.executed.states[:, 4]) / 0.1).min() >= -GENTLE_JERK - 1e-6
    then = decide(obs, ms.constant(obs), CONTEXT, harsh_before=True)
    assert not then.confirming and (np.diff(then.executed.states[:, 4]) / 0.1).min() < -GENTLE_JERK


def test_an_imminent_threat_brakes_hard_at_once():
    obs = _stopped_car_ahead(12.0)  # a comfortable stop touches it within a second and a half
    d = decide(obs, ms.constant(obs), CONTEXT, harsh_before=False)
    assert not d.confirming and d.executed.states[:, 4].min() < -4.05


def test_a_foe_that_would_hit_every_stop_is_cleared_by_breaking_only_right_of_way():
    """Stage 6b (s28): the ego at 4 m/s stands across the path of a car coming from its right at
    8 m/s that reaches it in 1.2 s. Every stop is hit there; the move that drives on clears the car's
    path in time and wins; a move whose boxes still meet the car never does. Which candidates may
    try (right_of_way the only rule broken): test_yield_only_is_right_of_way_and_nothing_else."""
    from sncosim.fallback.collision import LazyCollisionCheck
    from sncosim.fallback.decide import clearing_move
    from sncosim.fallback.filters import CandidateScreen

    crossing = ms.agent("X", 2.0, -13.0, theta=np.pi / 2, v=8.0)  # its front reaches the ego's side at 1.2 s
    obs = ms.observation(v=4.0, agents=(crossing,))
    stop = ms.constant(obs, a0=-3.0).states
    stop[:, 3] = np.maximum(stop[:, 3], 0.0)
    stop[:, 0] = np.concatenate([[0.0], np.cumsum(stop[:-1, 3] * 0.1)])
    go = ms.constant(obs, a0=2.0).states
    states = np.stack([stop, go])
    check = LazyCollisionCheck(states, obs.vehicle, _ctrv_forecast(obs), CONTEXT.config.collision)
    check.check(np.array([0]))
    assert check.unsafe[0], "the stop should be hit where it ends"
    ok = np.ones(2, bool)
    only_yield = CandidateScreen(comfort_ok=ok, physical_ok=ok, legal_ok=~ok, failure_count=np.ones(2, int),
                                 yield_only=ok)
    assert clearing_move(ms.constant(obs).states, only_yield, check) == 1
    too_slow = ms.constant(obs, a0=-1.5).states  # slowing on from 4 m/s: still in the car's path when it arrives
    slow_check = LazyCollisionCheck(np.stack([stop, too_slow]), obs.vehicle, _ctrv_forecast(obs),
                                    CONTEXT.config.collision)
    assert clearing_move(ms.constant(obs).states, only_yield, slow_check) is None


def test_where_every_stop_is_hit_a_move_touching_nothing_beats_it_inside_the_rss_distance():
    """Stage 6b's second pass (s29, stress intersection, dev seed 1): crossing 3 m behind a cyclist at
    4.5 m/s, with a car from the right forecast into every stop, no move keeps the RSS distance (about
    5 m at 5 m/s); driving on at 5 m/s closes to 1 m behind the cyclist but touches nothing, and beats
    the stop that is hit. The move breaks no rule, so it is not right_of_way-only."""
    from sncosim.fallback.collision import LazyCollisionCheck
    from sncosim.fallback.decide import clearing_move
    from sncosim.fallback.filters import CandidateScreen
    from sncosim.types import AgentKind, VehicleParams

    crossing = ms.agent("X", 3.0, -13.0, theta=np.pi / 2, v=8.0)
    bike = ms.agent("B", VehicleParams().front_from_rear_axle + 3.0 + 0.9, 0.0, v=4.5, kind=AgentKind.CYCLIST,
                    length=1.8, width=0.6)
    obs = ms.observation(v=5.0, agents=(crossing, bike))
    stop = ms.constant(obs, a0=-3.0).states
    stop[:, 3] = np.maximum(stop[:, 3], 0.0)
    stop[:, 0] = np.concatenate([[0.0], np.cumsum(stop[:-1, 3] * 0.1)])
    follow = ms.constant(obs, a0=0.0).states
    check = LazyCollisionCheck(np.stack([stop, follow]), obs.vehicle, _ctrv_forecast(obs), CONTEXT.config.collision)
    check.check(np.arange(2))
    steps = stop.shape[0]
    assert check.first_hit[0] < steps, "the stop should be hit"
    assert check.unsafe[1] and check.first_hit[1] == steps, "following should break RSS and touch nothing"
    ok = np.ones(2, bool)
    legal = CandidateScreen(comfort_ok=ok, physical_ok=ok, legal_ok=ok, failure_count=np.zeros(2, int),
                            yield_only=~ok)
    assert clearing_move(ms.constant(obs).states, legal, check) == 1
    hit_only = LazyCollisionCheck(np.stack([stop, stop]), obs.vehicle, _ctrv_forecast(obs), CONTEXT.config.collision)
    assert clearing_move(ms.constant(obs).states, legal, hit_only) is None


def _ctrv_forecast(obs, steps=40, dt=0.1):
    return ConstantVelocityTurnRate().predict(obs.agents, steps, dt)


def test_yield_only_is_right_of_way_and_nothing_else():
    """yield_only: a candidate failing right_of_way alone; one that also runs a red light, leaves the
    road or drives the wrong way is not, nor one that breaks no rule (stage 6b's pool adds the legal
    ones to it, s29)."""
    from sncosim.fallback.filters import yield_only

    masks = {cause: np.zeros(4, bool) for cause in ("red_light", "right_of_way", "off_drivable", "wrong_way")}
    masks["right_of_way"][[0, 1, 2]] = True
    masks["red_light"][1] = True
    masks["wrong_way"][2] = True
    assert yield_only(masks, 4).tolist() == [True, False, False, False]
    assert not yield_only({}, 3).any()
