"""Matrix files → MatrixSpec → cells (scene × planner × model), each with a content-hash id.

A *matrix file* (loaded strictly by ``sncosim.config``: an unknown key, a wrong type or a value
out of range is a ConfigError naming the file and the key)::

    name = "signalized"                       # required
    description = "..."
    scenarios = ["../intersection.toml"]      # required; paths relative to the matrix file
    planners = ["ml", "ml+fallback", "idm"]   # required; names from `sncosim planners`
    models = ["", "../../models/ml_50h.pt"]   # optional checkpoints ("" = the default one),
                                              # applied to planners whose base is in model_planners
    model_planners = ["ml"]                   # optional (default ["ml"])
    seeds = [1, 2]                            # optional: override every scenario's seeds
    scenes = [0, 1]                           # optional: only these scene indices
    duration_s = 5.0                          # optional: override every scenario's duration_s
    warmup_s = 30.0                           # optional: override every scenario's warmup_s
    timeout_s = 300.0                         # optional per-cell timeout (CLI --timeout wins)

Cells are identified by a content hash of what determines their result (cell_id), so `--resume`
skips a finished cell only when the same cell is asked for again.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path

from sncosim.config import DEFAULT_MODEL_PLANNERS, MatrixFile, fail, read_toml, validate
from sncosim.files import relative_to_cwd
from sncosim.scenario import ScenarioSpec, Scene, expand_scenes, load_scenario


@dataclass(frozen=True)
class MatrixSpec:
    """One matrix file, validated; scenario paths resolved against the file's folder."""

    path: Path | None
    name: str
    description: str
    scenarios: tuple[Path, ...]
    planners: tuple[str, ...]
    models: tuple[str, ...] = ("",)
    model_planners: tuple[str, ...] = DEFAULT_MODEL_PLANNERS
    seeds: tuple[int, ...] | None = None
    scenes: tuple[int, ...] | None = None
    duration_s: float | None = None  # s
    warmup_s: float | None = None  # s
    timeout_s: float | None = None  # s
    raw: dict = field(default_factory=dict, compare=False)  # as written (for the manifest)

    @property
    def base(self) -> Path:
        """The folder that the paths in the matrix are relative to."""
        return self.path.parent if self.path else Path(".")


def parse_matrix(raw: Mapping, path: Path | str, base: Path, check_planners: bool = True) -> MatrixSpec:
    """Validate a matrix dict (``path`` names it in errors; relative paths resolve against ``base``)."""
    m = validate(MatrixFile, raw, path, base)
    if check_planners:
        from sncosim.planners.registry import is_planner_name, planner_names

        known = planner_names()
        for i, p in enumerate(m.planners):
            if not is_planner_name(p):
                raise fail(path, f"planners[{i}]", f"unknown planner '{p}' (known: {', '.join(known)})")
    return MatrixSpec(
        path=Path(path) if path else None,
        name=m.name,
        description=m.description,
        scenarios=tuple((Path(base) / s).resolve() for s in m.scenarios),
        planners=tuple(m.planners),
        models=tuple(m.models) or ("",),
        model_planners=tuple(m.model_planners),
        seeds=tuple(m.seeds) if m.seeds is not None else None,
        scenes=tuple(m.scenes) if m.scenes is not None else None,
        duration_s=m.duration_s,
        warmup_s=m.warmup_s,
        timeout_s=m.timeout_s,
        raw=dict(raw),
    )


def load_matrix(path: str | Path, check_planners: bool = True) -> MatrixSpec:
    """Read and validate a matrix TOML file (raises ConfigError with a one-line message)."""
    path = Path(path)
    return parse_matrix(read_toml(path), path, path.parent, check_planners=check_planners)


@dataclass(frozen=True)
class Cell:
    """One (scene, planner, model) run. ``model`` is the checkpoint as written in the matrix
    ('' = default); ``model_path`` the resolved file handed to the planner."""

    scene: Scene
    planner: str
    model: str = ""
    model_path: str = ""
    scenario_file: str = ""  # the scenario file, relative to the working directory when possible
    run_scene: int = -1  # index of the same scene in the scenario file as written (-1: none, the matrix
    #                      changes its duration or warm-up, or uses a seed the file does not list)

    @property
    def key(self) -> tuple:
        """Sort key of results.parquet."""
        return (self.scene.scenario, self.scene.index, self.planner, self.model, self.scene.seed)

    @property
    def cell_id(self) -> str:
        """Content hash of everything that determines the cell's result (16 hex digits)."""
        s = self.scene
        ident = {
            "scenario": s.scenario, "index": s.index, "seed": s.seed, "planner": self.planner, "model": self.model,
            "route": list(s.ego_route), "begin": s.begin_s, "warmup": s.warmup_s, "duration": s.duration_s,
            "step": s.step_s, "network": s.network.name, "routes": [p.name for p in s.route_files],
            "additional": [p.name for p in s.additional_files],
        }
        if s.adversaries:  # only then, so cells without adversaries keep their ids
            ident["adversaries"] = [[a.kind, a.intensity, a.trigger_tta_s, a.junction, list(a.params)]
                                    for a in s.adversaries]
        return hashlib.sha1(json.dumps(ident, sort_keys=True).encode()).hexdigest()[:16]


def planner_takes_model(planner: str, model_planners: Iterable[str]) -> bool:
    """Whether ``planner`` (or the base of ``<base>+fallback``) is one of ``model_planners``."""
    from sncosim.planners.fallback import split_fallback_name

    return split_fallback_name(planner)[0] in tuple(model_planners)


def scenario_specs(spec: MatrixSpec) -> list[ScenarioSpec]:
    """The matrix's scenario files with its overrides applied (names must be unique)."""
    out = []
    names: dict[str, Path] = {}
    for p in spec.scenarios:
        sc = load_scenario(p)
        if sc.name in names:
            raise fail(spec.path, "scenarios", f"two scenario files named '{sc.name}': {names[sc.name]} and {p}")
        names[sc.name] = p
        changes = {}
        if spec.seeds is not None:
            changes["seeds"] = spec.seeds
        if spec.duration_s is not None:
            changes["duration_s"] = spec.duration_s
        if spec.warmup_s is not None:
            changes["warmup_s"] = spec.warmup_s
        out.append(replace(sc, **changes) if changes else sc)
    return out


def expand_cells(spec: MatrixSpec) -> list[Cell]:
    """Every cell of the matrix, sorted by Cell.key."""
    cells = []
    for sc in scenario_specs(spec):
        scenes = expand_scenes(sc)
        original = load_scenario(sc.path).seeds
        same_timing = spec.duration_s is None and spec.warmup_s is None
        if spec.scenes is not None:
            scenes = [s for s in scenes if s.index in spec.scenes]
        for scene in scenes:
            for planner in spec.planners:
                models = spec.models if planner_takes_model(planner, spec.model_planners) else ("",)
                for m in models:
                    mpath = str((spec.base / m).resolve()) if m else ""
                    ego, seed = divmod(scene.index, len(sc.seeds))[0], scene.seed
                    run_scene = ego * len(original) + original.index(seed) if same_timing and seed in original else -1
                    cells.append(Cell(scene, planner, m, mpath, relative_to_cwd(sc.path), run_scene))
    cells.sort(key=lambda c: c.key)
    return cells


def overrides_scenarios(spec: MatrixSpec) -> bool:
    """Whether the matrix changes scenes (then `sncosim run <scenario>` would not reproduce them)."""
    return spec.seeds is not None or spec.duration_s is not None or spec.warmup_s is not None
