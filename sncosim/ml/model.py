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
from sncosim.types import PLAN_DT_S, PLAN_HORIZON_STEPS, VehicleParams

# Fixed input scales (features are SI; the network sees values of order one).
POINT_SCALE = (1 / 20.0, 1 / 20.0, 1.0, 1.0, 1 / 10.0, 1.0)  # x y cos sin v t
ATTR_SCALE_HEAD = (1 / 5.0, 1 / 5.0, 1 / 15.0)  # length width speed-limit; the rest are flags
# v a speed-limit, lateral offset from the route (1 m -> 2: the closed loop must see 0.1 m), heading error
EGO_SCALE = (1 / 10.0, 1 / 3.0, 1 / 15.0, 1 / 0.5, 1 / 0.1)


def _default_limits() -> dict:
    return asdict(KinematicLimits.from_vehicle(VehicleParams()))


@dataclass(frozen=True)
class ModelConfig:
    """Network sizes and the decoder's kinematic limits. Stored in every checkpoint."""

    subgraph_width: int = 32
    subgraph_layers: int = 3
    d_model: int = 96
    num_heads: int = 4
    global_layers: int = 2
    ff_width: int = 192
    mlp_width: int = 256
    horizon: int = PLAN_HORIZON_STEPS  # T
    dt: float = PLAN_DT_S  # s
    jerk_scale: float = 1.0  # m/s^3 per unit of network output
    kappa_scale: float = 0.02  # 1/m per unit of network output
    limits: dict = field(default_factory=_default_limits)  # KinematicLimits fields
    ego_dim: int = EGO_DIM  # = FeatureConfig.ego_dim (3 in checkpoints without lane-relative inputs)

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
    """PointNet over the points of each polyline (VectorNet's local subgraph).

    The first layer's Linear over ``[point features, polyline attributes]`` is split into a
    per-point and a per-polyline part (the same linear map), so the attributes are never copied
    to every point.
    """

    def __init__(self, point_dim: int, attr_dim: int, width: int, layers: int) -> None:
        super().__init__()
        self.point_in = nn.Linear(point_dim, width)
        self.attr_in = nn.Linear(attr_dim, width, bias=False)
        self.first = nn.Sequential(nn.LayerNorm(width), nn.ReLU())
        self.layers = nn.ModuleList(
            nn.Sequential(nn.Linear(2 * width, width), nn.LayerNorm(width), nn.ReLU()) for _ in range(layers - 1)
        )
        self.width = width

    def forward(self, points: torch.Tensor, attrs: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """``points`` (M, N, Dp), ``attrs`` (M, Da) of M polylines, ``mask`` (M, N) -> (M, width)."""
        h = self.first(self.point_in(points) + self.attr_in(attrs).unsqueeze(1))
        for layer in self.layers:
            pooled = _masked_max(h, mask, dim=1)  # (M, W)
            h = layer(torch.cat([h, pooled.unsqueeze(1).expand_as(h)], dim=-1))
        return _masked_max(h, mask, dim=1)


class SafetyNetModel(nn.Module):
    """Hierarchical graph network with a kinematic decoder."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.limits = cfg.kinematic_limits
        attr_scale = torch.ones(ATTR_DIM)
        attr_scale[:3] = torch.tensor(ATTR_SCALE_HEAD)
        self.register_buffer("point_scale", torch.tensor(POINT_SCALE), persistent=False)
        self.register_buffer("attr_scale", attr_scale, persistent=False)
        self.register_buffer("ego_scale", torch.tensor(EGO_SCALE[: cfg.ego_dim]), persistent=False)
        self.subgraph = LocalSubgraph(POINT_DIM, ATTR_DIM, cfg.subgraph_width, cfg.subgraph_layers)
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
        self.ego_embed = nn.Sequential(nn.Linear(cfg.ego_dim, cfg.d_model), nn.ReLU())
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
        b, p, n, _ = points.shape
        # run the subgraph on the real polylines only (padding is a third of the slots)
        idx = poly_mask.reshape(-1).nonzero().squeeze(1)
        emb = self.subgraph(
            points.reshape(b * p, n, -1)[idx] * self.point_scale,
            attrs.reshape(b * p, -1)[idx] * self.attr_scale,
            point_mask.reshape(b * p, n)[idx],
        )
        flat = torch.zeros(b * p, emb.shape[-1], dtype=emb.dtype, device=emb.device).index_copy(0, idx, emb)
        poly = self.project(flat.reshape(b, p, -1))  # (B, P, D)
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
