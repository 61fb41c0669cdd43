"""``sncosim record | train | eval-open-loop``: thin argparse front ends over sncosim.ml.

``register(subparsers)`` adds the three subcommands; each sets ``func`` (called with the parsed
namespace, returns an exit code). User errors (missing or bad file, bad checkpoint, bad
scenario) print one line ``sncosim: error: ...`` on stderr and raise ``SystemExit(2)`` here, so the
calling CLI needs no mapping. ``python -m sncosim.ml.cli ...`` runs them standalone.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from sncosim.config import (
    non_negative_float,
    non_negative_int,
    non_negative_seconds,
    positive_float,
    positive_int,
    positive_seconds,
    seed_int,
)

DEFAULT_MODEL_PATH = Path(__file__).resolve().parent.parent.parent / "models" / "ml_planner.pt"


def _user_errors() -> tuple[type[BaseException], ...]:
    from sncosim.ml.checkpoint import CheckpointError
    from sncosim.ml.record import DemoError
    from sncosim.scenario import ConfigError

    return (CheckpointError, DemoError, ConfigError, FileNotFoundError)


def _guard(fn):
    def run(args: argparse.Namespace) -> int:
        try:
            return fn(args)
        except _user_errors() as exc:
            print(f"sncosim: error: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}", file=sys.stderr)
            raise SystemExit(2) from None

    return run


def _threads(n: int) -> None:
    if n:
        import torch

        torch.set_num_threads(n)


def _cmd_record(args: argparse.Namespace) -> int:
    from sncosim.ml.record import record

    for p in args.scenarios:
        if not Path(p).is_file():
            raise FileNotFoundError(f"{p}: scenario file not found")
    summary = record(args.scenarios, args.out, args.hours, record_s=args.scene_s, workers=args.workers,
                     progress=lambda s: print(s, file=sys.stderr))
    print(json.dumps(summary, indent=2))
    return 0


def _samples(args, folder: str = ""):
    """(FeatureConfig, SampleSet) of the demonstrations in ``folder`` (default ``args.data``)."""
    from sncosim.ml.dataset import SampleOptions, build_samples
    from sncosim.ml.features import FeatureConfig
    from sncosim.ml.record import shard_meta, shard_paths

    folder = folder or args.data
    fcfg = FeatureConfig()
    for shard in shard_paths(folder):  # fail fast on a missing folder or a foreign file
        shard_meta(shard)
    print(f"building samples from {folder} ...", file=sys.stderr)
    return fcfg, build_samples(folder, fcfg, SampleOptions(stride_steps=args.stride), workers=args.workers)


def _train_config(args):
    from sncosim.ml.train import TrainConfig

    # flags left unset keep TrainConfig's defaults
    given = {k: v for k, v in (("perturb_stop_longitudinal_m", args.perturb_stop), ("stop_weight", args.stop_weight),
                               ("overshoot_weight", args.overshoot_weight)) if v is not None}
    return TrainConfig(
        epochs=args.epochs, batch_size=args.batch_size, lr=args.lr, seed=args.seed, max_steps=args.max_steps,
        time_budget_s=args.time_budget, device=args.device, patience=args.patience, **given,
    )


def _cmd_train(args: argparse.Namespace) -> int:
    from sncosim.ml.model import ModelConfig
    from sncosim.ml.train import train

    _threads(args.threads)
    fcfg, ss = _samples(args)
    hours = sum(ss.scene_hours)
    meta = {"data": str(args.data), "data_demo_hours": round(hours, 2)}
    if args.extra_samples:
        from sncosim.ml.dataset import concat_samples, load_cache

        extra = []
        for path in args.extra_samples:
            if not Path(path).is_file():
                raise FileNotFoundError(f"{path}: samples file not found (--extra-samples)")
            extra.append(load_cache(Path(path)))
            for name in ("ego", "points"):
                got, want = getattr(extra[-1].features, name).shape[1:], getattr(ss.features, name).shape[1:]
                if got != want:
                    raise ValueError(f"{path}: {name} features {got} do not match the demonstrations' {want} "
                                     "(--extra-samples: other FeatureConfig)")
        ss = concat_samples(ss, *extra)
        meta["extra_samples"] = [f"{p} ({len(e)} samples)" for p, e in zip(args.extra_samples, extra)]
    if args.init:
        meta["init"] = str(args.init)
    metrics = train(ss, args.out, fcfg, ModelConfig(ego_dim=fcfg.ego_dim), _train_config(args), resume=args.resume,
                    meta=meta, progress=not args.no_progress, init=args.init or None)
    print(json.dumps({k: (round(v, 4) if isinstance(v, float) else v) for k, v in metrics.items()}, indent=2))
    return 0


def _cmd_eval(args: argparse.Namespace) -> int:
    from sncosim.ml.checkpoint import load_model
    from sncosim.ml.dataset import split_by_scene
    from sncosim.ml.evaluate import dataset_size_study, eval_checkpoint, markdown_table
    from sncosim.ml.model import ModelConfig

    _threads(args.threads)
    if args.checkpoint:
        load_model(args.checkpoint)  # fail fast on a bad checkpoint
    if args.val_data:
        from sncosim.ml.record import shard_meta, shard_paths

        for shard in shard_paths(args.val_data):  # fail fast, before the (long) sample building
            shard_meta(shard)
    fcfg, ss = _samples(args)
    tcfg = _train_config(args)
    out: dict = {}
    if args.checkpoint:
        _, ck_fcfg, meta = load_model(args.checkpoint)
        if ck_fcfg != fcfg:
            from sncosim.ml.checkpoint import CheckpointError

            raise CheckpointError(f"{args.checkpoint}: feature config differs from this sncosim's FeatureConfig")
        _, val_idx = split_by_scene(ss, tcfg.val_fraction, int(meta.get("seed", args.seed)))
        res = eval_checkpoint(args.checkpoint, ss, val_idx)
        out["checkpoint"] = {"path": str(args.checkpoint), **res}
        print(markdown_table([{"demo_hours": meta.get("data_demo_hours", "?"), "train_samples": meta.get(
            "train_samples", ""), **res}]), file=sys.stderr)
    if args.study:
        hours = list(args.study_hours)
        val = _samples(args, args.val_data)[1] if args.val_data else None
        rows = dataset_size_study(ss, args.study, fcfg, ModelConfig(), tcfg, hours,
                                  log=lambda s: print(s, file=sys.stderr), val=val)
        out["study"] = rows
        print(markdown_table(rows), file=sys.stderr)
    if not out:
        raise FileNotFoundError("eval-open-loop: give --checkpoint CKPT and/or --study DIR")
    print(json.dumps(out, indent=2))
    return 0


def _hours_list(text: str) -> tuple[float, ...]:
    """``--study-hours``: comma-separated positive finite hours."""
    return tuple(positive_float(h.strip()) for h in text.split(","))


def _common_data(p: argparse.ArgumentParser) -> None:
    p.add_argument("data", help="folder of demonstration shards (from 'sncosim record')")
    p.add_argument("--stride", type=positive_int, default=20,
                   help="steps between samples of one demonstrator (default 20)")
    p.add_argument("--workers", type=positive_int, default=2, help="processes building features (default 2)")
    p.add_argument("--threads", type=non_negative_int, default=0, help="torch threads (default: torch's choice)")


def _common_train(p: argparse.ArgumentParser) -> None:
    p.add_argument("--epochs", type=positive_int, default=10)
    p.add_argument("--batch-size", type=positive_int, default=128)
    p.add_argument("--lr", type=positive_float, default=1e-3)
    p.add_argument("--seed", type=seed_int, default=0)
    p.add_argument("--max-steps", type=non_negative_int, default=0, help="stop after this many optimiser steps")
    p.add_argument("--time-budget", type=non_negative_seconds, default=0.0,
                   help="stop after this many seconds of training")
    p.add_argument("--device", default="auto", choices=("auto", "cpu", "cuda"))
    p.add_argument("--patience", type=non_negative_int, default=0,
                   help="stop at a validation plateau: this many epochs without a 1 %% drop of ADE@4s; "
                        "the checkpoint keeps the best epoch (--epochs is then the most; default 0 = off)")
    p.add_argument("--perturb-stop", type=non_negative_float, default=None,
                   help="m: longitudinal perturbation of the samples that come to rest, held at their stop "
                        "(docs/ml.md, 'Leader'; default TrainConfig's 2; 0 = off, as before session 32)")
    p.add_argument("--overshoot-weight", type=non_negative_float, default=None,
                   help="extra L1 weight per metre the plan runs ahead of the demonstration behind a leader "
                        "within 30 m (default 0 = off)")
    p.add_argument("--stop-weight", type=positive_float, default=None,
                   help="loss weight of the samples that come to rest from moving (default TrainConfig's 4; "
                        "1 = unweighted)")


def register(subparsers) -> None:
    """Add ``record``, ``train`` and ``eval-open-loop`` to an argparse subparsers object."""
    p = subparsers.add_parser("record", help="record SUMO-driven demonstrations to Parquet shards")
    p.add_argument("scenarios", nargs="+", help="scenario TOML files")
    p.add_argument("--out", required=True, help="output folder (must hold no shards yet)")
    p.add_argument("--hours", type=positive_float, required=True, help="demonstration hours to record")
    p.add_argument("--scene-s", type=positive_seconds, default=45.0, help="seconds recorded per scene after warm-up")
    p.add_argument("--workers", type=positive_int, default=2, help="parallel SUMO processes (default 2)")
    p.set_defaults(func=_guard(_cmd_record))

    p = subparsers.add_parser("train", help="train the ML planner on recorded demonstrations")
    _common_data(p)
    p.add_argument("--out", required=True, help="checkpoint path (written after every epoch)")
    p.add_argument("--resume", action="store_true", help="continue from --out if it exists")
    p.add_argument("--init", default="", help="warm start from this checkpoint's weights (where shapes agree)")
    p.add_argument("--extra-samples", action="append", default=[], metavar="NPZ",
                   help="labelled closed-loop states to add (python -m sncosim.dagger; repeatable)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    _common_train(p)
    p.set_defaults(func=_guard(_cmd_train))

    p = subparsers.add_parser("eval-open-loop", help="ADE on held-out scenes; optional dataset-size study")
    _common_data(p)
    p.add_argument("--checkpoint", default="", help="checkpoint to evaluate")
    p.add_argument("--study", default="", help="run the dataset-size study, writing its models here")
    p.add_argument("--val-data", default="",
                   help="study: demonstrations recorded on networks not in DATA; the ADE reported is theirs")
    p.add_argument("--study-hours", type=_hours_list, default=_hours_list("2.5,5,10,20"),
                   help="comma-separated demonstration hours")
    _common_train(p)
    p.set_defaults(func=_guard(_cmd_eval))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="sncosim")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    raise SystemExit(main())
