"""Closed-loop training data (issue #11, DAgger; Ross et al. 2011): the learner drives, a rule-based
expert labels the states it visits.

SUMO demonstrations only show states SUMO's own cars drive into; the closed loop goes elsewhere
(off the lane centre, too slow after braking, too close to a leader, wide in a turn) and the
model has never seen what to do there. One round here:

1. run a checkpoint closed loop (``run_episode``, the same loop as a matrix cell) on training scenes;
2. every step, give the observation the learner acted on to the ``idm`` planner (the project's rule
   expert: lane-centre path following with curvature limits, IDM speed behind leaders, stops for
   signals and stop lines), so its stop-line memory follows the episode;
3. every ``stride_steps`` steps keep (the learner's features, the expert's plan): the plan's rear-axle
   x, y, heading, speed over the model's horizon in the ego frame, the target layout of
   :func:`sncosim.ml.dataset.samples_from_scene`;
4. stack the samples as a :class:`~sncosim.ml.dataset.SampleSet` file that ``sncosim train
   --extra-samples`` adds to the demonstrations (a labelled scene = one 'scene' of the split).

    python -m sncosim.dagger SCENARIO.toml ... --checkpoint M.pt --seeds 1,2 --out dagger.npz
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import sys
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from sncosim.ml.dataset import SampleSet, save_cache
from sncosim.ml.features import FEATURE_FIELDS, Features, extract_features
from sncosim.planners.base import PlannerInit, PlannerOutput
from sncosim.types import EgoState, Observation

STRIDE_STEPS = 5  # one labelled state every 0.5 s of the learner's drive


def expert_target(ego: EgoState, plan_states: np.ndarray, horizon: int) -> np.ndarray:
    """(horizon, 4) float32: the expert plan's states 1..horizon (rear axle x, y, heading, speed) in
    the frame of ``ego`` (m, m, rad unwrapped, m/s), as the demonstrations' targets."""
    e = ego
    c, s = math.cos(e.theta), math.sin(e.theta)
    fut = np.asarray(plan_states[1 : horizon + 1], dtype=float)
    if len(fut) < horizon:  # hold the last state (a shorter plan than the model's horizon)
        fut = np.vstack([fut, np.repeat(fut[-1:], horizon - len(fut), axis=0)])
    dx, dy = fut[:, 0] - e.x, fut[:, 1] - e.y
    heading = np.unwrap(np.arctan2(np.sin(fut[:, 2] - e.theta), np.cos(fut[:, 2] - e.theta)))
    return np.stack([c * dx + s * dy, -s * dx + c * dy, heading, fut[:, 3]], axis=1).astype(np.float32)


class LabellingPlanner:
    """Drives with ``learner`` and records (features, expert target) every ``stride_steps`` steps."""

    def __init__(self, learner, expert, stride_steps: int = STRIDE_STEPS) -> None:
        self.learner, self.expert, self.stride = learner, expert, stride_steps
        self.name = learner.name
        self.features: list[Features] = []
        self.targets: list[np.ndarray] = []
        self._k = 0

    def initialize(self, init: PlannerInit) -> None:
        self.learner.initialize(init)
        self.expert.initialize(init)
        self._k = 0

    def plan(self, observation: Observation) -> PlannerOutput:
        label = self.expert.plan(observation).trajectory.states  # every step: the expert's memory
        if self._k % self.stride == 0:
            horizon = self.learner.model.cfg.horizon
            self.features.append(extract_features(observation, self.learner.feature_cfg))
            self.targets.append(expert_target(observation.ego, label, horizon))
        self._k += 1
        return self.learner.plan(observation)


@dataclass(frozen=True)
class LabelJob:
    """One scene to drive: scenario file, scene index among its expanded scenes, checkpoint."""

    scenario: str
    index: int
    seeds: tuple[int, ...]
    checkpoint: str
    stride_steps: int = STRIDE_STEPS


def _scenes(scenario: str, seeds: tuple[int, ...]):
    from sncosim.scenario import expand_scenes, load_scenario

    return expand_scenes(replace(load_scenario(scenario), seeds=seeds))


def label_scene(job: LabelJob) -> tuple[str, float, dict | None, str]:
    """Drive one scene; returns (scene id, ego hours driven, arrays or None, error text)."""
    import torch

    from sncosim.planners.idm import IDMPlanner
    from sncosim.planners.ml import MLPlanner
    from sncosim.runner.episode import run_episode

    torch.set_num_threads(1)
    scene = _scenes(job.scenario, job.seeds)[job.index]
    sid = f"dagger:{scene.scenario}/{scene.index:03d}@{scene.seed}"
    planner = LabellingPlanner(MLPlanner(job.checkpoint), IDMPlanner(), job.stride_steps)
    try:
        ep = run_episode(scene, planner)
    except Exception as e:  # noqa: BLE001 - one failed scene (insertion, SUMO) must not stop the round
        return sid, 0.0, None, f"{type(e).__name__}: {e}"
    hours = len(ep.log.times) * scene.step_s / 3600.0
    if not planner.targets:
        return sid, hours, None, ""
    f = Features.stack(planner.features)
    return sid, hours, {**{n: getattr(f, n) for n in FEATURE_FIELDS}, "target": np.stack(planner.targets)}, ""


def label_round(jobs: list[LabelJob], workers: int = 2, progress=None) -> tuple[SampleSet, list[str]]:
    """Run every job (``workers`` processes); the stacked samples and the error lines."""
    results, errors = [], []
    ctx = mp.get_context("spawn")
    with ctx.Pool(workers, maxtasksperchild=20) as pool:
        for r in pool.imap_unordered(label_scene, jobs):
            results.append(r)
            if r[3]:
                errors.append(f"{r[0]}: {r[3]}")
            if progress:
                progress(len(results), len(jobs))
    results.sort(key=lambda r: r[0])
    parts = [(i, r[2]) for i, r in enumerate(results) if r[2] is not None]
    if not parts:
        raise ValueError("no scene gave a labelled state")
    arrays = {n: np.concatenate([p[n] for _, p in parts]) for n in (*FEATURE_FIELDS, "target")}
    scene = np.concatenate([np.full(len(p["target"]), i, dtype=np.int32) for i, p in parts])
    ss = SampleSet(Features(*(arrays[n] for n in FEATURE_FIELDS)), arrays["target"], scene,
                   [r[0] for r in results], [r[1] for r in results])
    return ss, errors


def jobs_for(scenarios: list[str], seeds: tuple[int, ...], checkpoint: str,
             stride_steps: int = STRIDE_STEPS) -> list[LabelJob]:
    """One job per scene of every scenario with ``seeds`` (ego entries x seeds)."""
    jobs = []
    for path in scenarios:
        n = len(_scenes(path, seeds))
        jobs += [LabelJob(str(path), i, seeds, str(checkpoint), stride_steps) for i in range(n)]
    return jobs


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sncosim.dagger", description=__doc__.split("\n\n")[0])
    ap.add_argument("scenarios", nargs="+", help="training scenario TOML files (never evaluation ones)")
    ap.add_argument("--checkpoint", required=True, help="the learner that drives")
    ap.add_argument("--seeds", required=True, help="comma-separated seeds (training seeds only)")
    ap.add_argument("--out", required=True, help="samples file to write (.npz)")
    ap.add_argument("--stride", type=int, default=STRIDE_STEPS, help="steps between labelled states")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    try:
        seeds = tuple(int(s) for s in args.seeds.split(","))
    except ValueError:
        ap.error(f"--seeds: comma-separated integers, got {args.seeds!r}")  # exit 2
    if not Path(args.checkpoint).is_file():
        ap.error(f"--checkpoint: {args.checkpoint}: file not found")
    try:
        jobs = jobs_for(args.scenarios, seeds, args.checkpoint, args.stride)
    except (ValueError, OSError) as e:  # ConfigError names the file and the field
        print(f"sncosim.dagger: error: {e}", file=sys.stderr)
        return 2
    print(f"labelling {len(jobs)} scenes driven by {args.checkpoint} ...", file=sys.stderr)
    ss, errors = label_round(jobs, args.workers,
                             progress=lambda i, n: print(f"\r{i}/{n} scenes", end="", file=sys.stderr))
    print(file=sys.stderr)
    for e in errors:
        print(f"skipped {e}", file=sys.stderr)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    save_cache(out, ss)
    print(f"{out}: {len(ss)} labelled states from {len(set(ss.scene.tolist()))} scenes "
          f"({sum(ss.scene_hours):.2f} ego hours driven)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
