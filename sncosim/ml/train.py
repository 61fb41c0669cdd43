"""Imitation training of the ML planner (paper eq. 5) with ChauffeurNet-style perturbations.

    L = sum_t |p_t - p^_t|_1 + alpha * sum_t kappa_t^2 + beta * sum_t j_t^2

``p`` = (x, y, theta) of the rolled-out rear axle, ``p^`` the demonstrator's. The loss lives here,
not in the model. Perturbation (Bansal et al. 2018): with probability ``perturb_prob`` a sample's
current ego pose is displaced laterally / longitudinally and rotated; the displacement fades out
along the ego history (the past stays where it was) and the target stays the demonstrator's
original future, so the model learns to recover. No pre-solver smoothing is needed: the
kinematic decoder keeps the output feasible (as in the paper).

Validation is split by scene (:func:`sncosim.ml.dataset.split_by_scene`). Seeds fix the
initialisation, the shuffling and the perturbations; a resumed run continues the same sequence.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from sncosim.ml.checkpoint import load_into, save_checkpoint
from sncosim.ml.dataset import SampleSet
from sncosim.ml.features import (
    EGO_GAP,
    EGO_HEADING,
    EGO_LATERAL,
    FEATURE_FIELDS,
    LANE_OFFSET_CLIP_M,
    LEADER_MIN_GAP_M,
    LEADER_RANGE_M,
    FeatureConfig,
)
from sncosim.ml.model import ModelConfig, Prediction, SafetyNetModel, count_parameters
from sncosim.types import PLAN_DT_S

ADE_HORIZONS_S = (1.0, 2.0, 3.0, 4.0)
STOP_MOVING_MPS = 0.05  # m/s: slower counts as standing (sample_weights)
RECOVERY_MIN_STEP_M = 0.05  # m per 0.1 s step below which the recovery path's heading is not used


@dataclass(frozen=True)
class TrainConfig:
    epochs: int = 10
    batch_size: int = 128
    lr: float = 1e-3
    weight_decay: float = 1e-4
    alpha_kappa: float = 1.0  # weight of sum kappa^2 (1/m^2)
    beta_jerk: float = 0.01  # weight of sum jerk^2 (m^2/s^6)
    seed: int = 0
    val_fraction: float = 0.25
    perturb_prob: float = 0.6
    perturb_lateral_m: float = 1.5  # uniform in +-
    perturb_longitudinal_m: float = 0.5
    perturb_heading_rad: float = 0.15
    perturb_fade_s: float = 1.0  # history displacement fades to 0 over this many seconds back
    # share of perturbed samples whose whole history moves with the ego (a car that has been driving
    # off the centre line, as a drifting closed loop does) instead of fading into the demonstrator's
    perturb_rigid_prob: float = 0.5
    # recovery target: the displacement fades out over this distance driven (smoothstep), instead of
    # asking for the demonstrator's path 0.1 s later (an infeasible sideways jump for 1.5 m)
    recovery_base_m: float = 10.0  # m
    recovery_time_s: float = 1.5  # s of the current speed added to it
    # stopping samples (the demonstrator ends its horizon at rest, starting below stop_max_v0): a stop
    # is at a world-fixed place (a stopped leader, a stop line), so their longitudinal displacement is
    # uniform in +-perturb_stop_longitudinal_m (never into the leader's box) and an ego displaced
    # ahead stays where it is until the demonstrator's path passes it, one displaced behind drives up
    # to the same stop, instead of creeping the demonstrator's last metre again from wherever it is
    # (docs/ml.md, "Leader"). 0 = off.
    perturb_stop_longitudinal_m: float = 2.0
    stop_end_speed: float = 0.1  # m/s
    stop_max_v0: float = 3.0  # m/s
    # loss weight of the samples that come to rest from moving (sample_weights; 1 = unweighted)
    stop_weight: float = 4.0
    stop_catch_up_s: float = 3.0  # s: a stopping sample displaced behind reaches the demonstrator's stop in this
    # behind a leader (the gap input below overshoot_leader_gap_m) being ahead of the demonstrator
    # along its heading costs 1 + overshoot_weight per metre, being behind it 1: the L1's median of
    # the progress becomes a lower quantile (1 / (2 + overshoot_weight)) where the demonstrations
    # mix "the queue moves on" with "it stays" (docs/ml.md, "Following"). 0 = off.
    overshoot_weight: float = 0.0
    overshoot_leader_gap_m: float = 30.0  # m, bumper gap to the leader in the ego's path
    max_steps: int = 0  # stop after this many optimiser steps (0 = no limit)
    time_budget_s: float = 0.0  # stop after this much wall time (0 = no limit)
    device: str = "auto"  # auto | cpu | cuda
    eval_each_epoch: bool = True  # False: validate only after the last epoch
    # train to a validation plateau: the learning rate is held constant (no cosine), and whenever val
    # ADE@4s has not fallen by plateau_min_drop (relative) for this many epochs in a row it is cut by
    # plateau_lr_factor, at most plateau_lr_drops times; the next plateau stops the run and the
    # checkpoint holds the best epoch (0 = off). Without the cuts, a run stopped at its first plateau
    # was stopped by the noise of a high learning rate, not by the data (s22: 5.3 h of demonstrations
    # stopped after 7 of 30 cosine epochs, worse than 2.5 h after 22). The checkpoint keeps the search's
    # state (best ADE, stale epochs, cuts made): --resume goes on from the best epoch with it and runs
    # the epochs after that again, with the same shuffles, so it ends where the uninterrupted run does
    patience: int = 0
    plateau_min_drop: float = 0.01
    plateau_lr_drops: int = 2
    plateau_lr_factor: float = 0.3


def to_tensors(ss: SampleSet, idx: np.ndarray, device: torch.device) -> dict[str, torch.Tensor]:
    out = {n: torch.from_numpy(np.ascontiguousarray(getattr(ss.features, n)[idx])).to(device) for n in FEATURE_FIELDS}
    out["target"] = torch.from_numpy(np.ascontiguousarray(ss.target[idx])).to(device)
    return out


def loss_fn(pred: Prediction, target: torch.Tensor, cfg: TrainConfig,
            weights: torch.Tensor | None = None,
            following: torch.Tensor | None = None) -> tuple[torch.Tensor, dict[str, float]]:
    """Eq. 5: L1 on (x, y, theta) summed over the horizon + alpha kappa^2 + beta jerk^2 (batch mean;
    the L1 term weighted by ``weights`` (B,) when given: ``sum(w l1) / sum(w)``); with
    ``cfg.overshoot_weight``, the samples ``following`` (B,) a leader pay that much more per metre
    the plan runs ahead of the demonstration along its heading."""
    pose = pred.states[:, 1:, :3]
    per_sample = (pose - target[..., :3]).abs().sum(dim=(1, 2))
    parts = {}
    if cfg.overshoot_weight > 0 and following is not None:
        over = overshoot(pred.states[:, 1:], target).sum(dim=1)
        per_sample = per_sample + cfg.overshoot_weight * torch.where(following, over, torch.zeros_like(over))
        parts["overshoot"] = float((over * following).sum().detach() / following.sum().clamp(min=1))
    l1 = per_sample.mean() if weights is None else (weights * per_sample).sum() / weights.sum().clamp(min=1e-9)
    reg_k = (pred.kappa**2).sum(dim=1).mean()
    reg_j = (pred.jerk**2).sum(dim=1).mean()
    loss = l1 + cfg.alpha_kappa * reg_k + cfg.beta_jerk * reg_j
    parts = {"l1": float(l1.detach()), "kappa2": float(reg_k.detach()), "jerk2": float(reg_j.detach()), **parts}
    return loss, parts


def recovery_keep(target: torch.Tensor, v0: torch.Tensor, cfg: TrainConfig) -> torch.Tensor:
    """(B, T) share of the perturbation still in the recovery target at each step: a smoothstep from 1
    to 0 over the first ``recovery_base_m + recovery_time_s * v0`` metres the demonstrator drives
    (a standing car keeps its displaced pose; a moving one returns to the demonstrated path)."""
    step = torch.hypot(*(torch.diff(target[..., :2], dim=1, prepend=torch.zeros_like(target[:, :1, :2])).unbind(-1)))
    dist = torch.cumsum(step, dim=1)
    length = cfg.recovery_base_m + cfg.recovery_time_s * v0.clamp(min=0.0)
    return _fade_out(dist / length[:, None])


def _fade_out(u: torch.Tensor) -> torch.Tensor:
    """Smoothstep from 1 at u <= 0 to 0 at u >= 1 (zero slope at both ends)."""
    u = u.clamp(0.0, 1.0)
    return 1.0 - u * u * (3.0 - 2.0 * u)


def at_rest_at_end(target: torch.Tensor, cfg: TrainConfig) -> torch.Tensor:
    """(B,) bool: the target moved less than ``stop_end_speed`` x 1 s over the horizon's last second."""
    last = min(max(1, int(round(1.0 / PLAN_DT_S))), target.shape[1] - 1)
    moved = torch.linalg.norm(target[:, -1, :2] - target[:, -1 - last, :2], dim=-1)
    return moved < cfg.stop_end_speed * last * PLAN_DT_S


def overshoot(states: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """(B, T) metres the plan's states (B, T, >= 2) are ahead of the target poses (B, T, >= 3: x, y,
    theta) along the target's heading; 0 where the plan is behind."""
    along = (states[..., 0] - target[..., 0]) * torch.cos(target[..., 2]) + (
        states[..., 1] - target[..., 1]) * torch.sin(target[..., 2])
    return along.clamp(min=0.0)


def following_leader(batch: dict[str, torch.Tensor], cfg: TrainConfig) -> torch.Tensor | None:
    """(B,) bool: a leader in the ego's path within ``overshoot_leader_gap_m`` (the gap input); None
    without overshoot_weight or for inputs without the leader columns."""
    ego = batch["ego"]
    if cfg.overshoot_weight <= 0 or ego.shape[1] <= EGO_GAP:
        return None
    return ego[:, EGO_GAP] < cfg.overshoot_leader_gap_m


def sample_weights(batch: dict[str, torch.Tensor], cfg: TrainConfig) -> torch.Tensor | None:
    """(B,) loss weights: ``stop_weight`` for a sample that comes to rest from moving (current speed
    in (STOP_MOVING_MPS, stop_max_v0), target at rest at the end: whether to creep on or stop, ~1 % of
    the demonstrations), 1 for the rest; None when ``stop_weight`` is 1."""
    if cfg.stop_weight == 1.0:
        return None
    v0 = batch["ego"][:, 0]
    creep = at_rest_at_end(batch["target"], cfg) & (v0 > STOP_MOVING_MPS) & (v0 < cfg.stop_max_v0)
    return torch.where(creep, cfg.stop_weight, 1.0).to(v0.dtype)


def perturb(batch: dict[str, torch.Tensor], cfg: TrainConfig, gen: torch.Generator) -> dict[str, torch.Tensor]:
    """Displace the current ego pose of some samples (ChauffeurNet); see the module docstring."""
    pts = batch["points"]
    b = pts.shape[0]
    dev = pts.device

    def uni(scale: float) -> torch.Tensor:
        return ((torch.rand(b, generator=gen) * 2 - 1) * scale).to(dev)

    on = (torch.rand(b, generator=gen) < cfg.perturb_prob).to(dev).float()
    dx = uni(cfg.perturb_longitudinal_m) * on
    dy = uni(cfg.perturb_lateral_m) * on
    dth = uni(cfg.perturb_heading_rad) * on
    rigid = (torch.rand(b, generator=gen) < cfg.perturb_rigid_prob).to(dev)
    stopping = at_rest_at_end(batch["target"], cfg) & (batch["ego"][:, 0] < cfg.stop_max_v0) & (on > 0)
    if cfg.perturb_stop_longitudinal_m > 0:
        dx_stop = uni(cfg.perturb_stop_longitudinal_m)
        if batch["ego"].shape[-1] > EGO_GAP:  # never into (or past) the leader's box
            dx_stop = torch.minimum(dx_stop, (batch["ego"][:, EGO_GAP] - 0.1).clamp(min=0.0))
        dx = torch.where(stopping, dx_stop, dx)
    else:
        stopping = torch.zeros_like(stopping)
    c, s = torch.cos(dth), torch.sin(dth)
    p = pts.clone()
    x, y, hc, hs = p[..., 0], p[..., 1], p[..., 2], p[..., 3]
    # every element: the world stays, the ego frame moves by (dx, dy) and turns by dth
    cc, ss_ = c[:, None, None], s[:, None, None]
    rx, ry = x - dx[:, None, None], y - dy[:, None, None]
    nx, ny = cc * rx + ss_ * ry, -ss_ * rx + cc * ry
    nhc, nhs = hc * cc + hs * ss_, hs * cc - hc * ss_
    # ego history: its past was displaced less (fading with age), so it converges to the old path
    t = p[:, 0, :, 5]
    w = (1.0 + t / cfg.perturb_fade_s).clamp(0.0, 1.0)  # 1 now, 0 far back
    ex, ey = p[:, 0, :, 0] + w * dx[:, None], p[:, 0, :, 1] + w * dy[:, None]
    eth = torch.atan2(p[:, 0, :, 3], p[:, 0, :, 2]) + w * dth[:, None] - dth[:, None]
    erx, ery = ex - dx[:, None], ey - dy[:, None]
    nx[:, 0] = c[:, None] * erx + s[:, None] * ery
    ny[:, 0] = -s[:, None] * erx + c[:, None] * ery
    nhc[:, 0], nhs[:, 0] = torch.cos(eth), torch.sin(eth)
    # rigid: the whole history moved with the ego, so in the ego frame it is what it was
    r = rigid[:, None]
    nx[:, 0] = torch.where(r, x[:, 0], nx[:, 0])
    ny[:, 0] = torch.where(r, y[:, 0], ny[:, 0])
    nhc[:, 0] = torch.where(r, hc[:, 0], nhc[:, 0])
    nhs[:, 0] = torch.where(r, hs[:, 0], nhs[:, 0])
    p[..., 0], p[..., 1], p[..., 2], p[..., 3] = nx, ny, nhc, nhs  # padding is masked anyway
    tg = batch["target"].clone()
    keep = recovery_keep(tg, batch["ego"][:, 0], cfg)  # (B, T): 1 = still displaced, 0 = back on the path
    tx = tg[..., 0] + keep * dx[:, None]  # old frame: displaced start, converging to the path
    # a stopping sample displaced ahead waits where it is until the demonstrator's path passes it;
    # one displaced behind closes the distance to the demonstrator's stop over stop_catch_up_s
    hold = (stopping & (dx > 0))[:, None]
    tx = torch.where(hold, torch.maximum(tg[..., 0], dx[:, None]), tx)
    t_s = torch.arange(1, tg.shape[1] + 1, device=dev, dtype=tg.dtype) * PLAN_DT_S
    catch_up = (stopping & (dx < 0))[:, None]
    tx = torch.where(catch_up, tg[..., 0] + dx[:, None] * _fade_out(t_s / cfg.stop_catch_up_s)[None], tx)
    ty = tg[..., 1] + keep * dy[:, None]
    th = tg[..., 2] + keep * dth[:, None]
    # heading of the recovery path where it moves; the (displaced) demonstrator heading where it stands
    px = torch.cat([dx[:, None], tx], dim=1)
    py = torch.cat([dy[:, None], ty], dim=1)
    sx, sy = px[:, 1:] - px[:, :-1], py[:, 1:] - py[:, :-1]
    moving = torch.hypot(sx, sy) > RECOVERY_MIN_STEP_M
    rel = torch.atan2(sy, sx) - tg[..., 2]
    th_path = tg[..., 2] + torch.atan2(torch.sin(rel), torch.cos(rel))  # unwrapped like the target
    th = torch.where(moving & (keep < 1.0), th_path, th)
    tx, ty = tx - dx[:, None], ty - dy[:, None]
    tg[..., 0] = c[:, None] * tx + s[:, None] * ty
    tg[..., 1] = -s[:, None] * tx + c[:, None] * ty
    tg[..., 2] = th - dth[:, None]
    ego = batch["ego"]
    if ego.shape[-1] > EGO_HEADING:  # lane-relative inputs: the offset of the displaced pose
        ego = ego.clone()
        lat, herr = ego[:, EGO_LATERAL], ego[:, EGO_HEADING]
        ego[:, EGO_LATERAL] = (lat + torch.sin(herr) * dx + torch.cos(herr) * dy).clamp(
            -LANE_OFFSET_CLIP_M, LANE_OFFSET_CLIP_M)
        ego[:, EGO_HEADING] = torch.atan2(torch.sin(herr + dth), torch.cos(herr + dth))
    if ego.shape[-1] > EGO_GAP:  # leader inputs: the displaced front bumper is dx nearer the leader
        gap = ego[:, EGO_GAP]
        ego[:, EGO_GAP] = torch.where(gap < LEADER_RANGE_M, (gap - dx).clamp(LEADER_MIN_GAP_M, LEADER_RANGE_M), gap)
    return {**batch, "points": p, "target": tg, "ego": ego}


def predict(model: SafetyNetModel, batch: dict[str, torch.Tensor]) -> Prediction:
    return model(*(batch[n] for n in FEATURE_FIELDS))


@torch.no_grad()
def evaluate_ade(model: SafetyNetModel, data: dict[str, torch.Tensor], batch_size: int = 512) -> dict[str, float]:
    """ADE@k s (mean displacement over steps 1..10k), FDE@4 s and the L1 pose loss, over ``data``."""
    model.eval()
    n = len(data["target"])
    errs = []
    for i in range(0, n, batch_size):
        b = {k: v[i : i + batch_size] for k, v in data.items()}
        pred = predict(model, b)
        errs.append(torch.linalg.norm(pred.states[:, 1:, :2] - b["target"][..., :2], dim=-1).cpu())
    e = torch.cat(errs) if errs else torch.zeros(0, model.cfg.horizon)
    dt = model.cfg.dt
    out = {}
    for h in ADE_HORIZONS_S:
        k = min(int(round(h / dt)), e.shape[1])
        out[f"ade_{h:g}s"] = float(e[:, :k].mean()) if len(e) else math.nan
    out["fde_4s"] = float(e[:, -1].mean()) if len(e) else math.nan
    out["samples"] = int(len(e))
    return out


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


def train(
    samples: SampleSet,
    out: str | Path,
    fcfg: FeatureConfig,
    mcfg: ModelConfig | None = None,
    tcfg: TrainConfig | None = None,
    train_idx: np.ndarray | None = None,
    val_idx: np.ndarray | None = None,
    resume: bool = False,
    meta: dict | None = None,
    init: str | Path | None = None,
    log=lambda s: print(s, file=sys.stderr),
    progress: bool = True,
) -> dict:
    """Train and write the checkpoint ``out`` after every epoch; returns the final metrics."""
    from sncosim.ml.dataset import split_by_scene

    mcfg = mcfg or ModelConfig(ego_dim=fcfg.ego_dim)
    tcfg = tcfg or TrainConfig()
    if mcfg.ego_dim != fcfg.ego_dim:
        raise ValueError(f"ModelConfig.ego_dim {mcfg.ego_dim} != FeatureConfig.ego_dim {fcfg.ego_dim}")
    device = resolve_device(tcfg.device)
    if train_idx is None or val_idx is None:
        train_idx, val_idx = split_by_scene(samples, tcfg.val_fraction, tcfg.seed)
    if len(train_idx) == 0:
        raise ValueError("no training samples (every scene went to validation)")
    torch.manual_seed(tcfg.seed)
    np.random.seed(tcfg.seed)
    model = SafetyNetModel(mcfg).to(device)
    if init and not (resume and Path(out).is_file()):
        from sncosim.ml.checkpoint import init_from

        left = init_from(init, model.cpu())
        model.to(device)
        log(f"initialised from {init}" + (f" (left as initialised: {', '.join(left)})" if left else ""))
    opt = torch.optim.AdamW(model.parameters(), lr=tcfg.lr, weight_decay=tcfg.weight_decay)
    start_epoch, step = 0, 0
    # the plateau search's state (patience > 0), kept in the checkpoint so a resumed run goes on with it
    plateau = {"best_ade": math.inf, "best_metrics": None, "stale": 0, "lr_drops": 0, "lr_scale": 1.0}
    out = Path(out)
    if resume and out.is_file():
        blob = load_into(out, model, fcfg)
        ts = blob.get("train_state") or {}
        if ts.get("optimizer"):
            opt.load_state_dict(ts["optimizer"])
        start_epoch, step = int(ts.get("epoch", 0)), int(ts.get("step", 0))
        plateau = ts.get("plateau") or plateau
        log(f"resumed {out} at epoch {start_epoch}, step {step}")
    tr = to_tensors(samples, train_idx, device)
    va = to_tensors(samples, val_idx, device)
    n = len(train_idx)
    steps_per_epoch = max(1, math.ceil(n / tcfg.batch_size))
    total_steps = tcfg.epochs * steps_per_epoch
    if tcfg.max_steps:
        total_steps = min(total_steps, tcfg.max_steps)
    lr_scale = [float(plateau["lr_scale"])]  # to a plateau: constant, cut at each plateau (below)
    if plateau.get("finished") and plateau["best_metrics"]:
        # the best epoch was the one the plateau rule stopped at: nothing after it to replay
        log(f"{out}: already stopped at its validation plateau (best epoch {plateau['best_metrics']['epoch']})")
        return {**plateau["best_metrics"], "epochs_run": plateau["best_metrics"]["epoch"], "train_wall_s": 0.0,
                "mean_samples_per_s": 0.0, "params": count_parameters(model)}

    def lr_factor(k: int) -> float:
        if tcfg.patience > 0:
            return lr_scale[0]
        return 0.5 * (1 + math.cos(math.pi * min(k, total_steps) / max(total_steps, 1)))

    sched = torch.optim.lr_scheduler.LambdaLR(opt, lr_factor)
    for _ in range(step):
        sched.step()
    log(f"training {count_parameters(model):,} parameters on {n} samples ({len(val_idx)} validation) on {device}")
    t_start = time.perf_counter()
    metrics: dict = {}
    seen = 0
    t_train = 0.0
    stop = finished = False
    best_ade, best_metrics = float(plateau["best_ade"]), plateau["best_metrics"]
    stale, lr_drops = int(plateau["stale"]), int(plateau["lr_drops"])
    for epoch in range(start_epoch, tcfg.epochs):
        model.train()
        gen = torch.Generator().manual_seed(tcfg.seed * 100_003 + epoch)
        order = torch.randperm(n, generator=gen)
        bar = _bar(steps_per_epoch, f"epoch {epoch + 1}/{tcfg.epochs}", progress)
        t0 = time.perf_counter()
        ep_seen = 0
        run_loss = 0.0
        for i in range(steps_per_epoch):
            idx = order[i * tcfg.batch_size : (i + 1) * tcfg.batch_size].to(device)
            batch = {k: v[idx] for k, v in tr.items()}
            if tcfg.perturb_prob > 0:
                batch = perturb(batch, tcfg, gen)
            pred = predict(model, batch)
            loss, parts = loss_fn(pred, batch["target"], tcfg, sample_weights(batch, tcfg),
                                  following_leader(batch, tcfg))
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 5.0)
            opt.step()
            sched.step()
            step += 1
            ep_seen += len(idx)
            lv = float(loss.detach())
            run_loss = 0.9 * run_loss + 0.1 * lv if i else lv
            bar.update(1, f"loss {run_loss:.2f} l1 {parts['l1']:.2f}")
            if (tcfg.max_steps and step >= tcfg.max_steps) or (
                tcfg.time_budget_s and time.perf_counter() - t_start > tcfg.time_budget_s
            ):
                stop = True
                break
        bar.close()
        dt_ep = time.perf_counter() - t0
        t_train += dt_ep
        seen += ep_seen
        last = stop or epoch + 1 == tcfg.epochs
        want_val = tcfg.eval_each_epoch or tcfg.patience > 0 or last
        val = evaluate_ade(model, va) if len(val_idx) and want_val else {}
        metrics = {
            "epoch": epoch + 1,
            "step": step,
            "train_loss": run_loss,
            "samples_per_s": ep_seen / max(dt_ep, 1e-9),
            **{f"val_{k}": v for k, v in val.items()},
        }
        log(
            f"epoch {epoch + 1}: loss {run_loss:.3f}, {metrics['samples_per_s']:.0f} samples/s, "
            + ", ".join(f"{k} {v:.3f}" for k, v in val.items() if k.startswith("ade"))
        )
        save = True
        if tcfg.patience > 0 and val:
            stale = 0 if val["ade_4s"] < best_ade * (1.0 - tcfg.plateau_min_drop) else stale + 1
            save = val["ade_4s"] < best_ade  # the checkpoint keeps the best epoch
            if save:
                best_ade, best_metrics = val["ade_4s"], dict(metrics)
            if stale >= tcfg.patience and lr_drops < tcfg.plateau_lr_drops:
                lr_drops, stale = lr_drops + 1, 0
                lr_scale[0] *= tcfg.plateau_lr_factor
                for group in opt.param_groups:  # from the next optimiser step on (lr_factor agrees)
                    group["lr"] = tcfg.lr * lr_scale[0]
                log(f"validation plateau {lr_drops}: learning rate x{tcfg.plateau_lr_factor:g} "
                    f"-> {tcfg.lr * lr_scale[0]:.2e}")
            elif stale >= tcfg.patience:
                log(f"validation plateau: ADE@4s fell by less than {100 * tcfg.plateau_min_drop:g} % for "
                    f"{tcfg.patience} epochs after {lr_drops} learning-rate cuts; best epoch "
                    f"{best_metrics['epoch']} (ADE@4s {best_ade:.3f})")
                stop = finished = True
        train_state = {
            "optimizer": opt.state_dict(),
            "epoch": epoch + 1,
            "step": step,
            "train_config": asdict(tcfg),
            "plateau": {"best_ade": best_ade, "best_metrics": best_metrics, "stale": stale, "lr_drops": lr_drops,
                        "lr_scale": lr_scale[0], "finished": finished},
        }
        if save:
            save_checkpoint(
                out,
                model,
                fcfg,
                train_state=train_state,
                meta={
                    **(meta or {}),
                    "train_samples": int(n),
                    "val_samples": int(len(val_idx)),
                    "seed": tcfg.seed,
                    "train_wall_s": round(t_train, 1),
                    "samples_per_s": round(seen / max(t_train, 1e-9), 1),
                    **{k: (round(v, 4) if isinstance(v, float) else v) for k, v in metrics.items()},
                },
            )
        if stop:
            break
    if best_metrics is not None:
        metrics = {**best_metrics, "epochs_run": metrics["epoch"]}
    metrics["train_wall_s"] = t_train
    metrics["mean_samples_per_s"] = seen / max(t_train, 1e-9)
    metrics["params"] = count_parameters(model)
    return metrics


class _bar:
    """tqdm when available and wanted, else nothing."""

    def __init__(self, total: int, desc: str, enabled: bool) -> None:
        self.t = None
        if enabled:
            try:
                from tqdm import tqdm

                self.t = tqdm(total=total, desc=desc, file=sys.stderr, leave=False, mininterval=1.0)
            except ImportError:  # pragma: no cover
                self.t = None

    def update(self, n: int, postfix: str) -> None:
        if self.t is not None:
            self.t.update(n)
            self.t.set_postfix_str(postfix, refresh=False)

    def close(self) -> None:
        if self.t is not None:
            self.t.close()
