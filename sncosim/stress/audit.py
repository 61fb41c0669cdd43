"""Did the ego arrive in the planned phase? The SUMO-driven (expert) ego of stress scenes, checked.

    python -m sncosim.stress.audit scenarios/stress/monaco.toml --scenes 40 [--seed 1]

For each scene (an entry of a ``sncosim stress generate`` file; the label names junction,
approach edge, direction and timing) the expert is run, its arrival at the approach's stop line
read from the episode (``arrival``) and compared with the free-flow prediction: the arrival
time error and whether the signal class at arrival is the planned one. Prints one line per scene
and the hit rates by timing and direction. Background traffic (queues, a leader, an upstream red)
delays the ego; this measures how often the plan survives it.
"""

from __future__ import annotations

import argparse
from collections import defaultdict
from dataclasses import dataclass

import numpy as np

from sncosim.stress.timing import LETTER_CLASS, RED, TIMING_CLASS, TIMINGS, YELLOW

__all__ = ["ARRIVE_M", "STOPPED_MPS", "ArrivalCheck", "arrival", "check_scene"]

ARRIVE_M = 3.0  # m before the stop line: where an expert that stops for a red counts as arrived
STOPPED_MPS = 0.1  # m/s: an ego this slow on red waits in the queue (it arrived while red)
STOP_LINE_MATCH_M = 0.5  # m: the episode's next link is the approach's when their stop lines agree
_DIR_WORDS = ("straight", "left", "right")


def arrival(times, next_links, stop_line: np.ndarray, speeds=None) -> tuple[float, str] | None:
    """(SUMO time, signal letter) at which the ego reached ``stop_line`` ((2, 2) m): the last step
    before its next link changed (it crossed), or the first step on red within ARRIVE_M of the
    line or (with ``speeds``, m/s) stopped in the queue before it. None when it never got there."""
    prev = None
    speeds = np.full(len(times), np.inf) if speeds is None else np.asarray(speeds)
    for t, lk, v in zip(times, next_links, speeds):
        if prev is not None and (lk is None or lk[1] > prev[1] + 5.0):
            return prev[2], prev[0]
        if lk is None or np.abs(np.asarray(lk[2]) - stop_line).max() > STOP_LINE_MATCH_M:
            prev = None  # another junction's signal
            continue
        if lk[0] in "rsu" and (lk[1] <= ARRIVE_M or v < STOPPED_MPS):
            return float(t), lk[0]
        prev = (lk[0], lk[1], float(t))
    return None


@dataclass(frozen=True)
class ArrivalCheck:
    """One scene: planned timing, predicted and observed arrival (s), letter, hit."""

    label: str
    timing: str
    direction: str
    predicted_s: float
    observed_s: float | None
    letter: str
    hit: bool  # the observed class is the planned one (a stop on yellow that waits into red counts)


def _parse_label(label: str) -> tuple[str, str, str, str]:
    head, timing = label.split(", ")[:2]
    junction, in_edge, direction = head.rsplit(" ", 2)
    return junction, in_edge, direction, timing.replace(" ", "_")


def check_scene(scene) -> ArrivalCheck:
    """Run the expert on ``scene`` and compare its arrival with the plan in the scene's label."""
    from sncosim.runner.episode import run_expert  # noqa: PLC0415
    from sncosim.stress.junctions import approaches  # noqa: PLC0415
    from sncosim.sumo.network import load_roadmap  # noqa: PLC0415

    junction, in_edge, direction, timing = _parse_label(scene.label)
    if timing not in TIMINGS or direction not in _DIR_WORDS:
        raise ValueError(f"{scene.scene_id}: label {scene.label!r} is no stress generate label")
    roadmap = load_roadmap(str(scene.network))
    (a,) = [a for a in approaches(roadmap, [junction]) if a.in_edge == in_edge and a.direction == direction]
    predicted = scene.ego_depart_s + scene.step_s + a.arrival_s
    ep = run_expert(scene)
    got = arrival(ep.log.times, ep.next_links, roadmap.stop_lines[a.stop_lane], ep.log.ego[:, 3])
    want = TIMING_CLASS[timing]
    if got is None:
        return ArrivalCheck(scene.label, timing, direction, predicted, None, "", False)
    cls = LETTER_CLASS.get(got[1], "other")
    hit = cls == want or (want == YELLOW and cls == RED)
    return ArrivalCheck(scene.label, timing, direction, predicted, got[0], got[1], hit)


def main(argv: list[str] | None = None) -> int:
    from sncosim.scenario import load_scenes  # noqa: PLC0415

    p = argparse.ArgumentParser(prog="python -m sncosim.stress.audit", description=__doc__.splitlines()[0])
    p.add_argument("scenario")
    p.add_argument("--scenes", type=int, default=20, help="the first N scenes")
    p.add_argument("--seed", type=int, default=None, help="only scenes of this seed")
    args = p.parse_args(argv)
    scenes = [s for s in load_scenes(args.scenario) if args.seed is None or s.seed == args.seed][: args.scenes]
    by: dict[tuple[str, str], list[ArrivalCheck]] = defaultdict(list)
    errs = []
    for s in scenes:
        c = check_scene(s)
        by[("timing", c.timing)].append(c)
        by[("direction", c.direction)].append(c)
        by[("all", "")].append(c)
        if c.observed_s is not None and LETTER_CLASS.get(c.letter) != RED:  # crossed: a time to compare
            errs.append(c.observed_s - c.predicted_s)
        obs = f"{c.observed_s:.1f}" if c.observed_s is not None else "never"
        print(f"{s.scene_id} {c.label[:60]:<60} pred {c.predicted_s:7.1f} obs {obs:>7} {c.letter or '-'} "
              f"{'hit' if c.hit else 'MISS'}", flush=True)
    for key in sorted(by):
        cs = by[key]
        print(f"{key[0]:>9} {key[1]:<12} {sum(c.hit for c in cs):>3}/{len(cs):<3} hit")
    if errs:
        e = np.asarray(errs)
        print(f"stop-line crossing time error (observed - predicted): median {np.median(e):+.2f} s, "
              f"|error| <= 1.5 s in {np.mean(np.abs(e) <= 1.5):.0%} of {len(e)} crossings")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
