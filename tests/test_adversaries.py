"""The adversary library (issue #13): every kind misbehaves in real SUMO, asserted on SUMO's own
state (signal letters, lanes, positions, speeds, devices); the pure decision logic; the registry."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import shapely
from shapely.geometry import Point, Polygon

from sncosim.config import ADVERSARY_KINDS
from sncosim.runner.episode import run_expert, start_episode, sumo_config
from sncosim.scenario import AdversarySpec, load_scenes
from sncosim.sumo import ego as ego_mod
from sncosim.sumo.adversaries import ADVERSARIES, AdversaryController, logic
from sncosim.sumo.network import load_roadmap
from sncosim.sumo.session import SumoSession

REPO = Path(__file__).resolve().parents[1]
GREEN_WARMUP_S = 55.0  # the W->E ego crosses its stop line ~18 s into its green (seed 1)
YELLOW_WARMUP_S = 67.5  # ... its leader is ~2 s from the line at the yellow onset
RED_WARMUP_S = 69.0  # ... the ego has to stop for the red


def _scene(kind: str, intensity: float = 1.0, warmup: float = GREEN_WARMUP_S, route=("W_in", "E_out"), **kw):
    base = load_scenes(REPO / "scenarios" / "intersection.toml")[0]
    return replace(base, warmup_s=warmup, ego_route=tuple(route), seed=1,
                   adversaries=(AdversarySpec(kind, intensity, **kw),))


def _run(scene, probe, steps: int = 250) -> AdversaryController:
    """SUMO drives the ego (as in run_expert) with the scene's adversaries; ``probe(ls, ctrl)``
    after every step."""
    import libsumo as ls

    roadmap = load_roadmap(str(scene.network))
    route = roadmap.route(scene.ego_route)
    ctrl = AdversaryController(scene.adversaries, roadmap, scene.seed)
    with SumoSession(sumo_config(scene)) as sim:
        start_episode(sim, scene, roadmap, route, ctrl)
        for _ in range(steps):
            if not ego_mod.ego_present():
                break
            ctrl.step()
            sim.step()
            probe(ls, ctrl)
    return ctrl


def _letter(ls, tls: str, index: int) -> str:
    return ls.trafficlight.getRedYellowGreenState(tls)[index]


def _ego_link(ls):
    """(state letter, distance m) of the ego's next signal, or None."""
    nxt = ls.vehicle.getNextTLS(ego_mod.EGO_ID)
    return (nxt[0][3], nxt[0][2]) if nxt else None


def _ego_has_priority_near(ls, within_m: float = 30.0) -> bool:
    """The ego is inside the junction, or within ``within_m`` of its stop line on 'G' (priority)."""
    if ls.vehicle.getLaneID(ego_mod.EGO_ID).startswith(":"):
        return True
    link = _ego_link(ls)
    return link is not None and link[0] == "G" and link[1] < within_m


def _entry_letters(kind: str, intensity: float = 1.0):
    """Per actor: SUMO's letter of its link (and the ego's next link) at the first step it is on a junction lane."""
    seen: dict[str, tuple] = {}

    def probe(ls, ctrl):
        b = ctrl.behaviours[0]
        a = b.actor
        if a and a in ls.vehicle.getIDList() and a not in seen and ls.vehicle.getLaneID(a).startswith(":"):
            seen[a] = (_letter(ls, b.foe.tls_id, b.foe.link_index), _ego_has_priority_near(ls), ls.vehicle.getSpeed(a))

    ctrl = _run(_scene(kind, intensity), probe)
    return seen, ctrl


def test_registry_keys_are_the_config_kinds():
    assert tuple(ADVERSARIES) == ADVERSARY_KINDS


def test_red_light_runner_enters_on_red_while_the_ego_has_green():
    seen, ctrl = _entry_letters("red_light_runner")
    assert seen, ctrl.events
    (letter, ego_link, speed), = seen.values()
    assert letter in "rR" and ego_link and speed > 1.0, (seen, ctrl.events)


def test_left_turner_crosses_while_the_ego_with_priority_is_close():
    hits = []

    def probe(ls, ctrl):
        b = ctrl.behaviours[0]
        a = b.actor
        if not a or a not in ls.vehicle.getIDList() or not ls.vehicle.getLaneID(a).startswith(":"):
            return
        if _ego_has_priority_near(ls) and ls.vehicle.getSpeed(a) > 2.0:
            hits.append((ls.vehicle.getLaneID(a), _ego_link(ls)))

    ctrl = _run(_scene("left_turn_no_yield"), probe)
    assert hits, ctrl.events
    lane = hits[0][0]
    roadmap = load_roadmap(str(_scene("left_turn_no_yield").network))
    assert any(c.direction == "l" for cs in roadmap.connections.values() for c in cs
               if c.via == lane or lane in roadmap.successors.get(c.via, ())), hits


def test_gap_taker_enters_against_its_signal_ahead_of_the_ego():
    seen, ctrl = _entry_letters("gap_taker")
    assert seen, ctrl.events
    (letter, ego_link, _), = seen.values()
    assert letter in "rRs" and ego_link, (seen, ctrl.events)


def test_turning_truck_is_long_and_turns_across_the_ego_path():
    seen: dict[str, tuple] = {}

    def probe(ls, ctrl):
        a = ctrl.behaviours[0].actor
        if a and a in ls.vehicle.getIDList() and ls.vehicle.getLaneID(a).startswith(":") and a not in seen:
            seen[a] = (ls.vehicle.getVehicleClass(a), ls.vehicle.getLength(a), tuple(ls.vehicle.getRoute(a)),
                       _ego_link(ls))

    ctrl = _run(_scene("turning_truck"), probe)
    assert seen, ctrl.events
    (vclass, length, route, ego_link), = seen.values()
    assert vclass in ("truck", "bus") and length >= 10.0, seen
    assert route[0] == "E_in" and route[-1] in ("S_out", "N_out"), seen  # the oncoming approach, turning
    assert ego_link is not None and ego_link[0] in "Gg", seen


def test_pedestrian_is_on_the_crosswalk_while_its_signal_is_red():
    roadmap = load_roadmap(str(_scene("jaywalker").network))
    on_red = []

    def probe(ls, ctrl):
        b = ctrl.behaviours[0]
        pid = b.actor
        if not pid or pid not in ls.person.getIDList() or b.cross is None:
            return
        cw = b.cross[0]
        poly = Polygon(roadmap.crosswalks[cw])
        tls = b.tracker.path.tls_id
        idx = next(i for i, lk in enumerate(ls.trafficlight.getControlledLinks(tls)) if lk and cw in lk[0][:2])
        if poly.buffer(0.1).contains(Point(*ls.person.getPosition(pid))) and _letter(ls, tls, idx) in "rR":
            on_red.append(ls.simulation.getTime())

    ctrl = _run(_scene("jaywalker"), probe)
    assert len(on_red) >= 5, ctrl.events


def test_jaywalker_is_placed_on_an_edge_with_a_sidewalk():
    """Monaco (OSM): the ego's out-edge of this approach has no sidewalk; a person put there made
    SUMO end the whole simulation at the insertion ("could not find sidewalk", s19)."""
    base = _monaco(["-1645#1", "-1645#0", "1745"], 117.5, "9424 -1645#0 left, early green, jaywalker@0.9",
                   "jaywalker", 0.9, "9424")
    seen = []

    def probe(ls, ctrl):
        pid = ctrl.behaviours[0].actor
        if pid and pid in ls.person.getIDList():
            seen.append(ls.person.getLaneID(pid))

    ctrl = _run(base, probe)
    assert seen and any(e[4] for e in ctrl.events), ctrl.events


def _monaco(route, warmup_s, label, kind, intensity, junction):
    """A Monaco (OSM) scene written out (the generated stress file is regenerated from time to time)."""
    return replace(load_scenes(REPO / "scenarios" / "stress" / "monaco.toml")[0], ego_route=tuple(route),
                   warmup_s=warmup_s, label=label, seed=1,
                   adversaries=(AdversarySpec(kind=kind, intensity=intensity, junction=junction),))


def test_a_foe_spawned_close_to_a_permissive_line_is_inserted_and_acts():
    """s20: the left-turner spawned 3 m before its permissive ('g', never 'G') line at 8.6 m/s could
    not have stopped there, so SUMO dropped it ("will not be able to depart ... never switches to
    'G'") and the adversary never acted (Monaco: left_turn_no_yield acted in 0 of 9 scenes). It now
    departs at a speed SUMO accepts and is released from there."""
    scene = _monaco(["-1325#2", "1345#1"], 71.1, "cluster_5604_5747 -1325#2 right, late green, "
                    "left_turn_no_yield@0.9", "left_turn_no_yield", 0.9, "cluster_5604_5747")
    present = []
    ctrl = _run(scene, lambda ls, ctrl: present.append(ctrl.behaviours[0].actor in ls.vehicle.getIDList()),
                steps=120)
    assert any(present), ctrl.events
    assert any(e[4] and "entered the junction" in e[3] for e in ctrl.events), ctrl.events


@pytest.mark.parametrize("scene", ["intersection", "monaco"])
def test_network_foe_paths_are_the_ones_sumo_reports(scene):
    """The generator's check (adversaries.can_act) reads the foe paths from the network file; they
    are the tracker's, which reads SUMO's controlled links of the ego's signal."""
    from sncosim.sumo.adversaries.junction import network_foe_paths

    if scene == "intersection":
        base = _scene("red_light_runner")
    else:
        base = _monaco(["-1325#2", "1345#1"], 71.1, "m", "left_turn_no_yield", 0.9, "cluster_5604_5747")
    found = []

    def probe(ls, ctrl):
        tr = ctrl.behaviours[0].tracker
        if tr.path is not None and not found:
            key = lambda p: (p.in_lane, p.out_lane, p.link_index)  # noqa: E731
            found.append((sorted(map(key, tr.foe_paths())), sorted(map(key, network_foe_paths(tr.roadmap, tr.path)))))

    _run(base, probe, steps=5)
    (live, offline), = found
    assert live and live == offline


def test_insertable_speed_is_krauss_safe_stop_speed():
    """SUMO's insertion check: from insertable_speed (without the margin) a Krauss car stops within
    the distance (v tau + v^2 / 2b = d)."""
    for d in (0.0, 3.0, 10.0, 40.0):
        v = logic.insertable_speed(d) / logic.INSERTION_SPEED_MARGIN
        assert v * logic.INSERTION_TAU_S + v * v / (2 * logic.INSERTION_DECEL_MPS2) == pytest.approx(d, abs=1e-9)
    assert logic.insertable_speed(3.0) < logic.insertable_speed(10.0)


def test_sudden_brake_leader_decelerates_beyond_its_type_decel():
    worst = {}

    def probe(ls, ctrl):
        a = ctrl.behaviours[0].actor
        if a and a in ls.vehicle.getIDList():
            worst[a] = min(worst.get(a, (0.0, 0.0))[0], ls.vehicle.getAcceleration(a)), ls.vehicle.getDecel(a)

    ctrl = _run(_scene("sudden_brake_leader"), probe)
    (acc, decel), = worst.values()
    assert acc < -decel - 1.0, (worst, ctrl.events)


def test_yellow_dilemma_leader_brakes_hard_at_yellow():
    worst = []

    def probe(ls, ctrl):
        a = ctrl.behaviours[0].actor
        if a and a in ls.vehicle.getIDList():
            nxt = ls.vehicle.getNextTLS(a)
            if nxt and nxt[0][3] in "yY":
                worst.append(ls.vehicle.getAcceleration(a) + ls.vehicle.getDecel(a))

    ctrl = _run(_scene("yellow_dilemma_leader", warmup=YELLOW_WARMUP_S), probe)
    assert worst and min(worst) < -1.0, (worst, ctrl.events)


def test_cut_in_enters_the_ego_lane_in_a_gap_below_its_normal_minimum():
    cuts = []
    state = {}

    def probe(ls, ctrl):
        a = ctrl.behaviours[0].actor
        if not a or a not in ls.vehicle.getIDList():
            return
        lane, ego_lane = ls.vehicle.getLaneID(a), ls.vehicle.getLaneID(ego_mod.EGO_ID)
        if state.get("lane") and state["lane"] != lane and lane == ego_lane:
            gap = ls.vehicle.getLanePosition(a) - ls.vehicle.getLength(a) - ls.vehicle.getLanePosition(ego_mod.EGO_ID)
            normal = ls.vehicle.getMinGap(a) + ls.vehicle.getTau(a) * ls.vehicle.getSpeed(ego_mod.EGO_ID)
            cuts.append((gap, normal))
        state["lane"] = lane

    ctrl = _run(_scene("cut_in"), probe)
    assert cuts and 0.0 < cuts[0][0] < cuts[0][1], (cuts, ctrl.events)


def test_blocked_lane_stands_still_in_the_ego_exit_lane():
    seen = []

    def probe(ls, ctrl):
        a = ctrl.behaviours[0].actor
        if a and a in ls.vehicle.getIDList():
            seen.append((ls.vehicle.getLaneID(a), ls.vehicle.getLanePosition(a), ls.vehicle.getSpeed(a)))

    scene = _scene("blocked_lane")
    ctrl = _run(scene, probe)
    assert len(seen) > 50, ctrl.events
    lanes = {s[0] for s in seen}
    assert len(lanes) == 1 and lanes.pop().startswith("E_out"), seen[:3]  # the ego's exit edge
    assert max(s[2] for s in seen) < 0.05 and max(s[1] for s in seen) - min(s[1] for s in seen) < 0.05


def test_inattentive_followers_have_the_driverstate_device_and_follow_the_ego():
    seen = {}

    def probe(ls, ctrl):
        fol = ls.vehicle.getFollower(ego_mod.EGO_ID, 40.0)
        if fol and fol[0] in ctrl.behaviours[0].ids:
            seen[fol[0]] = float(ls.vehicle.getParameter(fol[0], "device.driverstate.awareness"))

    ctrl = _run(_scene("inattentive_follower", warmup=RED_WARMUP_S), probe)
    assert seen and all(0.0 < aw <= 1.0 for aw in seen.values()), (seen, ctrl.events)


def test_expert_reference_sees_the_adversaries_and_logs_them():
    ep = run_expert(_scene("red_light_runner"))
    acted = [e for e in ep.log.adversary_events if e[4]]
    assert acted and all(e[1] == "red_light_runner" for e in acted)
    assert any("on red" in e[3] for e in acted)


def test_scene_without_adversaries_has_an_empty_log():
    scene = replace(load_scenes(REPO / "scenarios" / "intersection.toml")[0], duration_s=2.0)
    assert run_expert(scene).log.adversary_events == ()


# ------------------------------------------------------------------ pure logic


def test_intensity_makes_every_kind_more_dangerous():
    lo = {k: logic.settings(AdversarySpec(k, 0.0)) for k in ADVERSARY_KINDS}
    hi = {k: logic.settings(AdversarySpec(k, 1.0)) for k in ADVERSARY_KINDS}
    for k in ("red_light_runner", "left_turn_no_yield", "turning_truck", "jaywalker"):
        assert hi[k].offset_s < lo[k].offset_s  # arrives closer to the ego's arrival (or before it)
    assert hi["gap_taker"].offset_s > lo["gap_taker"].offset_s  # a shorter gap ahead of the ego
    for k in ("sudden_brake_leader", "yellow_dilemma_leader"):
        assert hi[k].decel_mps2 > lo[k].decel_mps2 > logic.SUMO_DECEL_MPS2 and hi[k].headway_s < lo[k].headway_s
    assert hi["cut_in"].gap_m < lo["cut_in"].gap_m
    assert hi["blocked_lane"].past_m < lo["blocked_lane"].past_m
    assert hi["inattentive_follower"].action_step_s > lo["inattentive_follower"].action_step_s


def test_params_and_trigger_override_and_unknown_params_fail():
    s = logic.settings(AdversarySpec("red_light_runner", 0.5, trigger_tta_s=2.2, params=(("speed_mps", 12.0),)))
    assert (s.speed_mps, s.trigger_tta_s) == (12.0, 2.2)
    with pytest.raises(ValueError, match="unknown params"):
        logic.settings(AdversarySpec("cut_in", 0.5, params=(("speed_mps", 1.0),)))


def test_timing_functions():
    assert logic.time_to_arrival(20.0, 10.0) == 2.0 and logic.time_to_arrival(5.0, 0.1) == math.inf
    assert logic.time_to_arrival(-1.0, 0.0) == 0.0
    # from rest at 2 m/s^2 up to 10 m/s: 25 m in 5 s, then 10 m/s
    assert logic.time_to_cover(25.0, 0.0, 2.0, 10.0) == pytest.approx(5.0)
    assert logic.time_to_cover(35.0, 0.0, 2.0, 10.0) == pytest.approx(6.0)
    assert logic.time_to_cover(4.0, 0.0, 2.0, 10.0) == pytest.approx(2.0)
    assert logic.fires(2.0, 2.2) and not logic.fires(2.5, 2.2) and not logic.fires(math.inf, 2.2)


def test_path_crossing_of_two_perpendicular_lines():
    a = np.array([[0.0, 0.0], [20.0, 0.0]])
    b = np.array([[10.0, -5.0], [10.0, 5.0]])
    sa, sb = logic.path_crossing(a, b)
    assert (sa, sb) == pytest.approx((10.0, 5.0))
    assert logic.path_crossing(a, b + [0.0, 20.0]) is None
    assert shapely.Point(*logic.point_at(a, 7.0)[:2]).distance(shapely.Point(7.0, 0.0)) < 1e-9


def test_a_leader_that_sumo_inserts_late_is_not_moved_onto_the_ego(monkeypatch):
    """s27: with the harness driving the ego (idm), SUMO inserted a sudden-brake leader 1.8 s after it
    was added (the stress scene below), and settle() moved it back to where it had been wanted 1.8 s
    earlier, which by then was the ego's place: a collision that was no adversary's doing. It is placed
    by the ego's position now."""
    import libsumo as ls

    from sncosim.planners.registry import make_planner
    from sncosim.runner.episode import run_episode

    scenes = load_scenes(REPO / "scenarios" / "stress" / "intersection_adversaries.toml")
    scene = next(s for s in scenes if s.label == "W straight, green: sudden_brake_leader@0.5" and s.seed == 2)
    scene = replace(scene, duration_s=10.0)
    gaps, first_seen = [], []
    step = AdversaryController.step

    def probed(ctrl):
        step(ctrl)
        a = ctrl.behaviours[0].actor
        ids = ls.vehicle.getIDList()
        if a and a in ids and ego_mod.EGO_ID in ids:
            first_seen.append(ls.simulation.getTime())
            if ls.vehicle.getLaneID(a) == ls.vehicle.getLaneID(ego_mod.EGO_ID):
                gaps.append(ls.vehicle.getLanePosition(a) - ls.vehicle.getLength(a)
                            - ls.vehicle.getLanePosition(ego_mod.EGO_ID))

    monkeypatch.setattr(AdversaryController, "step", probed)
    run_episode(scene, make_planner("idm"))
    assert gaps, "the leader never shared the ego's lane"
    assert min(gaps) > 2.0, (min(gaps), first_seen[:3])


def test_a_vehicle_made_long_is_observed_long():
    """s27: the turning truck can be a queued car given a 12 m type (vehicle.setType); the frame reader
    had cached the car's 5 m and the layer, the trace and the scores saw the front 5 m of the bus only."""
    import libsumo as ls

    from sncosim.sumo.adversaries.kinds import _ensure_type
    from sncosim.sumo.observe import FrameReader, vehicle_resized

    scene = _scene("turning_truck")
    with SumoSession(sumo_config(scene)):
        for _ in range(200):
            ls.simulationStep()
        vid = ls.vehicle.getIDList()[0]
        reader = FrameReader()

        def length():
            frame = reader.read()
            return float(frame.length[list(frame.ids).index(vid)])

        assert length() == pytest.approx(ls.vehicle.getLength(vid))
        _ensure_type("sncosim_test_bus_12", "bus", length=12.0)
        ls.vehicle.setType(vid, "sncosim_test_bus_12")
        vehicle_resized(vid)
        assert length() == pytest.approx(12.0)


def test_a_turning_bus_is_forecast_where_sumo_drives_its_box():
    """s28: the lane-following forecast puts a vehicle's box where SUMO does: along the chord between
    its bumpers on the lane (the back one on the lane leading in while the front turns), not tangent
    to the lane at its centre. The tangent box of a 14 m bus in a turn sat up to 2 m off the real one,
    and a stop in the real sweep looked collision-free. Asserted on 12 m and 14 m buses turning left
    and right: every SUMO pose in the 2 s after a bus enters the junction is within 0.25 m and 0.08 rad
    of the forecast's path (the tangent box: 0.3-1.7 m and 0.10-0.26 rad). Poses beyond the forecast's
    end are speed errors along the path and are skipped."""
    import libsumo as ls

    from sncosim.fallback.prediction import JunctionLanes
    from sncosim.types import AgentKind, AgentTrack

    scene = _scene("blocked_lane")
    predictor = JunctionLanes(load_roadmap(str(scene.network)))
    turns = [("W_in", "N_out"), ("W_in", "S_out"), ("E_in", "S_out"), ("S_in", "E_out"), ("N_in", "E_out")]
    forecasts, actual = {}, {}
    with SumoSession(sumo_config(scene)):
        ls.vehicletype.copy("bus", "test_bus_14")
        ls.vehicletype.setLength("test_bus_14", 14.0)
        for i, edges in enumerate(turns):
            ls.route.add(f"test_turn_{i}", list(edges))
            bus_type = "test_bus_14" if i % 2 else "bus"
            ls.vehicle.add(f"turn{i}", f"test_turn_{i}", typeID=bus_type, depart=str(5 + 3 * i))
        for step in range(1500):
            ls.simulationStep()
            for vid in ls.vehicle.getIDList():
                if not vid.startswith("turn"):
                    continue
                fx, fy = ls.vehicle.getPosition(vid)
                theta = math.radians(90.0 - ls.vehicle.getAngle(vid))
                length, v = ls.vehicle.getLength(vid), ls.vehicle.getSpeed(vid)
                x, y = fx - 0.5 * length * math.cos(theta), fy - 0.5 * length * math.sin(theta)
                actual[vid, step] = (x, y, theta)
                lane = ls.vehicle.getLaneID(vid)
                if lane.startswith(":") and vid not in forecasts and v > 1.0:
                    track = AgentTrack(id=vid, kind=AgentKind.BUS, x=x, y=y, theta=theta, v=v,
                                       a=ls.vehicle.getAcceleration(vid), length=length,
                                       width=ls.vehicle.getWidth(vid), lane_id=lane,
                                       history=np.array([[x, y, theta, v]]))
                    forecasts[vid] = (step, predictor.predict((track,), 40, 0.1))
    assert len(forecasts) == len(turns), sorted(forecasts)
    for vid, (step, fc) in forecasts.items():
        path = shapely.LineString(np.stack([fc.x[0], fc.y[0]], axis=1))
        for later in range(step + 1, step + 21):
            x, y, theta = actual[vid, later]
            if path.project(Point(x, y)) >= path.length - 1e-6:
                break
            assert path.distance(Point(x, y)) < 0.25, (vid, later - step, path.distance(Point(x, y)))
            k = int(np.argmin(np.hypot(fc.x[0] - x, fc.y[0] - y)))
            assert abs(math.remainder(fc.theta[0, k] - theta, math.tau)) < 0.08, (vid, later - step)
