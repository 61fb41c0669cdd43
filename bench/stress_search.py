"""Does the failure search search? (issue #13: "the failure search finds, within 200 cells,
settings with >= 3x the collision rate of uniform sampling for idm").

Runs :func:`sncosim.stress.search.run_search` twice on the same base scene, planner and budget:
once with the default sampler (``DEFAULT_RANDOM_FRACTION`` uniform, then CMA-ES) and once with
``random_fraction = 1.0`` (uniform sampling over the whole budget), and prints both collision
rates (collisions / ok cells) with exact Clopper-Pearson 95 % intervals
(``scipy.stats.binomtest``), their ratio, and the exact one-sided test that the search's rate is
higher (Fisher's exact test, ``scipy.stats.fisher_exact``). Both runs use the same sampler seed,
so the search's random phase is the same points as the start of the uniform run.

Run (from the repository root)::

    python bench/stress_search.py --budget 200 --duration 16 --out /tmp/stress_search

The default base scene is ``scenarios/stress/intersection_adversaries.toml``, W straight on green
with ``turning_truck@1``, seed 3 (idm collided in one of the two turning-truck scenes of the
seed-3 stress run): a kind where idm sometimes, not always, collides. Collisions there happen
11-15 s after the ego's warm-up (the ego first drives to the junction), so cells need
``--duration`` >= ~15 s.

Measured 2026-12-15 (2 cores, local executor, --duration 16, sampler seed 1):
  turning_truck W (default), budget 200 each: search 115/200 = 0.575 [0.503, 0.644] (random phase
  6/50, CMA-ES 109/150), uniform 22/200 = 0.110 [0.070, 0.162]: ratio 5.2, Fisher p 6e-24.
  ``--label "E straight, green: red_light_runner@1"``, budget 100 each: search 10/100 (CMA-ES
  10/75), uniform 1/100: ratio 10.0, Fisher p 0.005.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # this checkout's sncosim

from scipy import stats  # noqa: E402

from sncosim.scenario import load_scenes  # noqa: E402
from sncosim.stress.search import DEFAULT_RANDOM_FRACTION, run_search  # noqa: E402

DEFAULT_SCENARIO = ROOT / "scenarios" / "stress" / "intersection_adversaries.toml"
DEFAULT_LABEL = "W straight, green: turning_truck@1"
DEFAULT_SEED = 3
TARGET_RATIO = 3.0  # issue #13
CONFIDENCE = 0.95


def pick_scene(scenario: Path, label: str, seed: int):
    """The scene of ``scenario`` with this ego label and SUMO seed (SystemExit when none)."""
    for s in load_scenes(scenario):
        if s.label == label and s.seed == seed:
            return s
    raise SystemExit(f"{scenario}: no scene labelled {label!r} with seed {seed}")


def rate_line(name: str, collisions: int, cells: int) -> str:
    ci = stats.binomtest(collisions, cells).proportion_ci(confidence_level=CONFIDENCE, method="exact") if cells \
        else None
    rate = collisions / cells if cells else math.nan
    interval = f"[{ci.low:.3f}, {ci.high:.3f}]" if ci is not None else "[–]"
    return f"{name:<28}{collisions:>4} / {cells:<4} = {rate:.3f}  95% CI {interval}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", type=Path, default=DEFAULT_SCENARIO)
    ap.add_argument("--label", default=DEFAULT_LABEL, help="ego label of the base scene")
    ap.add_argument("--seed", type=int, default=DEFAULT_SEED, help="SUMO seed of the base scene")
    ap.add_argument("--planner", default="idm")
    ap.add_argument("--budget", type=int, default=200, help="cells per run")
    ap.add_argument("--duration", type=float, default=16.0, help="scene duration (s)")
    ap.add_argument("--sampler-seed", type=int, default=1)
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--timeout", type=float, default=120.0, help="s per cell")
    ap.add_argument("--out", type=Path, required=True, help="scratch folder (two runs under it)")
    args = ap.parse_args(argv)

    base = replace(pick_scene(args.scenario, args.label, args.seed), duration_s=args.duration)
    counts = {}
    for name, fraction in (("search", DEFAULT_RANDOM_FRACTION), ("uniform", 1.0)):
        t0 = time.perf_counter()
        r = run_search(base, args.planner, args.out / name, budget=args.budget, random_fraction=fraction,
                       seed=args.sampler_seed, workers=args.workers, timeout_s=args.timeout, progress=False)
        ok = [e for e in r.evaluations if e["status"] == "ok"]
        counts[name] = (sum(e["collision"] for e in ok), len(ok), len(r.evaluations) - len(ok))
        print(f"{name}: {len(r.evaluations)} cells ({counts[name][2]} errors) in {time.perf_counter() - t0:.0f} s; "
              f"{r.summary}", flush=True)
        if name == "search":
            s = json.loads(r.summary.read_text())
            for phase in ("random", "cma"):
                print(f"  {phase}: {s[phase]['collisions']} collisions / {s[phase]['cells']} cells", flush=True)

    print(f"\nbase scene: {base.scene_id} ({base.label}), seed {base.seed}, duration {args.duration:g} s, "
          f"planner {args.planner}, budget {args.budget} cells each")
    (k_s, n_s, _), (k_u, n_u, _) = counts["search"], counts["uniform"]
    print(rate_line(f"search (random {DEFAULT_RANDOM_FRACTION:g} + CMA-ES)", k_s, n_s))
    print(rate_line("uniform (random 1.0)", k_u, n_u))
    ratio = (k_s / n_s) / (k_u / n_u) if n_s and n_u and k_u else math.inf if k_s else math.nan
    p = stats.fisher_exact([[k_s, n_s - k_s], [k_u, n_u - k_u]], alternative="greater").pvalue
    verdict = "meets" if ratio >= TARGET_RATIO else "does NOT meet"
    print(f"ratio search / uniform = {ratio:.2f} ({verdict} the >= {TARGET_RATIO:g}x target); one-sided Fisher "
          f"exact p (search rate > uniform) = {p:.3g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
