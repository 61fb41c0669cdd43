"""The SafetyNet ML planner network (paper, Sec. "ML planner"; VectorNet-style).

    polyline points ─▶ PointNet local subgraph (Linear→LayerNorm→ReLU, max-pool concatenated back)
                    ─▶ polyline embeddings ─▶ Transformer encoder (global graph, key padding masks)
                    ─▶ ego token ⊕ ego state ─▶ 3-layer MLP ─▶ jerk j_1..T, curvature κ_1..T
                    ─▶ kinematic layer (eqs. 2-4, clipped) ─▶ x, y, θ, v, a for T steps

``forward`` returns predictions only (:class:`Prediction`); the loss lives in ``train.py``.
Inputs are the arrays of :mod:`sncosim.ml.features` as torch tensors, in the ego frame.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import NamedTuple

import torch
from torch import nn

from sncosim.kinematics import KinematicLimits
from sncosim.ml.features import ATTR_DIM, EGO_DIM, POINT_DIM
from sncosim.ml.kinematic_layer import kinematic_rollout
from sncosim.planners.base import PLAN_DT_S, PLAN_HORIZON_STEPS
from sncosim.types import VehicleParams

# Fixed input scales (features are SI; the network sees values of order one).
POINT_SCALE = (1 / 20.0, 1 / 20.0, 1.0, 1.0, 1 / 10.0, 1.0)  # x y cos sin v t
ATTR_SCALE_HEAD = (1 / 5.0, 1 / 5.0, 1 / 15.0)  # length width speed-limit; the rest are flags
EGO_SCALE = (1 / 10.0, 1 / 3.0, 1 / 15.0)  # v a speed-limit


def _default_limits() -> dict:
    return asdict(KinematicLimits.from_vehicle(VehicleParams()))


@dataclass(frozen=True)
class ModelConfig:
    """Network sizes and the decoder's kinematic limits. Stored in every checkpoint."""

    subgraph_width: int = 64
    subgraph_layers: int = 3
    d_model: int = 128
    num_heads: int = 4
    global_layers: int = 2
    ff_width: int = 256
    mlp_width: int = 256
    horizon: int = PLAN_HORIZON_STEPS  # T
    dt: float = PLAN_DT_S  # s
    jerk_scale: float = 1.0  # m/s^3 per unit of network output
    kappa_scale: float = 0.02  # 1/m per unit of network output
    limits: dict = field(default_factory=_default_limits)  # KinematicLimits fields

    @property
    def kinematic_limits(self) -> KinematicLimits:
        return KinematicLimits(**self.limits)

    def to_dict(self) -> dict:
        return asdict(self)


class Prediction(NamedTuple):
    """``jerk``, ``kappa`` (B, T) raw controls; ``states`` (B, T + 1, 7) rolled out (row 0 = now)."""

    jerk: torch.Tensor
    kappa: torch.Tensor
    states: torch.Tensor


def _masked_max(h: torch.Tensor, mask: torch.Tensor, dim: int) -> torch.Tensor:
    """Max over ``dim`` of the entries where ``mask``; 0 where nothing is valid."""
    neg = torch.finfo(h.dtype).min
    out = h.masked_fill(~mask.unsqueeze(-1), neg).amax(dim=dim)
    return torch.where(mask.any(dim=dim).unsqueeze(-1), out, torch.zeros_like(out))


class LocalSubgraph(nn.Module):
    """PointNet over the points of each polyline (VectorNet's local subgraph)."""

    def __init__(self, in_dim: int, width: int, layers: int) -> None:
        super().__init__()
        self.layers = nn.ModuleList()
        d = in_dim
        for _ in range(layers):
            self.layers.append(nn.Sequential(nn.Linear(d, width), nn.LayerNorm(width), nn.ReLU()))
            d = 2 * width
        self.width = width

    def forward(self, x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """``x`` (B, P, N, D), ``mask`` (B, P, N) -> (B, P, width)."""
        h = x
        for layer in self.layers:
            h = layer(h)
            pooled = _masked_max(h, mask, dim=2)  # (B, P, W)
            h = torch.cat([h, pooled.unsqueeze(2).expand_as(h)], dim=-1)
        return _masked_max(h[..., : self.width], mask, dim=2)


class SafetyNetModel(nn.Module):
    """Hierarchical graph network with a kinematic decoder."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.limits = cfg.kinematic_limits
        point_scale = torch.ones(POINT_DIM + ATTR_DIM)
        point_scale[:POINT_DIM] = torch.tensor(POINT_SCALE)
        point_scale[POINT_DIM : POINT_DIM + 3] = torch.tensor(ATTR_SCALE_HEAD)
        self.register_buffer("input_scale", point_scale, persistent=False)
        self.register_buffer("ego_scale", torch.tensor(EGO_SCALE), persistent=False)
        self.subgraph = LocalSubgraph(POINT_DIM + ATTR_DIM, cfg.subgraph_width, cfg.subgraph_layers)
        self.project = nn.Linear(cfg.subgraph_width, cfg.d_model)
        layer = nn.TransformerEncoderLayer(
            cfg.d_model,
            cfg.num_heads,
            dim_feedforward=cfg.ff_width,
            dropout=0.0,
            batch_first=True,
            norm_first=True,
        )
        self.global_graph = nn.TransformerEncoder(layer, cfg.global_layers, enable_nested_tensor=False)
        self.ego_embed = nn.Sequential(nn.Linear(EGO_DIM, cfg.d_model), nn.ReLU())
        self.head = nn.Sequential(
            nn.Linear(2 * cfg.d_model, cfg.mlp_width),
            nn.ReLU(),
            nn.Linear(cfg.mlp_width, cfg.mlp_width),
            nn.ReLU(),
            nn.Linear(cfg.mlp_width, 2 * cfg.horizon),
        )
        with torch.no_grad():  # start near "keep the current acceleration, drive straight"
            self.head[-1].weight.mul_(0.01)
            self.head[-1].bias.zero_()

    def controls(
        self,
        points: torch.Tensor,
        point_mask: torch.Tensor,
        attrs: torch.Tensor,
        poly_mask: torch.Tensor,
        ego: torch.Tensor,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Raw (unclipped) jerk and curvature (B, T) each."""
        n = points.shape[2]
        x = torch.cat([points, attrs.unsqueeze(2).expand(-1, -1, n, -1)], dim=-1) * self.input_scale
        poly = self.project(self.subgraph(x, point_mask))  # (B, P, D)
        enc = self.global_graph(poly, src_key_padding_mask=~poly_mask)
        h = torch.cat([enc[:, 0], self.ego_embed(ego * self.ego_scale)], dim=-1)
        out = self.head(h)
        t = self.cfg.horizon
        return out[:, :t] * self.cfg.jerk_scale, out[:, t:] * self.cfg.kappa_scale

    def forward(
        self,
        points: torch.Tensor,
        point_mask: torch.Tensor,
        attrs: torch.Tensor,
        poly_mask: torch.Tensor,
        ego: torch.Tensor,
    ) -> Prediction:
        jerk, kappa = self.controls(points, point_mask, attrs, poly_mask, ego)
        start = torch.zeros(points.shape[0], 7, dtype=points.dtype, device=points.device)
        start[:, 3] = ego[:, 0]
        start[:, 4] = ego[:, 1]
        states = kinematic_rollout(start, jerk, kappa, self.cfg.dt, self.limits)
        return Prediction(jerk, kappa, states)


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
