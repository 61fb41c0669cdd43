"""build_observation's cheaper helpers (itemgetter history lookup, ego history from states4, AgentTrack
built without the frozen dataclass's __setattr__) give the same Observation as the plain code, on
frames recorded from a real SUMO run (every vehicle with a drivable route, every step)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from sncosim.sumo import observe as O
from sncosim.types import AgentTrack

REPO = Path(__file__).resolve().parent.parent


def plain_history(frames, vid):
    rows = []
    for f in frames[-O.HISTORY_STEPS - 1:]:
        i = f.row_of(vid)
        if i >= 0:
            rows.append((f.time, float(f.x[i]), float(f.y[i]), float(f.theta[i]), float(f.v[i])))
    return np.asarray(rows, dtype=float).reshape(-1, 5)


def plain_histories(frames, ids):
    out = []
    for a in ids:
        rows = [f.states4[f.row_of(a)] for f in frames[-O.HISTORY_STEPS - 1:] if f.row_of(a) >= 0]
        out.append(np.asarray(rows, dtype=float).reshape(-1, 4))
    return out


def same(a, b, path="obs") -> None:
    """Deep equality (arrays exactly, NaN equal to NaN); AssertionError naming the first difference."""
    assert type(a) is type(b), (path, type(a), type(b))
    if dataclasses.is_dataclass(a):
        for f in dataclasses.fields(a):
            same(getattr(a, f.name), getattr(b, f.name), f"{path}.{f.name}")
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b, equal_nan=True), path
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), path
        for k, (x, y) in enumerate(zip(a, b)):
            same(x, y, f"{path}[{k}]")
    elif isinstance(a, dict):
        assert a.keys() == b.keys(), path
        for k in a:
            same(a[k], b[k], f"{path}[{k!r}]")
    else:
        assert a == b or (a != a and b != b), (path, a, b)


def test_agent_track_without_setattr_is_the_dataclass():
    values = {f.name: k for k, f in enumerate(dataclasses.fields(AgentTrack))}
    values["history"] = np.zeros((1, 4))
    fast, plain = O._agent_track(**values), AgentTrack(**values)
    same(fast, plain)
    with pytest.raises(dataclasses.FrozenInstanceError):
        fast.x = 1.0


def test_same_observation_as_the_plain_code_on_recorded_frames(monkeypatch):
    pytest.importorskip("libsumo")
    from sncosim.roadmap import RouteError
    from sncosim.runner.episode import sumo_config
    from sncosim.scenario import load_scenes
    from sncosim.sumo.network import load_roadmap
    from sncosim.sumo.record import record_frames
    from sncosim.types import VehicleParams

    scene = load_scenes(REPO / "scenarios" / "intersection.toml")[0]
    roadmap = load_roadmap(str(scene.network))
    rec = record_frames(sumo_config(scene), start_s=scene.begin_s + scene.warmup_s, n_steps=40)
    frames = list(rec.frames)
    vehicle = VehicleParams()
    compared = agents = 0
    for vid, edges in sorted(rec.routes.items()):
        try:
            route = roadmap.route(edges)
        except RouteError:
            continue
        for k in range(1, len(frames) + 1):
            window = frames[max(0, k - O.HISTORY_STEPS - 1):k]
            if window[-1].row_of(vid) < 0:
                continue
            fast = O.build_observation(window, roadmap, vid, route, vehicle)
            with monkeypatch.context() as m:
                m.setattr(O, "_history", plain_history)
                m.setattr(O, "_histories", plain_histories)
                m.setattr(O, "_agent_track", AgentTrack)
                plain = O.build_observation(window, roadmap, vid, route, vehicle)
            same(fast, plain)
            compared += 1
            agents += len(fast.agents)
    assert compared >= 100 and agents >= 500, (compared, agents)  # many vehicles, steps and neighbours
