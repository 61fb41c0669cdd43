"""Recording round trip and the central promise: features of a recorded demonstration equal the
features of the live observation at the same step (real SUMO, a few seconds of one scene)."""

import numpy as np
import pyarrow.parquet as pq
import pytest

from sncosim.ml.features import FEATURE_FIELDS, FeatureConfig, extract_features
from sncosim.ml.record import RecordJob, _worker, iter_scenes, record_scene, shard_meta
from sncosim.networks import networks_dir

SCENARIO = networks_dir().parent / "scenarios" / "intersection.toml"
RECORD_S = 3.0

pytestmark = pytest.mark.skipif(not SCENARIO.is_file(), reason="scenarios/intersection.toml not present")


def _live_frames(job: RecordJob):
    """Re-run the same scene live (same seed) and collect the frames the closed loop would read."""
    from sncosim.scenario import load_scenario
    from sncosim.sumo.observe import FrameReader
    from sncosim.sumo.session import SumoConfig, SumoSession

    spec = load_scenario(job.scenario_path)
    config = SumoConfig(network=spec.network, route_files=spec.route_files, additional_files=spec.additional_files,
                        seed=job.seed, step_s=spec.step_s, begin_s=spec.begin_s)
    frames = []
    with SumoSession(config) as sim:
        while sim.time < spec.begin_s + spec.warmup_s - 1e-6:
            sim.step()
        reader = FrameReader()
        for _ in range(int(round(job.record_s / spec.step_s))):
            sim.step()
            frames.append(reader.read())
    return frames


def test_recorded_features_equal_live_features(tmp_path):
    from sncosim.sumo.network import load_roadmap
    from sncosim.sumo.observe import build_observation
    from sncosim.types import VehicleParams

    job = RecordJob(str(SCENARIO), 1, RECORD_S)
    shard = tmp_path / "shard-000.parquet"
    metas = _worker(([job], str(shard), 1e9))
    (sid,) = metas
    assert pq.ParquetFile(shard).num_row_groups == 1
    assert sid in shard_meta(shard)["scenes"] and metas[sid]["demo_hours"] > 0
    (rec,) = list(iter_scenes(shard))
    live = _live_frames(job)
    assert len(rec.frames) == len(live) == int(RECORD_S * 10)
    k = len(live) - 1
    f_live, f_rec = live[k], rec.frames[k]
    assert f_live.ids == f_rec.ids and f_live.tls_states == f_rec.tls_states
    np.testing.assert_array_equal(f_live.x, f_rec.x)
    roadmap = load_roadmap(rec.network)
    cfg = FeatureConfig()
    checked = 0
    for vid, kind in zip(f_live.ids, f_live.kinds):
        if kind != "car" or vid not in rec.routes:
            continue
        route = roadmap.route(rec.routes[vid])
        vp = VehicleParams(length=float(f_live.length[f_live.index(vid)]), width=float(f_live.width[f_live.index(vid)]))
        a = extract_features(build_observation(live[k - 10 : k + 1], roadmap, vid, route, vp), cfg)
        b = extract_features(build_observation(rec.frames[k - 10 : k + 1], roadmap, vid, route, vp), cfg)
        for n in FEATURE_FIELDS:
            np.testing.assert_array_equal(getattr(a, n), getattr(b, n), err_msg=f"{vid} {n}")
        checked += 1
        if checked >= 5:
            break
    assert checked >= 1


def test_record_scene_counts_demonstration_hours():
    sid, table, meta = record_scene(RecordJob(str(SCENARIO), 2, 1.0))
    assert table.num_rows == 10 and sid == "intersection/seed0002"
    n_cars = sum(k == "car" for ks in table.column("kinds").to_pylist() for k in ks)
    assert meta["demo_hours"] == pytest.approx(n_cars * 0.1 / 3600)
    assert all(isinstance(r, list) and r for r in meta["routes"].values())
