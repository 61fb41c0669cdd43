"""The fallback layer's fast paths against straightforward references, candidate by candidate (issue #12).

On hypothesis-generated micro-scenes (tests/junction_microscenes.py: lights, stop signs, a leader,
oncoming, crossing, queued and parked cars, pedestrians on a crosswalk, the ego off its lane), every
candidate's accept / reject from the fast path (one batched screen, the mode-prefiltered collision
check in chunks, the closest-first selection) must equal the one from references that check each
candidate on its own, state by state: the plain per-state feasibility comparisons, the per-profile
footprint samples, a crosswalk check over every state, and the collision check with every agent mode.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sncosim.fallback import FallbackConfig, FallbackContext, decide
from sncosim.fallback.candidates import STOP_FAMILIES, generate_candidates
from sncosim.fallback.checks import any_failure
from sncosim.fallback.collision import LazyCollisionCheck, collision_failures
from sncosim.fallback.decide import PATH_CAUSES, candidate_set, finite_reference
from sncosim.fallback.feasibility import CAUSES as FEASIBILITY_CAUSES
from sncosim.fallback.feasibility import feasibility_failures, feasibility_failures_by_preset
from sncosim.fallback.filters import ARC_STEP_M, footprint_states_by_arc, screen_candidates
from sncosim.fallback.legality import LegalityConfig, footprint_corners, footprint_state_masks, legality_failures
from sncosim.fallback.limits import COMFORT, PHYSICAL
from sncosim.fallback.selection import GENTLE_JERK, l2_distances
from sncosim.geometry import wrap_angle
from sncosim.types import KAPPA, THETA, A, AgentKind, V, X, Y
from tests import junction_microscenes as ms

DT = 0.1
STEPS = 40
ROADMAP = ms.roadmap()
CONTEXTS = {name: FallbackContext.build(ROADMAP, FallbackConfig(predictor=name)) for name in ("ctrv", "lane")}


@st.composite
def scenes(draw):
    """A micro-scene around the junction at x = 60 m, with a link ahead and up to 16 agents."""
    v0 = draw(st.floats(0.0, 14.0))
    y0 = draw(st.floats(-1.5, 1.5))  # beyond 1 m off the centre line: the off-lane returns
    th0 = draw(st.floats(-0.15, 0.15))
    light = draw(st.sampled_from("rGyYsg"))
    x_line = draw(st.floats(12.0, 70.0))
    agents = []
    for i in range(draw(st.integers(0, 16))):
        kind = draw(st.sampled_from(("lead", "oncoming", "crossing", "behind", "parked", "cutin", "free")))
        x = draw(st.floats(-40.0, 80.0))
        v = draw(st.floats(0.0, 13.0))
        if kind == "lead":
            agents.append(ms.agent(f"a{i}", abs(x) + 6.0, 0.0, v=v))
        elif kind == "oncoming":
            agents.append(ms.agent(f"a{i}", x, ms.LANE_W, theta=np.pi, v=v, lane_id="w_0"))
        elif kind == "crossing":
            agents.append(ms.agent(f"a{i}", ms.JUNCTION_X + 1.6, x - 20.0, theta=np.pi / 2, v=v, lane_id="n_0"))
        elif kind == "behind":
            agents.append(ms.agent(f"a{i}", -abs(x) - 6.0, 0.0, v=v))
        elif kind == "parked":
            agents.append(ms.agent(f"a{i}", x, ms.LANE_W + 2.6, v=0.0, stopped_for_s=60.0, lane_id="w_0"))
        elif kind == "cutin":  # an agent turning into the ego's lane at an angle
            agents.append(ms.agent(f"a{i}", abs(x) + 4.0, 1.8, theta=-0.35, v=v, lane_id="w_0"))
        else:  # anywhere near the road, any heading (the collision prefilter's edge cases)
            agents.append(ms.agent(f"a{i}", x, draw(st.floats(-4.0, 7.0)), theta=draw(st.floats(-np.pi, np.pi)),
                                   v=v, lane_id=draw(st.sampled_from(("e_0", "w_0")))))
    peds = []
    for i in range(draw(st.integers(0, 3))):
        peds.append(f"p{i}")
        agents.append(ms.agent(f"p{i}", x_line + 2.0 + draw(st.floats(0.0, 2.0)), draw(st.floats(-3.0, 6.0)),
                               theta=draw(st.sampled_from((np.pi / 2, -np.pi / 2))), v=draw(st.floats(0.0, 2.0)),
                               kind=AgentKind.PEDESTRIAN, length=0.5, width=0.6, lane_id=":c"))
    obs = ms.observation(v=v0, y=y0, theta=th0, agents=agents,
                         crosswalks=(ms.crosswalk(x_line + 2.0, peds=tuple(peds)),) if peds else ())
    return ms.with_stop_line(obs, light, x_line), draw(st.sampled_from(("ctrv", "lane")))


def reference_feasibility(states: np.ndarray, ego, limits) -> dict[str, np.ndarray]:
    """Every bound compared at every state, one trajectory at a time."""
    out = {cause: np.zeros(len(states), bool) for cause in FEASIBILITY_CAUSES}
    eps = 1e-6
    with np.errstate(invalid="ignore"):
        for i, s in enumerate(states):
            v, a, k = s[:, V], s[:, A], s[:, KAPPA]
            jerk, kdot = np.diff(a) / DT, np.diff(k) / DT
            out["non_finite"][i] = not np.isfinite(s).all()
            out["not_at_ego_state"][i] = bool(np.hypot(s[0, X] - ego.x, s[0, Y] - ego.y) > limits.start_position_tol
                                              or abs(wrap_angle(s[0, THETA] - ego.theta)) > limits.start_heading_tol
                                              or abs(s[0, V] - ego.v) > limits.start_speed_tol)
            out["infeasible_speed"][i] = any(x < -eps or x > limits.max_speed + eps for x in v)
            out["infeasible_accel"][i] = any(x > limits.max_accel + eps or x < -limits.max_decel - eps for x in a)
            # the step that arrives at rest while braking is not checked (feasibility.STANDSTILL_MPS)
            out["infeasible_jerk"][i] = any(abs(x) > limits.max_lon_jerk + eps
                                            and not (a[t] < 0 and v[t + 1] <= 1e-3 and abs(a[t + 1]) <= eps)
                                            for t, x in enumerate(jerk))
            out["infeasible_curvature"][i] = any(abs(x) > limits.max_curvature + eps for x in k)
            out["infeasible_curvature_rate"][i] = any(abs(x) > limits.max_curvature_rate + eps for x in kdot)
            out["infeasible_lat_accel"][i] = any(abs(x * x * y) > limits.max_lat_accel + eps for x, y in zip(v, k))
            v_mid = 0.5 * (v[1:] + v[:-1])
            out["infeasible_steering_jerk"][i] = any(abs(x * y) > limits.max_steering_jerk + eps
                                                     for x, y in zip(kdot, v_mid))
    return out


def reference_footprints(candidates, rows, legality_map, vehicle) -> dict[str, np.ndarray]:
    """The arc-length footprint samples of each candidate on its own, from its own lateral profile."""
    out: dict[str, np.ndarray] = {}
    grid_top = float(candidates.arc[rows].max())
    grid = candidates.s0 + ARC_STEP_M * np.arange(int(np.ceil(max(grid_top - candidates.s0, 0.0) / ARC_STEP_M)) + 2)
    for k, i in enumerate(rows):
        path = candidates.path_states(float(candidates.lateral_length[i]), grid)[None]
        masks = footprint_state_masks(path, footprint_corners(path, vehicle), legality_map)
        pos = np.clip((candidates.arc[i] - candidates.s0) / ARC_STEP_M, 0.0, len(grid) - 1)
        lo, hi = np.floor(pos).astype(int), np.ceil(pos).astype(int)
        for cause, bad in masks.items():
            out.setdefault(cause, np.zeros((len(rows), candidates.arc.shape[1]), bool))[k] = bad[0, lo] | bad[0, hi]
    return out


def reference_crosswalk(states: np.ndarray, obs, config: LegalityConfig) -> np.ndarray:
    """(N,) some state after now has a footprint point on a crosswalk with one of its pedestrians near."""
    veh, agents = obs.vehicle, {a.id: a for a in obs.agents}
    corners = footprint_corners(states, veh)  # (N, T, 4, 2)
    pts = np.concatenate([corners, 0.5 * (corners + np.roll(corners, -1, axis=2))], axis=2)
    bad = np.zeros(len(states), bool)
    for cw in obs.crosswalks:
        on = shapely.contains_xy(shapely.Polygon(cw.polygon), pts[..., 0], pts[..., 1]).any(-1)  # (N, T)
        for n, t in zip(*np.nonzero(on)):
            if t == 0:
                continue
            th = states[n, t, THETA]
            cx = states[n, t, X] + veh.center_from_rear_axle * np.cos(th)
            cy = states[n, t, Y] + veh.center_from_rear_axle * np.sin(th)
            for pid in cw.pedestrians:
                p = agents.get(pid)
                if p is None:
                    continue
                dx = p.x + p.v * np.cos(p.theta) * DT * t - cx
                dy = p.y + p.v * np.sin(p.theta) * DT * t - cy
                lx = abs(dx * np.cos(th) + dy * np.sin(th)) - veh.length / 2
                ly = abs(-dx * np.sin(th) + dy * np.cos(th)) - veh.width / 2
                bad[n] |= bool(np.hypot(max(lx, 0.0), max(ly, 0.0)) < config.ped_clearance)
    return bad


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenes())
def test_fast_screen_and_collisions_match_per_candidate_references(scene):
    """The batched screen and the prefiltered, chunked collision check give every candidate the
    verdict its own straightforward check gives."""
    obs, predictor = scene
    context = CONTEXTS[predictor]
    config, lmap = context.config, context.legality_map
    cands, _ = generate_candidates(obs, STEPS, DT)
    states = cands.states
    # feasibility: the shared-quantity batch equals per-state comparisons, for both presets
    comfort, physical = feasibility_failures_by_preset(states, DT, obs.ego, (COMFORT, PHYSICAL))
    for fast, limits in ((comfort, COMFORT), (physical, PHYSICAL)):
        ref = reference_feasibility(states, obs.ego, limits)
        single = feasibility_failures(states, DT, obs.ego, limits)
        for cause in FEASIBILITY_CAUSES:
            assert (fast[cause] == ref[cause]).all() and (single[cause] == ref[cause]).all(), cause
    screen = screen_candidates(cands, DT, obs, config, lmap)
    assert (screen.comfort_ok == ~any_failure(reference_feasibility(states, obs.ego, COMFORT), len(states))).all()
    physical_ok = ~any_failure(reference_feasibility(states, obs.ego, PHYSICAL), len(states))
    assert (screen.physical_ok == physical_ok).all()
    # legality: each checked candidate alone, with its own footprint samples
    rows = np.flatnonzero(physical_ok | np.isin(cands.family, STOP_FAMILIES))  # the stops: stage 6 compares them
    batched = footprint_states_by_arc(cands, rows, lmap, obs.vehicle)
    own = reference_footprints(cands, rows, lmap, obs.vehicle)
    assert batched.keys() == own.keys() and all((batched[c] == own[c]).all() for c in own)
    legal_ref = np.zeros(len(states), bool)
    for k, i in enumerate(rows):
        fails = legality_failures(states[i : i + 1], DT, obs, lmap, config.legality,
                                  footprint_states={c: m[k : k + 1] for c, m in own.items()})
        legal_ref[i] = not any(m[0] for m in fails.values())
    assert (screen.legal_ok == legal_ref).all()
    crosswalk = legality_failures(states, DT, obs, lmap, config.legality)["pedestrian_crosswalk"]
    assert (crosswalk == reference_crosswalk(states, obs, config.legality)).all()
    # collisions: the prefiltered batch and the chunks equal every candidate alone with every mode
    forecast = context.predictor.predict(obs.agents, STEPS, DT)
    batch, batch_first = collision_failures(states, obs.vehicle, forecast, config.collision)
    lazy = LazyCollisionCheck(states, obs.vehicle, forecast, config.collision)
    for start in range(0, len(states), 5):
        lazy.check(np.arange(start, min(start + 5, len(states))))
    collides = np.zeros(len(states), bool)
    for i in range(len(states)):
        alone, first = collision_failures(states[i : i + 1], obs.vehicle, forecast, config.collision, prefilter=False)
        for cause, mask in alone.items():
            assert batch[cause][i] == mask[0], (cause, i)
        assert batch_first[i] == first[0] == lazy.first_hit[i]
        collides[i] = any(m[0] for m in alone.values())
    assert (lazy.collides == collides).all()


def reference_choice(proposal_states, cands, screen, collides, unsafe) -> int | None:
    """Eq. 6 over fully checked candidates: the closest collision-free one of the comfort tier (the
    gentle ones first, selection.GENTLE_JERK), else its closest safe one, then the same in the physical tier."""
    distance = l2_distances(cands.states, proposal_states)
    harsh = [bool(np.nanmin(c[:, 6]) < -GENTLE_JERK - 1e-6) for c in cands.states]
    for feasible in (screen.comfort_ok, screen.physical_ok):
        ranked = sorted(range(len(distance)), key=lambda i: (harsh[i], distance[i], i))
        order = [i for i in ranked if feasible[i] and screen.legal_ok[i]]
        for i in order:
            if not collides[i]:
                return i
        for i in order:
            if not unsafe[i]:
                return i
    return None


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenes(), st.floats(-3.0, 1.0))
def test_decision_equals_full_argmin(scene, jerk):
    """decide's lazily collision-checked, chunked selection picks the candidate that checking every
    candidate first and taking the closest would pick."""
    obs, predictor = scene
    context = CONTEXTS[predictor]
    proposal = ms.constant(obs, jerk=jerk)
    decision = decide(obs, proposal, context)
    if decision.label == "feasible":
        return
    cands = candidate_set(obs, proposal, context.config, path_ok=not set(decision.failed_checks) & PATH_CAUSES)
    screen = screen_candidates(cands, DT, obs, context.config, context.legality_map)
    forecast = context.predictor.predict(obs.agents, STEPS, DT)
    masks, _ = collision_failures(cands.states, obs.vehicle, forecast, context.config.collision, prefilter=False)
    collides = any_failure(masks, len(cands.states))
    unsafe = masks["collision_agent"] | masks["collision_static"] | masks["unsafe_distance"]
    chosen = reference_choice(finite_reference(proposal, obs), cands, screen, collides, unsafe)
    if chosen is None:
        assert decision.label == "emergency"
    else:
        assert decision.label == "fallback"
        assert np.array_equal(decision.executed.states, cands.states[chosen])


def test_feasibility_by_preset_ignores_nan_like_the_per_state_comparisons():
    """A trajectory with NaN in some states still reports the finite states that break a bound."""
    obs = ms.observation(v=8.0)
    traj = ms.constant(obs, jerk=-9.0).states.copy()  # decelerates past the comfort bounds
    traj[10:12, V] = np.nan
    traj[20, KAPPA] = np.nan
    states = traj[None]
    presets = (COMFORT, PHYSICAL)
    for limits, fast in zip(presets, feasibility_failures_by_preset(states, DT, obs.ego, presets)):
        ref = reference_feasibility(states, obs.ego, limits)
        assert all((fast[c] == ref[c]).all() for c in FEASIBILITY_CAUSES)
    assert fast["non_finite"][0] and fast["infeasible_accel"][0]


def test_collision_prefilter_keeps_an_angled_leader():
    """A car 40 m ahead in the ego's lane at 50 deg (leaving it at 3 m/s) is an RSS leader that no box
    ever touches: the mode prefilter must keep it (its heading bound is 60 deg, widened by the
    candidates' spread), and some candidates, not all, then fail the RSS distance."""
    for theta in (0.87, -0.87):
        obs = ms.observation(v=10.0, agents=(ms.agent("x", 40.0, 0.3, theta=theta, v=3.0),))
        context = CONTEXTS["ctrv"]
        forecast = context.predictor.predict(obs.agents, STEPS, DT)
        cands, _ = generate_candidates(obs, STEPS, DT)
        fast, _ = collision_failures(cands.states, obs.vehicle, forecast, context.config.collision)
        full, _ = collision_failures(cands.states, obs.vehicle, forecast, context.config.collision, prefilter=False)
        assert all((fast[c] == full[c]).all() for c in full)
        assert fast["unsafe_distance"].any() and not fast["unsafe_distance"].all()
        assert not fast["collision_agent"].any()


@settings(max_examples=30, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 8), st.floats(-4.0, 4.0), st.floats(0.0, 1.5), st.booleans()),
                max_size=12))
def test_yaw_rates_in_one_pass_equal_the_per_agent_loop(specs):
    """prediction._yaw_rates (one array pass) gives each agent the yaw rate the per-agent loop gives:
    heading change over the last YAW_RATE_WINDOW rows, 0 for pedestrians and short histories."""
    from sncosim.fallback.prediction import MAX_YAW_RATE, YAW_RATE_WINDOW, _yaw_rates

    agents = []
    for i, (rows, theta, turn, walker) in enumerate(specs):
        a = ms.agent(f"a{i}", 0.0, 0.0, theta=theta, v=5.0,
                     kind=AgentKind.PEDESTRIAN if walker else AgentKind.CAR)
        hist = a.history[-rows:].copy() if rows else a.history[:0]
        hist[:, 2] += turn * np.arange(len(hist)) * DT
        agents.append(dataclasses.replace(a, history=hist))
    expected = np.zeros(len(agents))
    for i, a in enumerate(agents):
        h = a.history
        if a.kind != AgentKind.PEDESTRIAN and len(h) >= 2:
            k = min(len(h), YAW_RATE_WINDOW)
            expected[i] = np.clip(wrap_angle(h[-1, 2] - h[-k, 2]) / ((k - 1) * DT), -MAX_YAW_RATE, MAX_YAW_RATE)
    assert np.array_equal(_yaw_rates(tuple(agents), DT), expected)
