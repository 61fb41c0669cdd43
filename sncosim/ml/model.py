"""The SafetyNet ML planner network (paper, Sec. "ML planner"; VectorNet-style).

    polyline points ─▶ PointNet local subgraph (Linear→LayerNorm→ReLU, max-pool concatenated back)
                    ─▶ polyline embeddings ─▶ Transformer encoder (global graph, key padding masks)
                    ─▶ ego token ⊕ ego state ─▶ 3-layer MLP ─▶ jerk j_1..T, curvature κ_1..T
                    ─▶ kinematic layer (eqs. 2-4, clipped) ─▶ x, y, θ, v, a for T steps

``forward`` returns predictions only (:class:`Prediction`); the loss lives in ``train.py``.
Inputs are the arrays of :mod:`sncosim.ml.features` as torch tensors, in the ego frame.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from typing import NamedTuple

import numpy as np
import torch
from torch import nn

from sncosim.fallback.limits import COMFORT
from sncosim.kinematics import KinematicLimits
from sncosim.ml.features import ATTR_DIM, EGO_DIM, POINT_DIM
from sncosim.ml.kinematic_layer import kinematic_rollout
from sncosim.types import PLAN_DT_S, PLAN_HORIZON_STEPS, VehicleParams

# Fixed input scales (features are SI; the network sees values of order one).
POINT_SCALE = (1 / 20.0, 1 / 20.0, 1.0, 1.0, 1 / 10.0, 1.0)  # x y cos sin v t
ATTR_SCALE_HEAD = (1 / 5.0, 1 / 5.0, 1 / 15.0)  # length width speed-limit; the rest are flags
# v a speed-limit, lateral offset from the route (1 m -> 2: the closed loop must see 0.1 m), heading error,
# leader gap (10 m -> 1), leader speed
EGO_SCALE = (1 / 10.0, 1 / 3.0, 1 / 15.0, 1 / 0.5, 1 / 0.1, 1 / 10.0, 1 / 10.0)


def _default_limits() -> dict:
    """The vehicle's limits and the steering bounds the fallback checks a proposal against (its
    comfort preset, sncosim.fallback.limits: the actuator's dκ/dt, nuPlan's yaw acceleration): a new
    model's plans pass the curvature-rate and steering-jerk checks by construction."""
    limits = KinematicLimits.from_vehicle(VehicleParams())
    return asdict(replace(limits, max_curvature_rate=COMFORT.max_curvature_rate,
                          max_steering_jerk=COMFORT.max_steering_jerk))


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


# --- fast inference (one sample, numpy) -------------------------------------------------------------

FAST_DTYPE = np.float32  # the torch model's dtype (float64 is no closer to it: ~1.4e-6 vs ~1.9e-6)
LAYER_NORM_EPS = 1e-5  # torch nn.LayerNorm / TransformerEncoderLayer default (layer_norm_eps)


def _np(t: torch.Tensor) -> np.ndarray:
    """A read-only float32 copy (the arrays are shared by every planner of the process)."""
    out = np.ascontiguousarray(t.detach().cpu().numpy().astype(FAST_DTYPE))
    out.flags.writeable = False
    return out


def _col(t: torch.Tensor) -> np.ndarray:
    """A bias / norm vector as a (W, 1) column, to broadcast over feature-major (W, R) arrays."""
    return _np(t.reshape(-1, 1))


def _layer_norm_cols(x: np.ndarray, avg: np.ndarray, w_col: np.ndarray, b_col: np.ndarray) -> np.ndarray:
    """LayerNorm (biased variance, eps 1e-5, as torch) of every column of a feature-major (W, R) array;
    ``avg`` is the (1, W) row of 1 / W: the column means are a product (numpy's reductions along a
    short axis cost ~10 us a call), and per-column statistics broadcast along rows (fast)."""
    d = x - avg @ x
    d *= 1.0 / np.sqrt(avg @ (d * d) + np.float32(LAYER_NORM_EPS))
    d *= w_col
    d += b_col
    return d


@dataclass(frozen=True)
class _EncoderLayerWeights:
    """One pre-norm Transformer encoder layer, feature-major: weights (out, in), vectors (out, 1)."""

    ln1_w: np.ndarray
    ln1_b: np.ndarray
    in_w: np.ndarray  # (3D, D): q, k, v projections; q's rows scaled by 1 / sqrt(head dim)
    in_b: np.ndarray
    out_w: np.ndarray
    out_b: np.ndarray
    ln2_w: np.ndarray
    ln2_b: np.ndarray
    ff1_w: np.ndarray
    ff1_b: np.ndarray
    ff2_w: np.ndarray
    ff2_b: np.ndarray

    @staticmethod
    def from_layer(layer: nn.TransformerEncoderLayer) -> _EncoderLayerWeights:
        norms_eps = (layer.norm1.eps, layer.norm2.eps)
        if not layer.norm_first or layer.activation_relu_or_gelu != 1 or norms_eps != (LAYER_NORM_EPS,) * 2:
            raise ValueError("FastControls: the encoder layer is not SafetyNetModel's (pre-norm, ReLU, eps 1e-5)")
        sa = layer.self_attn
        d = sa.embed_dim
        q_scale = torch.ones(3 * d)
        q_scale[:d] = 1.0 / (d // sa.num_heads) ** 0.5
        return _EncoderLayerWeights(
            _col(layer.norm1.weight),
            _col(layer.norm1.bias),
            _np(sa.in_proj_weight * q_scale[:, None]),
            _col(sa.in_proj_bias * q_scale),
            _np(sa.out_proj.weight),
            _col(sa.out_proj.bias),
            _col(layer.norm2.weight),
            _col(layer.norm2.bias),
            _np(layer.linear1.weight),
            _col(layer.linear1.bias),
            _np(layer.linear2.weight),
            _col(layer.linear2.bias),
        )


@dataclass(frozen=True)
class FastControls:
    """The network's ``controls`` for one sample in float32 numpy, from a :class:`SafetyNetModel`'s
    weights (inference only; training keeps the torch model). ~2.5x cheaper than the torch call at
    batch size 1, where torch's per-op dispatch dominates; equal to it within float32 rounding
    (``tests/test_ml_fast.py``).

    Everything runs feature-major ((features, points or tokens) arrays), so that normalisation
    statistics and the max over a polyline's points broadcast / reduce along the fast axes. The
    fixed input scales are folded into the first weights. Exact shortcuts: padded points of a real
    polyline are replaced by copies of its first real point (the subgraph is per point, so a copy
    changes no max); padded polylines are dropped before the global graph (the key padding mask
    gives them zero attention weight, and only the ego token's output is used); the last encoder
    layer computes the query, attention and feed-forward of the ego token only.
    """

    sub_point_w: np.ndarray  # (W, 6), point scale folded in
    sub_point_b: np.ndarray  # (W, 1)
    sub_attr_w: np.ndarray  # (W, 23), attribute scale folded in
    sub_first_ln: tuple[np.ndarray, np.ndarray]
    sub_layers: tuple[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray], ...]  # W_h, W_pool, b, ln
    project_w: np.ndarray
    project_b: np.ndarray
    encoder: tuple[_EncoderLayerWeights, ...]
    num_heads: int
    ego_w: np.ndarray  # (D, ego_dim), ego scale folded in
    ego_b: np.ndarray
    head: tuple[tuple[np.ndarray, np.ndarray], ...]  # (out, in) weights, (out,) bias
    horizon: int
    jerk_scale: float
    kappa_scale: float

    @staticmethod
    def from_model(model: SafetyNetModel) -> FastControls:
        sg = model.subgraph
        sub_eps = {sg.first[0].eps, *(seq[1].eps for seq in sg.layers)}
        if model.global_graph.norm is not None or sub_eps != {LAYER_NORM_EPS}:
            raise ValueError("FastControls: not SafetyNetModel's layout (no final encoder norm, LayerNorm eps 1e-5)")
        w = sg.width
        with torch.no_grad():
            return FastControls(
                sub_point_w=_np(sg.point_in.weight * model.point_scale[None]),
                sub_point_b=_col(sg.point_in.bias),
                sub_attr_w=_np(sg.attr_in.weight * model.attr_scale[None]),
                sub_first_ln=(_col(sg.first[0].weight), _col(sg.first[0].bias)),
                sub_layers=tuple(
                    (
                        _np(seq[0].weight[:, :w]),
                        _np(seq[0].weight[:, w:]),
                        _col(seq[0].bias),
                        _col(seq[1].weight),
                        _col(seq[1].bias),
                    )
                    for seq in sg.layers
                ),
                project_w=_np(model.project.weight),
                project_b=_col(model.project.bias),
                encoder=tuple(_EncoderLayerWeights.from_layer(layer) for layer in model.global_graph.layers),
                num_heads=model.cfg.num_heads,
                ego_w=_np(model.ego_embed[0].weight * model.ego_scale[None]),
                ego_b=_np(model.ego_embed[0].bias),
                head=tuple((_np(m.weight), _np(m.bias)) for m in model.head if isinstance(m, nn.Linear)),
                horizon=model.cfg.horizon,
                jerk_scale=float(model.cfg.jerk_scale),
                kappa_scale=float(model.cfg.kappa_scale),
            )

    def _layer(self, w: _EncoderLayerWeights, x: np.ndarray, ego_only: bool) -> np.ndarray:
        """One encoder layer on (D, L) tokens (all real): x + SA(LN1(x)), then + FF(LN2(.)); only
        column 0 (the ego) when ``ego_only``. Scores are (head, key, query): the softmax reduces
        over the middle axis."""
        d, n_tok = x.shape
        heads = self.num_heads
        hd = d // heads
        avg = np.full((1, d), 1.0 / d, dtype=np.float32)
        y = _layer_norm_cols(x, avg, w.ln1_w, w.ln1_b)
        if ego_only:
            kv = w.in_w[d:] @ y + w.in_b[d:]  # (2D, L)
            q = w.in_w[:d] @ y[:, :1] + w.in_b[:d]  # (D, 1), pre-scaled
            x = x[:, :1]
        else:
            qkv = w.in_w @ y + w.in_b  # (3D, L)
            q, kv = qkv[:d], qkv[d:]
        kh = kv[:d].reshape(heads, hd, n_tok).transpose(0, 2, 1)  # (H, L, hd)
        s = kh @ q.reshape(heads, hd, -1)  # (H, L, Q)
        s = np.exp(s - np.maximum.reduce(s, axis=1, keepdims=True))
        s /= np.add.reduce(s, axis=1, keepdims=True)
        att = (kv[d:].reshape(heads, hd, n_tok) @ s).reshape(d, -1)  # (D, Q)
        x = x + (w.out_w @ att + w.out_b)
        y = _layer_norm_cols(x, avg, w.ln2_w, w.ln2_b)
        return x + (w.ff2_w @ np.maximum(w.ff1_w @ y + w.ff1_b, np.float32(0.0)) + w.ff2_b)

    def __call__(
        self,
        points: np.ndarray,
        point_mask: np.ndarray,
        attrs: np.ndarray,
        poly_mask: np.ndarray,
        ego: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """One sample's features (unbatched, as :func:`extract_features` returns them) -> raw jerk,
        kappa (T,) each, float32."""
        idx = np.flatnonzero(poly_mask)
        m, n = len(idx), points.shape[1]
        pm = point_mask[idx]  # (M, N)
        # every point of the real polylines, point-major (N, M); a padded point reads the
        # polyline's first real point (point 0 where it has none: its output is zeroed below)
        src = np.where(pm, np.arange(n), np.argmax(pm, axis=1)[:, None]) + (idx * n)[:, None]
        pts = points.reshape(-1, points.shape[-1])[src.T.ravel()]  # (N M, 6)
        width = self.sub_point_w.shape[0]
        avg = np.full((1, width), 1.0 / width, dtype=np.float32)
        h = (self.sub_point_w @ pts.T + self.sub_point_b).reshape(width, n, m)
        h += (self.sub_attr_w @ attrs[idx].T)[:, None, :]
        h = _layer_norm_cols(h.reshape(width, n * m), avg, *self.sub_first_ln)
        np.maximum(h, np.float32(0.0), out=h)
        for w_h, w_pool, b, ln_w, ln_b in self.sub_layers:
            pooled = np.maximum.reduce(h.reshape(width, n, m), axis=1)  # (W, M)
            # Linear(cat[h, pooled]) split in its per-point and per-polyline halves
            z = (w_h @ h).reshape(width, n, m)
            z += (w_pool @ pooled + b)[:, None, :]
            h = _layer_norm_cols(z.reshape(width, n * m), avg, ln_w, ln_b)
            np.maximum(h, np.float32(0.0), out=h)
        emb = np.maximum.reduce(h.reshape(width, n, m), axis=1)  # (W, M)
        empty = ~pm.any(axis=1)
        if empty.any():  # a polyline without a real point embeds as 0 (the torch model's rule)
            emb[:, empty] = 0.0
        x = self.project_w @ emb + self.project_b  # (D, M); column 0 is the ego (slot 0 is always real)
        last = len(self.encoder) - 1
        for i, w in enumerate(self.encoder):
            x = self._layer(w, x, ego_only=i == last)
        e = np.maximum(self.ego_w @ ego + self.ego_b, np.float32(0.0))
        z = np.concatenate([x[:, 0], e])
        for j, (w, b) in enumerate(self.head):
            z = w @ z + b
            if j < len(self.head) - 1:
                z = np.maximum(z, np.float32(0.0))
        t = self.horizon
        return z[:t] * np.float32(self.jerk_scale), z[t:] * np.float32(self.kappa_scale)
