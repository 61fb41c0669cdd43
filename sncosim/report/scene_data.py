"""What the report reads from a results folder (layout: docs/results.md): results.parquet,
manifest.json, maps/<scenario>.json and each cell's trace and plans. Every path is resolved
inside the folder given; a stored path that points outside it is refused (FileNotFoundError)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from sncosim.metrics.registry import EVENT_NAMES
from sncosim.report.tables import EVENT_TITLES

MAP_MARGIN_M = 60.0  # m of road kept around a scene's ego path on its page
KIND_CODES = {"car": 0, "truck": 1, "bus": 2, "cyclist": 3, "pedestrian": 4}


def inside(root: Path, rel: str) -> Path:
    """``root / rel``, refusing a path that leaves the folder (absolute, '..', or a link out)."""
    path = (root / rel).resolve()
    if not path.is_relative_to(root.resolve()):
        raise FileNotFoundError(f"{root}: {rel!r} lies outside the results folder")
    return path


def read_results(root: Path) -> pd.DataFrame:
    """results.parquet of the folder (FileNotFoundError when it is not a results folder)."""
    results = root / "results.parquet"
    if not results.is_file():
        raise FileNotFoundError(f"{results}: no results.parquet (not a results folder?)")
    return pd.read_parquet(results)


def read_manifest(root: Path) -> dict:
    """manifest.json of the folder ({} when absent)."""
    path = root / "manifest.json"
    return json.loads(path.read_text()) if path.is_file() else {}


def read_map(root: Path, scenario: str) -> dict | None:
    """The road geometry the runner stored for ``scenario`` (None when absent)."""
    path = root / "maps" / f"{''.join(c if c.isalnum() or c in '-_+.' else '_' for c in scenario)}.json"
    return json.loads(path.read_text()) if path.is_file() else None


def _clip_map(mp: dict | None, xs: np.ndarray, ys: np.ndarray) -> dict:
    """Lanes, crosswalks and junctions within MAP_MARGIN_M of the ego path, y negated for SVG."""
    if not mp or not len(xs):
        return {"lanes": [], "crosswalks": [], "junctions": []}
    x0, x1 = float(np.nanmin(xs)) - MAP_MARGIN_M, float(np.nanmax(xs)) + MAP_MARGIN_M
    y0, y1 = float(np.nanmin(ys)) - MAP_MARGIN_M, float(np.nanmax(ys)) + MAP_MARGIN_M

    def near(pts) -> bool:
        a = np.asarray(pts, dtype=float)
        return bool(((a[:, 0] >= x0) & (a[:, 0] <= x1) & (a[:, 1] >= y0) & (a[:, 1] <= y1)).any())

    def flip(pts):
        return [[p[0], -p[1]] for p in pts]

    return {
        "lanes": [{"w": ln["w"], "car": ln["car"], "pts": flip(ln["pts"])} for ln in mp.get("lanes", [])
                  if len(ln["pts"]) >= 2 and near(ln["pts"])],
        "crosswalks": [flip(c["pts"]) for c in mp.get("crosswalks", []) if len(c["pts"]) >= 3 and near(c["pts"])],
        "junctions": [flip(j["pts"]) for j in mp.get("junctions", []) if near(j["pts"])],
        "bbox": [x0, -y1, x1 - x0, y1 - y0],
    }


def _r2(a) -> np.ndarray:
    return np.round(np.asarray(a, dtype=float), 2)


def scene_data(root: Path, row, mp: dict | None) -> dict | None:
    """The JSON a scene page draws (y and headings negated for SVG), or None without a trace."""
    trace = inside(root, str(row["trace"])) if row.get("trace") else None
    if trace is None or not trace.is_file():
        return None
    t = pd.read_parquet(trace)
    ego = t[t["kind"] == "ego"].sort_values("step")
    agents = t[t["kind"] != "ego"]
    steps = ego["step"].to_numpy()
    ego_arr = np.column_stack([_r2(ego["x"]), -_r2(ego["y"]), np.round(-ego["heading"].to_numpy(float), 3),
                               _r2(ego["length"]), _r2(ego["width"]), _r2(ego["speed"])])
    decisions = ego["decision"].fillna("").astype(str).tolist() if "decision" in ego else [""] * len(ego)
    failed = ego["failed_checks"].fillna("").astype(str).tolist() if "failed_checks" in ego else [""] * len(ego)
    signals = [None] * len(ego)
    if "signal" in ego:
        cols = ego[["signal", "stop_x0", "stop_y0", "stop_x1", "stop_y1"]].to_numpy(object)
        signals = [[str(r[0]), *np.round([r[1], -r[2], r[3], -r[4]], 2).tolist()] if r[0] else None for r in cols]
    ids = sorted(agents["id"].astype(str).unique())
    id_index = {a: i for i, a in enumerate(ids)}
    kinds = {}
    per_step: dict[int, list] = {int(s): [] for s in steps}
    if len(agents):
        arr = np.column_stack([agents["step"].to_numpy(int), agents["id"].astype(str).map(id_index).to_numpy(int),
                               _r2(agents["x"]), -_r2(agents["y"]), np.round(-agents["heading"].to_numpy(float), 3),
                               _r2(agents["length"]), _r2(agents["width"])])
        for i, k in zip(agents["id"].astype(str), agents["kind"].astype(str)):
            kinds.setdefault(i, KIND_CODES.get(k, 0))
        for rec in arr.tolist():
            per_step.setdefault(int(rec[0]), []).append([int(rec[1]), *rec[2:]])
    plans: dict[int, dict] = {}
    ppath = inside(root, str(row["plans"])) if row.get("plans") else None
    if ppath is not None and ppath.is_file():
        p = pd.read_parquet(ppath).sort_values(["step", "which", "k"])
        for (s, which), g in p.groupby(["step", "which"], sort=True):
            plans.setdefault(int(s), {})[str(which)] = np.column_stack([_r2(g["x"]), -_r2(g["y"])]).tolist()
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
        "agents": [per_step.get(int(s), []) for s in steps],
        "agent_kind": [kinds.get(a, 0) for a in ids],
        "agent_ids": ids,
        "plans": {str(k): v for k, v in plans.items()},
        "events": events,
        "map": _clip_map(mp, ego["x"].to_numpy(float), ego["y"].to_numpy(float)),
    }
