"""The network: shapes, masks, gradients, and that a tiny model overfits a tiny dataset."""

import numpy as np
import pytest
import torch

from sncosim.ml.features import FEATURE_FIELDS, Features, extract_features
from sncosim.ml.model import SafetyNetModel, count_parameters
from sncosim.ml.train import TrainConfig, loss_fn, perturb
from tests.test_ml_helpers import TINY_FEATURES, TINY_MODEL, make_obs

torch.set_num_threads(1)


def _batch(n=4, seed=0):
    rng = np.random.default_rng(seed)
    feats = [extract_features(make_obs(v=float(rng.uniform(2, 12)), agent_ahead=float(rng.uniform(8, 40)),
                                       signal="rG"[i % 2]), TINY_FEATURES) for i in range(n)]
    f = Features.stack(feats)
    return {k: torch.from_numpy(getattr(f, k)) for k in FEATURE_FIELDS}


def test_forward_shapes_and_start_state():
    torch.manual_seed(0)
    m = SafetyNetModel(TINY_MODEL)
    b = _batch()
    pred = m(*(b[k] for k in FEATURE_FIELDS))
    T = TINY_MODEL.horizon
    assert pred.jerk.shape == (4, T) and pred.kappa.shape == (4, T) and pred.states.shape == (4, T + 1, 7)
    np.testing.assert_allclose(pred.states[:, 0, :3].detach(), 0.0)
    np.testing.assert_allclose(pred.states[:, 0, 3].detach(), b["ego"][:, 0])


def test_padding_does_not_change_the_output():
    torch.manual_seed(0)
    m = SafetyNetModel(TINY_MODEL).eval()
    b = _batch()
    out = m(*(b[k] for k in FEATURE_FIELDS)).states
    noisy = dict(b)
    pts = b["points"].clone()
    pts[~b["point_mask"]] = 123.0
    noisy["points"] = pts
    attrs = b["attrs"].clone()
    attrs[~b["poly_mask"]] = -7.0
    noisy["attrs"] = attrs
    out2 = m(*(noisy[k] for k in FEATURE_FIELDS)).states
    torch.testing.assert_close(out, out2)


def test_gradients_reach_every_parameter():
    torch.manual_seed(0)
    m = SafetyNetModel(TINY_MODEL)
    b = _batch()
    pred = m(*(b[k] for k in FEATURE_FIELDS))
    target = torch.randn(4, TINY_MODEL.horizon, 4)
    loss, _ = loss_fn(pred, target, TrainConfig())
    loss.backward()
    for name, p in m.named_parameters():
        assert p.grad is not None, name
        assert torch.isfinite(p.grad).all(), name
        assert p.grad.abs().sum() > 0, name


def test_default_model_is_small():
    from sncosim.ml.model import ModelConfig

    n = count_parameters(SafetyNetModel(ModelConfig()))
    assert 100_000 < n < 1_000_000  # a few hundred k: a checkpoint of a few MB


def test_tiny_model_overfits_tiny_dataset():
    torch.manual_seed(0)
    b = _batch(n=8, seed=1)
    # targets: constant-speed arcs whose curvature depends on the sample (signal / speed)
    v = b["ego"][:, 0]
    kap = torch.linspace(-0.02, 0.02, 8)
    t = torch.arange(1, TINY_MODEL.horizon + 1) * TINY_MODEL.dt
    th = kap[:, None] * v[:, None] * t
    x = torch.where(kap[:, None].abs() > 0, torch.sin(th) / kap[:, None], v[:, None] * t)
    y = torch.where(kap[:, None].abs() > 0, (1 - torch.cos(th)) / kap[:, None], 0 * t)
    target = torch.stack([x, y, th, v[:, None].expand_as(x)], dim=-1)
    m = SafetyNetModel(TINY_MODEL)
    opt = torch.optim.Adam(m.parameters(), lr=1e-3)
    cfg = TrainConfig(alpha_kappa=0.0, beta_jerk=0.0)
    first = None
    for _ in range(300):
        pred = m(*(b[k] for k in FEATURE_FIELDS))
        loss, parts = loss_fn(pred, target, cfg)
        first = first or parts["l1"]
        opt.zero_grad()
        loss.backward()
        opt.step()
    err = torch.linalg.norm(pred.states[:, 1:, :2] - target[..., :2], dim=-1).mean()
    assert parts["l1"] < 0.1 * first
    assert err < 0.3


def test_perturbation_keeps_ego_at_origin_and_moves_world_consistently():
    b = _batch(n=4)
    b["target"] = torch.zeros(4, TINY_MODEL.horizon, 4)
    b["target"][..., 0] = torch.arange(1, TINY_MODEL.horizon + 1) * 1.0
    out = perturb(b, TrainConfig(perturb_prob=1.0), torch.Generator().manual_seed(0))
    np.testing.assert_allclose(out["points"][:, 0, -1, :4], torch.tensor([[0, 0, 1, 0]] * 4).float(), atol=1e-5)
    # the first agent's current point and the end of the target (past the recovery distance, where
    # the recovery target is back on the demonstrated path) moved by the same rigid transform
    a = TINY_FEATURES.slots()["agents"].start
    before = b["points"][:, a, -1, :2] - b["target"][:, -1, :2]
    after = out["points"][:, a, -1, :2] - out["target"][:, -1, :2]
    torch.testing.assert_close(before.norm(dim=-1), after.norm(dim=-1), rtol=1e-4, atol=1e-4)
    assert not torch.allclose(out["target"], b["target"])
    # the recovery target starts where the displaced ego is: its first point is one 1 m step ahead
    torch.testing.assert_close(out["target"][:, 0, :2].norm(dim=-1), torch.ones(4), rtol=0.05, atol=0.05)


def test_a_stopping_sample_displaced_ahead_waits_and_never_enters_the_leader():
    """Stopping samples (the demonstrator comes to rest) are displaced by up to
    perturb_stop_longitudinal_m; one displaced ahead holds where it is until the demonstrated path
    passes it, so the model learns that a stop is at a place, not a last metre to creep."""
    from sncosim.ml.features import EGO_GAP

    n, T = 256, TINY_MODEL.horizon
    b = _batch(n=n)
    b["ego"][:, 0] = 0.5
    b["ego"][:, EGO_GAP] = 1.5
    creep = torch.linspace(0.05, 0.9, T).clamp(max=0.6)
    b["target"] = torch.zeros(n, T, 4)
    b["target"][..., 0] = creep  # creeps 0.6 m to its stop
    cfg = TrainConfig(perturb_prob=1.0, perturb_lateral_m=0.0, perturb_heading_rad=0.0, perturb_longitudinal_m=0.0)
    out = perturb(b, cfg, torch.Generator().manual_seed(3))
    gap = out["ego"][:, EGO_GAP]
    dx = 1.5 - gap  # the displacement, read back from the leader gap
    assert float(dx.max()) <= 1.4 + 1e-5 and float(dx.min()) < -1.0  # never into the leader's box
    ahead = dx > 0.05
    assert ahead.sum() > 20
    # in the displaced frame: hold at 0 until the demonstrated path passes, then follow it to its stop
    want = torch.clamp(creep[None] - dx[ahead, None], min=0.0)
    torch.testing.assert_close(out["target"][ahead, :, 0], want, atol=1e-4, rtol=0)
    off = TrainConfig(**{**cfg.__dict__, "perturb_stop_longitudinal_m": 0.0})
    same = perturb(b, off, torch.Generator().manual_seed(3))
    torch.testing.assert_close(same["target"][..., 0], b["target"][..., 0])  # longitudinal 0: untouched
    behind = dx < -0.05
    end = out["target"][behind, -1, 0]
    torch.testing.assert_close(end, 0.6 - dx[behind], atol=1e-4, rtol=0)  # drives up to the same stop
    assert float(out["target"][behind, 0, 0].abs().max()) < 0.1  # from where it is, no jump


def test_samples_coming_to_rest_from_moving_weigh_stop_weight_in_the_loss():
    from sncosim.ml.model import Prediction
    from sncosim.ml.train import sample_weights

    T = TINY_MODEL.horizon
    target = torch.zeros(3, T, 4)
    target[2, :, 0] = torch.arange(1, T + 1) * 1.0  # still moving at the end
    ego = torch.tensor([[0.6, 0, 0], [0.0, 0, 0], [0.6, 0, 0]])  # creeping, standing, creeping
    w = sample_weights({"ego": ego, "target": target}, TrainConfig(stop_weight=4.0))
    torch.testing.assert_close(w, torch.tensor([4.0, 1.0, 1.0]))
    assert sample_weights({"ego": ego, "target": target}, TrainConfig(stop_weight=1.0)) is None
    states = torch.zeros(3, T + 1, 7)
    states[0, 1:, 0] = 1.0  # only the creeping sample is wrong, by 1 m a step
    pred = Prediction(torch.zeros(3, T), torch.zeros(3, T), states)
    per = (states[:, 1:, :3] - target[..., :3]).abs().sum(dim=(1, 2))
    plain, _ = loss_fn(pred, target, TrainConfig(), None)
    weighted, _ = loss_fn(pred, target, TrainConfig(), w)
    assert float(plain) == pytest.approx(float(per.mean()))
    assert float(weighted) == pytest.approx(float((w * per).sum() / w.sum()))


def test_running_ahead_of_the_demonstration_behind_a_leader_costs_more_only_when_asked():
    from sncosim.ml.features import EGO_GAP
    from sncosim.ml.model import Prediction
    from sncosim.ml.train import following_leader, overshoot

    T = TINY_MODEL.horizon
    target = torch.zeros(3, T, 4)
    target[:, :, 0] = torch.arange(1, T + 1) * 0.5  # 5 m/s straight on
    ego = torch.zeros(3, 7)
    ego[:, EGO_GAP] = torch.tensor([10.0, 10.0, 60.0])  # leader 10 m ahead, 10 m, none
    states = torch.zeros(3, T + 1, 7)
    states[:, 1:, 0] = target[:, :, 0]
    states[0, 1:, 0] += 1.0  # 1 m ahead of the demonstration, behind a leader
    states[1, 1:, 0] -= 1.0  # 1 m behind it, behind a leader
    states[2, 1:, 0] += 1.0  # 1 m ahead, no leader
    torch.testing.assert_close(overshoot(states[:, 1:], target).sum(1), torch.tensor([T * 1.0, 0.0, T * 1.0]))
    cfg = TrainConfig(overshoot_weight=2.0, alpha_kappa=0.0, beta_jerk=0.0)
    follow = following_leader({"ego": ego}, cfg)
    assert follow.tolist() == [True, True, False]
    assert following_leader({"ego": ego}, TrainConfig()) is None and following_leader({"ego": ego[:, :5]}, cfg) is None
    pred = Prediction(torch.zeros(3, T), torch.zeros(3, T), states)
    plain, _ = loss_fn(pred, target, TrainConfig(alpha_kappa=0.0, beta_jerk=0.0), None, follow)
    asym, parts = loss_fn(pred, target, cfg, None, follow)
    assert float(plain) == pytest.approx(T)  # 1 m off at every step, all three
    assert float(asym) == pytest.approx((3 * T + 2.0 * T) / 3)  # only the first pays the extra
    assert parts["overshoot"] == pytest.approx(T / 2)
