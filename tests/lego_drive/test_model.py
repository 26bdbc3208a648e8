import numpy as np
import torch
import pytest

from lego_protocol.camera import CameraModel
from lego_drive.data.dataset import LANE_S_M
from lego_drive.goal_net import GoalNet, GoalNetConfig, soft_argmax
from lego_drive.model import LeGoDrive, build_problem, clip_row_grad, pixel_to_ground, to_cartesian, to_frenet
from lego_drive.planner import neural
from lego_protocol import geometry as geo

TINY = GoalNetConfig(width_px=96, height_px=64, channels=(8, 8, 16, 16, 24), d_model=16, head_channels=8,
                     text_tokens=2, layers=1, heads=2)


def _batch(B: int = 3):
    cam = CameraModel.front(96, 64)
    s = torch.tensor(LANE_S_M, dtype=torch.float64)
    R = 250.0  # a gentle left curve, sampled by arc length as the dataset's lanes are
    lane = torch.stack([R * torch.sin(s / R), R * (1 - torch.cos(s / R))], 1).float()
    lanes = torch.stack([lane, lane + torch.tensor([0.0, 3.2]), lane - torch.tensor([0.0, 3.2])])
    return {"image": torch.rand(B, 3, 64, 96), "lanes": lanes[None].repeat(B, 1, 1, 1),
            "lanes_valid": torch.ones(B, 3, dtype=torch.bool),
            "obstacles": torch.tensor([[20.0, 0.0, 0.0, 5.0, 0.0, 4.5, 1.9, 0.0]]).repeat(B, 5, 1),
            "obstacles_valid": torch.tensor([True, False, False, False, False]).repeat(B, 1),
            "ego_speed_mps": torch.full((B,), 8.0), "road_m": torch.tensor([[-4.8, 4.8]]).repeat(B, 1),
            "stops": torch.tensor([True, False, True][:B]),
            "K": torch.tensor(cam.K, dtype=torch.float32)[None].repeat(B, 1, 1),
            "T_cam_from_ego": torch.tensor(cam.T_cam_from_ego, dtype=torch.float32)[None].repeat(B, 1, 1)}, cam


def test_pixel_to_ground_matches_the_camera_model_and_clamps_at_the_horizon():
    b, cam = _batch()
    px = torch.tensor([[48.0, 50.0], [10.0, 60.0], [70.0, 40.0]])
    got = pixel_to_ground(px, b["K"], b["T_cam_from_ego"])
    want = cam.pixel_to_ground(px.numpy())
    assert np.allclose(got.numpy(), want, atol=1e-3)
    sky = pixel_to_ground(torch.tensor([[48.0, 2.0]]), b["K"][:1], b["T_cam_from_ego"][:1])
    assert torch.isfinite(sky).all() and float(sky.norm()) <= 80.0 + 1.6 + 1e-3  # from the camera


def test_frenet_round_trip_and_agreement_with_numpy():
    b, _ = _batch()
    S = torch.tensor(LANE_S_M, dtype=torch.float32)
    pts = torch.tensor([[12.0, 1.5], [40.0, -2.0], [65.0, 0.3]])
    s, d = to_frenet(b["lanes"][:, 0], pts, S)
    ns, nd = geo.project(b["lanes"][0, 0].numpy(), pts.numpy())
    assert np.allclose(s.numpy(), ns + LANE_S_M[0], atol=1e-3) and np.allclose(d.numpy(), nd, atol=1e-3)
    back = to_cartesian(b["lanes"][:, 0], s[:, None], d[:, None], S)[:, 0]
    assert torch.allclose(back, pts, atol=1e-2)


def test_soft_argmax_finds_a_peak_between_cells():
    logits = torch.full((1, 1, 8, 8), -30.0)
    logits[0, 0, 3, 5] = 0.0
    logits[0, 0, 3, 6] = 0.0
    uv = soft_argmax(logits, 4)
    assert torch.allclose(uv, torch.tensor([[(5.5 + 0.5) * 4 - 0.5, (3 + 0.5) * 4 - 0.5]]), atol=1e-3)


def test_build_problem_puts_the_goal_on_the_lane_and_stops_where_asked():
    b, _ = _batch()
    goal = torch.tensor([[30.0, 1.8], [30.0, 1.8], [30.0, 1.8]])
    prob, sd = build_problem(b, goal, b["stops"])
    assert prob.term[0, 2] == 0.0 and prob.term[1, 2] > 0.0  # stop: at rest at the end
    assert torch.allclose(prob.term[:, 0], sd[:, 0] - 1.4)
    assert prob.obstacle_mask[:, 0].all() and not prob.obstacle_mask[:, 1:].any()
    assert (prob.lane[:, 0] < -4.7).all() and (prob.lane[:, 1] > 4.7).all()


def test_gradients_flow_from_l_goal_through_the_planner_into_the_goal_network():
    torch.manual_seed(0)
    b, _ = _batch()
    model = LeGoDrive(GoalNet(TINY), neural.load())
    model.train()
    out = model(b, torch.randn(3, 384))
    assert out.trajectory_sd.shape[:2] == (3, 100) and out.mask_logits.shape == (3, 1, 16, 24)
    l_goal = ((out.end_sd - out.goal_sd) ** 2).sum(1).mean()
    (l_goal + out.violation.mean()).backward()
    stem = model.goal_net.encoder.stem[0].weight.grad
    head = model.goal_net.goal_head.out.weight.grad
    assert stem is not None and float(stem.abs().sum()) > 0 and float(head.abs().sum()) > 0
    assert all(torch.isfinite(p.grad).all() for p in model.parameters() if p.grad is not None)
    mask_grad = model.goal_net.mask_head.out.weight.grad  # the mask head is not on this path
    assert mask_grad is None or float(mask_grad.abs().sum()) == 0.0


def test_row_grad_clip_bounds_each_sample_and_leaves_the_forward_and_small_rows_alone():
    x = torch.tensor([[1.0, 2.0], [3.0, 4.0]], requires_grad=True)
    y = clip_row_grad(x, 0.5)
    assert torch.equal(y, x)
    (y * torch.tensor([[30.0, 40.0], [0.1, 0.2]])).sum().backward()
    assert torch.allclose(x.grad[0], torch.tensor([0.3, 0.4]))  # norm 50 -> 0.5, direction kept
    assert torch.allclose(x.grad[1], torch.tensor([0.1, 0.2]))  # under the bound: untouched


def test_e2e_pixel_clip_bounds_the_planner_pull_but_not_the_supervised_one():
    torch.manual_seed(0)
    b, _ = _batch()
    model = LeGoDrive(GoalNet(TINY), neural.load())
    model.train()
    emb = torch.randn(3, 384)
    grads = {}
    for bound in (None, 1e-4):
        model.planner_px_grad_max = bound
        out = model(b, emb)
        out.goal_px.retain_grad()
        l_goal = ((out.end_sd - out.goal_sd) ** 2).sum(1) + 1e3 * (out.goal_ego[:, 0] - 30.0) ** 2
        l_goal.mean().backward()
        grads[bound] = out.goal_px.grad.clone()
        model.zero_grad()
    assert float(grads[None].norm(dim=1).max()) > 1e-3
    assert float(grads[1e-4].norm(dim=1).max()) <= 1e-4 / 3 * (1 + 1e-5)
    out = model(b, emb)  # a loss on the goal pixel itself is not clipped
    out.goal_px.retain_grad()
    (100.0 * out.goal_px.sum()).backward()
    assert torch.allclose(out.goal_px.grad, torch.full((3, 2), 100.0))


def test_mask_only_cascade_model_plans_from_the_mask_centroid():
    b, _ = _batch(2)
    b["stops"] = b["stops"][:2]
    model = LeGoDrive(GoalNet(TINY), None, goal_from="mask_centroid")
    with torch.no_grad():
        out = model(b, torch.randn(2, 384))
    assert out.goal_px.shape == (2, 2) and torch.isfinite(out.end_sd).all()


def test_the_goal_confidence_is_the_presence_head_where_there_is_one_and_else_the_mask_peak():
    from dataclasses import replace

    from lego_drive.model import goal_confidence

    mask = torch.full((2, 1, 4, 5), -6.0)
    mask[0, 0, 2, 3] = 3.0  # one confident cell in the first sample
    peak = goal_confidence(mask, None)
    assert peak[0] == pytest.approx(torch.sigmoid(torch.tensor(3.0)).item()) and peak[1] < 0.01
    assert torch.allclose(goal_confidence(mask, torch.tensor([-4.0, 2.0])), torch.sigmoid(torch.tensor([-4.0, 2.0])))
    net = GoalNet(replace(TINY, presence_head=True)).eval()
    with torch.no_grad():
        out = net(torch.rand(3, 3, TINY.height_px, TINY.width_px), torch.randn(3, TINY.text_dim))
    assert out["presence_logit"].shape == (3,) and "presence_logit" not in GoalNet(TINY).eval()(
        torch.rand(1, 3, TINY.height_px, TINY.width_px), torch.randn(1, TINY.text_dim))


def test_absent_commands_run_in_the_batch_s_own_forward_and_only_their_presence_comes_out():
    from dataclasses import replace

    b, _ = _batch(2)
    b["stops"] = b["stops"][:2]
    model = LeGoDrive(GoalNet(replace(TINY, presence_head=True)), None, goal_from="mask_centroid").eval()
    emb = torch.randn(2, 384)
    absent = (torch.rand(3, 3, TINY.height_px, TINY.width_px), torch.randn(3, 384))
    with torch.no_grad():
        alone, beside = model(b, emb, plan=False), model(b, emb, plan=False, absent=absent)
        direct = model.goal_net(*absent)["presence_logit"]
    assert beside.goal_px.shape == (2, 2) and beside.presence_logit.shape == (2,)
    assert torch.allclose(beside.absent_presence_logit, direct, atol=1e-5)  # eval mode: batch-independent
    assert torch.allclose(beside.mask_logits, alone.mask_logits, atol=1e-5) and alone.absent_presence_logit is None
