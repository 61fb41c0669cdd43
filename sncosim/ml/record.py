"""Demonstration datasets: recorded scenes (``sncosim.sumo.record``) as Parquet shards, and back.

Any SUMO-driven car is a demonstrator (its frames, rebuilt into its own Observation with
``build_observation``, are one expert trajectory), so one simulated hour yields many
demonstration hours. The amount is reported as *demonstration hours*: the sum over cars of
their time on the road while recorded.

Shard layout (schema in docs/ml.md): one Parquet file per worker, one row group per recorded
scene, one row per simulation step with list columns (one entry per vehicle / person) mirroring
:class:`~sncosim.sumo.observe.RawFrame`; the file's key-value metadata ``sncosim.demos`` holds
JSON with each scene's network, seed, timing and the route (edge ids) of every vehicle.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from sncosim.files import atomic_write
from sncosim.types import AgentKind

FORMAT = "sncosim-demos"
VERSION = 1
META_KEY = b"sncosim.demos"
DEFAULT_SCENE_S = 45.0  # s recorded per scene (after the scenario's warm-up)
DEMONSTRATOR_KIND = AgentKind.CAR.value

FLOAT_COLUMNS = ("x", "y", "theta", "v", "a", "length", "width", "lane_pos", "waiting_s")
SCHEMA = pa.schema(
    [
        ("scene_id", pa.string()),
        ("step", pa.int32()),
        ("time", pa.float64()),
        ("ids", pa.list_(pa.string())),
        ("kinds", pa.list_(pa.string())),
        *((c, pa.list_(pa.float64())) for c in FLOAT_COLUMNS),
        ("lanes", pa.list_(pa.string())),
        ("tls_ids", pa.list_(pa.string())),
        ("tls_states", pa.list_(pa.string())),
    ]
)


class DemoError(ValueError):
    """A demonstrations folder or shard cannot be used (one-line message naming the file)."""


@dataclass(frozen=True)
class RecordJob:
    """One recorded scene: a scenario file, a seed, how long to record."""

    scenario_path: str
    seed: int
    record_s: float


@dataclass(frozen=True)
class RecordedScene:
    """One scene read back: its frames and metadata (``routes``: vehicle id -> edge ids)."""

    scene_id: str
    network: str
    seed: int
    step_s: float
    frames: list  # list[RawFrame]
    routes: dict[str, tuple[str, ...]]
    demo_hours: float


def scene_id_of(job: RecordJob, scenario_name: str) -> str:
    return f"{scenario_name}/seed{job.seed:04d}"


def _frames_table(scene_id: str, frames: list) -> pa.Table:
    cols: dict[str, list] = {name: [] for name in SCHEMA.names}
    for k, f in enumerate(frames):
        cols["scene_id"].append(scene_id)
        cols["step"].append(k)
        cols["time"].append(f.time)
        cols["ids"].append(list(f.ids))
        cols["kinds"].append(list(f.kinds))
        for c in FLOAT_COLUMNS:
            cols[c].append(np.asarray(getattr(f, c), dtype=np.float64))
        cols["lanes"].append(list(f.lanes))
        cols["tls_ids"].append(list(f.tls_states))
        cols["tls_states"].append(list(f.tls_states.values()))
    return pa.table({n: pa.array(cols[n], type=SCHEMA.field(n).type) for n in SCHEMA.names}, schema=SCHEMA)


def record_scene(job: RecordJob) -> tuple[str, pa.Table, dict]:
    """Run one scene with SUMO driving everything; return (scene id, frames table, metadata)."""
    from sncosim.scenario import load_scenario
    from sncosim.sumo.record import record_frames
    from sncosim.sumo.session import SumoConfig

    spec = load_scenario(job.scenario_path)
    sid = scene_id_of(job, spec.name)
    config = SumoConfig(
        network=spec.network, route_files=spec.route_files, additional_files=spec.additional_files, seed=job.seed,
        step_s=spec.step_s, begin_s=spec.begin_s, label=sid,
    )
    rec = record_frames(config, start_s=spec.begin_s + spec.warmup_s, n_steps=int(round(job.record_s / spec.step_s)))
    frames = list(rec.frames)
    car_steps = sum(1 for f in frames for k in f.kinds if k == DEMONSTRATOR_KIND)
    seen = set()
    for f in frames:
        seen.update(f.ids)
    meta = {
        "scenario": spec.name,
        "scenario_path": str(spec.path),
        "network": str(spec.network),
        "seed": job.seed,
        "step_s": spec.step_s,
        "warmup_s": spec.warmup_s,
        "record_s": job.record_s,
        "demo_hours": car_steps * spec.step_s / 3600.0,
        "routes": {v: list(r) for v, r in rec.routes.items() if v in seen},
    }
    return sid, _frames_table(sid, frames), meta


def _worker(args: tuple[list[RecordJob], str, float]) -> dict:
    """Record ``jobs`` in order into one shard until ``hours`` demonstration hours are reached."""
    jobs, out_path, hours = args
    metas: dict[str, dict] = {}

    def write(tmp: Path) -> None:
        total = 0.0
        with pq.ParquetWriter(tmp, SCHEMA, compression="zstd") as writer:
            for job in jobs:
                if total >= hours:
                    break
                sid, table, meta = record_scene(job)
                metas[sid] = meta
                total += meta["demo_hours"]
                writer.write_table(table, row_group_size=max(len(table), 1))
            writer.add_key_value_metadata({META_KEY: json.dumps({"format": FORMAT, "version": VERSION,
                                                                 "scenes": metas})})

    atomic_write(out_path, write)
    return metas


def plan_jobs(scenario_paths: list[str], record_s: float, rounds: int = 200) -> list[RecordJob]:
    """Scenes round-robin over the scenarios: their own seeds first, then fresh seeds 1000+r."""
    from sncosim.scenario import load_scenario

    specs = [load_scenario(p) for p in scenario_paths]
    jobs = []
    for r in range(rounds):
        for spec in specs:
            seed = spec.seeds[r] if r < len(spec.seeds) else 1000 + r
            jobs.append(RecordJob(str(spec.path), seed, record_s))
    return jobs


def record(
    scenario_paths: list[str],
    out_dir: str | os.PathLike,
    hours: float,
    record_s: float = DEFAULT_SCENE_S,
    workers: int = 2,
    progress=print,
) -> dict:
    """Record demonstrations until about ``hours`` demonstration hours; returns a summary dict.

    Scenes are dealt round-robin to ``workers`` processes (one SUMO and one shard each); each
    worker stops once it holds ``hours / workers`` demonstration hours.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if any(out.glob("shard-*.parquet")):
        raise DemoError(f"{out}: already holds shards; record into an empty folder")
    t0 = time.perf_counter()
    jobs = plan_jobs(scenario_paths, record_s)
    n = max(1, workers)
    args = [(jobs[i::n], str(out / f"shard-{i:03d}.parquet"), hours / n) for i in range(n)]
    progress(f"recording {hours:g} demonstration hours ({record_s:.0f} s scenes) with {n} worker(s)")
    if n == 1:
        metas = [_worker(args[0])]
    else:
        ctx = mp.get_context("spawn")  # one SUMO per process
        with ctx.Pool(n) as pool:
            metas = pool.map(_worker, args)
    wall = time.perf_counter() - t0
    scenes = {k: v for m in metas for k, v in m.items()}
    demo_h = sum(m["demo_hours"] for m in scenes.values())
    sim_h = sum(m["record_s"] for m in scenes.values()) / 3600.0
    summary = {
        "scenes": len(scenes),
        "demo_hours": round(demo_h, 3),
        "simulated_hours": round(sim_h, 3),
        "wall_s": round(wall, 1),
        "demo_hours_per_wall_minute": round(demo_h / max(wall / 60.0, 1e-9), 3),
        "workers": n,
        "per_scenario_demo_hours": _per_scenario(scenes),
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def _per_scenario(scenes: dict[str, dict]) -> dict[str, float]:
    out: dict[str, float] = {}
    for m in scenes.values():
        out[m["scenario"]] = round(out.get(m["scenario"], 0.0) + m["demo_hours"], 3)
    return out


# ------------------------------------------------------------------ reading


def shard_paths(data: str | os.PathLike) -> list[Path]:
    p = Path(data)
    if p.is_file():
        return [p]
    if not p.is_dir():
        raise DemoError(f"{p}: demonstrations folder not found")
    shards = sorted(p.glob("shard-*.parquet"))
    if not shards:
        raise DemoError(f"{p}: no shard-*.parquet files (record some with 'sncosim record')")
    return shards


def shard_meta(path: Path) -> dict:
    try:
        md = pq.ParquetFile(path).metadata.metadata or {}
    except Exception as exc:  # noqa: BLE001
        raise DemoError(f"{path}: not a readable Parquet shard ({str(exc).splitlines()[0][:100]})") from None
    if META_KEY not in md:
        raise DemoError(f"{path}: not an sncosim demonstrations shard (no '{META_KEY.decode()}' metadata)")
    meta = json.loads(md[META_KEY])
    if meta.get("format") != FORMAT or meta.get("version") != VERSION:
        raise DemoError(f"{path}: unsupported demonstrations format {meta.get('format')!r} v{meta.get('version')!r}")
    return meta


def _split_lists(col: pa.ChunkedArray, as_numpy: bool):
    arr = col.combine_chunks()
    offsets = arr.offsets.to_numpy()
    values = arr.values.to_numpy(zero_copy_only=False) if as_numpy else arr.values.to_pylist()
    return [values[offsets[i] : offsets[i + 1]] for i in range(len(offsets) - 1)]


def frames_from_table(table: pa.Table) -> list:
    """RawFrames of one scene's rows (ordered by step)."""
    from sncosim.sumo.observe import RawFrame

    cols = {}
    for c in FLOAT_COLUMNS:
        cols[c] = _split_lists(table.column(c), True)
    for c in ("ids", "kinds", "lanes", "tls_ids", "tls_states"):
        cols[c] = _split_lists(table.column(c), False)
    times = table.column("time").to_numpy()
    out = []
    for k in range(table.num_rows):
        out.append(
            RawFrame(
                time=float(times[k]),
                ids=tuple(cols["ids"][k]),
                kinds=tuple(cols["kinds"][k]),
                **{c: np.array(cols[c][k], dtype=np.float64) for c in FLOAT_COLUMNS},
                lanes=tuple(cols["lanes"][k]),
                tls_states=dict(zip(cols["tls_ids"][k], cols["tls_states"][k])),
            )
        )
    return out


def resolve_network(path: str) -> str:
    """The network file of a recorded scene; falls back to networks/<name>/ of this source tree."""
    p = Path(path)
    if p.is_file():
        return str(p)
    from sncosim.networks import networks_dir

    cand = networks_dir() / p.name.split(".")[0] / p.name
    if cand.is_file():
        return str(cand)
    raise DemoError(f"{path}: network of a recorded scene not found")


def iter_scenes(data: str | os.PathLike, only: set[str] | None = None) -> Iterator[RecordedScene]:
    """Every recorded scene of a demonstrations folder (or one shard), in file order."""
    for shard in shard_paths(data):
        meta = shard_meta(shard)
        pf = pq.ParquetFile(shard)
        for g in range(pf.num_row_groups):
            table = pf.read_row_group(g)
            sid = table.column("scene_id")[0].as_py()
            if only is not None and sid not in only:
                continue
            m = meta["scenes"][sid]
            yield RecordedScene(
                scene_id=sid,
                network=resolve_network(m["network"]),
                seed=int(m["seed"]),
                step_s=float(m["step_s"]),
                frames=frames_from_table(table),
                routes={v: tuple(r) for v, r in m["routes"].items()},
                demo_hours=float(m["demo_hours"]),
            )


def scene_index(data: str | os.PathLike) -> dict[str, dict]:
    """scene id -> metadata (without routes) of every scene in a folder, from the footers only."""
    out = {}
    for shard in shard_paths(data):
        for sid, m in shard_meta(shard)["scenes"].items():
            out[sid] = {k: v for k, v in m.items() if k != "routes"} | {"shard": str(shard)}
    return out


def last_frame_observations(scenario: str, seconds: float = 3.0, seed: int = 1) -> tuple[str, list]:
    """(network file, Observations) of every car with a routable route in the last frame of a
    ``seconds``-long recording of ``scenario`` (SUMO drives everyone): real inputs for benches and
    equivalence checks of the planners and the fallback."""
    from sncosim.sumo.network import load_roadmap
    from sncosim.sumo.observe import build_observation
    from sncosim.types import VehicleParams

    _, table, meta = record_scene(RecordJob(scenario, seed, seconds))
    frames = frames_from_table(table)
    roadmap = load_roadmap(meta["network"])
    out = []
    for vid, kind in zip(frames[-1].ids, frames[-1].kinds):
        if kind == "car" and vid in meta["routes"]:
            try:
                route = roadmap.route(tuple(meta["routes"][vid]))
            except ValueError:
                continue
            out.append(build_observation(frames[-11:], roadmap, vid, route, VehicleParams()))
    return meta["network"], out


__all__ = ["RecordJob", "RecordedScene", "DemoError", "record", "record_scene", "iter_scenes", "scene_index",
           "last_frame_observations"]
