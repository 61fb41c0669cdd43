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
