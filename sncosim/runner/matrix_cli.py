"""`sncosim matrix`, `sncosim report`, `sncosim demo` (registered by sncosim.cli).

Only argparse at import time: the modules behind the commands load when a command runs.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from sncosim.config import cli_number, positive_seconds, seed_int

DEMO_SCENARIOS = ("intersection.toml", "grid.toml", "arterial.toml")  # the shipped signalized scenarios
DEMO_PLANNERS = ("ml", "ml+fallback", "idm", "expert")
DEMO_OUT = Path("reports") / "demo"
DEMO_SEEDS = (1, 2)  # 24 scenes x 4 planners: a few minutes on 2 cores; --seeds 1 2 3 4 for all 48 scenes


MAX_WORKERS = 1024  # processes a matrix may start at once (each runs one SUMO)
_positive_int = cli_number(int, 1, True, MAX_WORKERS)
_positive_float = positive_seconds


def _add_run_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--workers", type=_positive_int, default=None,
                   help="cells run at the same time (default: os.cpu_count())")
    p.add_argument("--executor", choices=("local", "sequential", "ray"), default="local",
                   help="local: process pool (default); sequential: this process; ray: Ray tasks (sncosim[ray])")
    p.add_argument("--address", "--ray-address", dest="ray_address", default=None, metavar="auto|HOST:PORT",
                   help="with --executor ray: a running Ray cluster ('auto', or the head's HOST:PORT; "
                        "default: start a local one)")
    p.add_argument("--resume", action="store_true", help="keep the finished cells in --out and run the rest")
    p.add_argument("--timeout", type=_positive_float, default=None, metavar="S",
                   help="per-cell timeout in seconds (a late cell becomes an error row)")
    p.add_argument("--no-report", action="store_true", help="do not write report.html at the end")


def cmd_matrix(args: argparse.Namespace) -> int:
    from sncosim.runner.matrix import run_matrix
    from sncosim.runner.spec import load_matrix

    spec = load_matrix(args.matrix)
    run = run_matrix(spec, args.out, executor=args.executor, workers=args.workers, resume=args.resume,
                     timeout_s=args.timeout, only=args.cell, ray_address=args.ray_address,
                     report=not args.no_report)
    _print_done(run)
    return 0 if run.failed == 0 else 1


def _print_done(run) -> None:
    from sncosim.report.text import fallback_causes_text, stress_text, table_one_text

    print(table_one_text(run.results))
    for extra in (fallback_causes_text(run.out, run.results) if len(run.results) else "", stress_text(run.results)):
        if extra:
            print(extra)
    errors = run.results[run.results["status"] != "ok"] if len(run.results) else run.results
    if len(errors):
        print(f"{len(errors)} of {len(run.results)} cells failed; first: {errors.iloc[0]['scene_id']} "
              f"{errors.iloc[0]['planner']}: {errors.iloc[0]['error']}")
    print(f"results: {run.out / 'results.parquet'}")
    if run.report:
        print(f"report:  {run.report}")


def cmd_report(args: argparse.Namespace) -> int:
    from sncosim.config import ConfigError, one_line
    from sncosim.report.html import existing_pages, select_cells, write_report
    from sncosim.report.text import fallback_causes_text, stress_text, table_one_text
    from sncosim.runner.store import ResultStore

    store = ResultStore(args.dir)
    df = store.results()  # a one-line ConfigError when the folder holds no readable results table
    if args.scene:
        try:
            chosen = select_cells(df, args.scene)
        except KeyError as e:
            print(f"sncosim report: {e.args[0]}", file=sys.stderr)
            return 2
    try:
        with store.lock():
            path = write_report(Path(args.dir), scenes=args.scene, all_pages=args.all_pages)
        text = "" if args.scene else "\n".join(t for t in (table_one_text(df), fallback_causes_text(Path(args.dir), df),
                                                                stress_text(df)) if t)
    except (KeyError, ValueError, TypeError, AttributeError, IndexError) as e:
        if isinstance(e, ConfigError):
            raise
        message = f"{args.dir}: broken results table or files ({type(e).__name__}: {e})"
        raise ConfigError(one_line(message[:400])) from None
    if args.scene:
        pages = existing_pages(Path(args.dir), df)
        for cell in chosen:
            print(f"scene page: {Path(args.dir) / pages[cell]}" if cell in pages else f"no page for {cell} (no trace)")
    else:
        print(text)
    print(f"report: {path}")
    return 0


def demo_spec(seeds: list[int] | None = None):
    """The built-in demo matrix: ml vs ml+fallback, plus idm and the expert, over the shipped
    signalized scenarios (planners not registered in this build are left out)."""
    from sncosim.config import ConfigError
    from sncosim.planners.registry import planner_names
    from sncosim.runner.spec import parse_matrix

    root = Path(__file__).resolve().parents[2] / "scenarios"
    missing = [s for s in DEMO_SCENARIOS if not (root / s).is_file()]
    if missing:
        raise ConfigError(f"demo: shipped scenarios not found in {root} ({', '.join(missing)}); "
                          "run from a source checkout or use `sncosim matrix`")
    known = planner_names()
    raw = {
        "name": "demo",
        "description": "ML planner with and without the fallback layer, IDM and the expert, on the shipped "
                       "signalized scenarios",
        "scenarios": [os.path.relpath(root / s) for s in DEMO_SCENARIOS],
        "planners": [p for p in DEMO_PLANNERS if p in known],
    }
    if seeds:
        raw["seeds"] = list(seeds)
    return parse_matrix(raw, "demo", Path("."))


def cmd_demo(args: argparse.Namespace) -> int:
    from sncosim.runner.matrix import run_matrix

    spec = demo_spec(args.seeds or list(DEMO_SEEDS))
    if args.out is None:  # the default folder: never refuse and never overwrite an earlier demo
        args.out = str(_free_demo_folder(Path(DEMO_OUT), args.resume))
    from sncosim.runner.store import prepare_folder

    prepare_folder(args.out)  # an unusable --out is one line, before anything is printed
    t0 = time.perf_counter()
    print(f"demo: {', '.join(spec.planners)} on {len(spec.scenarios)} signalized scenarios -> {args.out}",
          file=sys.stderr)
    run = run_matrix(spec, args.out, executor=args.executor, workers=args.workers, resume=args.resume,
                     timeout_s=args.timeout, only=args.cell, ray_address=args.ray_address,
                     report=not args.no_report)
    _print_done(run)
    print(f"demo finished in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    return 0 if run.failed == 0 else 1


def _free_demo_folder(base: Path, resume: bool) -> Path:
    """``base`` unless it already holds results (then base-2, base-3, ...); with --resume: base."""
    if resume or not (base / "cells").exists():
        return base
    n = 2
    while (base.with_name(f"{base.name}-{n}") / "cells").exists():
        n += 1
    return base.with_name(f"{base.name}-{n}")


def register(subparsers) -> None:
    m = subparsers.add_parser("matrix", help="run a scenario matrix (scenarios x planners x models x seeds)")
    m.add_argument("matrix", help="matrix TOML file (see docs/results.md)")
    m.add_argument("--out", required=True, help="results folder")
    m.add_argument("--cell", action="append", default=None, metavar="ID",
                   help="only the cell(s) whose id starts with ID (repeatable; ids are in results.parquet)")
    _add_run_options(m)
    m.set_defaults(func=cmd_matrix)

    r = subparsers.add_parser("report", help="(re)write the HTML report of a results folder")
    r.add_argument("dir", help="results folder (with results.parquet)")
    r.add_argument("--scene", action="append", default=None, metavar="ID",
                   help="write the page of this cell (id prefix) or of every cell of this scene (e.g. grid/003); "
                        "repeatable. Default: pages of the cells with an event and of a few sampled scenes")
    r.add_argument("--all-pages", action="store_true", help="write a page for every cell")
    r.set_defaults(func=cmd_report)

    d = subparsers.add_parser("demo", help="the built-in matrix: ml vs ml+fallback (+ idm, expert), signalized")
    d.add_argument("--out", default=None,
                   help=f"results folder (default: {DEMO_OUT}, or {DEMO_OUT}-2, -3, ... when it already holds results)")
    d.add_argument("--cell", action="append", default=None, metavar="ID", help="only the cell(s) with this id prefix")
    d.add_argument("--seeds", type=seed_int, nargs="+", default=None,
                   help=f"seeds of the scenes (default: {' '.join(map(str, DEMO_SEEDS))}; the scenarios have 1 2 3 4)")
    _add_run_options(d)
    d.set_defaults(func=cmd_demo)
