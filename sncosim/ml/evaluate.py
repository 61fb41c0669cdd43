"""Open-loop evaluation: ADE at 1/2/3/4 s on held-out scenes, and the dataset-size study.

ADE@k s is the mean displacement (m) between the predicted and the demonstrated rear axle over
the steps 0.1 .. k s (all samples of the held-out scenes, no perturbation). The study trains the
same model on growing subsets of the *training* scenes (whole scenes, in a seeded order, so each
subset contains the smaller ones) with the same optimiser budget, and evaluates every run on the
same held-out scenes.
"""

from __future__ import annotations

import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from sncosim.ml.checkpoint import load_model
from sncosim.ml.dataset import SampleSet, concat_samples, split_by_scene
from sncosim.ml.train import TrainConfig, evaluate_ade, to_tensors, train


def eval_checkpoint(ckpt: str | Path, samples: SampleSet, idx: np.ndarray) -> dict[str, float]:
    model, _, _ = load_model(ckpt)
    return evaluate_ade(model, to_tensors(samples, idx, torch.device("cpu")))


def scene_subsets(samples: SampleSet, train_idx: np.ndarray, hours: list[float], seed: int) -> list[np.ndarray]:
    """Nested subsets of the training samples holding about ``hours`` demonstration hours each."""
    train_scenes = sorted(set(samples.scene[train_idx].tolist()))
    rng = np.random.default_rng(seed)
    order = list(rng.permutation(train_scenes))
    cum = np.cumsum([samples.scene_hours[s] for s in order])
    out = []
    for h in hours:
        n = int(np.searchsorted(cum, h - 1e-9) + 1)
        keep = set(order[: max(1, min(n, len(order)))])
        out.append(train_idx[np.isin(samples.scene[train_idx], sorted(keep))])
    return out


def dataset_size_study(
    samples: SampleSet,
    out_dir: str | Path,
    fcfg,
    mcfg,
    tcfg: TrainConfig,
    hours: list[float],
    log=print,
    val: SampleSet | None = None,
) -> list[dict]:
    """Train one model per amount of data and evaluate each on the held-out scenes: with
    ``tcfg.patience`` each to its validation plateau (at most ``tcfg.epochs``), else all with the
    same budget of ``tcfg.max_steps`` optimiser steps. A seeded share of ``samples``' scenes is held
    out for that plateau (and reported without ``val``). ``val``: demonstrations recorded on
    networks not in ``samples``; the ADE reported is then theirs (``stop_ade_4s`` the held-out
    scenes'), so the plateau is not picked on the figures reported."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    train_idx, val_idx = split_by_scene(samples, tcfg.val_fraction, tcfg.seed)
    report_idx = None
    if val is not None:
        n_train = len(samples)
        samples = concat_samples(samples, val)
        report_idx = np.arange(n_train, len(samples))
    rows = []
    for h, idx in zip(hours, scene_subsets(samples, train_idx, hours, tcfg.seed)):
        got_h = sum(samples.scene_hours[s] for s in set(samples.scene[idx].tolist()))
        t0 = time.perf_counter()
        ckpt = out_dir / f"study-{h:g}h.pt"
        spe = max(1, -(-len(idx) // tcfg.batch_size))
        if tcfg.patience:
            run_cfg = tcfg
        else:
            run_cfg = replace(tcfg, epochs=max(1, -(-tcfg.max_steps // spe)), eval_each_epoch=False)
        m = train(samples, ckpt, fcfg, mcfg, run_cfg, train_idx=idx, val_idx=val_idx, meta={"demo_hours": got_h},
                  log=log, progress=False)
        row = {
            "demo_hours": round(got_h, 2),
            "train_samples": int(len(idx)),
            "epochs": int(m.get("epoch", 0)),
            "wall_s": round(time.perf_counter() - t0, 1),
            **{k[4:]: round(v, 3) for k, v in m.items() if k.startswith("val_ade") or k == "val_fde_4s"},
        }
        if report_idx is not None:
            row["stop_ade_4s"] = row.pop("ade_4s", float("nan"))
            reported = eval_checkpoint(ckpt, samples, report_idx)
            row["val_samples"] = int(reported.pop("samples", len(report_idx)))
            row.update({k: round(v, 3) for k, v in reported.items()})
        rows.append(row)
        log(json.dumps(row))
    (out_dir / "study.json").write_text(json.dumps(rows, indent=2) + "\n")
    return rows


def markdown_table(rows: list[dict], key: str = "demo_hours", label: str = "Demonstration hours") -> str:
    head = f"| {label} | train samples | ADE@1s | ADE@2s | ADE@3s | ADE@4s |\n|---|---|---|---|---|---|\n"
    return head + "".join(
        f"| {r[key]} | {r.get('train_samples', '')} | {r['ade_1s']:.2f} | {r['ade_2s']:.2f} | {r['ade_3s']:.2f} "
        f"| {r['ade_4s']:.2f} |\n"
        for r in rows
    )


__all__ = ["dataset_size_study", "eval_checkpoint", "markdown_table", "scene_subsets"]
