"""Scenario loading (strict), scene expansion, routes on the shipped and the real networks."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sncosim.roadmap import RouteError
from sncosim.scenario import ConfigError, draw_route_via_junction, load_scenario, load_scenes
from sncosim.sumo.network import load_roadmap

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = sorted((ROOT / "scenarios").glob("*.toml"))
SCENARIO_FILES = [p for p in SCENARIOS if "matrix" not in p.name]


@pytest.mark.parametrize("path", SCENARIO_FILES, ids=lambda p: p.stem)
def test_shipped_scenarios_expand_to_drivable_scenes(path):
    spec = load_scenario(path)
    scenes = load_scenes(path)
    assert len(scenes) == len(spec.seeds) * len(spec.egos)
    assert len({s.scene_id for s in scenes}) == len(scenes)
    roadmap = load_roadmap(str(spec.network))
    for s in scenes:
        route = roadmap.route(s.ego_route)
        # consecutive lanes of the route meet (lane changes inside an edge are blended, not jumps)
        for a, b in zip(route.lane_ids, route.lane_ids[1:]):
            la, lb = roadmap.lanes[a], roadmap.lanes[b]
            if la.edge_id != lb.edge_id:
                assert np.hypot(*(la.centerline[-1] - lb.centerline[0])) < 1.0, (a, b)
        assert route.arclength[-1] > 150.0


def test_via_junction_draws_deterministic_routes_through_it():
    rm = load_roadmap(str(ROOT / "networks" / "grid" / "grid.net.xml"))
    a = draw_route_via_junction(rm, "B1", 7)
    assert a == draw_route_via_junction(rm, "B1", 7)
    assert any(rm.edge_to_node[e] == "B1" for e in a)
    rm.route(a)
    with pytest.raises(RouteError):
        draw_route_via_junction(rm, "no_such_junction", 1)


def test_seeds_must_be_ints(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(f'name = "x"\nnetwork = "{ROOT}/networks/grid/grid.net.xml"\nseeds = [1, "two"]\n'
                 '[[ego]]\nvia_junction = "B1"\n')
    with pytest.raises(ConfigError, match=r"seeds\[1\]: expected int"):
        load_scenario(p)


def test_ego_needs_exactly_one_of_route_or_junction(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(f'name = "x"\nnetwork = "{ROOT}/networks/grid/grid.net.xml"\n'
                 '[[ego]]\nvia_junction = "B1"\nroute = ["A1B1"]\n')
    with pytest.raises(ConfigError, match=r"ego\[0\]: give exactly one"):
        load_scenario(p)


def test_drivable_area_covers_lanes_and_junctions_on_bologna():
    rm = load_roadmap(str(ROOT / "networks" / "bologna" / "acosta_buslanes.net.xml"))
    import shapely

    car_lanes = [lg for lg in rm.lanes.values() if lg.allows_car and not lg.is_internal]
    from sncosim.geometry import interpolate_polyline, polyline_arclength

    arcs = [polyline_arclength(lg.centerline) for lg in car_lanes]
    mids = [interpolate_polyline(lg.centerline, arc, 0.5 * arc[-1])[0] for lg, arc in zip(car_lanes, arcs)]
    inside = shapely.contains_xy(rm.drivable_area, np.array(mids)[:, 0], np.array(mids)[:, 1])
    assert inside.mean() > 0.99
    assert not shapely.contains_xy(rm.drivable_area, -1e4, -1e4)


def test_a_lane_going_on_at_an_angle_leaves_no_wedge_open_at_its_joint():
    """s30, Monaco (development seeds): each lane polygon ends square to its last segment, so where the
    next lane goes on at an angle the two left a wedge open on the outside of the bend, 5 cm wide at the
    kerb and reaching the centre line. A car on the centre line touched that "kerb" (an at-fault kerb
    collision) and every fallback plan was off the drivable area. The joint is now road."""
    import shapely

    from sncosim.roadmap import drivable_area
    from sncosim.types import Lane

    def lane(lid, pts):
        pts = np.asarray(pts, float)
        return Lane(lid, lid, 0, pts, 3.2, 13.9, True, False, float(np.hypot(*(pts[-1] - pts[0]))))

    bend = np.radians(10.0)
    lanes = {"a": lane("a", [(0, 0), (20, 0)]), "b": lane("b", [(20, 0), (20 + 20 * np.cos(bend), 20 * np.sin(bend))])}
    wedge = (20.0 + 0.05, -1.5)  # outside of the bend, just past the joint, near the kerb line (y = -1.6)
    assert not shapely.contains_xy(drivable_area(lanes, []), *wedge)
    joined = drivable_area(lanes, [], {"a": ("b",)})
    assert shapely.contains_xy(joined, *wedge)
    assert not shapely.contains_xy(joined, 20.0, -1.7)  # the kerb itself stays where it was
    rm = load_roadmap(str(ROOT / "networks" / "monaco" / "monaco.net.xml"))
    car = shapely.box(-2.4, -0.95, 2.4, 0.95)  # the ego's box, centred on the lane's centre line at the wedge
    pose = shapely.affinity.translate(shapely.affinity.rotate(car, 1.10, use_radians=True, origin=(0, 0)), 576.5, 640.3)
    assert rm.drivable_area.contains(pose) and rm.road_surface.contains(pose)
