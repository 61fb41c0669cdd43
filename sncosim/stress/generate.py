"""Stress scenario files: approaches x arrival timings x adversaries x intensities, on any network.

``generate_stress`` enumerates the signalized junctions of a network (``junctions.approaches``),
times the ego's free-flow arrival at each approach's stop line against the link's signal program
(``timing.warmup_for``: early green, late green, yellow onset, red) and writes one ``[[ego]]``
entry per (approach, timing, adversary kind, intensity) with an explicit route, its own
``warmup_s`` and a label ``"<junction> <in edge> <direction>, <timing>[, <kind>@<intensity>]"``.
Every entry runs with every seed of the file. The file is loaded back with
``sncosim.scenario.load_scenes`` before it is kept.
"""

from __future__ import annotations

import json
import os
import random
from dataclasses import dataclass, field
from pathlib import Path

from sncosim.config import ADVERSARY_KINDS, ConfigError
from sncosim.stress.junctions import Approach, approaches
from sncosim.stress.timing import TIMINGS, warmup_for

__all__ = ["StressEntry", "StressInputs", "balanced_subset", "generate_stress", "plan_entries", "relative_path",
           "resolve_inputs", "toml_value", "write_scenario"]

DEFAULT_BASE_WARMUP_S = 60.0  # s of background traffic before the earliest ego (demand fills the net)
DEFAULT_DURATION_S = 25.0  # s, the paper's scene length
SUBSET_SEED = 0  # the fixed draw that picks --max-scenes entries (the file is reproducible)
# Approach directions an adversary kind is crossed with (others: every direction). The oncoming
# left-turner that fails to yield conflicts with an ego going straight or turning right (issue #13).
KIND_DIRECTIONS = {"left_turn_no_yield": ("straight", "right")}


@dataclass(frozen=True)
class StressInputs:
    """The network and demand a stress file runs on (absolute paths) and its base warm-up (s)."""

    network: Path
    additional_files: tuple[Path, ...] = ()
    route_files: tuple[Path, ...] = ()
    base_warmup_s: float = DEFAULT_BASE_WARMUP_S
    begin_s: float = 0.0
    step_s: float = 0.1
    description: str = ""


@dataclass(frozen=True)
class StressEntry:
    """One ``[[ego]]`` entry: an approach, a timing, its warm-up (s) and its adversaries."""

    approach: Approach
    timing: str
    warmup_s: float
    adversaries: tuple[tuple[str, float], ...] = field(default_factory=tuple)  # (kind, intensity)

    @property
    def label(self) -> str:
        adv = "".join(f", {k}@{i:g}" for k, i in self.adversaries)
        return f"{self.approach.name}, {self.timing.replace('_', ' ')}{adv}"


def resolve_inputs(source: str | Path, routes: list[str] | None = None, additional: list[str] | None = None,
                   base_warmup_s: float | None = None) -> StressInputs:
    """The inputs from a ``.net.xml`` (demand: ``routes``, else ``<stem>.rou.xml`` beside it if
    present) or from a scenario ``.toml`` (its network, files and warm-up)."""
    source = Path(source)
    if source.suffix == ".toml":
        from sncosim.scenario import load_scenario  # noqa: PLC0415

        spec = load_scenario(source)
        return StressInputs(spec.network, spec.additional_files, spec.route_files,
                            spec.warmup_s if base_warmup_s is None else base_warmup_s, spec.begin_s, spec.step_s,
                            spec.description)
    if not source.is_file():
        raise FileNotFoundError(2, "No such file or directory", str(source))
    if routes is None:
        stem = source.name.removesuffix(".net.xml")
        guess = source.with_name(f"{stem}.rou.xml")
        routes = [str(guess)] if guess.is_file() else []
    return StressInputs(source.resolve(), tuple(Path(a).resolve() for a in additional or ()),
                        tuple(Path(r).resolve() for r in routes),
                        DEFAULT_BASE_WARMUP_S if base_warmup_s is None else base_warmup_s)


def plan_entries(inputs: StressInputs, *, adversaries: tuple[str, ...] = (), intensities: tuple[float, ...] = (0.5,),
                 junctions: list[str] | None = None, timings: tuple[str, ...] = TIMINGS,
                 max_entries: int | None = None) -> list[StressEntry]:
    """The entries of a stress file, in (approach, timing, kind, intensity) order; at most
    ``max_entries`` of them (:func:`balanced_subset`). Raises ConfigError when the
    network has no signalized approach to time."""
    from sncosim.sumo.adversaries import can_act  # noqa: PLC0415 - libsumo-free, but heavy
    from sncosim.sumo.network import load_roadmap  # noqa: PLC0415 - the one network reader
    from sncosim.sumo.programs import read_programs  # noqa: PLC0415

    for k in adversaries:
        if k not in ADVERSARY_KINDS:
            raise ConfigError(f"adversary kind {k!r}: one of {', '.join(ADVERSARY_KINDS)}")
    for t in timings:
        if t not in TIMINGS:
            raise ConfigError(f"timing {t!r}: one of {', '.join(TIMINGS)}")
    for i in intensities:
        if not 0.0 <= i <= 1.0:
            raise ConfigError(f"intensity {i:g}: must be in [0, 1]")
    roadmap = load_roadmap(str(inputs.network))
    programs = read_programs(inputs.network, inputs.additional_files)
    if junctions:
        known = {n for n in roadmap.edge_to_node.values()}
        missing = [j for j in junctions if j not in known]
        if missing:
            raise ConfigError(f"{inputs.network}: no junction {missing[0]!r}")
    aps = approaches(roadmap, junctions)
    advs = [((k, i),) for k in adversaries for i in intensities] or [()]
    entries = []
    for a in aps:
        exit_lane = _exit_lane(roadmap, a)

        def acts(kind: str, a=a, exit_lane=exit_lane) -> bool:
            # a kind is crossed only with approaches where it has someone to act with (a red-light
            # runner needs a crossing straight foe path: on Monaco 7 of 8 drawn entries had none)
            return (a.direction in KIND_DIRECTIONS.get(kind, (a.direction,))
                    and can_act(kind, roadmap, a.stop_lane, exit_lane))

        program = programs.get(a.tls_id)
        if program is None or program.type != "static":  # only static programs can be timed offline
            continue
        for t in timings:
            w = warmup_for(program, a.link_index, t, a.arrival_s, begin_s=inputs.begin_s,
                           base_warmup_s=inputs.base_warmup_s, step_s=inputs.step_s)
            if w is None:
                continue
            entries += [StressEntry(a, t, w, adv) for adv in advs if all(acts(k) for k, _ in adv)]
    if not entries:
        raise ConfigError(f"{inputs.network}: no signalized approach with a static program to time "
                          f"({len(aps)} approaches)")
    if max_entries is not None and len(entries) > max_entries:
        entries = balanced_subset(entries, max_entries)
    return entries


def _exit_lane(roadmap, a: Approach) -> str:
    """The lane of ``a.out_edge`` that the ego's stop lane connects to through the signal ('' if none)."""
    for c in roadmap.connections.get(a.stop_lane, ()):
        if roadmap.lanes[c.to_lane].edge_id == a.out_edge and c.tls_id:
            return c.to_lane
    return ""


def balanced_subset(entries: list[StressEntry], n: int) -> list[StressEntry]:
    """``n`` entries spread evenly over the adversary settings and, within each, over the timings:
    a round robin over the settings, each of which yields its entries in a round robin over its
    timings (entries, timings and settings shuffled with SUBSET_SEED). The original order is kept."""
    rng = random.Random(SUBSET_SEED)
    by_adv: dict[tuple, dict[str, list[int]]] = {}
    for i, e in enumerate(entries):
        by_adv.setdefault(e.adversaries, {}).setdefault(e.timing, []).append(i)
    queues = []
    for adv in sorted(by_adv):
        subs = [by_adv[adv][t] for t in sorted(by_adv[adv])]
        for q in subs:
            rng.shuffle(q)
        rng.shuffle(subs)  # which timing comes first differs between settings
        order = []
        while any(subs):
            order += [q.pop() for q in subs if q]
        queues.append(order[::-1])  # pop() from the end takes them in round-robin order
    rng.shuffle(queues)  # which settings get one more entry when n is no multiple of their number
    keep: list[int] = []
    while len(keep) < n:
        for q in queues:
            if q and len(keep) < n:
                keep.append(q.pop())
    return [entries[i] for i in sorted(keep)]


def toml_value(v) -> str:
    """A TOML value for a str, bool, int, float, list or dict (strings JSON-quoted)."""
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(round(v, 6))
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{json.dumps(k)} = {toml_value(x)}" for k, x in v.items()) + " }"
    return str(v)


def write_scenario(out: Path, top: dict, egos: list[dict], comment: str = "") -> Path:
    """Write a scenario file: ``top`` keys, then one ``[[ego]]`` table per dict in ``egos`` (its
    ``adversaries`` list becomes ``[[ego.adversaries]]`` tables)."""
    lines = [f"# {c}" for c in comment.splitlines()]
    lines += [f"{k} = {toml_value(v)}" for k, v in top.items()]
    for e in egos:
        lines += ["", "[[ego]]"]
        lines += [f"{k} = {toml_value(v)}" for k, v in e.items() if k != "adversaries"]
        for a in e.get("adversaries", ()):
            lines += ["[[ego.adversaries]]"] + [f"{k} = {toml_value(v)}" for k, v in a.items()]
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp")
    tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
    os.replace(tmp, out)
    return out


def relative_path(path: Path, folder: Path) -> str:
    """``path`` relative to ``folder`` (posix), as scenario files write their paths."""
    return Path(os.path.relpath(path, folder.resolve())).as_posix()


def generate_stress(inputs: StressInputs, out: str | Path, *, name: str | None = None, seeds: tuple[int, ...] = (1,),
                    adversaries: tuple[str, ...] = (), intensities: tuple[float, ...] = (0.5,),
                    junctions: list[str] | None = None, timings: tuple[str, ...] = TIMINGS,
                    max_scenes: int | None = None, duration_s: float = DEFAULT_DURATION_S,
                    command: str = "") -> tuple[Path, int]:
    """Write the stress scenario file ``out``; returns (path, number of scenes). ``max_scenes``
    caps entries x seeds."""
    from sncosim.scenario import load_scenes  # noqa: PLC0415

    out = Path(out)
    if not seeds:
        raise ConfigError("stress generate: give at least one seed")
    max_entries = None if max_scenes is None else max(1, max_scenes // len(seeds))
    entries = plan_entries(inputs, adversaries=adversaries, intensities=intensities, junctions=junctions,
                           timings=timings, max_entries=max_entries)
    folder = out.parent
    name = name or out.stem
    junction_ids = sorted({e.approach.junction for e in entries})
    desc = (f"Stress scenes (sncosim stress generate) at {len(junction_ids)} signalized junction(s) of "
            f"{inputs.network.name}: ego approaches straight/left/right timed to arrive at early green, late green, "
            f"yellow onset or red (free-flow estimate), adversaries {', '.join(adversaries) or 'none'}.")
    top = {"name": name, "description": desc, "tags": ["signalized", "stress"],
           "network": relative_path(inputs.network, folder),
           "additional_files": [relative_path(p, folder) for p in inputs.additional_files],
           "route_files": [relative_path(p, folder) for p in inputs.route_files],
           "seeds": list(seeds), "warmup_s": inputs.base_warmup_s, "duration_s": duration_s,
           "step_s": inputs.step_s, "begin_s": inputs.begin_s}
    egos = []
    for e in entries:
        ego = {"route": list(e.approach.route), "warmup_s": e.warmup_s, "label": e.label}
        if e.adversaries:
            ego["adversaries"] = [{"kind": k, "intensity": i, "junction": e.approach.junction}
                                  for k, i in e.adversaries]
        egos.append(ego)
    comment = "Generated by sncosim stress generate" + (f":\n  {command}" if command else "") + \
        f"\n{len(entries)} entries x {len(seeds)} seed(s) = {len(entries) * len(seeds)} scenes."
    write_scenario(out, top, egos, comment)
    try:
        scenes = load_scenes(out)
    except ConfigError:
        out.unlink(missing_ok=True)
        raise
    return out, len(scenes)
