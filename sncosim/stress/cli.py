"""``sncosim stress generate`` and ``sncosim stress search`` (thin over generate.py / search.py)."""

from __future__ import annotations

import argparse
import shlex
import sys
from dataclasses import replace

from sncosim.config import ConfigError, non_negative_int, positive_seconds

__all__ = ["register"]


def _csv(kind):
    def parse(text: str):
        try:
            return tuple(kind(v) for v in text.split(",") if v.strip())
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r}: a comma-separated list of {kind.__name__}") from None

    parse.__name__ = f"list of {kind.__name__}"
    return parse


def cmd_generate(args: argparse.Namespace) -> int:
    from sncosim.stress.generate import generate_stress, resolve_inputs
    from sncosim.stress.timing import TIMINGS

    inputs = resolve_inputs(args.network, routes=args.routes, additional=args.additional,
                            base_warmup_s=args.warmup)
    if args.max_scenes is not None and args.max_scenes < 1:
        raise ConfigError("--max-scenes must be >= 1")
    command = "sncosim stress generate " + " ".join(shlex.quote(a) for a in sys.argv[1:][2:]) if args.record_command \
        else ""
    path, n = generate_stress(inputs, args.out, name=args.name, seeds=args.seeds or (1,),
                              adversaries=args.adversaries or (), intensities=args.intensities or (0.5,),
                              junctions=list(args.junctions) if args.junctions else None,
                              timings=args.timings or TIMINGS, max_scenes=args.max_scenes,
                              duration_s=args.duration, command=command)
    print(f"{path}: {n} scenes", flush=True)
    return 0


def cmd_search(args: argparse.Namespace) -> int:
    import json

    from sncosim.scenario import load_scenes
    from sncosim.stress.search import parse_param, run_search

    scenes = load_scenes(args.scenario_base)
    by_index = {s.index: s for s in scenes}
    if args.scene not in by_index:
        raise ConfigError(f"--scene {args.scene}: {args.scenario_base} has scenes 0..{len(scenes) - 1}")
    base = by_index[args.scene]
    if args.duration is not None:
        base = replace(base, duration_s=args.duration)
    params = tuple(parse_param(p) for p in args.param or ())
    r = run_search(base, args.planner, args.out, budget=args.budget, kind=args.kind or "", params=params,
                   warmup_range_s=args.warmup_range, random_fraction=args.random_fraction, seed=args.seed,
                   executor=args.executor, workers=args.workers, timeout_s=args.timeout, model=args.model or "",
                   keep=args.keep, progress=True)
    summary = json.loads(r.summary.read_text())
    for phase in ("random", "cma"):
        s = summary[phase]
        print(f"{phase:>6}: {s['cells']} cells, {s['collisions']} collisions, {s['close_calls']} close calls, "
              f"{s['errors']} errors")
    b = summary["best"]
    print(f"best: search {b['index']} score {b['score']:.3f} (collision {b['collision']}, min TTC {b['min_ttc_s']} s)")
    print(f"found scenes: {r.found}\nsummary: {r.summary}\nresults: {r.results}")
    return 0


def register(sub) -> None:
    """Add ``stress`` (generate, search) to the top-level subcommands."""
    from sncosim.config import ADVERSARY_KINDS
    from sncosim.runner.executors import executor_names
    from sncosim.stress.generate import DEFAULT_DURATION_S
    from sncosim.stress.search import DEFAULT_RANDOM_FRACTION, DEFAULT_WARMUP_RANGE_S
    from sncosim.stress.timing import TIMINGS

    st = sub.add_parser("stress", help="stress scenes at signalized junctions: generate, search")
    ssub = st.add_subparsers(dest="stress_command", required=True)

    g = ssub.add_parser("generate", help="approaches x arrival timings x adversaries x intensities -> a scenario file",
                        description="Enumerate the signalized junctions of NETWORK (a .net.xml, or a scenario .toml "
                        "whose network, demand and warm-up are used), the ego's approaches through each (straight, "
                        "left, right), time the ego's arrival at the stop line against the signal program (early "
                        "green, late green, yellow onset, red) and cross them with adversaries x intensities x "
                        "seeds into one scenario file.")
    g.add_argument("network", help=".net.xml or scenario .toml")
    g.add_argument("--out", required=True, help="scenario file to write (e.g. scenarios/stress/X.toml)")
    g.add_argument("--name", default=None, help="scenario name (default: the file's stem)")
    g.add_argument("--adversaries", type=_csv(str), default=None,
                   help=f"comma-separated kinds (default: none): {', '.join(ADVERSARY_KINDS)}")
    g.add_argument("--intensities", type=_csv(float), default=None, help="comma-separated, in [0, 1] (default 0.5)")
    g.add_argument("--seeds", type=_csv(int), default=None, help="comma-separated (default 1)")
    g.add_argument("--junctions", type=_csv(str), default=None, help="only these junction ids")
    g.add_argument("--timings", type=_csv(str), default=None, help=f"subset of {', '.join(TIMINGS)}")
    g.add_argument("--max-scenes", type=int, default=None, help="at most this many scenes (a fixed random subset)")
    g.add_argument("--routes", action="append", default=None, help="route file for a .net.xml (repeatable; "
                   "default <stem>.rou.xml beside it)")
    g.add_argument("--additional", action="append", default=None, help="additional file for a .net.xml (repeatable)")
    g.add_argument("--warmup", type=positive_seconds, default=None,
                   help="base warm-up in s (default: the scenario's, or 60); each entry adds < one signal cycle")
    g.add_argument("--duration", type=positive_seconds, default=DEFAULT_DURATION_S, help="scene duration in s")
    g.add_argument("--no-record-command", dest="record_command", action="store_false",
                   help="do not write the command line into the file's header")
    g.set_defaults(func=cmd_generate)

    s = ssub.add_parser("search", help="search adversary parameters and timing for failures of a planner",
                        description="Random search, then CMA-ES, over the warm-up (arrival timing), the adversary's "
                        "intensity and trigger time and --param ranges around one scene; each evaluation is a cell "
                        "run by the project's executors. Writes results.parquet, search.csv, summary.json and "
                        "found.toml (a scenario file reproducing the worst scenes) into --out.")
    s.add_argument("--planner", required=True, help="planner name (see `sncosim planners`)")
    s.add_argument("--scenario-base", required=True, help="scenario file holding the base scene")
    s.add_argument("--scene", type=non_negative_int, default=0, help="index of the base scene in it (default 0)")
    s.add_argument("--budget", type=int, required=True, help="cells to run (>= 2)")
    s.add_argument("--out", required=True, help="output folder")
    s.add_argument("--kind", default=None, help="adversary kind to search (default: the base scene's first)")
    s.add_argument("--param", action="append", default=None, metavar="NAME=LO:HI",
                   help="a kind-specific parameter range (repeatable)")
    s.add_argument("--warmup-range", type=positive_seconds, default=DEFAULT_WARMUP_RANGE_S,
                   help=f"s each way the ego's warm-up may move (default {DEFAULT_WARMUP_RANGE_S:g})")
    s.add_argument("--random-fraction", type=float, default=DEFAULT_RANDOM_FRACTION,
                   help=f"share of the budget sampled uniformly first (default {DEFAULT_RANDOM_FRACTION:g})")
    s.add_argument("--seed", type=int, default=1, help="seed of the sampler (not of SUMO)")
    s.add_argument("--duration", type=positive_seconds, default=None, help="override the scene duration (s)")
    s.add_argument("--executor", choices=executor_names(), default="local")
    s.add_argument("--workers", type=int, default=None, help="parallel cells (local executor; default: cores)")
    s.add_argument("--timeout", type=positive_seconds, default=None, help="s per cell")
    s.add_argument("--model", default=None, help="checkpoint for ml planners")
    s.add_argument("--keep", type=int, default=5, help="scenes written to found.toml (default 5)")
    s.set_defaults(func=cmd_search)
