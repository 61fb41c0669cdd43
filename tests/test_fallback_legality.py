"""Legality on micro-scenes: signals, stop signs, right of way, crosswalks, drivable surface."""

import dataclasses

import numpy as np
import pytest

from sncosim.fallback.candidates import comfortable_stop_distance
from sncosim.fallback.legality import OFF_DRIVABLE_TOL_M, foe_acceleration, legality_failures
from sncosim.fallback.legality_map import LegalityMap
from sncosim.types import AgentKind, Observation, Trajectory
from tests import junction_microscenes as ms

RM = ms.roadmap()
RM_LEGALITY = LegalityMap.build(RM, OFF_DRIVABLE_TOL_M)


def fails(obs, traj, **kw):
    out = legality_failures(traj.states, traj.dt, obs, RM_LEGALITY, **kw)
    return {k for k, v in out.items() if v[0]}


def braking(obs, decel):
    """Constant deceleration to rest."""
    return ms.constant(obs, a0=-decel)


def test_free_road_is_legal():
    obs = ms.observation(v=10)
    assert fails(obs, ms.constant(obs)) == set()


@pytest.mark.parametrize("state", ["r", "u"])
def test_red_light(state):
    obs = ms.with_stop_line(ms.observation(v=10), state, 30.0)
    assert fails(obs, ms.constant(obs)) == {"red_light"}
    assert fails(obs, braking(obs, 2.0)) == set()  # stops after 25 m: bumper at 28.8 < 30


def test_a_plan_stays_short_of_a_red_line_by_the_margin():
    """s19: a stop 1 cm short was legal, the tracker rolled the bumper over and the link vanished."""
    obs = ms.with_stop_line(ms.observation(v=10), "r", 30.0)
    stop = ms.constant(obs, steps=60, a0=-2.0)  # 6 s: the bumper comes to rest at 29.3 m
    for x_line, bad in ((29.4, True), (29.5, True), (29.7, False)):
        line = ms.with_stop_line(ms.observation(v=10), "r", x_line)
        assert (fails(line, stop) == {"red_light"}) is bad, x_line
    # at rest inside the margin: standing is legal, rolling on is not
    still = ms.observation(v=0.0, x=20.0, history_v=0.0)
    at = ms.with_stop_line(still, "r", 20.0 + still.vehicle.front_from_rear_axle + 0.1)
    assert fails(at, ms.constant(at)) == set()
    assert fails(at, ms.constant(at, a0=1.0)) == {"red_light"}


def test_red_light_plan_that_cannot_stop_after_its_horizon():
    obs = ms.with_stop_line(ms.observation(v=10), "r", 38.0)
    slow = ms.constant(obs, a0=-1.0)  # ends at 6 m/s, 2.2 m short of the line: no comfortable stop
    assert fails(obs, slow) == {"red_light"}


def test_yellow_with_room_to_stop_is_red():
    obs = ms.with_stop_line(ms.observation(v=10), "y", 40.0)  # 36.2 m > 10²/(2·4.05) = 12.3 m
    assert fails(obs, ms.constant(obs)) == {"red_light"}


def test_yellow_without_room_to_stop_may_go():
    obs = ms.with_stop_line(ms.observation(v=10), "Y", 14.0)  # 10.2 m < 12.3 m
    assert fails(obs, ms.constant(obs)) == set()


def test_yellow_that_only_a_harsh_stop_could_make_may_go():
    """s23: 16 m ahead at 10 m/s the ideal stop (12.3 m) fits, but the firmest comfortable stop (jerk
    3 m/s³ into 3.6 m/s²) needs 19.9 m: going on is legal, so no harsh stop is forced."""
    ego = ms.observation(v=10)
    obs = ms.with_stop_line(ego, "y", 16.0 + ego.vehicle.front_from_rear_axle)
    assert fails(obs, ms.constant(obs)) == set()


@pytest.mark.parametrize("v", [3.0, 6.0, 9.3, 13.9])
@pytest.mark.parametrize("a0", [-1.5, 0.0, 0.4])
def test_at_yellow_a_comfortable_stop_is_legal_exactly_when_going_on_is_not(v, a0):
    """The yellow rule and the comfort_stop candidates agree: where the rule says stop, the firmest
    comfortable stop is legal; where it says go, no comfortable stop stays short of the line."""
    from sncosim.fallback.candidates import COMFORT_STOP, generate_candidates
    from sncosim.fallback.legality import LegalityConfig, must_stop_at_yellow

    base = ms.observation(v=v, a=a0)
    stop_len = comfortable_stop_distance(v, a0)
    for gap in (0.5 * stop_len, stop_len - 0.5, stop_len + 0.5, stop_len + 1.5):
        if gap <= 0.5:
            continue
        obs = ms.with_stop_line(base, "y", gap + base.vehicle.front_from_rear_axle)
        stop_line = obs.links_ahead[0].distance
        must = must_stop_at_yellow(stop_line, v, a0, LegalityConfig())
        cands, _ = generate_candidates(obs, 60, 0.1)
        stops = cands.states[cands.family == COMFORT_STOP]
        legal = ~legality_failures(stops, 0.1, obs, RM_LEGALITY)["red_light"]
        going = ~legality_failures(ms.constant(obs, a0=0.0).states, 0.1, obs, RM_LEGALITY)["red_light"][0]  # on at v
        assert going is not must, (gap, must)
        if must:
            assert legal[-1], gap  # the firmest comfortable stop (the last decel) is legal


def test_green_is_legal():
    obs = ms.with_stop_line(ms.observation(v=10), "G", 30.0)
    assert fails(obs, ms.constant(obs)) == set()


@pytest.mark.parametrize("state", ["s", "w"])
def test_stop_sign_requires_full_stop(state):
    obs = ms.with_stop_line(ms.observation(v=10), state, 30.0)
    assert fails(obs, ms.constant(obs)) == {"stop_sign"}


@pytest.mark.parametrize("state", ["s", "w"])
def test_stopped_at_stop_line_may_go(state):
    still = ms.observation(v=0.0, x=20.0, history_v=0.0)
    obs = ms.with_stop_line(still, state, 20.0 + still.vehicle.front_from_rear_axle + 1.0)
    go = ms.constant(obs, a0=1.5)
    assert fails(obs, go) == set()
    # the same plan from a rolling start is a violation; remembered stops count
    rolling = ms.with_stop_line(ms.observation(v=3.0, x=20.0), state, 20.0 + still.vehicle.front_from_rear_axle + 5.0)
    assert fails(rolling, ms.constant(rolling, a0=0.5)) == {"stop_sign"}
    assert fails(rolling, ms.constant(rolling, a0=0.5), stopped_at=frozenset({"e_0"})) == set()


def test_stop_sign_stop_inside_the_plan():
    obs = ms.with_stop_line(ms.observation(v=5.0), "s", 2.0 + ms.observation().vehicle.front_from_rear_axle + 6.5)
    # brake to rest within the stop zone (5²/(2·2) = 6.25 m), then the plan ends
    assert fails(obs, braking(obs, 2.0)) == set()


def test_stop_sign_a_speed_dip_is_not_a_stop():
    """A plan that dips below 0.1 m/s for one state and drives on is not a full stop (executed and
    replanned every step, such dips crept over the line at 0.11 m/s); one that stays at rest for
    0.5 s before it drives on is."""
    obs = ms.with_stop_line(ms.observation(v=1.0), "s", 3.0 + ms.observation().vehicle.front_from_rear_axle)
    t = 0.1 * np.arange(41)

    def plan(rest_s: float) -> np.ndarray:
        v = np.where(t < 0.8, 1.0 - t / 0.8 * 0.95, 0.05)  # 1 -> 0.05 m/s in 0.8 s
        v = np.where(t >= 0.8 + rest_s, 0.05 + (t - 0.8 - rest_s) * 1.0, v)  # then away at 1 m/s²
        s = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * 0.1)])
        states = np.zeros((41, 7))
        states[:, 0], states[:, 3] = s, v
        states[:-1, 4] = np.diff(v) / 0.1
        return states

    dip, hold = plan(0.1), plan(0.6)
    assert dip[-1, 0] > 3.0 and hold[-1, 0] > 3.0  # both cross the line
    assert fails(obs, Trajectory(0.0, 0.1, dip)) == {"stop_sign"}
    assert fails(obs, Trajectory(0.0, 0.1, hold)) == set()


def _with(obs: Observation, **kw) -> Observation:
    return Observation(**{**obs.__dict__, **kw})


def test_priority_junction_must_yield():
    obs = ms.with_stop_line(ms.observation(v=10), "m", 20.0)
    foe = ms.agent("F", ms.JUNCTION_X + 1.6, -20.0, theta=np.pi / 2, v=10.0, lane_id="n_0")
    # ego reaches the conflict 20 m ahead in ~1.6 s; the foe reaches it in ~1.5 s
    jf = ms.junction_foe("F", ego_distance=20.0, foe_distance=15.0, must_yield=True)
    o = _with(obs, agents=(foe,), junction_foes=(jf,))
    assert fails(o, ms.constant(o)) == {"right_of_way"}
    assert fails(o, braking(o, 3.0)) == set()  # stops before the conflict area


def test_priority_junction_no_yield_when_ego_has_priority_or_foe_is_far():
    obs = ms.with_stop_line(ms.observation(v=10), "M", 20.0)
    foe = ms.agent("F", ms.JUNCTION_X + 1.6, -20.0, theta=np.pi / 2, v=10.0, lane_id="n_0")
    o = _with(obs, agents=(foe,), junction_foes=(ms.junction_foe("F", 20.0, 15.0, must_yield=False),))
    assert fails(o, ms.constant(o)) == set()
    o = _with(obs, agents=(foe,), junction_foes=(ms.junction_foe("F", 20.0, 90.0, must_yield=True),))
    assert fails(o, ms.constant(o)) == set()  # foe arrives after 9 s: ego long gone


def test_right_before_left_junction_foe():
    obs = ms.with_stop_line(ms.observation(v=8), "=", 15.0)
    foe = ms.agent("R", ms.JUNCTION_X + 1.6, -15.0, theta=np.pi / 2, v=8.0, lane_id="n_0")
    o = _with(obs, agents=(foe,), junction_foes=(ms.junction_foe("R", 15.0, 10.0, must_yield=True),))
    assert fails(o, ms.constant(o)) == {"right_of_way"}


def test_vehicle_already_inside_the_junction_on_a_crossing_lane():
    obs = ms.with_stop_line(ms.observation(v=8), "=", 10.0)
    inside = ms.agent("I", ms.JUNCTION_X + 1.6, -3.0, theta=np.pi / 2, v=1.0, lane_id=":j_1_0")
    o = _with(obs, agents=(inside,))
    assert fails(o, ms.constant(o)) == {"right_of_way"}
    gone = ms.agent("I", ms.JUNCTION_X + 1.6, 30.0, theta=np.pi / 2, v=5.0, lane_id="n2_0")
    o = _with(obs, agents=(gone,))
    assert fails(o, ms.constant(o)) == set()


def test_pedestrian_on_crosswalk_in_the_path():
    ped = ms.agent("P", 30.0, -2.0, theta=np.pi / 2, v=1.2, kind=AgentKind.PEDESTRIAN, length=0.5, width=0.6)
    obs = _with(ms.observation(v=10), agents=(ped,), crosswalks=(ms.crosswalk(28.0, peds=("P",)),))
    assert fails(obs, ms.constant(obs)) == {"pedestrian_crosswalk"}
    assert fails(obs, braking(obs, 3.0)) == set()  # stops at 16.7 m, short of the crossing


def test_pedestrian_far_side_of_crosswalk_walking_away():
    ped = ms.agent("P", 30.0, 7.5, theta=np.pi / 2, v=1.2, kind=AgentKind.PEDESTRIAN, length=0.5, width=0.6)
    obs = _with(ms.observation(v=10), agents=(ped,), crosswalks=(ms.crosswalk(28.0, peds=("P",)),))
    assert fails(obs, ms.constant(obs)) == set()


def test_leaving_the_drivable_surface():
    obs = ms.observation(v=10)
    swerve = ms.constant(obs, kappa=0.05)  # right turn... left by 0.05 1/m: leaves the 2-lane road
    assert "off_drivable" in fails(obs, swerve)
    assert fails(obs, ms.constant(obs, kappa=0.001)) == set()  # drifts 0.8 m: stays in its own lane


def test_encroaching_the_oncoming_lane_is_wrong_way():
    """Hole 4: a drift of 1.6 m puts the left corners 0.95 m into the oncoming lane (w_0)."""
    obs = ms.observation(v=10)
    assert fails(obs, ms.constant(obs, kappa=0.002)) == {"wrong_way"}
    # driving in the oncoming lane's direction there is legal
    west = ms.observation(v=10, x=100.0, y=ms.LANE_W, theta=np.pi)
    assert fails(west, ms.constant(west)) == set()


def test_stopping_in_the_oncoming_lane_is_wrong_way_returning_is_not():
    """Hole 4: starting 1 m into the oncoming lane, a plan that stays there fails, one that leaves passes."""
    obs = ms.observation(v=5.0, y=1.8)  # left corners at y = 2.75: 1.15 m into w_0
    assert "wrong_way" in fails(obs, braking(obs, 3.0))
    assert "wrong_way" not in fails(obs, ms.constant(obs, kappa=-0.02))  # steers back to the right


def _left_turn(state_foe: str, v_foe: float = 12.0, x_foe: float = ms.JUNCTION_X + 2 * ms.LANE_W + 20.0):
    """The ego 19.8 m before a permissive left ('g') with an oncoming car on wa_0 whose link is ``state_foe``."""
    lk = ms.link("g", 19.8, via=":j_2_0", to_lane="n2_0")
    foe = ms.agent("F", x_foe, ms.LANE_W, theta=np.pi, v=v_foe, lane_id="wa_0")
    return ms.observation(v=10.0, x=30.0, agents=(foe,), links=(lk,), route_=ms.left_turn_route(),
                          tls_states={"tl": "g" + state_foe})


def test_permissive_left_yields_to_oncoming_green():
    """Hole 2: the crossing lies on the second part of SUMO's split left turn; the foe's link is 'G'."""
    obs = _left_turn("G")
    assert fails(obs, ms.constant(obs)) == {"right_of_way"}
    assert "right_of_way" not in fails(obs, braking(obs, 3.0))


@pytest.mark.parametrize("state", ["r", "u", "g"])
def test_permissive_left_need_not_yield_to_a_foe_without_priority(state):
    """Hole 2: SUMO's junction model yields to foe links with priority now; an oncoming car at red does not come."""
    obs = _left_turn(state)
    assert fails(obs, ms.constant(obs)) == set()


def test_permissive_left_yellow_foe_that_cannot_stop_still_comes():
    assert "right_of_way" in fails(_left_turn("y"), ms.constant(_left_turn("y")))  # 20 m at 12 m/s: 17.8 m to stop
    far = _left_turn("y", v_foe=8.0)  # 7.9 m to stop comfortably < 17.75 m: it stops
    assert "right_of_way" not in fails(far, ms.constant(far))


def test_ego_waiting_inside_the_junction_still_yields():
    """Hole 2: on the internal lane (its link no longer ahead) the ego still yields to the oncoming 'G' car."""
    turn = RM.lanes[":j_2_0"].centerline
    heading = float(np.arctan2(*(turn[-1] - turn[-2])[::-1]))
    front = turn[-1] - 0.3 * (turn[-1] - turn[-2]) / np.hypot(*(turn[-1] - turn[-2]))
    rear = front - 3.8 * np.array([np.cos(heading), np.sin(heading)])
    foe = ms.agent("F", ms.JUNCTION_X + 2 * ms.LANE_W + 15.0, ms.LANE_W, theta=np.pi, v=12.0, lane_id="wa_0")
    for foe_state, expect in (("G", True), ("r", False)):
        obs = ms.observation(v=0.0, x=float(rear[0]), y=float(rear[1]), theta=heading, agents=(foe,),
                             route_=ms.left_turn_route(), ego_lane_id=":j_2_0", tls_states={"tl": "g" + foe_state},
                             history_v=0.0)
        go = ms.constant(obs, a0=2.0, kappa=0.1)
        assert ("right_of_way" in fails(obs, go)) is expect
        assert "right_of_way" not in fails(obs, ms.constant(obs))  # waiting


def test_sumo_route_footprints_stay_on_the_drivable_area():
    """A real network: boxes along the centre line of a turning route pass, a 3 m offset fails."""
    from pathlib import Path

    from sncosim.fallback.legality import footprint_corners
    from sncosim.sumo.network import load_roadmap

    net = Path(__file__).resolve().parents[1] / "networks" / "grid" / "grid.net.xml"
    if not net.is_file():
        pytest.skip("grid network not built")
    rm = load_roadmap(str(net))
    # a route with a turn: the first edge's successor whose direction is a turn
    conn = next(c for cs in rm.connections.values() for c in cs
                if c.direction in "lr" and not rm.lanes[c.from_lane].is_internal and rm.lanes[c.from_lane].allows_car)
    route = rm.route((rm.lanes[conn.from_lane].edge_id, rm.lanes[conn.to_lane].edge_id))
    line = route.centerline
    s = np.arange(2.0, route.arclength[-1] - 6.0, 1.0)
    xy = np.stack([np.interp(s, route.arclength, line[:, 0]), np.interp(s, route.arclength, line[:, 1])], -1)
    d = np.gradient(xy, axis=0)
    th = np.arctan2(d[:, 1], d[:, 0])
    states = np.zeros((1, len(s), 7))
    states[0, :, 0], states[0, :, 1], states[0, :, 2] = xy[:, 0], xy[:, 1], th
    from sncosim.types import VehicleParams

    corners = footprint_corners(states, VehicleParams())
    ras = LegalityMap.build(rm, OFF_DRIVABLE_TOL_M).drivable
    assert ras.contains(corners[..., 0], corners[..., 1]).all()
    off = states.copy()  # 15 m to the side: between the grid's roads
    off[0, :, 0] -= 15.0 * np.sin(th)
    off[0, :, 1] += 15.0 * np.cos(th)
    corners = footprint_corners(off, VehicleParams())
    outside = ~ras.contains(corners[..., 0], corners[..., 1]).all(-1)
    assert outside.mean() > 0.5


def test_off_drivable_reads_the_collision_metrics_kerb():
    """Step 3 of s16: the check reads roadmap.road_surface shrunk by the paper's 5 cm (the kerb rule
    of the collision metric), exactly at the boundary; the old check let a corner 0.5 m past the bare
    area. The micro road's right kerb is at y = -1.6 m; the ego box is 1.9 m wide (rear axle centred)."""
    import dataclasses

    from sncosim.fallback.legality_map import DrivableRaster

    rm = dataclasses.replace(RM, road_surface=RM.drivable_area)
    lmap = LegalityMap.build(rm, OFF_DRIVABLE_TOL_M)

    def shifted(dy):
        obs = ms.observation(v=10, y=dy)
        return obs, ms.constant(obs)

    for dy, kerb_hit in ((-0.62, True), (-0.58, False)):  # right side at 3 cm / 7 cm from the kerb
        obs, traj = shifted(dy)
        out = legality_failures(traj.states, traj.dt, obs, lmap)
        assert bool(out["off_drivable"][0]) is kerb_hit
        assert not legality_failures(traj.states, traj.dt, obs, RM_LEGALITY)["off_drivable"][0]  # old: bare + 0.5 m
    # exact at the boundary: agrees with shapely on random points near the kerb, raster cells or not
    ras = DrivableRaster(RM.drivable_area, -0.05)
    rng = np.random.default_rng(1)
    x, y = rng.uniform(-50, 50, 4000), rng.uniform(-1.9, -1.3, 4000)
    import shapely

    truth = shapely.contains_xy(RM.drivable_area.buffer(-0.05), x, y)
    assert (ras.contains(x, y) == truth).all()
    # a plan that starts within 5 cm of the kerb (the ego is there) passes by steering away for good
    obs, _ = shifted(-0.62)
    back = ms.constant(obs, kappa=0.004)
    assert not legality_failures(back.states, back.dt, obs, lmap)["off_drivable"][0]


def test_a_kerb_corner_poking_into_the_box_side_is_off_drivable():
    """s18: the check tested the box's corners and long-side midpoints only; a sharp kerb corner
    could reach into the box side between them (ml+fallback at arterial J1: the metric's clearance
    0.039 m, a kerb collision, while all six points were on the road). The exact test (corners plus
    the boundary's reflex vertices inside the box) agrees with shapely on random boxes around an
    L-shaped kerb corner."""
    import shapely

    from sncosim.fallback.legality_map import DrivableRaster

    road = shapely.union(shapely.box(-50, -5, 50, 0), shapely.box(0, -50, 5, 0))  # a T: kerb corners at x 0, 5
    ras = DrivableRaster(road, -0.05)
    shrunk = road.buffer(-0.05)
    rng = np.random.default_rng(7)
    n = 3000
    cx, cy = rng.uniform(-6, 11, n), rng.uniform(-9, 1, n)
    th = rng.uniform(-np.pi, np.pi, n)
    local = np.array([[3.8, 0.95], [-1.0, 0.95], [-1.0, -0.95], [3.8, -0.95]])
    c, s = np.cos(th)[:, None], np.sin(th)[:, None]
    corners = np.stack([cx[:, None] + local[:, 0] * c - local[:, 1] * s,
                        cy[:, None] + local[:, 0] * s + local[:, 1] * c], -1)
    truth = shapely.within(shapely.polygons(corners), shrunk)
    got = ras.boxes_inside(corners)
    assert (got == truth).all(), int((got != truth).sum())
    assert truth.sum() > 100 and (~truth).sum() > 100
    # the case the old six points missed: a 45 deg box whose long side passes 2 cm beyond the kerb
    # corner (0, -5), the corner 1 m from the side's midpoint; corners and midpoints all on the road
    u, nrm = np.array([1.0, -1.0]) / np.sqrt(2), np.array([1.0, 1.0]) / np.sqrt(2)
    p = np.array([0.0, -5.0]) - 0.02 * nrm + 1.0 * u  # the long side's midpoint
    box = np.array([[p + 2.4 * u + 1.9 * nrm, p - 2.4 * u + 1.9 * nrm, p - 2.4 * u, p + 2.4 * u]])
    six = np.concatenate([box[0], 0.5 * (box[0, [0, 2]] + box[0, [1, 3]])])
    assert ras.contains(six[:, 0], six[:, 1]).all()  # the old check: on the road
    assert not shapely.within(shapely.polygons(box), shrunk)[0]  # the metric: within 5 cm of the kerb
    assert not ras.boxes_inside(box)[0]


def _arterial_kerb():
    """The arterial network's road surface shrunk by the kerb margin (a real kerb: many reflex vertices)."""
    from pathlib import Path

    from sncosim.fallback.legality_map import DrivableRaster
    from sncosim.sumo.network import load_roadmap

    net = Path(__file__).resolve().parents[1] / "networks" / "arterial" / "arterial.net.xml"
    if not net.is_file():
        pytest.skip("arterial network not built")
    return DrivableRaster(load_roadmap(str(net)).road_surface, -0.05)


_KERBS: dict = {}


def _kerb(name: str):
    if name not in _KERBS:
        import shapely

        from sncosim.fallback.legality_map import DrivableRaster

        if name == "T":
            road = shapely.union(shapely.box(-50, -5, 50, 0), shapely.box(0, -50, 5, 0))
            _KERBS[name] = DrivableRaster(road, -0.05)
        elif name == "micro":
            _KERBS[name] = RM_LEGALITY.drivable
        else:
            _KERBS[name] = _arterial_kerb()
    return _KERBS[name]


from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(name=st.sampled_from(("T", "micro", "arterial")), seed=st.integers(0, 2**32 - 1),
       length=st.floats(0.5, 14.0), width=st.floats(0.3, 3.0), spread=st.floats(0.0, 6.0))
def test_boxes_inside_fast_path_agrees_with_the_exact_vertex_test_near_kerbs(name, seed, length, width, spread):
    """s19: boxes_inside runs the exact reflex-vertex test only on boxes near_vertex cannot rule out (a
    per-cell distance to the nearest reflex vertex), and on few pairs tests every (box, vertex) pair
    instead of k-d tree neighbours. On random boxes around random reflex vertices (kerb corners) of
    three kerbs, every verdict equals the exact test on every box through the k-d tree, and a box
    near_vertex rules out holds no reflex vertex (shapely)."""
    import shapely

    from sncosim.fallback import legality_map as lm

    ras = _kerb(name)
    rng = np.random.default_rng(seed)
    # the reflex vertices of the tiles around a random point of the kerb
    kerb = shapely.get_coordinates(ras.area)
    anchor = kerb[rng.integers(len(kerb))]
    size = ras.cell * ras.tile
    ix, iy = int(np.floor(anchor[0] / size)), int(np.floor(anchor[1] / size))
    verts = np.concatenate([ras._tile_geometry(ix + i, iy + j)[1] for i in (-1, 0, 1) for j in (-1, 0, 1)])
    if not len(verts):
        verts = np.array([anchor], float)
    n = 400
    at = verts[rng.integers(len(verts), size=n)] + rng.normal(0.0, spread + 1e-3, (n, 2))
    th = rng.uniform(-np.pi, np.pi, n)
    local = np.array([[length / 2, width / 2], [-length / 2, width / 2], [-length / 2, -width / 2],
                      [length / 2, -width / 2]])
    if rng.random() < 0.5:
        local = local[::-1]  # clockwise boxes too
    c, s = np.cos(th)[:, None], np.sin(th)[:, None]
    corners = np.stack([at[:, None, 0] + local[:, 0] * c - local[:, 1] * s,
                        at[:, None, 1] + local[:, 0] * s + local[:, 1] * c], -1)
    got = ras.boxes_inside(corners)
    all_in = ras.contains(corners[..., 0], corners[..., 1]).all(-1)
    saved = lm.ALL_PAIRS_MAX
    try:
        lm.ALL_PAIRS_MAX = 0  # every box, pairs from the k-d tree: the s18 test
        exact = all_in & ~ras._vertex_inside(corners)
    finally:
        lm.ALL_PAIRS_MAX = saved
    assert (got == exact).all(), int((got != exact).sum())
    far = ~ras.near_vertex(corners)
    if far.any():
        polys = shapely.polygons(corners[far])
        nearby = np.concatenate([ras._tile_geometry(ix + i, iy + j)[1] for i in range(-2, 3) for j in range(-2, 3)])
        if len(nearby):
            held = shapely.contains_xy(polys[:, None], nearby[None, :, 0], nearby[None, :, 1])
            assert not held.any()


def test_a_plan_past_the_end_of_its_route_is_not_off_the_map():
    """The map ends where the route leaves the network (x = 400 m here); the episode is complete
    3 m before that, so a plan that runs on past it is not off_drivable (s19: ml+fallback braked to
    a stop on the last 50 m of its route). A route that goes on past the map's edge still fails."""
    from sncosim.geometry import polyline_arclength
    from sncosim.types import Route

    obs = ms.observation(v=10.0, x=370.0)
    assert fails(obs, ms.constant(obs)) == set()
    line = np.array([[-100.0, 0.0], [ms.JUNCTION_X, 0.0], [500.0, 0.0]])
    longer = Route(edges=("e", "e2"), centerline=line, arclength=polyline_arclength(line),
                   lane_ids=("e_0", ":j_0_0", "e2_0"))
    on = ms.observation(v=10.0, x=370.0, route_=longer)
    assert fails(on, ms.constant(on)) == {"off_drivable"}


def test_an_ego_standing_across_a_foes_path_must_leave_before_the_foe_comes():
    """s25, arterial J3: stopped 2.7 m into the near oncoming lane's conflict zone, the ego waited for a car
    100 m away to come up and brake for it; standing there does not yield, leaving in time does."""
    foe = ms.agent("F", ms.JUNCTION_X + 1.6, -80.0, theta=np.pi / 2, v=10.0, lane_id="n_0")
    obs = ms.observation(v=0.0, x=10.0, agents=(foe,), history_v=0.0,
                         junction_foes=(ms.junction_foe("F", ego_distance=-2.7, foe_distance=80.0, size=8.0),))
    assert fails(obs, ms.constant(obs)) == {"right_of_way"}  # standing in its way until it arrives
    assert fails(obs, ms.constant(obs, a0=2.0)) == set()  # out of the zone within 2 s, the foe 8 s away
    near = _with(obs, junction_foes=(ms.junction_foe("F", ego_distance=-2.7, foe_distance=15.0, size=8.0),))
    assert fails(near, ms.constant(near, a0=2.0)) == {"right_of_way"}  # 1.5 s away: too late to leave
    edge = _with(obs, junction_foes=(ms.junction_foe("F", ego_distance=-0.5, foe_distance=80.0, size=8.0),))
    assert fails(edge, ms.constant(edge)) == set()  # at the zone's edge, short of the foe's path: a waiting place


def test_a_foe_arriving_after_the_egos_rear_has_left_the_zone_is_no_violation():
    """s29, stress arterial J2: SUMO still listed a crossing car as a foe the ego must yield to after the
    ego's rear had left the conflict zone; its arrival within the 1 s gap after the ego's (past) exit failed
    every candidate, and the layer emergency-braked the ego from 7.4 to 3.5 m/s in the junction."""
    foe = ms.agent("F", ms.JUNCTION_X + 1.6, -8.0, theta=np.pi / 2, v=6.0, lane_id="n_0")
    obs = ms.observation(v=7.0, x=10.0, agents=(foe,))
    rear_out = obs.vehicle.length + 1.0  # front 1 m + one length past the zone's exit
    past = _with(obs, junction_foes=(ms.junction_foe("F", ego_distance=-3.0 - rear_out, foe_distance=5.0,
                                                     size=3.0),))
    assert fails(past, ms.constant(past)) == set()
    assert fails(past, braking(past, 3.0)) == set()
    inside = _with(obs, junction_foes=(ms.junction_foe("F", ego_distance=-3.0 - obs.vehicle.length + 1.0,
                                                       foe_distance=5.0, size=3.0),))
    assert fails(inside, ms.constant(inside)) == {"right_of_way"}  # its rear still in the zone, the foe 0.8 s off


def test_a_plan_still_moving_at_its_horizon_is_taken_on_to_clear_the_zone():
    """s25, arterial J3: a plan at 3 m/s that could not clear its zone within its 4 s 'never' left it,
    so the ego crept towards a permissive left behind a foe 95 m away; at its last speed it clears in time."""
    foe = ms.agent("F", ms.JUNCTION_X + 1.6, -80.0, theta=np.pi / 2, v=10.0, lane_id="n_0")
    obs = ms.observation(v=3.0, x=10.0, agents=(foe,))
    exit_m = 5.0 + 12.0 + obs.vehicle.length  # the rear clears the zone
    assert 12.0 < exit_m < 3.0 * 8.0  # beyond the 4 s horizon at 3 m/s, within 8 s
    far = _with(obs, junction_foes=(ms.junction_foe("F", ego_distance=5.0, foe_distance=95.0, size=12.0),))
    assert fails(far, ms.constant(far)) == set()  # out after < 8 s, the foe due after 9.5 s
    near = _with(obs, junction_foes=(ms.junction_foe("F", ego_distance=5.0, foe_distance=75.0, size=12.0),))
    assert fails(near, ms.constant(near)) == {"right_of_way"}  # due after 7.5 s: within the 1 s gap
    assert fails(far, braking(far, 0.6)) == {"right_of_way"}  # comes to rest inside the zone (7.5 m on)


def test_a_foes_acceleration_is_its_speed_change_over_the_last_0_4_s():
    """s26, held-out arterial 203: SUMO's dawdling swung a cruising foe's instantaneous acceleration
    between -0.9 and +1.0 m/s² from step to step; counted as +1.0 over 47 m, its arrival came 1 s early
    and the layer braked for one step (-9.2 m/s³). The mean over the history does not swing; a car
    pulling away from rest keeps its acceleration."""
    obs = ms.observation(v=8.0)
    speeds = [9.45, 9.55, 9.47, 9.56, 9.48]
    history = np.array([[50.0 - 0.95 * (4 - k), 20.0, 0.0, v] for k, v in enumerate(speeds)])
    cruising = dataclasses.replace(ms.agent("F", 50.0, 20.0, v=9.48, a=0.97), history=history)
    assert abs(foe_acceleration(cruising, obs)) < 0.1
    pulling = dataclasses.replace(ms.agent("P", 50.0, 20.0, v=1.04, a=2.6),
                                  history=np.array([[50.0, 20.0, 0.0, 0.26 * k] for k in range(5)]))
    assert foe_acceleration(pulling, obs) == pytest.approx(2.6)
    short = dataclasses.replace(pulling, history=pulling.history[-1:])
    assert foe_acceleration(short, obs) == pytest.approx(2.6)  # the last step's value
