"""The ego coupling in real SUMO: followers react, speeds agree, collisions are seen, SSM agrees."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from sncosim.geometry import interpolate_polyline
from sncosim.metrics.events import collision
from sncosim.metrics.footprints import agent_distances, ttc_and_headway
from sncosim.planners.base import PLAN_DT_S, PLAN_HORIZON_STEPS, PlannerInit, PlannerOutput
from sncosim.planners.registry import make_planner
from sncosim.runner.episode import run_episode, run_expert
from sncosim.scenario import load_scenes
from sncosim.types import Observation, Trajectory

ROOT = Path(__file__).resolve().parent.parent


def scene(name: str, index: int, **changes):
    return replace(load_scenes(ROOT / "scenarios" / f"{name}.toml")[index], **changes)


class RoutePlanner:
    """Test planner: follows the route centre line at a speed profile of our choosing, with an
    optional constant lateral offset (m, + = left); ignores everything else."""

    def __init__(self, speed_fn, offset: float = 0.0, name: str = "route-test") -> None:
        self.speed_fn = speed_fn  # (time, current speed) -> target speed
        self.offset = offset
        self.name = name
        self.log: list[tuple[float, float]] = []  # (time, commanded speed for the next step)

    def initialize(self, init: PlannerInit) -> None:
        self.route = init.route

    def plan(self, obs: Observation) -> PlannerOutput:
        n, dt = PLAN_HORIZON_STEPS, PLAN_DT_S
        v_target = self.speed_fn(obs.time, obs.ego.v)
        v = np.empty(n + 1)
        v[0] = obs.ego.v
        for k in range(n):
            v[k + 1] = v[k] + np.clip(v_target - v[k], -8.0 * dt, 3.0 * dt)
        s = obs.route_progress + np.concatenate([[0.0], np.cumsum((v[1:] + v[:-1]) / 2 * dt)])
        pts, heading = interpolate_polyline(self.route.centerline, self.route.arclength, s)
        pts = pts + self.offset * np.stack([-np.sin(heading), np.cos(heading)], -1)
        states = np.zeros((n + 1, 7))
        states[:, :2] = pts
        states[:, 2] = heading
        states[:, 3] = v
        # the tracker reads the plan's curvature (as planners fill it): dθ/ds of the route at the offset
        ds = np.maximum(np.gradient(s), 1e-6)
        kappa_route = np.gradient(np.unwrap(heading)) / ds
        states[:, 5] = kappa_route / np.maximum(1.0 - self.offset * kappa_route, 0.2)
        states[:-1, 4] = np.diff(v) / dt
        self.log.append((obs.time, v[1]))
        return PlannerOutput(Trajectory(obs.time, dt, states))


def test_followers_brake_for_the_moved_ego():
    import libsumo

    sc = scene("arterial", 0, duration_s=12.0)
    seen = []

    class Spy(RoutePlanner):
        def plan(self, obs):
            # who follows the ego, and how fast, straight from SUMO
            follower, gap = libsumo.vehicle.getFollower("ego", 50.0)
            if follower:
                leader = libsumo.vehicle.getLeader(follower, 60)
                seen.append((obs.time, follower, libsumo.vehicle.getSpeed(follower), leader))
            return super().plan(obs)

    # cruise, then brake to a stop from t0 + 4 s
    planner = Spy(lambda t, v: 13.0 if t < sc.ego_depart_s + 7.0 else 0.0)
    run_episode(sc, planner)
    assert seen, "no vehicle followed the ego"
    led_by_ego = [s for s in seen if s[3] and s[3][0] == "ego"]
    assert len(led_by_ego) >= 0.9 * len(seen)
    late = [s for s in seen if s[0] > sc.ego_depart_s + 10.0]
    assert late and min(s[2] for s in late) < 5.0, "the follower did not slow down behind the stopping ego"


def test_reported_speed_matches_commanded():
    import libsumo

    sc = scene("arterial", 0, duration_s=10.0)
    pairs = []

    class Spy(RoutePlanner):
        def plan(self, obs):
            if self.log:  # SUMO's speed now vs the vehicle model's speed after the last step
                pairs.append((libsumo.vehicle.getSpeed("ego"), obs.ego.v))
            return super().plan(obs)

    run_episode(sc, Spy(lambda t, v: 8.0 + 4.0 * np.sin(t)))
    sumo_v, own_v = np.array(pairs).T
    assert len(pairs) > 50
    assert np.median(np.abs(sumo_v - own_v)) < 0.05
    assert np.percentile(np.abs(sumo_v - own_v), 95) < 0.3


def test_deliberate_collision_is_flagged_by_us_and_sumo():
    sc = scene("intersection", 0, duration_s=20.0)
    # full speed into the back of the queue at the red light
    ep = run_episode(sc, RoutePlanner(lambda t, v: 14.0, name="rammer"))
    ours = collision(ep.log)
    assert ours.fired and ours.other != "road_boundary"
    assert ep.log.sumo_collisions, "SUMO saw no collision"
    sumo_t, sumo_other = ep.log.sumo_collisions[0]
    assert abs(sumo_t - ours.first_time) < 0.35


def test_lane_straddling_ego_is_seen_by_sumo():
    """Sublane model + route-bound moveToXY: SUMO keeps the ego's lateral offset, so a collision of
    an ego astride lanes 0 and 1 is SUMO's too (same car, same step; with SUMO's lane model and an
    exact-position move it saw none: every lane-1 car drove through the ego)."""
    sc = scene("arterial", 0, duration_s=20.0)
    ep = run_episode(sc, RoutePlanner(lambda t, v: 20.0, offset=1.6, name="straddler"))
    ours = collision(ep.log)
    assert ours.fired and ours.other not in ("", "road_boundary")
    assert ep.log.sumo_collisions, "SUMO saw no collision of the straddling ego"
    # SUMO's first collision is ours too: the same car, boxes in contact within 0.15 s (our metric also
    # counts boxes that only touch, which SUMO does not: since s18's tracker the first contact here is
    # such a graze with a car of the other approach, 0.8 s before SUMO's first)
    sumo_t, sumo_other = min(ep.log.sumo_collisions)
    ag = ep.log.agents
    touching = (np.asarray(ag.id, dtype=object) == sumo_other) & (agent_distances(ep.log) <= 0.0)
    contact_times = np.asarray(ep.log.times)[np.asarray(ag.step, dtype=int)[touching]]
    assert len(contact_times) and np.abs(contact_times - sumo_t).min() < 0.15


def test_stopped_straddling_ego_is_perceived_from_both_lanes():
    """An ego standing astride lanes 0/1: SUMO reports its true lateral offset, traffic in both
    lanes treats it as the leader and stops or steers around it; no car drives into it (with
    SUMO's lane model and an exact-position move, 3 lane-1 cars drove through it here)."""
    import libsumo

    sc = scene("arterial", 0, duration_s=20.0)
    stop_at = sc.ego_depart_s + 5.0
    offsets, lanes_led = [], set()

    class Spy(RoutePlanner):
        def plan(self, obs):
            if obs.time > stop_at + 3.0 and obs.ego.v < 0.05:
                lane = libsumo.vehicle.getLaneID("ego")  # lane 0 or 1: offset from lane 0's centre
                edge, _, idx = lane.rpartition("_")
                shift = 0.0 if idx == "0" else (libsumo.lane.getWidth(f"{edge}_0") + libsumo.lane.getWidth(lane)) / 2
                offsets.append(libsumo.vehicle.getLateralLanePosition("ego") + shift)
                follower, _ = libsumo.vehicle.getFollower("ego", 60.0)  # SUMO's view from behind
                if follower:
                    lanes_led.add(libsumo.vehicle.getLaneIndex(follower))
                for vid in libsumo.vehicle.getIDList():  # and each car's own leader
                    leader = libsumo.vehicle.getLeader(vid, 60.0) if vid != "ego" else None
                    if leader and leader[0] == "ego":
                        lanes_led.add(libsumo.vehicle.getLaneIndex(vid))
            return super().plan(obs)

    ep = run_episode(sc, Spy(lambda t, v: 8.0 if t < stop_at else 0.0, offset=1.6, name="stopper"))
    assert len(offsets) > 50 and np.allclose(offsets, 1.6, atol=0.1)
    assert lanes_led == {0, 1}
    assert not collision(ep.log).fired and not ep.log.sumo_collisions


def test_background_lane_changes_are_continuous():
    """SUMO's sublane model: background cars change lanes (lane index changes seen) and no car
    moves more than 1 m sideways in one 0.1 s step (SUMO's lane model jumps 3.2 m)."""
    import libsumo

    sc = scene("arterial", 2)  # with SUMO's lane model: 3 jumps of 3.2 m near the idm ego
    last_lane: dict[str, str] = {}
    changes = []

    class Spy(type(make_planner("idm"))):
        def plan(self, obs):
            for vid in libsumo.vehicle.getIDList():
                lane = libsumo.vehicle.getLaneID(vid)
                prev = last_lane.get(vid)
                if prev and prev != lane and prev.rsplit("_", 1)[0] == lane.rsplit("_", 1)[0]:
                    changes.append(vid)
                last_lane[vid] = lane
            return super().plan(obs)

    ep = run_episode(sc, Spy())
    assert len(changes) >= 3, "no background lane change to look at"
    ag = ep.log.agents
    order = np.lexsort((ag.step, ag.id))
    ids, step = ag.id[order], ag.step[order]
    x, y, th = ag.x[order], ag.y[order], ag.theta[order]
    same = (ids[1:] == ids[:-1]) & (step[1:] == step[:-1] + 1) & (ag.kind[order][1:] != "pedestrian")
    lat = np.abs(-np.sin(th[:-1]) * np.diff(x) + np.cos(th[:-1]) * np.diff(y))[same]
    assert same.sum() > 1000 and lat.max() < 1.0


def test_closed_loop_jerk_stays_within_the_vehicle_bound():
    """A plan that slams from cruising to -8 m/s^2 at once: the executed (logged) jerk is the
    finite difference of the logged acceleration and never exceeds VehicleParams.max_jerk."""
    sc = scene("arterial", 0, duration_s=10.0)
    ep = run_episode(sc, RoutePlanner(lambda t, v: 12.0 if t < sc.ego_depart_s + 4.0 else 0.0, name="slammer"))
    ego = ep.log.ego
    assert ego[:, 4].min() < -6.0  # it did brake hard
    assert np.allclose(ego[1:, 6], np.diff(ego[:, 4]) / ep.log.dt)
    assert np.abs(ego[:, 6]).max() <= ep.log.vehicle.max_jerk + 1e-9


def _ssm_series(path: Path) -> tuple[dict[float, float], dict[float, tuple[float, float]]]:
    """(time -> min TTC over SSM's follow conflicts, time -> (SGAP, TGAP) to SUMO's leader)."""
    root = ET.parse(path).getroot()
    ttc: dict[float, float] = {}
    for conflict in root.iter("conflict"):
        spans = {c.tag: c.attrib.get("values", "").split() for c in conflict}
        for t, kind, value in zip(spans["timeSpan"], spans["typeSpan"], spans["TTCSpan"]):
            if kind == "2" and value != "NA":  # 2 = the ego follows the foe on its lane
                key = round(float(t), 1)
                ttc[key] = min(ttc.get(key, np.inf), float(value))
    spans = {c.tag: c.attrib.get("values", "").split() for c in root.find("globalMeasures")}
    gaps = {
        round(float(t), 1): (float(g), float(h))
        for t, g, h in zip(spans["timeSpan"], spans["SGAPSpan"], spans["TGAPSpan"])
        if g != "NA" and h != "NA"
    }
    return ttc, gaps


def test_ttc_and_headway_agree_with_sumo_ssm(tmp_path):
    sc = scene("arterial", 0, duration_s=25.0)
    ssm = tmp_path / "ssm.xml"
    ep = run_episode(sc, make_planner("idm"), ssm_file=str(ssm))
    ttc, headway, leader = ttc_and_headway(ep.log)
    ssm_ttc, ssm_gaps = _ssm_series(ssm)
    # SSM's record at time t describes the state read after the step that ends at t + 0.1
    errs_ttc, errs_tgap = [], []
    for k, t in enumerate(ep.log.times):
        key = round(float(t) - 0.1, 1)
        if not leader[k]:
            continue
        gap = ssm_gaps.get(key)
        if gap is not None and gap[0] < 50.0 and np.isfinite(headway[k]):
            errs_tgap.append(abs(gap[1] - headway[k]))
        if key in ssm_ttc and ssm_ttc[key] < 10.0 and np.isfinite(ttc[k]):
            errs_ttc.append(abs(ssm_ttc[key] - ttc[k]) / ssm_ttc[key])
    assert len(errs_tgap) > 20, "too few following steps to compare"
    assert np.median(errs_tgap) < 0.05  # s
    assert len(errs_ttc) > 5, "too few closing-in steps to compare"
    assert np.median(errs_ttc) < 0.05  # relative


def test_expert_reproduces_the_log_exactly():
    sc = scene("grid", 1, duration_s=10.0)
    a = run_expert(sc).log
    b = run_expert(sc).log
    assert np.array_equal(a.times, b.times)
    assert np.array_equal(a.ego, b.ego)
    assert np.array_equal(a.agents.x, b.agents.x)


def test_idm_stops_at_red_lights():
    """Over several signalized scenes the idm ego meets red lights and never crosses a red line."""
    met_red = 0
    for name, index in (("intersection", 0), ("intersection", 1), ("arterial", 0), ("grid", 0)):
        sc = scene(name, index)
        records: list = []

        class Spy(type(make_planner("idm"))):
            def plan(self, obs, records=records):
                records.append(obs.links_ahead[0] if obs.links_ahead else None)
                return super().plan(obs)

        run_episode(sc, Spy())
        for prev, cur in zip(records, records[1:]):
            if prev is None or prev.state not in "ru" or prev.distance < 0.5:
                continue
            met_red += 1
            # still before the same red line one step later (the line was not crossed)
            assert cur is not None and cur.from_lane == prev.from_lane and cur.distance > 0.0, (name, index, prev)
    assert met_red > 20, "the scenes never brought the ego to a red light"


@pytest.mark.parametrize("planner", ["expert", "idm"])
def test_real_city_network_bologna(planner):
    sc = scene("bologna", 0, duration_s=15.0)
    ep = run_expert(sc) if planner == "expert" else run_episode(sc, make_planner(planner))
    assert len(ep.log.times) > 50 and ep.end_reason in ("duration", "route_completed")
    driven = np.hypot(*np.diff(ep.log.ego[:, :2], axis=0).T).sum()
    assert driven > 10.0  # it moves (a red light may hold it for part of the scene)
    if planner == "expert":
        assert not collision(ep.log).fired


@pytest.mark.parametrize("name", ["intersection", "grid", "unsignalized", "arterial"])
def test_expert_is_clean_on_every_shipped_scenario(name):
    """The reference drives like the log by construction: a collision or an off-route event here
    would be a metric or coupling bug (full matrix: all 64 scenes clean, see the issue note)."""
    from sncosim.metrics.events import off_route
    from sncosim.runner.cell import align_reference

    scenes = load_scenes(ROOT / "scenarios" / f"{name}.toml")
    for sc in scenes[:: max(len(scenes) // 3, 1)]:
        log = run_expert(sc).log
        log = replace(log, reference_ego=align_reference(log, np.column_stack([log.times, log.ego])))
        assert not collision(log).fired, (sc.scene_id, collision(log).detail)
        assert not off_route(log).fired, sc.scene_id


def test_observation_links_match_sumo_next_tls_and_sees_all_kinds():
    """Our upcoming-link letters and distances equal SUMO's own getNextTLS for the ego."""
    import libsumo

    sc = scene("intersection", 1)
    checked = []
    kinds = set()

    class Spy(RoutePlanner):
        def plan(self, obs):
            kinds.update(a.kind.value for a in obs.agents)
            nxt = libsumo.vehicle.getNextTLS("ego")
            tls_links = [lk for lk in obs.links_ahead if lk.tls_id]
            if nxt and tls_links:
                _, _, dist, state = nxt[0]
                checked.append((tls_links[0].state, state, tls_links[0].distance, dist))
            return super().plan(obs)

    run_episode(sc, Spy(lambda t, v: 10.0))
    assert len(checked) > 50
    assert all(ours == theirs for ours, theirs, _, _ in checked)
    assert max(abs(a - b) for _, _, a, b in checked) < 0.5
    assert {"car", "pedestrian"} <= kinds


def test_context_subscription_variables_and_frames_agree_with_getters():
    import libsumo

    from sncosim.sumo import observe

    assert observe._CONTEXT_VARS == (libsumo.VAR_POSITION, libsumo.VAR_ANGLE, libsumo.VAR_SPEED,
                                     libsumo.VAR_ACCELERATION, libsumo.VAR_LANE_ID, libsumo.VAR_LANEPOSITION,
                                     libsumo.VAR_WAITING_TIME)
    sc = scene("intersection", 0, duration_s=4.0)
    pairs = []

    class Spy(RoutePlanner):
        def plan(self, obs):
            full = observe.FrameReader().read()  # every vehicle, plain getters
            near = {a.id: a for a in obs.agents}
            for k, vid in enumerate(full.ids):
                if vid in near:
                    pairs.append((near[vid].x - full.x[k], near[vid].v - full.v[k]))
            return super().plan(obs)

    run_episode(sc, Spy(lambda t, v: 10.0))
    assert len(pairs) > 100
    assert np.abs(np.array(pairs)).max() < 1e-9


def _imports(path: Path) -> set[str]:
    """Top-level names of every module ``path`` imports (lazy imports included)."""
    import ast

    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            out.add(node.module)
    return out


def test_only_the_sumo_adapter_talks_to_sumo_and_it_imports_no_caller():
    pkg = ROOT / "sncosim"
    callers = ("sncosim.scenario", "sncosim.runner", "sncosim.planners", "sncosim.fallback", "sncosim.ml",
               "sncosim.metrics", "sncosim.report", "sncosim.cli")
    for path in sorted(pkg.rglob("*.py")):
        names = _imports(path)
        if (pkg / "sumo") in path.parents:
            bad = {n for n in names if n.startswith(callers)}
            assert not bad, f"{path.relative_to(ROOT)} imports {bad}: sumo/ must not import its callers"
        else:
            bad = {n for n in names if n.split(".")[0] in ("libsumo", "sumolib", "traci")}
            assert not bad, f"{path.relative_to(ROOT)} imports {bad}: only sncosim/sumo/ may"
