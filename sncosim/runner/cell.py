"""One result row: run a scene with a planner, score it, write its trace.

Files under an output folder (paths from sncosim.runner.store, all relative, so results folders
can be moved):
  traces/<scenario>/<scene index>__<planner>.parquet   per-step trace (schema: docs/results.md)
  plans/<scenario>/<scene index>__<planner>.parquet    executed and proposed plans every 0.5 s
  reference/<scenario>/<scene index>.parquet           the logged (expert) ego of the scene
"""

from __future__ import annotations

import os
import traceback
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd

from sncosim.files import atomic_write_parquet
from sncosim.metrics.score import score_episode
from sncosim.planners.expert import EXPERT_NAME
from sncosim.planners.registry import make_planner
from sncosim.runner.episode import Episode, run_episode, run_expert
from sncosim.runner.store import (
    MAX_ERROR_CHARS,
    adversary_log_frame,
    adversary_log_path,
    plans_path,
    reference_path,
    scene_row,
    trace_path,
    with_defaults,
)
from sncosim.scenario import Scene
from sncosim.tracefile import write_plans, write_trace
from sncosim.types import STATE_COLUMNS, EpisodeLog

PLAN_LOG_EVERY = 5  # steps between logged plans (0.5 s at 0.1 s): enough to draw them in a report
def plans_frame(ep: Episode) -> pd.DataFrame:
    """Planned x/y of the executed trajectory and of the planner's own proposal, every
    PLAN_LOG_EVERY steps: columns step, which ('executed' | 'proposal'), k (state index), x, y."""
    steps = range(0, len(ep.proposals), PLAN_LOG_EVERY)
    arrs = [(step, which, arr) for step in steps
            for which, arr in zip(("executed", "proposal"), ep.proposals[step])]
    if not arrs:
        return pd.DataFrame({"step": [], "which": [], "k": [], "x": [], "y": []})
    # one frame built at once (the same columns, dtypes and order as one small frame per plan)
    lens = [len(a) for _, _, a in arrs]
    xy = np.concatenate([a[:, :2] for _, _, a in arrs])
    which = np.repeat(np.array([w for _, w, _ in arrs], dtype=object), lens)
    return pd.DataFrame({"step": np.repeat(np.array([s for s, _, _ in arrs], dtype=np.int64), lens),
                         "which": which, "k": np.concatenate([np.arange(n) for n in lens]),
                         "x": xy[:, 0], "y": xy[:, 1]})


def reference_ego(scene: Scene, out_dir: Path | None) -> np.ndarray:
    """The logged (expert) ego of ``scene`` as (N, 8): time + STATE_COLUMNS; cached under out_dir."""
    path = out_dir / reference_path(scene) if out_dir else None
    if path is not None and path.is_file():
        return pd.read_parquet(path).to_numpy()
    return write_reference(run_expert(scene), scene, out_dir)


def write_reference(ep: Episode, scene: Scene, out_dir: Path | None) -> np.ndarray:
    """The reference array of an expert episode, cached under out_dir (unless there already):
    the expert cell of a scene writes it, so the scene's other planners need no expert run."""
    ref = np.column_stack([ep.log.times, ep.log.ego])
    path = out_dir / reference_path(scene) if out_dir else None
    if path is not None and not path.is_file():
        atomic_write_parquet(pd.DataFrame(ref, columns=["time", *STATE_COLUMNS]), path)
    return ref


def align_reference(log: EpisodeLog, ref: np.ndarray) -> np.ndarray:
    """Reference ego states at the log's times (N, 7); NaN where the reference had ended."""
    out = np.full((len(log.times), 7), np.nan)
    index = {round(t, 3): i for i, t in enumerate(ref[:, 0])}
    for k, t in enumerate(log.times):
        i = index.get(round(float(t), 3))
        if i is not None:
            out[k] = ref[i, 1:]
    return out


def trace_frame(ep: Episode) -> pd.DataFrame:
    """Per-step trace: one row per (step, object); the ego's rows have kind 'ego'.

    Poses are box centres for every object (ego included) so anyone can rebuild the boxes;
    ego rows also carry the rear-axle pose, the fallback decision of that step and the ego's next
    link: its SUMO state letter (``signal``), the distance to its stop line and the line's end points.
    """
    log = ep.log
    v = log.vehicle
    e = log.ego
    off = v.center_from_rear_axle
    n = len(log.times)
    dec = list(log.decisions) + [None] * (n - len(log.decisions))
    links = list(ep.next_links) + [None] * (n - len(ep.next_links))
    stop = np.array([lk[2].ravel() if lk is not None else np.full(4, np.nan) for lk in links]).reshape(n, 4)
    ego = pd.DataFrame(
        {
            "step": np.arange(n), "time": log.times, "id": "ego", "kind": "ego",
            "x": e[:, 0] + off * np.cos(e[:, 2]), "y": e[:, 1] + off * np.sin(e[:, 2]), "heading": e[:, 2],
            "speed": e[:, 3], "accel": e[:, 4], "length": v.length, "width": v.width,
            "rear_x": e[:, 0], "rear_y": e[:, 1], "curvature": e[:, 5], "jerk": e[:, 6],
            "decision": [d.label if d else "" for d in dec],
            "failed_checks": [",".join(d.failed_checks) if d else "" for d in dec],
            "candidate": [d.candidate_family if d else "" for d in dec],
            "signal": [lk[0] if lk is not None else "" for lk in links],
            "signal_distance": [lk[1] if lk is not None else np.nan for lk in links],
            "stop_x0": stop[:, 0], "stop_y0": stop[:, 1], "stop_x1": stop[:, 2], "stop_y1": stop[:, 3],
        }
    )
    a = log.agents
    agents = pd.DataFrame(
        {
            "step": a.step, "time": log.times[a.step] if len(a.step) else np.zeros(0), "id": a.id.astype(str),
            "kind": a.kind.astype(str), "x": a.x, "y": a.y, "heading": a.theta, "speed": a.v, "accel": np.nan,
            "length": a.length, "width": a.width,
        }
    )
    return pd.concat([ego, agents], ignore_index=True).sort_values(["step", "kind"], kind="stable")


def score(ep: Episode, ref: np.ndarray | None) -> dict:
    """Events and bookkeeping of an episode (a results row without the scene identity)."""
    log = ep.log if ref is None else replace(ep.log, reference_ego=align_reference(ep.log, ref))
    return score_episode(log, route_progress_m=ep.route_progress_m, route_length_m=ep.route_length_m,
                         end_reason=ep.end_reason, wall_s=ep.wall_s)


def _one_thread_per_scene() -> None:
    """A scene runs on one core (the matrix runs one scene per core): torch's intra-op threads
    would only contend with the other workers (measured: ml plan 2.2 ms with 1 thread, 190 ms with
    2 threads while another process kept both cores busy)."""
    import sys

    torch = sys.modules.get("torch")
    if torch is not None and torch.get_num_threads() != 1:
        torch.set_num_threads(1)


def run_cell(scene: Scene, planner_name: str, out_dir: Path, model: str | None = None) -> dict:
    """Run one (scene, planner) cell, write its trace, return its results row (never raises
    for a failing scene: the row gets status 'error' and the message)."""
    out_dir = Path(out_dir)
    row = scene_row(scene, planner_name, model or "")
    try:
        planner = make_planner(planner_name, model)
        _one_thread_per_scene()
        expert = planner_name == EXPERT_NAME
        ep = run_expert(scene) if expert else run_episode(scene, planner, keep_plans=True)
        if expert:  # the scene's reference, for the scene's other planners
            ref = write_reference(ep, scene, out_dir)
        else:
            ref = reference_ego(scene, out_dir)
        row.update(score(ep, ref))
        rel = trace_path(scene, planner_name)
        # compact format (float32 offsets from a per-file origin, zstd): sncosim/tracefile.py
        write_trace(trace_frame(ep), out_dir / rel)
        row["trace"] = str(rel)
        row["adversary_acted"] = any(e[4] for e in ep.log.adversary_events)
        if scene.adversaries:  # who misbehaved: the adversary log beside the trace
            log_path = adversary_log_path(scene, planner_name)
            atomic_write_parquet(adversary_log_frame(ep.log.adversary_events), out_dir / log_path)
            row["adversary_log"] = str(log_path)
        if ep.proposals:
            write_plans(plans_frame(ep), out_dir / plans_path(scene, planner_name))
            row["plans"] = str(plans_path(scene, planner_name))
    except Exception as e:  # a failing scene becomes a row; the matrix goes on
        msg = f"{type(e).__name__}: {e}".splitlines()[0]
        row.update(status="error", error=msg[:MAX_ERROR_CHARS])
        if os.environ.get("SNCOSIM_DEBUG"):
            traceback.print_exc()
    return with_defaults(row)
