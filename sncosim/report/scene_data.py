"""What the report reads from a results folder (layout: docs/results.md): results.parquet,
manifest.json, maps/<scenario>.json and each cell's trace and plans. Every path is resolved
inside the folder given; a stored path that points outside it, a cell id that is no plain file
name and an unreadable file are refused with a one-line ConfigError naming the file."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from sncosim.config import ConfigError, one_line
from sncosim.metrics.registry import EVENT_NAMES
from sncosim.report.tables import EVENT_TITLES
from sncosim.tracefile import read_plans, read_trace

MAP_MARGIN_M = 60.0  # m of road kept around a scene's ego path on its page
KIND_CODES = {"car": 0, "truck": 1, "bus": 2, "cyclist": 3, "pedestrian": 4}


REQUIRED_COLUMNS = ("scenario", "scene_id", "planner", "status", "error", "seed")  # what the report cannot do without
MAX_CELL_CHARS = 100  # a cell id names a page file (report/scenes/<cell>.html)


def inside(root: Path, rel: str) -> Path:
    """``root / rel``, refusing (FileNotFoundError, one line) a path that leaves the folder
    (absolute, '..', or a link out) or cannot be resolved."""
    try:
        path = (root / str(rel)).resolve()
        base = root.resolve()
    except (OSError, RuntimeError, ValueError) as e:  # a symlink loop, a name too long, a NUL byte
        raise FileNotFoundError(one_line(f"{root}: {str(rel)!r}: unusable path ({e})")) from None
    if not path.is_relative_to(base):
        raise FileNotFoundError(one_line(f"{root}: {str(rel)!r} lies outside the results folder"))
    return path


def _read_parquet(root: Path, path: Path, what: str) -> pd.DataFrame:
    try:
        return pd.read_parquet(path)
    except Exception as e:  # noqa: BLE001 - Arrow, OS and thrift errors of a corrupt or foreign file
        first = (str(e).strip().splitlines() or [type(e).__name__])[0]
        raise ConfigError(one_line(f"{path}: unreadable {what} ({type(e).__name__}: {first[:200]})")) from None


def _read_json(path: Path, what: str):
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeError, ValueError, RecursionError) as e:
        raise ConfigError(one_line(f"{path}: unreadable {what} ({type(e).__name__}: {e})"[:400])) from None


def valid_cell_id(cell: object) -> bool:
    """Whether ``cell`` can name a page file inside the folder (letters, digits, -_+. only)."""
    return (isinstance(cell, str) and 0 < len(cell) <= MAX_CELL_CHARS and not cell.startswith(".")
            and all(c.isascii() and (c.isalnum() or c in "-_+.") for c in cell))


def read_results(root: Path) -> pd.DataFrame:
    """results.parquet of the folder, checked: ConfigError naming the file when it is absent,
    unreadable, lacks a REQUIRED_COLUMNS column or holds a cell id that is no plain file name."""
    root = Path(root)
    if not root.is_dir():
        raise ConfigError(one_line(f"{root}: not a results folder (no such folder)"))
    results = inside(root, "results.parquet")
    if not results.is_file():
        raise ConfigError(one_line(f"{root / 'results.parquet'}: no results.parquet (not a results folder?)"))
    df = _read_parquet(root, results, "results table")
    missing = [c for c in REQUIRED_COLUMNS if c not in df.columns]
    if missing:
        raise ConfigError(one_line(f"{results}: not an sncosim results table (lacks {', '.join(missing)})"))
    if "cell" in df.columns:
        bad = [c for c in df["cell"].tolist() if not valid_cell_id(c)]
        if bad:
            raise ConfigError(one_line(f"{results}: cell {str(bad[0])[:80]!r} is not a plain cell id"))
    return df


def read_manifest(root: Path) -> dict:
    """manifest.json of the folder ({} when absent; ConfigError when unreadable or not an object)."""
    path = inside(root, "manifest.json")
    if not path.is_file():
        return {}
    data = _read_json(path, "manifest")
    if not isinstance(data, dict):
        raise ConfigError(one_line(f"{path}: unreadable manifest (not a JSON object)"))
    return data


def read_map(root: Path, scenario: str) -> dict | None:
    """The road geometry the runner stored for ``scenario`` (None when absent)."""
    name = "".join(c if c.isalnum() or c in "-_+." else "_" for c in str(scenario))
    path = inside(root, f"maps/{name}.json")
    if not path.is_file():
        return None
    data = _read_json(path, "map")
    if not isinstance(data, dict):
        raise ConfigError(one_line(f"{path}: unreadable map (not a JSON object)"))
    return data


@dataclass(frozen=True)
class MapIndex:
    """A stored map (maps/<scenario>.json) prepared once per report: every polyline's points in
    one array with the index of its polyline, so clipping a page's map is one vectorised test."""

    lanes: list[dict]
    crosswalks: list[list]
    junctions: list[list]
    points: np.ndarray  # (P, 2) all points of the kept lanes, then crosswalks, then junctions
    owner: np.ndarray  # (P,) index into lanes + crosswalks + junctions


def index_map(mp: dict | None) -> MapIndex | None:
    """``mp`` as a MapIndex (lanes with >= 2 points, crosswalks >= 3; y negated for SVG once)."""
    if not mp:
        return None

    def flip(pts):
        return [[p[0], -p[1]] for p in pts]

    lanes = [ln for ln in mp.get("lanes", []) if len(ln["pts"]) >= 2]
    cws = [c["pts"] for c in mp.get("crosswalks", []) if len(c["pts"]) >= 3]
    juncs = [j["pts"] for j in mp.get("junctions", []) if len(j["pts"])]
    polys = [ln["pts"] for ln in lanes] + cws + juncs
    pts = np.asarray([p[:2] for poly in polys for p in poly], dtype=float).reshape(-1, 2)
    owner = np.repeat(np.arange(len(polys)), [len(poly) for poly in polys])
    return MapIndex(lanes=[{"w": ln["w"], "car": ln["car"], "pts": flip(ln["pts"])} for ln in lanes],
                    crosswalks=[flip(c) for c in cws], junctions=[flip(j) for j in juncs], points=pts, owner=owner)


def _clip_map(mp: dict | MapIndex | None, xs: np.ndarray, ys: np.ndarray) -> dict:
    """Lanes, crosswalks and junctions with a point within MAP_MARGIN_M of the ego path's bounding
    box, y negated for SVG."""
    mi = mp if isinstance(mp, MapIndex) or mp is None else index_map(mp)
    if mi is None or not len(xs):
        return {"lanes": [], "crosswalks": [], "junctions": []}
    x0, x1 = float(np.nanmin(xs)) - MAP_MARGIN_M, float(np.nanmax(xs)) + MAP_MARGIN_M
    y0, y1 = float(np.nanmin(ys)) - MAP_MARGIN_M, float(np.nanmax(ys)) + MAP_MARGIN_M
    p = mi.points
    inside_box = (p[:, 0] >= x0) & (p[:, 0] <= x1) & (p[:, 1] >= y0) & (p[:, 1] <= y1)
    n_l, n_c = len(mi.lanes), len(mi.crosswalks)
    near = np.zeros(n_l + n_c + len(mi.junctions), bool)
    near[mi.owner[inside_box]] = True
    return {
        "lanes": [ln for ln, k in zip(mi.lanes, near[:n_l]) if k],
        "crosswalks": [c for c, k in zip(mi.crosswalks, near[n_l:n_l + n_c]) if k],
        "junctions": [j for j, k in zip(mi.junctions, near[n_l + n_c:]) if k],
        "bbox": [x0, -y1, x1 - x0, y1 - y0],
    }


def _r2(a) -> np.ndarray:
    return np.round(np.asarray(a, dtype=float), 2)


def _runs(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start and end (exclusive) of each run of equal consecutive values of ``keys``."""
    if not len(keys):
        return np.zeros(0, int), np.zeros(0, int)
    change = np.flatnonzero(keys[1:] != keys[:-1]) + 1
    return np.concatenate([[0], change]), np.concatenate([change, [len(keys)]])


def scene_data(root: Path, row, mp: dict | MapIndex | None) -> dict | None:
    """The JSON a scene page draws (y and headings negated for SVG), or None without a trace.

    ConfigError naming the trace when it, its plans or the map do not have the layout written by
    sncosim.runner.cell (a corrupt or foreign file in a shared folder)."""
    trace = inside(root, str(row["trace"])) if row.get("trace") else None
    if trace is None or not trace.is_file():
        return None
    try:
        return _scene_data(root, row, mp, trace)
    except ConfigError:
        raise
    except (KeyError, ValueError, TypeError, AttributeError, IndexError) as e:
        raise ConfigError(one_line(f"{trace}: not an sncosim trace, or its plans or map are broken "
                                   f"({type(e).__name__}: {e})"[:400])) from None


def _read(path: Path, what: str, reader) -> pd.DataFrame:
    try:
        return reader(path)
    except Exception as e:  # noqa: BLE001 - Arrow, OS and thrift errors of a corrupt or foreign file
        first = (str(e).strip().splitlines() or [type(e).__name__])[0]
        raise ConfigError(one_line(f"{path}: unreadable {what} ({type(e).__name__}: {first[:200]})")) from None


def _scene_data(root: Path, row, mp: dict | MapIndex | None, trace: Path) -> dict:
    t = _read(trace, "trace", lambda p: read_trace(p, order="step"))  # by step; (kind, id) within a step
    kind = t["kind"].to_numpy(object)
    is_ego = kind == "ego"
    ego = t[is_ego]
    agents = t[~is_ego]
    steps = ego["step"].to_numpy(np.int64)
    ego_arr = np.column_stack([_r2(ego["x"]), -_r2(ego["y"]), np.round(-ego["heading"].to_numpy(float), 3),
                               _r2(ego["length"]), _r2(ego["width"]), _r2(ego["speed"])])
    decisions = ego["decision"].fillna("").astype(str).tolist() if "decision" in ego else [""] * len(ego)
    failed = ego["failed_checks"].fillna("").astype(str).tolist() if "failed_checks" in ego else [""] * len(ego)
    signals = [None] * len(ego)
    if "signal" in ego:
        sig = ego["signal"].fillna("").astype(str).tolist()
        stop = np.round(ego[["stop_x0", "stop_y0", "stop_x1", "stop_y1"]].to_numpy(float) * [1, -1, 1, -1], 2).tolist()
        signals = [[s, *p] if s else None for s, p in zip(sig, stop)]
    a_ids = agents["id"].astype(str).to_numpy(object)
    ids_arr, inverse = np.unique(a_ids, return_inverse=True) if len(a_ids) else (np.zeros(0, object), np.zeros(0, int))
    ids = ids_arr.tolist()
    agent_kind = [0] * len(ids)
    a_steps = agents["step"].to_numpy(np.int64)
    per_step: list[list] = [[] for _ in steps]
    if len(agents):
        first = np.unique(inverse, return_index=True)[1]
        a_kinds = agents["kind"].astype(str).to_numpy(object)
        agent_kind = [KIND_CODES.get(k, 0) for k in a_kinds[first].tolist()]
        recs = np.column_stack([_r2(agents["x"]), -_r2(agents["y"]), np.round(-agents["heading"].to_numpy(float), 3),
                                _r2(agents["length"]), _r2(agents["width"])]).tolist()
        idx = inverse.tolist()
        for r, i in zip(recs, idx):
            r.insert(0, i)
        lo = np.searchsorted(a_steps, steps, side="left").tolist()
        hi = np.searchsorted(a_steps, steps, side="right").tolist()
        per_step = [recs[a:b] for a, b in zip(lo, hi)]
    plans: dict[str, dict] = {}
    ppath = inside(root, str(row["plans"])) if row.get("plans") else None
    if ppath is not None and ppath.is_file():
        p = _read(ppath, "plans", read_plans)  # (step, which, k) order
        pstep = p["step"].to_numpy(np.int64)
        which = p["which"].astype(str).to_numpy(object)
        key = pstep * 2 + (which == "proposal")
        xy = np.column_stack([_r2(p["x"]), -_r2(p["y"])]).tolist()
        for a, b in zip(*(r.tolist() for r in _runs(key))):
            plans.setdefault(str(int(pstep[a])), {})[str(which[a])] = xy[a:b]
    events = []
    for e in EVENT_NAMES:
        if bool(row.get(e)) is True:
            tm = row.get(e + "_time")
            events.append({"name": EVENT_TITLES[e], "key": e,
                           "time": None if tm is None or pd.isna(tm) else float(tm),
                           "detail": str(row.get(e + "_detail", ""))})
    return {
        "times": np.round(ego["time"].to_numpy(float), 2).tolist(),
        "ego": ego_arr.tolist(),
        "decision": decisions,
        "failed": failed,
        "signal": signals,
        "agents": per_step,
        "agent_kind": agent_kind,
        "agent_ids": ids,
        "plans": plans,
        "events": events,
        "map": _clip_map(mp, ego["x"].to_numpy(float), ego["y"].to_numpy(float)),
    }
