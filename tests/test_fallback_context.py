"""The fallback context's per-process sharing: one map geometry and predictor per RoadMap object, and
decisions that do not depend on what earlier episodes built into them (issue #14: per-worker state)."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sncosim.fallback import FallbackConfig, FallbackContext, decide
from sncosim.fallback import context as context_module
from sncosim.fallback.legality_map import LegalityMap
from tests import junction_microscenes as ms

DT = 0.1


def test_contexts_on_one_roadmap_share_its_map_and_predictor_and_another_roadmap_gets_its_own():
    roadmap = ms.roadmap()
    a, b = FallbackContext.build(roadmap), FallbackContext.build(roadmap)
    assert a.legality_map is b.legality_map and a.predictor is b.predictor
    other = FallbackContext.build(ms.roadmap())  # an equal RoadMap, another object
    assert other.legality_map is not a.legality_map and other.predictor is not a.predictor
    lane = FallbackContext.build(roadmap, FallbackConfig(predictor="lane"))
    assert lane.predictor is not a.predictor and lane.legality_map is a.legality_map


def test_the_process_keeps_a_bounded_number_of_entries_least_recently_used_first_out():
    maps = [ms.roadmap() for _ in range(context_module.SHARED_ENTRIES)]
    first = FallbackContext.build(maps[0])
    for rm in maps[1:]:
        FallbackContext.build(rm)  # two entries each: the first map's pair is pushed out
    assert len(context_module._shared) <= context_module.SHARED_ENTRIES
    kept = {key[0] for key in context_module._shared}
    assert id(maps[-1]) in kept and id(maps[0]) not in kept  # the newest stay, the oldest went first
    assert FallbackContext.build(maps[0]).legality_map is not first.legality_map


def test_a_tile_whose_build_failed_leaves_every_later_verdict_as_a_fresh_map_gives_it(monkeypatch):
    """An episode that dies halfway through building a tile (a cell timeout, an error) must not shift
    which exact geometry later lookups on the shared map read."""
    roadmap = ms.roadmap()
    shared_map = LegalityMap.build(roadmap, 0.1).drivable
    rng = np.random.default_rng(3)
    x, y = rng.uniform(-100.0, 300.0, 4000), rng.uniform(-8.0, 11.0, 4000)  # tiles -2 .. 5, near the kerbs
    shared_map.contains(x[:10], y[:10])  # one tile built
    build, calls = shared_map.cache.build, {"n": 0}

    def failing(ix, iy):  # the next tile's build fails at its very end (a cell timeout, an error)
        tile = build(ix, iy)
        calls["n"] += 1
        if calls["n"] == 1:
            raise TimeoutError("cell timeout")
        return tile

    monkeypatch.setattr(shared_map.cache, "build", failing)
    try:
        shared_map.contains(x, y)
    except TimeoutError:
        pass
    monkeypatch.setattr(shared_map.cache, "build", build)
    fresh = LegalityMap.build(roadmap, 0.1).drivable
    assert np.array_equal(shared_map.contains(x, y), fresh.contains(x, y))


@st.composite
def scenes(draw):
    """A micro-scene with a light ahead, a leader and traffic on the crossing road, the ego anywhere
    on the 120 m of road before the junction (its footprints fall in three tiles of 51.2 m, which
    another scene may or may not have built)."""
    x0 = draw(st.floats(-80.0, 40.0))
    v0 = draw(st.floats(0.0, 14.0))
    y0 = draw(st.floats(-1.8, 1.8))  # up to the kerb: footprints on the rasters' boundary cells
    th0 = draw(st.floats(-0.1, 0.1))
    light = draw(st.sampled_from("rGyg"))
    agents = [ms.agent("lead", x0 + draw(st.floats(8.0, 40.0)), 0.0, v=draw(st.floats(0.0, 12.0))),
              ms.agent("cross", ms.JUNCTION_X + 1.6, draw(st.floats(-40.0, 10.0)), theta=np.pi / 2,
                       v=draw(st.floats(0.0, 12.0)), lane_id="n_0"),
              ms.agent("oncoming", x0 + draw(st.floats(-30.0, 60.0)), ms.LANE_W, theta=np.pi, v=10.0, lane_id="w_0")]
    obs = ms.observation(x=x0, v=v0, y=y0, theta=th0, agents=agents)
    line_x = ms.JUNCTION_X - 2 * ms.LANE_W
    ahead = line_x > x0 + obs.vehicle.front_from_rear_axle
    return ms.with_stop_line(obs, light, line_x) if ahead else obs, draw(st.floats(-3.0, 1.0))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(scenes(), min_size=2, max_size=4))
def test_a_warm_shared_map_decides_as_a_fresh_one(scene_list):
    """Decisions with a context whose map earlier scenes filled (in whatever order) equal the decisions
    with a map built for this scene alone, bit for bit."""
    roadmap = ms.roadmap()
    warm = FallbackContext.build(roadmap)
    for obs, jerk in scene_list[1:]:  # earlier episodes build their tiles first
        decide(obs, ms.constant(obs, jerk=jerk), warm)
    obs, jerk = scene_list[0]
    fresh_map = LegalityMap.build(roadmap, warm.config.legality.off_drivable_tol)
    fresh = FallbackContext(warm.config, type(warm.predictor)(roadmap), fresh_map, warm.selector, warm.emergency)
    got, want = decide(obs, ms.constant(obs, jerk=jerk), warm), decide(obs, ms.constant(obs, jerk=jerk), fresh)
    for field in ("label", "failed_checks", "candidate_family", "confirming"):
        assert getattr(got, field) == getattr(want, field), field
    assert np.array_equal(got.executed.states, want.executed.states)
