"""Training samples from recorded demonstrations.

For every recorded scene, every SUMO-driven car (kind 'car' with a drivable route) is a
demonstrator: every ``stride_steps`` steps where it has ``HISTORY_STEPS`` frames of past and
``horizon`` frames of future, its Observation is rebuilt from the frames with the same
``build_observation`` the closed loop uses, turned into features with ``extract_features``, and
paired with its future rear-axle poses (the target) in its own ego frame.

Samples whose past or future contains a jump SUMO makes without driving (an instantaneous lane
change, a teleport) are dropped: the kinematic decoder cannot follow them and they are not
driving to imitate.

The arrays are cached next to the shards (``features-<key>.npz``; the key hashes the feature
config, the sampling options and the shards' sizes and times).
"""

from __future__ import annotations

import hashlib
import json
import math
import multiprocessing as mp
import os
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from sncosim.files import atomic_write
from sncosim.ml.features import FEATURE_FIELDS, FEATURES_VERSION, FeatureConfig, Features, extract_features
from sncosim.ml.record import DEMONSTRATOR_KIND, RecordedScene, iter_scenes, shard_paths
from sncosim.types import PLAN_HORIZON_STEPS, VehicleParams

JUMP_SLACK_M = 0.5  # m a step may exceed v*dt before it counts as a jump (lane change / teleport)


@dataclass(frozen=True)
class SampleOptions:
    """How samples are drawn from the frames."""

    stride_steps: int = 10  # one sample per demonstrator per second
    horizon: int = PLAN_HORIZON_STEPS
    min_speed_any: float = 0.0  # m/s; keep samples where the car moves at some point (0 keeps all)


@dataclass
class SampleSet:
    """Stacked samples. ``target`` (M, T, 4): x, y, theta, v of the future rear axle, ego frame."""

    features: Features
    target: np.ndarray
    scene: np.ndarray  # (M,) index into scene_ids
    scene_ids: list[str]
    scene_hours: list[float]

    def __len__(self) -> int:
        return len(self.target)

    def subset(self, idx: np.ndarray) -> SampleSet:
        f = Features(*(getattr(self.features, n)[idx] for n in FEATURE_FIELDS))
        return SampleSet(f, self.target[idx], self.scene[idx], self.scene_ids, self.scene_hours)


def _vehicle_params(length: float, width: float) -> VehicleParams:
    return VehicleParams(length=float(length), width=float(width))


def samples_from_scene(
    scene: RecordedScene, fcfg: FeatureConfig, opts: SampleOptions
) -> tuple[list[Features], list[np.ndarray]]:
    """Features and targets of every demonstrator sample of one recorded scene."""
    from sncosim.roadmap import RouteError
    from sncosim.sumo.network import load_roadmap
    from sncosim.sumo.observe import HISTORY_STEPS, build_observation, rear_axle_state

    roadmap = load_roadmap(scene.network)
    frames = scene.frames
    T = opts.horizon
    dt = scene.step_s
    rows: dict[str, list[int]] = {}  # vehicle -> row per frame (-1 absent)
    for k, f in enumerate(frames):
        for r, (vid, kind) in enumerate(zip(f.ids, f.kinds)):
            if kind != DEMONSTRATOR_KIND:
                continue
            lst = rows.get(vid)
            if lst is None:
                lst = rows[vid] = [-1] * len(frames)
            lst[k] = r
    route_cache: dict[tuple, object] = {}
    feats, targets = [], []
    for vid, rl in rows.items():
        edges = scene.routes.get(vid)
        if not edges:
            continue
        if edges not in route_cache:
            try:
                route_cache[edges] = roadmap.route(edges)
            except RouteError:
                route_cache[edges] = None
        route = route_cache[edges]
        if route is None:
            continue
        rl = np.asarray(rl)
        present = rl >= 0
        ks = np.nonzero(present)[0]
        if len(ks) < HISTORY_STEPS + T + 1:
            continue
        k0 = ks[0]
        f0 = frames[k0]
        vp = _vehicle_params(f0.length[rl[k0]], f0.width[rl[k0]])
        # jump detector over the vehicle's whole presence
        xs = np.array([frames[k].x[rl[k]] if rl[k] >= 0 else np.nan for k in range(len(frames))])
        ys = np.array([frames[k].y[rl[k]] if rl[k] >= 0 else np.nan for k in range(len(frames))])
        vs = np.array([frames[k].v[rl[k]] if rl[k] >= 0 else np.nan for k in range(len(frames))])
        step = np.hypot(np.diff(xs), np.diff(ys))
        vmax = np.maximum(vs[1:], vs[:-1])
        bad = ~(step <= vmax * dt + JUMP_SLACK_M)  # NaN (absent) counts as bad
        bad_cum = np.concatenate([[0], np.cumsum(bad)])
        phase = int(hashlib.md5(vid.encode()).hexdigest(), 16) % opts.stride_steps
        for k in range(k0 + HISTORY_STEPS + phase, len(frames) - T, opts.stride_steps):
            lo, hi = k - HISTORY_STEPS, k + T
            if bad_cum[hi] - bad_cum[lo] > 0:
                continue
            if opts.min_speed_any > 0 and np.nanmax(vs[lo : hi + 1]) < opts.min_speed_any:
                continue
            obs = build_observation(frames[lo : k + 1], roadmap, vid, route, vp)
            feats.append(extract_features(obs, fcfg))
            e = obs.ego
            c, s = math.cos(e.theta), math.sin(e.theta)
            tgt = np.empty((T, 4))
            for t in range(T):
                f = frames[k + 1 + t]
                x, y, th = rear_axle_state(f, rl[k + 1 + t], vp)
                dx, dy = x - e.x, y - e.y
                tgt[t] = (c * dx + s * dy, -s * dx + c * dy, th - e.theta, f.v[rl[k + 1 + t]])
            tgt[:, 2] = np.arctan2(np.sin(tgt[:, 2]), np.cos(tgt[:, 2]))
            tgt[:, 2] = np.unwrap(tgt[:, 2])
            targets.append(tgt.astype(np.float32))
    return feats, targets


def _scene_job(args) -> tuple[str, float, dict | None]:
    shard, sid, fcfg, opts = args
    for scene in iter_scenes(shard, only={sid}):
        feats, targets = samples_from_scene(scene, fcfg, opts)
        if not feats:
            return sid, scene.demo_hours, None
        f = Features.stack(feats)
        return sid, scene.demo_hours, {**{n: getattr(f, n) for n in FEATURE_FIELDS}, "target": np.stack(targets)}
    return sid, 0.0, None


def cache_key(data: str | os.PathLike, fcfg: FeatureConfig, opts: SampleOptions) -> str:
    h = hashlib.sha1()
    h.update(json.dumps([fcfg.to_dict(), asdict(opts), FEATURES_VERSION], sort_keys=True).encode())
    for p in shard_paths(data):
        st = p.stat()
        h.update(f"{p.name}:{st.st_size}:{int(st.st_mtime)}".encode())
    return h.hexdigest()[:12]


def build_samples(
    data: str | os.PathLike,
    fcfg: FeatureConfig,
    opts: SampleOptions | None = None,
    workers: int = 2,
    cache: bool = True,
    progress=None,
) -> SampleSet:
    """All samples of a demonstrations folder (built in ``workers`` processes, cached)."""
    import pyarrow.parquet as pq

    opts = opts or SampleOptions()
    data_dir = Path(data) if Path(data).is_dir() else Path(data).parent
    cache_path = data_dir / f"features-{cache_key(data, fcfg, opts)}.npz"
    if cache and cache_path.is_file():
        return load_cache(cache_path)
    jobs = []
    for shard in shard_paths(data):
        pf = pq.ParquetFile(shard)
        for g in range(pf.num_row_groups):
            sid = pf.read_row_group(g, columns=["scene_id"]).column(0)[0].as_py()
            jobs.append((str(shard), sid, fcfg, opts))
    results = []
    if workers <= 1 or len(jobs) == 1:
        for j in jobs:
            results.append(_scene_job(j))
            if progress:
                progress(len(results), len(jobs))
    else:
        with mp.get_context("spawn").Pool(workers) as pool:
            for r in pool.imap(_scene_job, jobs):
                results.append(r)
                if progress:
                    progress(len(results), len(jobs))
    scene_ids = [r[0] for r in results]
    scene_hours = [r[1] for r in results]
    parts = [(i, r[2]) for i, r in enumerate(results) if r[2] is not None]
    if not parts:
        raise ValueError(f"{data}: no usable demonstrations (no car with {opts.horizon} future steps)")
    arrays = {n: np.concatenate([p[n] for _, p in parts]) for n in (*FEATURE_FIELDS, "target")}
    scene = np.concatenate([np.full(len(p["target"]), i, dtype=np.int32) for i, p in parts])
    ss = SampleSet(Features(*(arrays[n] for n in FEATURE_FIELDS)), arrays["target"], scene, scene_ids, scene_hours)
    if cache:
        save_cache(cache_path, ss)
    return ss


def save_cache(path: Path, ss: SampleSet) -> None:
    atomic_write(path, lambda tmp: np.savez(
        tmp,
        **{n: getattr(ss.features, n) for n in FEATURE_FIELDS},
        target=ss.target,
        scene=ss.scene,
        scene_ids=np.array(json.dumps(ss.scene_ids)),
        scene_hours=np.array(ss.scene_hours, dtype=np.float64),
    ), tmp_suffix=".npz")


def load_cache(path: Path) -> SampleSet:
    z = np.load(path)
    return SampleSet(
        Features(*(z[n] for n in FEATURE_FIELDS)),
        z["target"],
        z["scene"],
        json.loads(str(z["scene_ids"])),
        [float(h) for h in z["scene_hours"]],
    )


def concat_samples(*sets: SampleSet) -> SampleSet:
    """One SampleSet of several (e.g. demonstrations + closed-loop labelled states); scene indices
    are offset so every set's scenes stay distinct (and whole in split_by_scene)."""
    offsets = np.cumsum([0] + [len(s.scene_ids) for s in sets[:-1]])
    return SampleSet(
        Features(*(np.concatenate([getattr(s.features, n) for s in sets]) for n in FEATURE_FIELDS)),
        np.concatenate([s.target for s in sets]),
        np.concatenate([s.scene.astype(np.int32) + np.int32(o) for s, o in zip(sets, offsets)]),
        [sid for s in sets for sid in s.scene_ids],
        [h for s in sets for h in s.scene_hours],
    )


def split_by_scene(ss: SampleSet, val_fraction: float = 0.25, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Sample indices (train, val). Whole scenes go to one side: the scenes are ordered by a seeded
    hash of their id and the first ``round(val_fraction * scenes)`` (at least one) are held out."""

    def u(sid: str) -> str:
        return hashlib.sha1(f"{seed}:{sid}".encode()).hexdigest()

    n = len(ss.scene_ids)
    n_val = max(1, int(round(val_fraction * n))) if n > 1 and val_fraction > 0 else 0
    ranked = sorted(range(n), key=lambda i: u(ss.scene_ids[i]))
    is_val = np.isin(ss.scene, ranked[:n_val])
    return np.nonzero(~is_val)[0], np.nonzero(is_val)[0]
