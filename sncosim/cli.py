"""`sncosim` command line: thin over the modules.

One error boundary (``main``): anything the user can fix — a bad file or name, and any OS, Arrow,
XML, GEOS or torch error from user data — is one line on stderr, ``sncosim: error: ...`` naming
the file, and exit code 2 (argparse's own errors too). A traceback means a bug in sncosim;
``--debug`` shows one for user errors as well.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from sncosim.config import non_negative_int, positive_seconds

EXIT_USER_ERROR = 2
EXIT_INTERRUPTED = 130
DEFAULT_RUN_TIMEOUT_S = 1800.0  # s of wall clock per scene of `sncosim run` (a 25 s scene takes 5-40 s)


class UserError(Exception):
    """Anything the user can fix (bad file, unknown name); printed as one line, exit code 2."""


class OneLineParser(argparse.ArgumentParser):
    """argparse whose errors are one line (``sncosim run: error: ...``) and exit code 2."""

    def error(self, message: str):
        from sncosim.config import one_line

        self.exit(EXIT_USER_ERROR, one_line(f"{self.prog}: error: {message} (see {self.prog} --help)") + "\n")


def _user_error_types() -> tuple[type[BaseException], ...]:
    """Exceptions that mean bad user input or an unusable environment, never a bug."""
    import xml.sax
    from xml.etree.ElementTree import ParseError

    from sncosim.config import ConfigError
    from sncosim.networks import UnknownNetworkError
    from sncosim.planners.registry import UnknownPlannerError
    from sncosim.roadmap import RouteError
    from sncosim.sumo.network import NetworkError

    types: list[type[BaseException]] = [UserError, ConfigError, UnknownPlannerError, RouteError, NetworkError,
                                        UnknownNetworkError, OSError, xml.sax.SAXException, ParseError,
                                        UnicodeError, RecursionError]
    for module, name in (("sncosim.ml.checkpoint", "CheckpointError"), ("pyarrow", "ArrowException"),
                         ("shapely.errors", "GEOSException")):
        try:
            types.append(getattr(__import__(module, fromlist=[name]), name))
        except (ImportError, AttributeError):
            pass
    return tuple(types)


def error_line(e: BaseException) -> str:
    """The one line printed for a user error: an OSError names its file, others their message."""
    from sncosim.config import one_line

    if isinstance(e, OSError) and getattr(e, "filename", None) is not None and e.strerror:
        text = f"{e.filename}: {e.strerror}" + (f" -> {e.filename2}" if getattr(e, "filename2", None) else "")
    elif isinstance(e, RecursionError):
        text = "input nested too deeply"
    else:
        lines = str(e).strip().splitlines()
        text = lines[0] if lines else type(e).__name__
        if not isinstance(e, (UserError, ValueError, LookupError, OSError)) or type(e).__module__.startswith(
                ("pyarrow", "xml")):
            text = f"{type(e).__name__}: {text}"
    return one_line(text)[:2000]


# ------------------------------------------------------------------ run


def cmd_run(args: argparse.Namespace) -> int:
    from sncosim.planners.registry import make_planner
    from sncosim.runner.store import ResultStore, prepare_folder
    from sncosim.scenario import load_scenes

    make_planner(args.planner, args.model)  # fail fast on an unknown planner or a bad model
    scenes = []
    for path in args.scenario:
        scenes += load_scenes(path)
    if args.scene is not None:
        missing = sorted(set(args.scene) - {s.index for s in scenes})
        if missing:
            raise UserError(f"--scene {missing[0]}: no such scene (the scenarios have indices "
                            f"{', '.join(str(s.index) for s in scenes[:20])})")
        scenes = [s for s in scenes if s.index in args.scene]
    out = prepare_folder(args.out)  # nothing is written before the inputs are valid
    with ResultStore(out).lock():
        return _run_scenes(args, scenes, out)


def _run_scenes(args: argparse.Namespace, scenes: list, out: Path) -> int:
    from sncosim.files import atomic_write_parquet
    from sncosim.metrics.distance import METERS_PER_MILE
    from sncosim.metrics.registry import EVENT_NAMES
    from sncosim.runner.executors import make_executor
    from sncosim.runner.store import CELL_COLUMNS, results_frame
    from sncosim.runner.task import Task

    model = args.model or ""
    tasks = [Task(cell_id="", scene=scene, planner=args.planner, model=model, model_path=model,
                  out_dir=str(out.resolve())) for scene in scenes]
    rows = []
    t0 = time.perf_counter()

    def on_result(task: Task, row: dict) -> None:
        row = {k: v for k, v in row.items() if k not in CELL_COLUMNS}  # a run is no matrix: no cell bookkeeping
        rows.append(row)
        status = "ok" if row["status"] == "ok" else f"ERROR {row['error']}"
        events = " ".join(e for e in EVENT_NAMES if row.get(e) is True)
        print(f"[{len(rows)}/{len(tasks)}] {task.scene.scene_id} {args.planner}: {status} "
              f"{row.get('miles', 0) * METERS_PER_MILE:.0f} m {events or 'no events'} "
              f"({time.perf_counter() - t0:.0f} s)", file=sys.stderr, flush=True)
        atomic_write_parquet(results_frame(rows), out / "results.parquet")  # what finished so far, at every scene

    make_executor("sequential", timeout_s=args.timeout or None).run(tasks, on_result)
    print_summary(results_frame(rows))
    print(f"results: {out / 'results.parquet'}")
    return 0 if all(r["status"] == "ok" for r in rows) else 1


def print_summary(df) -> None:
    """Event counts and rates per 1,000 miles by planner."""
    from sncosim.metrics.rates import event_rates
    from sncosim.metrics.registry import EVENT_NAMES

    ok = df[df["status"] == "ok"]
    if ok.empty:
        print("no successful scenes")
        return
    rates = event_rates(ok, by=("planner",))
    header = f"{'planner':<18}{'scenes':>7}{'miles':>8}" + "".join(f"{e:>20}" for e in EVENT_NAMES)
    print(header)
    for planner, g in ok.groupby("planner"):
        cells = []
        for e in EVENT_NAMES:
            r = rates[(rates["planner"] == planner) & (rates["event"] == e)].iloc[0]
            cells.append(f"{int(r['count']):>4} ({r['rate']:>9.1f}/1k)")
        print(f"{planner:<18}{len(g):>7}{g['miles'].sum():>8.2f}" + "".join(f"{c:>20}" for c in cells))


# ------------------------------------------------------------------ networks


def cmd_networks_build(args: argparse.Namespace) -> int:
    from sncosim.networks import build_all

    t0 = time.perf_counter()
    paths = build_all(Path(args.out) if args.out else None, args.names or None)
    for p in paths:
        print(p)
    print(f"built {len(paths)} networks in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    return 0


def cmd_planners(args: argparse.Namespace) -> int:
    from sncosim.planners.registry import planner_names

    print("\n".join(planner_names()))
    return 0


# ------------------------------------------------------------------ main


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="sncosim", description="SafetyNet closed-loop co-simulation with SUMO")
    p.add_argument("--debug", action="store_true", help="show a traceback for user errors too")
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("run", help="run scenes closed-loop with one planner")
    r.add_argument("scenario", nargs="+", help="scenario TOML file(s)")
    r.add_argument("--planner", required=True, help="planner name (see `sncosim planners`)")
    r.add_argument("--model", default=None, help="checkpoint for the ml planner (default: the shipped one)")
    r.add_argument("--scene", type=non_negative_int, action="append", help="only this scene index (repeatable)")
    r.add_argument("--out", required=True, help="output folder")
    r.add_argument("--timeout", type=positive_seconds, default=DEFAULT_RUN_TIMEOUT_S, metavar="S",
                   help=f"wall-clock limit per scene in seconds (default {DEFAULT_RUN_TIMEOUT_S:g}; a late scene "
                        "becomes an error row)")
    r.set_defaults(func=cmd_run)

    n = sub.add_parser("networks", help="SUMO networks shipped with sncosim")
    nsub = n.add_subparsers(dest="networks_command", required=True)
    nb = nsub.add_parser("build", help="rebuild the networks from their sources")
    nb.add_argument("names", nargs="*", help="only these networks")
    nb.add_argument("--out", default=None, help="output folder (default: networks/ in place)")
    nb.set_defaults(func=cmd_networks_build)
    from sncosim.networks import register_generate
    from sncosim.osm import register_import_osm

    register_generate(nsub)
    register_import_osm(nsub)

    pl = sub.add_parser("planners", help="list planner names")
    pl.set_defaults(func=cmd_planners)

    for register in _registrars():
        register(sub)
    return p


def _registrars():
    """Subcommands that live beside their modules (ml: record/train/eval-open-loop; matrix/report/demo;
    stress: generate/search)."""
    from sncosim.ml.cli import register as ml_register
    from sncosim.runner.matrix_cli import register as matrix_register
    from sncosim.stress.cli import register as stress_register

    return [ml_register, matrix_register, stress_register]


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("sncosim: interrupted; finished results are kept", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as e:
        if not isinstance(e, _user_error_types()):
            raise  # a bug in sncosim: the traceback is what to report
        if getattr(args, "debug", False):
            import traceback

            traceback.print_exc()
        print(f"sncosim: error: {error_line(e)}", file=sys.stderr)
        return EXIT_USER_ERROR


if __name__ == "__main__":
    sys.exit(main())
