"""The kinematic decoder layer of the ML planner, in torch (the paper's eqs. 2-4).

A batched, differentiable mirror of :func:`sncosim.kinematics.rollout`: the same explicit Euler
step, the same clipping (curvature, jerk, acceleration, no reversing, speed cap, and the curvature
rate where the limits give one: the clipped change passes its gradient, a saturated one does not) and the same
bookkeeping of the *effective* controls in the kappa / jerk columns. ``tests/test_ml_kinematic_layer.py``
keeps the two equal to float precision.
"""

from __future__ import annotations

import torch

from sncosim.kinematics import KinematicLimits


def limits_tensor(limits: KinematicLimits) -> tuple[float, float, float, float, float]:
    """The clip set as plain floats (jerk, accel, decel, curvature, speed) for torch code."""
    return (
        float(limits.max_jerk),
        float(limits.max_accel),
        float(limits.max_decel),
        float(limits.max_curvature),
        float(limits.max_speed),
    )


def kinematic_rollout(
    start: torch.Tensor,
    jerk: torch.Tensor,
    kappa: torch.Tensor,
    dt: float,
    limits: KinematicLimits,
) -> torch.Tensor:
    """Roll the jerk/curvature unicycle forward, batched.

    ``start`` (B, 7) states in STATE_COLUMNS order (x, y, theta, v, a, kappa, jerk);
    ``jerk`` and ``kappa`` (B, T) controls applied during each step.
    Returns (B, T + 1, 7); row 0 is the start (its kappa clipped), like the numpy rollout.
    """
    max_j, max_a, max_d, max_k, max_v = limits_tensor(limits)
    n = jerk.shape[1]
    x, y, th, v, a = (start[:, i] for i in range(5))
    k_raw = kappa.clamp(-max_k, max_k)
    j_all = jerk.clamp(-max_j, max_j)
    rate_clip = limits.clips_curvature_rate
    rows_pose = [torch.stack([x, y, th, v, a], dim=-1)]
    j_eff_list = []
    k_list = []
    zero = torch.zeros_like(v)
    k_prev = v_prev = None
    for t in range(n):
        k = k_raw[:, t]
        if rate_clip and t > 0:  # sncosim.kinematics.rate_limited_curvature, step by step
            # (the bound is a constant to the gradient: at rest max_steering_jerk / v would be inf)
            v_mid = (0.5 * (v_prev + v)).detach().clamp(min=1e-9)
            bound = torch.clamp(limits.max_steering_jerk / v_mid, max=limits.max_curvature_rate) * dt
            k = torch.minimum(torch.maximum(k, k_prev - bound), k_prev + bound)
        k_list.append(k)
        k_prev, v_prev = k, v
        j = j_all[:, t]
        x_n = x + v * torch.cos(th) * dt
        y_n = y + v * torch.sin(th) * dt
        th_n = th + k * v * dt
        v_n = v + a * dt
        a_n = (a + j * dt).clamp(-max_d, max_a)
        stopped = v_n <= 0.0
        capped = v_n >= max_v
        v_n2 = torch.where(stopped, zero, torch.where(capped, torch.full_like(v_n, max_v), v_n))
        a_n2 = torch.where(stopped, a_n.clamp(min=0.0), torch.where(capped, a_n.clamp(max=0.0), a_n))
        j_eff_list.append((a_n2 - a) / dt)
        x, y, th, v, a = x_n, y_n, th_n, v_n2, a_n2
        rows_pose.append(torch.stack([x, y, th, v, a], dim=-1))
    pose = torch.stack(rows_pose, dim=1)  # (B, T+1, 5)
    if n:
        k_all = torch.stack(k_list, dim=1)
        j_eff = torch.stack(j_eff_list, dim=1)
        k_col = torch.cat([k_all, k_all[:, -1:]], dim=1)
        j_col = torch.cat([j_eff, j_eff[:, -1:]], dim=1)
    else:
        k_col = start[:, 5:6].clamp(-max_k, max_k)
        j_col = start[:, 6:7]
    return torch.cat([pose, k_col.unsqueeze(-1), j_col.unsqueeze(-1)], dim=-1)
