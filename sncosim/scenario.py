"""Scenario files (TOML) → frozen dataclasses, loaded strictly; scenes expanded from them.

A scenario file describes a network, its demand and one or more ego entries; every
(seed × ego entry) pair is one *scene*: SUMO runs ``warmup_s`` seconds alone, then the ego departs
on its route and is driven by the planner for ``duration_s`` seconds at ``step_s``.
"""

from __future__ import annotations

import random
from dataclasses import dataclass
from pathlib import Path

import tomllib


class ConfigError(ValueError):
    """A user's file is wrong; the message is one line naming the file and the key."""


@dataclass(frozen=True)
class EgoSpec:
    """How the ego is chosen: an explicit edge route, or a route drawn through a junction."""

    route: tuple[str, ...] = ()
    via_junction: str = ""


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

    @property
    def scene_id(self) -> str:
        return f"{self.scenario}/{self.index:03d}"

    @property
    def ego_depart_s(self) -> float:
        """SUMO time at which the ego is inserted (s)."""
        return self.begin_s + self.warmup_s


# key -> (type(s), required, default)
_SCHEMA: dict[str, tuple[tuple[type, ...], bool, object]] = {
    "name": ((str,), True, None),
    "description": ((str,), False, ""),
    "network": ((str,), True, None),
    "additional_files": ((list,), False, []),
    "route_files": ((list,), False, []),
    "seeds": ((list,), False, [1]),
    "warmup_s": ((int, float), False, 60.0),
    "duration_s": ((int, float), False, 25.0),
    "step_s": ((int, float), False, 0.1),
    "begin_s": ((int, float), False, 0.0),
    "ego": ((list,), True, None),
    "tags": ((list,), False, []),
}
_EGO_KEYS = {"route": list, "via_junction": str}


def _fail(path: Path, key: str, problem: str) -> ConfigError:
    return ConfigError(f"{path}: {key}: {problem}")


def _type_name(types: tuple[type, ...]) -> str:
    return " or ".join(dict.fromkeys("number" if t in (int, float) else t.__name__ for t in types))


def read_toml(path: Path) -> dict:
    """A TOML file as a dict (ConfigError naming the file when missing or malformed)."""
    if not path.is_file():
        raise ConfigError(f"{path}: file not found")
    try:
        return tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: malformed TOML: {e}") from None


def load_scenario(path: str | Path) -> ScenarioSpec:
    """Read and validate a scenario TOML file (raises ConfigError with a one-line message)."""
    path = Path(path)
    raw = read_toml(path)
    for key in raw:
        if key not in _SCHEMA:
            raise _fail(path, key, f"unknown key (allowed: {', '.join(sorted(_SCHEMA))})")
    values = {}
    for key, (types, required, default) in _SCHEMA.items():
        if key not in raw:
            if required:
                raise _fail(path, key, "missing required key")
            values[key] = default
            continue
        v = raw[key]
        if isinstance(v, bool) or not isinstance(v, types):
            raise _fail(path, key, f"expected {_type_name(types)}, got {type(v).__name__}")
        values[key] = v
    base = path.parent

    def file_list(key: str) -> tuple[Path, ...]:
        out = []
        for i, item in enumerate(values[key]):
            if not isinstance(item, str):
                raise _fail(path, f"{key}[{i}]", f"expected str, got {type(item).__name__}")
            p = (base / item).resolve()
            if not p.is_file():
                raise _fail(path, f"{key}[{i}]", f"file not found: {item}")
            out.append(p)
        return tuple(out)

    network = (base / values["network"]).resolve()
    if not network.is_file():
        raise _fail(path, "network", f"file not found: {values['network']}")
    seeds = values["seeds"]
    for i, s in enumerate(seeds):
        if isinstance(s, bool) or not isinstance(s, int):
            raise _fail(path, f"seeds[{i}]", f"expected int, got {type(s).__name__}")
    if not seeds:
        raise _fail(path, "seeds", "must not be empty")
    for key in ("warmup_s", "duration_s", "step_s", "begin_s"):
        if values[key] < 0 or (key in ("duration_s", "step_s") and values[key] == 0):
            raise _fail(path, key, "must be positive")
    egos = []
    if not values["ego"]:
        raise _fail(path, "ego", "needs at least one [[ego]] entry")
    for i, e in enumerate(values["ego"]):
        where = f"ego[{i}]"
        if not isinstance(e, dict):
            raise _fail(path, where, "expected a table ([[ego]])")
        for k, v in e.items():
            if k not in _EGO_KEYS:
                raise _fail(path, f"{where}.{k}", f"unknown key (allowed: {', '.join(sorted(_EGO_KEYS))})")
            if not isinstance(v, _EGO_KEYS[k]):
                raise _fail(path, f"{where}.{k}", f"expected {_EGO_KEYS[k].__name__}, got {type(v).__name__}")
        if ("route" in e) == ("via_junction" in e):
            raise _fail(path, where, "give exactly one of 'route' or 'via_junction'")
        route = tuple(e.get("route", ()))
        if "route" in e and (not route or not all(isinstance(r, str) for r in route)):
            raise _fail(path, f"{where}.route", "expected a non-empty list of edge ids")
        egos.append(EgoSpec(route=route, via_junction=e.get("via_junction", "")))
    return ScenarioSpec(
        path=path,
        name=values["name"],
        description=values["description"],
        network=network,
        additional_files=file_list("additional_files"),
        route_files=file_list("route_files"),
        seeds=tuple(seeds),
        warmup_s=float(values["warmup_s"]),
        duration_s=float(values["duration_s"]),
        step_s=float(values["step_s"]),
        begin_s=float(values["begin_s"]),
        egos=tuple(egos),
        tags=tuple(str(t) for t in values["tags"]),
    )


def expand_scenes(spec: ScenarioSpec) -> list[Scene]:
    """All scenes of a scenario: ego entries × seeds, in that order; routes checked on the network.

    Raises ConfigError when an ego route cannot be driven (names the file and the entry).
    """
    from sncosim.roadmap import RouteError
    from sncosim.sumo.network import load_roadmap

    roadmap = load_roadmap(str(spec.network))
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
                    raise _fail(spec.path, f"ego[{i}].via_junction", str(e)) from None
            try:
                roadmap.route(route)
            except RouteError as e:
                raise _fail(spec.path, f"ego[{i}].route", f"impossible ego route: {e}") from None
            scenes.append(
                Scene(
                    scenario=spec.name,
                    index=index,
                    seed=seed,
                    network=spec.network,
                    additional_files=spec.additional_files,
                    route_files=spec.route_files,
                    begin_s=spec.begin_s,
                    warmup_s=spec.warmup_s,
                    duration_s=spec.duration_s,
                    step_s=spec.step_s,
                    ego_route=tuple(route),
                    scenario_path=spec.path,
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
