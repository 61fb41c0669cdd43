"""Scenario files (TOML) → frozen dataclasses, loaded strictly; scenes expanded from them.

A scenario file describes a network, its demand and one or more ego entries; every
(seed × ego entry) pair is one *scene*: SUMO runs ``warmup_s`` seconds alone, then the ego departs
on its route and is driven by the planner for ``duration_s`` seconds at ``step_s``.
"""

from __future__ import annotations

import random
from dataclasses import dataclass
from pathlib import Path

from sncosim.config import ConfigError, ScenarioFile, fail, load_toml

__all__ = ["AdversarySpec", "ConfigError", "EgoSpec", "Scene", "ScenarioSpec", "draw_route_via_junction",
           "expand_scenes", "load_scenario", "load_scenes"]


@dataclass(frozen=True)
class AdversarySpec:
    """One adversary of a scene (kinds: ``config.ADVERSARY_KINDS``; runtime: ``sumo/adversaries.py``)."""

    kind: str
    intensity: float = 0.5  # 0 = harmless .. 1 = the kind's worst setting
    trigger_tta_s: float | None = None  # s of ego time-to-arrival that triggers it (None = kind default)
    junction: str = ""  # "" = the ego's next signalized junction
    params: tuple[tuple[str, float], ...] = ()  # kind-specific overrides, sorted by name

    @property
    def label(self) -> str:
        """``kind@intensity``, e.g. ``red_light_runner@0.8``."""
        return f"{self.kind}@{self.intensity:g}"


@dataclass(frozen=True)
class EgoSpec:
    """How the ego is chosen: an explicit edge route, or a route drawn through a junction; optionally
    its own warm-up (s, None = the scenario's), a label and the adversaries of its scenes."""

    route: tuple[str, ...] = ()
    via_junction: str = ""
    warmup_s: float | None = None
    label: str = ""
    adversaries: tuple[AdversarySpec, ...] = ()


@dataclass(frozen=True)
class ScenarioSpec:
    """One scenario file, as written (paths resolved against the file's folder)."""

    path: Path
    name: str
    description: str
    network: Path
    additional_files: tuple[Path, ...]
    route_files: tuple[Path, ...]
    seeds: tuple[int, ...]
    warmup_s: float
    duration_s: float
    step_s: float
    begin_s: float
    egos: tuple[EgoSpec, ...]
    tags: tuple[str, ...]


@dataclass(frozen=True)
class Scene:
    """One closed-loop scene: everything needed to start SUMO and place the ego."""

    scenario: str
    index: int
    seed: int
    network: Path
    additional_files: tuple[Path, ...]
    route_files: tuple[Path, ...]
    begin_s: float
    warmup_s: float
    duration_s: float
    step_s: float
    ego_route: tuple[str, ...]
    scenario_path: Path
    label: str = ""  # the ego entry's label
    adversaries: tuple[AdversarySpec, ...] = ()  # background misbehaviours of this scene

    @property
    def scene_id(self) -> str:
        return f"{self.scenario}/{self.index:03d}"

    @property
    def ego_depart_s(self) -> float:
        """SUMO time at which the ego is inserted (s)."""
        return self.begin_s + self.warmup_s


def load_scenario(path: str | Path) -> ScenarioSpec:
    """Read and validate a scenario TOML file (raises ConfigError with a one-line message)."""
    path = Path(path)
    f = load_toml(ScenarioFile, path)
    base = path.parent

    def resolved(files: list[str]) -> tuple[Path, ...]:
        return tuple((base / item).resolve() for item in files)

    return ScenarioSpec(
        path=path,
        name=f.name,
        description=f.description,
        network=(base / f.network).resolve(),
        additional_files=resolved(f.additional_files),
        route_files=resolved(f.route_files),
        seeds=tuple(f.seeds),
        warmup_s=f.warmup_s,
        duration_s=f.duration_s,
        step_s=f.step_s,
        begin_s=f.begin_s,
        egos=tuple(_ego_spec(e) for e in f.ego),
        tags=tuple(f.tags),
    )


def _ego_spec(entry) -> EgoSpec:
    """A validated ``[[ego]]`` table as an EgoSpec."""
    return EgoSpec(
        route=tuple(entry.route or ()),
        via_junction=entry.via_junction or "",
        warmup_s=entry.warmup_s,
        label=entry.label,
        adversaries=tuple(
            AdversarySpec(kind=a.kind, intensity=a.intensity, trigger_tta_s=a.trigger_tta_s,
                          junction=a.junction or "", params=tuple(sorted(a.params.items())))
            for a in entry.adversaries),
    )


def expand_scenes(spec: ScenarioSpec) -> list[Scene]:
    """All scenes of a scenario: ego entries × seeds, in that order; routes checked on the network.

    Raises ConfigError when an ego route cannot be driven (names the file and the entry).
    """
    from sncosim.roadmap import RouteError
    from sncosim.sumo.network import NetworkError, load_roadmap

    try:
        roadmap = load_roadmap(str(spec.network))
    except NetworkError as e:
        raise fail(spec.path, "network", str(e)) from None
    scenes = []
    index = 0
    for i, ego in enumerate(spec.egos):
        for seed in spec.seeds:
            if ego.route:
                route = ego.route
            else:
                try:
                    route = draw_route_via_junction(roadmap, ego.via_junction, seed * 1000 + i)
                except RouteError as e:
                    raise fail(spec.path, f"ego[{i}].via_junction", str(e)) from None
            try:
                roadmap.route(route)
            except RouteError as e:
                raise fail(spec.path, f"ego[{i}].route", f"impossible ego route: {e}") from None
            scenes.append(
                Scene(
                    scenario=spec.name,
                    index=index,
                    seed=seed,
                    network=spec.network,
                    additional_files=spec.additional_files,
                    route_files=spec.route_files,
                    begin_s=spec.begin_s,
                    warmup_s=spec.warmup_s if ego.warmup_s is None else ego.warmup_s,
                    duration_s=spec.duration_s,
                    step_s=spec.step_s,
                    ego_route=tuple(route),
                    scenario_path=spec.path,
                    label=ego.label,
                    adversaries=ego.adversaries,
                )
            )
            index += 1
    return scenes


def load_scenes(path: str | Path) -> list[Scene]:
    """load_scenario + expand_scenes."""
    return expand_scenes(load_scenario(path))


MIN_APPROACH_M = 120.0  # m of road before the junction on a drawn route
MIN_EXIT_M = 250.0  # m of road after it


def draw_route_via_junction(roadmap, junction: str, seed: int) -> tuple[str, ...]:
    """A car route through ``junction``: a random approach and exit (no turnaround), extended
    upstream and downstream with random non-turnaround edges. Deterministic in ``seed``."""
    from sncosim.roadmap import RouteError

    rng = random.Random(seed)
    incoming = sorted(e for e, n in roadmap.edge_to_node.items() if n == junction and _car_edge(roadmap, e))
    if not incoming:
        raise RouteError(f"junction '{junction}' has no incoming car edge")
    pairs = []
    for e in incoming:
        for nxt in _next_edges(roadmap, e):
            pairs.append((e, nxt))
    if not pairs:
        raise RouteError(f"junction '{junction}' has no car connection")
    first, second = rng.choice(pairs)
    route = [first, second]
    length = _edge_len(roadmap, first)
    prev_map: dict[str, list[str]] = {}
    for e in roadmap.edge_to_node:
        for nxt in _next_edges(roadmap, e):
            prev_map.setdefault(nxt, []).append(e)
    while length < MIN_APPROACH_M:
        cands = sorted(p for p in prev_map.get(route[0], []) if p not in route)
        if not cands:
            break
        route.insert(0, rng.choice(cands))
        length += _edge_len(roadmap, route[0])
    length = _edge_len(roadmap, second)
    while length < MIN_EXIT_M:
        cands = sorted(n for n in _next_edges(roadmap, route[-1]) if n not in route)
        if not cands:
            break
        route.append(rng.choice(cands))
        length += _edge_len(roadmap, route[-1])
    return tuple(route)


def _car_edge(roadmap, edge: str) -> bool:
    return any(roadmap.lanes[lid].allows_car for lid in roadmap.edge_lanes.get(edge, ()))


def _edge_len(roadmap, edge: str) -> float:
    return roadmap.lanes[roadmap.edge_lanes[edge][0]].length


def _next_edges(roadmap, edge: str) -> list[str]:
    out = set()
    for lid in roadmap.edge_lanes.get(edge, ()):
        if not roadmap.lanes[lid].allows_car:
            continue
        for c in roadmap.connections.get(lid, ()):
            to = roadmap.lanes[c.to_lane]
            if c.direction != "t" and to.allows_car:
                out.add(to.edge_id)
    return sorted(out)
