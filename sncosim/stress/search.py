"""Black-box failure search over adversary parameters and timing (``sncosim stress search``).

Given one scene of a scenario file (the *base*: route, seed, warm-up, adversary), the search
varies, in a box normalised to [0, 1]^d:
  - ``warmup_offset_s``: the ego's warm-up shifted by up to +-``warmup_range_s`` (its arrival
    against the signal program; always searched),
  - ``intensity`` in [0, 1] and ``trigger_tta_s`` in TRIGGER_RANGE_S of the adversary (when the
    base has one or ``kind`` is given),
  - any kind-specific parameter ``name=lo:hi``.
It starts with uniform random samples (``random_fraction`` of the budget), then runs CMA-ES (the
``cma`` package, bounded to the box, started at the best random point) on the search score.
Each evaluation is one cell (scene x planner) run through the project's executors and written to
the results store; it is scored by its results row: ``score = -(COLLISION_WEIGHT * collision +
CLOSE_CALL_WEIGHT * close_call) + min(min TTC, TTC_CAP_S) / TTC_CAP_S`` (lower = closer to a
failure; an error row scores ERROR_SCORE). What it found goes to ``found.toml``, a scenario file
whose scenes reproduce the worst evaluations, and ``summary.json``.
"""

from __future__ import annotations

import json
import math
import re
import warnings
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from sncosim.config import ADVERSARY_KINDS, ConfigError
from sncosim.scenario import AdversarySpec, Scene

__all__ = ["SearchSpace", "Dimension", "SearchResult", "row_score", "min_ttc", "run_search", "parse_param"]

COLLISION_WEIGHT = 10.0
CLOSE_CALL_WEIGHT = 3.0
TTC_CAP_S = 10.0  # s: a minimum TTC above this counts as harmless
ERROR_SCORE = 1.0  # an error row tells nothing: as harmless as a scene without any conflict
TRIGGER_RANGE_S = (0.5, 6.0)  # s of the ego's time to arrival (CARLA's runner uses 2.2 s)
DEFAULT_WARMUP_RANGE_S = 8.0  # s each way
DEFAULT_RANDOM_FRACTION = 0.25
CMA_SIGMA0 = 0.25  # of the unit box
CMA_SEED = 1
_TTC_RE = re.compile(r"min TTC ([0-9.]+|inf) s")


@dataclass(frozen=True)
class Dimension:
    """One searched coordinate: ``name`` and its range [lo, hi] (in its own unit)."""

    name: str
    lo: float
    hi: float

    def value(self, u: float) -> float:
        """The coordinate at ``u`` in [0, 1] (clipped), rounded to 4 decimals (as written to files)."""
        return round(self.lo + float(np.clip(u, 0.0, 1.0)) * (self.hi - self.lo), 4)


@dataclass(frozen=True)
class SearchSpace:
    """The box searched around a base scene."""

    base: Scene
    kind: str  # "" = no adversary (timing only)
    dims: tuple[Dimension, ...]

    def scene(self, u: np.ndarray, index: int, scenario: str) -> Scene:
        """The scene of point ``u`` in [0, 1]^d."""
        vals = {d.name: d.value(x) for d, x in zip(self.dims, u)}
        warmup = max(0.0, round(self.base.warmup_s + vals.pop("warmup_offset_s", 0.0), 1))
        adversaries: tuple[AdversarySpec, ...] = ()
        if self.kind:
            base = next((a for a in self.base.adversaries if a.kind == self.kind), AdversarySpec(self.kind))
            params = dict(base.params)
            intensity = vals.pop("intensity", base.intensity)
            trigger = vals.pop("trigger_tta_s", base.trigger_tta_s)
            params.update(vals)
            adversaries = (AdversarySpec(self.kind, intensity, trigger,
                                         base.junction, tuple(sorted(params.items()))),)
        label = f"{self.base.label or self.base.scene_id} | search {index}: warm-up {warmup:g} s" + "".join(
            f", {a.label} tta {a.trigger_tta_s}" for a in adversaries)
        return replace(self.base, scenario=scenario, index=index, warmup_s=warmup, adversaries=adversaries,
                       label=label[:200])


def parse_param(text: str) -> Dimension:
    """``name=lo:hi`` -> Dimension (ConfigError when malformed)."""
    m = re.fullmatch(r"([A-Za-z_][A-Za-z0-9_.]*)=([-+0-9.eE]+):([-+0-9.eE]+)", text.strip())
    if not m:
        raise ConfigError(f"--param {text!r}: expected name=lo:hi, e.g. decel=4:9")
    lo, hi = float(m.group(2)), float(m.group(3))
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ConfigError(f"--param {text!r}: need finite lo < hi")
    return Dimension(m.group(1), lo, hi)


def make_space(base: Scene, kind: str = "", params: tuple[Dimension, ...] = (),
               warmup_range_s: float = DEFAULT_WARMUP_RANGE_S) -> SearchSpace:
    """The search box around ``base``: its warm-up, and the adversary ``kind`` (default: the
    base's first adversary; none: timing only)."""
    kind = kind or (base.adversaries[0].kind if base.adversaries else "")
    if kind and kind not in ADVERSARY_KINDS:
        raise ConfigError(f"--kind {kind!r}: one of {', '.join(ADVERSARY_KINDS)}")
    if params and not kind:
        raise ConfigError("--param needs an adversary (--kind, or a base scene with one)")
    if warmup_range_s <= 0:
        raise ConfigError("--warmup-range must be > 0")
    lo = -min(warmup_range_s, base.warmup_s)
    dims = [Dimension("warmup_offset_s", lo, warmup_range_s)]
    if kind:
        dims += [Dimension("intensity", 0.0, 1.0), Dimension("trigger_tta_s", *TRIGGER_RANGE_S)]
    dims += list(params)
    names = [d.name for d in dims]
    if len(set(names)) != len(names):
        raise ConfigError(f"--param: a dimension is given twice ({', '.join(names)})")
    return SearchSpace(base, kind, tuple(dims))


def min_ttc(row: dict) -> float:
    """The episode's minimum TTC (s) from the close-call detail of a results row (inf if none)."""
    m = _TTC_RE.search(str(row.get("close_call_detail", "")))
    return float(m.group(1)) if m else math.inf


def row_score(row: dict) -> float:
    """Search score of a results row (lower = closer to a failure)."""
    if row.get("status") != "ok":
        return ERROR_SCORE
    ttc = min(min_ttc(row), TTC_CAP_S)
    return -(COLLISION_WEIGHT * bool(row.get("collision")) + CLOSE_CALL_WEIGHT * bool(row.get("close_call"))) + \
        ttc / TTC_CAP_S


@dataclass(frozen=True)
class SearchResult:
    """What a search did: every evaluation (phase, point, score, row) and the files it wrote."""

    evaluations: list[dict]
    found: Path
    summary: Path
    results: Path


def _evaluate(space: SearchSpace, points: list[np.ndarray], start: int, planner: str, model: str, store, executor,
              progress, scenario: str) -> list[tuple[Scene, dict]]:
    from sncosim.runner.spec import Cell  # noqa: PLC0415
    from sncosim.runner.task import Task  # noqa: PLC0415

    scenes = [space.scene(u, start + i, scenario) for i, u in enumerate(points)]
    tasks = [Task(Cell(s, planner, model, model).cell_id, s, planner, model, model, str(store.root.resolve()))
             for s in scenes]
    rows: dict[str, dict] = {}

    def on_result(task, row) -> None:
        row = dict(row, cell=task.cell_id)
        store.write_cell(task.cell_id, row)
        rows[task.cell_id] = row
        if progress is not None:
            progress.cell_finished(row.get("status") == "ok")

    executor.run(tasks, on_result, progress)
    return [(s, rows.get(t.cell_id, {"status": "error", "error": "no result"})) for s, t in zip(scenes, tasks)]


def run_search(base: Scene, planner: str, out: str | Path, *, budget: int, kind: str = "",
               params: tuple[Dimension, ...] = (), warmup_range_s: float = DEFAULT_WARMUP_RANGE_S,
               random_fraction: float = DEFAULT_RANDOM_FRACTION, seed: int = CMA_SEED, executor: str = "local",
               workers: int | None = None, timeout_s: float | None = None, model: str = "", keep: int = 5,
               progress: bool = True) -> SearchResult:
    """Search ``budget`` cells around ``base`` for ``planner``; writes results.parquet,
    search.csv, summary.json and found.toml (the ``keep`` lowest-scoring scenes) into ``out``."""
    from sncosim.planners.registry import make_planner  # noqa: PLC0415
    from sncosim.runner.executors import make_executor  # noqa: PLC0415
    from sncosim.runner.progress import Progress  # noqa: PLC0415
    from sncosim.runner.store import ResultStore, prepare_folder  # noqa: PLC0415

    if budget < 2:
        raise ConfigError("--budget must be >= 2 cells")
    if not 0.0 < random_fraction <= 1.0:
        raise ConfigError("--random-fraction must be in (0, 1]")
    make_planner(planner, model or None)  # fail fast on an unknown planner
    space = make_space(base, kind, params, warmup_range_s)
    store = ResultStore(prepare_folder(out))
    scenario = f"{base.scenario}-search"
    rng = np.random.default_rng(seed)
    ex = make_executor(executor, workers=workers, timeout_s=timeout_s)
    evals: list[dict] = []
    prog = Progress(budget) if progress else None
    with store.lock():
        n_random = min(budget, max(2, round(budget * random_fraction)))
        points = [rng.uniform(0.0, 1.0, len(space.dims)) for _ in range(n_random)]
        for (scene, row), u in zip(_evaluate(space, points, 0, planner, model, store, ex, prog, scenario), points):
            evals.append(_record("random", u, scene, row, space))
        if len(evals) < budget:
            best = min(evals, key=lambda e: (e["score"], e["index"]))
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # cma warns about matplotlib, and about a flat landscape
                import cma  # noqa: PLC0415 - only a search needs it

                es = cma.CMAEvolutionStrategy(list(best["u"]), CMA_SIGMA0,
                                              {"bounds": [0.0, 1.0], "seed": seed, "verbose": -9})
                while len(evals) < budget:
                    asked = es.ask()[: budget - len(evals)]
                    pts = [np.clip(np.asarray(a, dtype=float), 0.0, 1.0) for a in asked]
                    got = _evaluate(space, pts, len(evals), planner, model, store, ex, prog, scenario)
                    recs = [_record("cma", u, s, r, space) for (s, r), u in zip(got, pts)]
                    evals += recs
                    if len(asked) == es.popsize:
                        es.tell(asked, [r["score"] for r in recs])
        if prog is not None:
            prog.close()
        store.assemble()
    outp = Path(out)
    _write_table(evals, outp / "search.csv")
    found = write_found(evals, space, outp / "found.toml", keep=keep)
    summary = outp / "summary.json"
    summary.write_text(json.dumps(summarize(evals, space, planner, budget, found), indent=2) + "\n")
    return SearchResult(evals, found, summary, outp / "results.parquet")


def _record(phase: str, u: np.ndarray, scene: Scene, row: dict, space: SearchSpace) -> dict:
    return {"phase": phase, "index": scene.index, "u": [float(x) for x in u],
            **{d.name: d.value(x) for d, x in zip(space.dims, u)}, "warmup_s": scene.warmup_s,
            "status": row.get("status"), "collision": bool(row.get("collision")),
            "close_call": bool(row.get("close_call")), "min_ttc_s": min_ttc(row), "score": row_score(row),
            "cell": row.get("cell", ""), "scene": scene, "row": row}


def _write_table(evals: list[dict], path: Path) -> None:
    import pandas as pd  # noqa: PLC0415

    cols = [c for c in evals[0] if c not in ("u", "scene", "row")] if evals else []
    pd.DataFrame([{c: e[c] for c in cols} for e in evals]).to_csv(path, index=False)


def summarize(evals: list[dict], space: SearchSpace, planner: str, budget: int, found: Path) -> dict:
    """Counts and rates by phase, and the best evaluation."""
    out = {"planner": planner, "base_scene": space.base.scene_id, "base_label": space.base.label,
           "kind": space.kind, "budget": budget,
           "dimensions": [{"name": d.name, "lo": d.lo, "hi": d.hi} for d in space.dims], "found": found.name}
    for phase in ("random", "cma", "all"):
        es = [e for e in evals if phase in ("all", e["phase"])]
        n = len(es)
        out[phase] = {"cells": n, "errors": sum(e["status"] != "ok" for e in es),
                      "collisions": sum(e["collision"] for e in es), "close_calls": sum(e["close_call"] for e in es),
                      "collision_rate": (sum(e["collision"] for e in es) / n) if n else None}
    best = min(evals, key=lambda e: (e["score"], e["index"]))
    out["best"] = {k: best[k] for k in best if k not in ("u", "scene", "row")}
    return out


def write_found(evals: list[dict], space: SearchSpace, path: Path, keep: int = 5) -> Path:
    """A scenario file whose scenes 0..k-1 are the ``keep`` lowest-scoring evaluations (ties by
    index): explicit route, warm-up and adversary, the base's seed (each entry is one scene)."""
    from sncosim.stress.generate import relative_path, write_scenario  # noqa: PLC0415

    ok = sorted((e for e in evals if e["status"] == "ok"), key=lambda e: (e["score"], e["index"]))[:max(1, keep)]
    if not ok:
        raise ConfigError(f"{path.parent}: no evaluation ran (every cell is an error row; see search.csv)")
    base = space.base
    folder = path.parent
    top = {"name": f"{base.scenario}-found", "description": f"Scenes found by sncosim stress search around "
           f"{base.scene_id} ({len(ok)} lowest scores of {len(evals)} cells); scene i = found evaluation i.",
           "tags": ["stress", "found"], "network": relative_path(base.network, folder),
           "additional_files": [relative_path(p, folder) for p in base.additional_files],
           "route_files": [relative_path(p, folder) for p in base.route_files], "seeds": [base.seed],
           "warmup_s": base.warmup_s, "duration_s": base.duration_s, "step_s": base.step_s, "begin_s": base.begin_s}
    egos = []
    for e in ok:
        s = e["scene"]
        what = "collision" if e["collision"] else "close call" if e["close_call"] else f"min TTC {e['min_ttc_s']:g} s"
        advs_text = "".join(f", {a.label} tta {a.trigger_tta_s:g} s" for a in s.adversaries
                            if a.trigger_tta_s is not None)
        ego = {"route": list(s.ego_route), "warmup_s": s.warmup_s,
               "label": f"search {e['index']}: score {e['score']:.3f} ({what}), warm-up {s.warmup_s:g} s{advs_text}"}
        advs = []
        for a in s.adversaries:
            d = {"kind": a.kind, "intensity": a.intensity}
            if a.trigger_tta_s is not None:
                d["trigger_tta_s"] = a.trigger_tta_s
            if a.junction:
                d["junction"] = a.junction
            if a.params:
                d["params"] = dict(a.params)
            advs.append(d)
        if advs:
            ego["adversaries"] = advs
        egos.append(ego)
    return write_scenario(path, top, egos, "Written by sncosim stress search (search.csv has every evaluation).")
