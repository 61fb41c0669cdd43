"""Scoring an episode: the metric registry, distance driven, time on the fallback, the results row."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from sncosim.metrics import events as ev
from sncosim.metrics import registry
from sncosim.metrics.distance import METERS_PER_MILE, ego_distance_m, miles
from sncosim.metrics.fallback_usage import fallback_usage
from sncosim.metrics.score import route_completion, score_episode
from sncosim.types import Decision, Trajectory
from tests.episode_logs import agent, lead_x, make_log, straight

BOOKKEEPING = dict(route_progress_m=40.0, route_length_m=80.0, end_reason="duration", wall_s=1.5)


def decision(label: str, *failed: str) -> Decision:
    traj = Trajectory(0.0, 0.1, np.zeros((3, 7)))
    return Decision(label, failed, traj, traj)


# ------------------------------------------------------------------------------------ registry
def test_registry_lists_the_paper_events():
    assert registry.registered_names() == registry.BUILTIN_NAMES
    assert registry.BUILTIN_NAMES == (*registry.EVENT_NAMES, *registry.COLLISION_KIND_NAMES)
    assert registry.get_event("collision") is ev.collision
    with pytest.raises(KeyError):
        registry.get_event("nope")
    log = make_log(straight())
    assert registry.score_events(log) == {name: getattr(ev, name)(log) for name in registry.BUILTIN_NAMES}


def test_registry_register_extra_event():
    def always(log):
        return ev.EventResult(True, 0.0, 1.0, "always")

    registry.register_event("always", always)
    try:
        assert registry.registered_names() == (*registry.BUILTIN_NAMES, "always")
        with pytest.raises(KeyError):
            registry.register_event("always", always)
        assert registry.score_events(make_log(straight()), ["always"])["always"].fired
        row = score_episode(make_log(straight()), **BOOKKEEPING)
        assert row["always"] is True and row["always_time"] == 0.0 and row["always_detail"] == "always"
    finally:
        registry.unregister_event("always")
    assert registry.registered_names() == registry.BUILTIN_NAMES
    for name in ("collision", "collision_kerb"):
        with pytest.raises(KeyError):
            registry.unregister_event(name)


# ------------------------------------------------------------------------------------ distance
def test_distance_and_miles():
    log = make_log(straight(n=51, v=10.0))
    assert ego_distance_m(log) == pytest.approx(50.0)
    assert miles(log) == pytest.approx(50.0 / METERS_PER_MILE)
    assert METERS_PER_MILE == 1609.344
    assert ego_distance_m(make_log(straight(n=1))) == 0.0


# ------------------------------------------------------------------------------------ fallback usage
def test_fallback_usage_counts_steps_and_causes():
    usage = fallback_usage((None, decision("feasible"), decision("fallback", "collision_agent", "red_light"),
                            decision("emergency", "collision_agent")))
    assert usage.fraction == pytest.approx(2 / 4)  # over all steps, None included
    assert usage.causes == {"collision_agent": 2, "red_light": 1}


def test_fallback_usage_without_a_fallback_is_nan():
    usage = fallback_usage((None, None))
    assert math.isnan(usage.fraction) and usage.causes == {}


# ------------------------------------------------------------------------------------ results row
def test_score_episode_row():
    log = make_log(straight(), [agent("lead", x0=lead_x(9.0), v=10.0)])
    log = replace(log, decisions=(decision("fallback", "ttc"),) + (decision("feasible"),) * 50,
                  sumo_collisions=((1.0, "x"),))
    row = score_episode(log, **BOOKKEEPING)
    names = registry.BUILTIN_NAMES
    assert list(row) == ["miles", "duration_s", *names, "fallback_fraction", "route_completion", "end_reason",
                         "sumo_collision", "wall_s", *[f"{n}_{c}" for n in names for c in ("time", "detail")],
                         "cause_ttc"]
    assert row["close_call"] is True and row["collision"] is False
    assert row["close_call_time"] == 0.0 and math.isnan(row["collision_time"])
    assert row["close_call_detail"].startswith("headway")
    assert row["miles"] == pytest.approx(50.0 / METERS_PER_MILE)
    assert row["duration_s"] == pytest.approx(5.1)
    assert row["fallback_fraction"] == pytest.approx(1 / 51) and row["cause_ttc"] == 1
    assert row["route_completion"] == 0.5 and row["end_reason"] == "duration" and row["wall_s"] == 1.5
    assert row["sumo_collision"] is True


def test_route_completion_is_capped():
    assert route_completion(120.0, 100.0) == 1.0
    assert route_completion(5.0, 0.0) == 1.0
    assert route_completion(25.0, 100.0) == 0.25
