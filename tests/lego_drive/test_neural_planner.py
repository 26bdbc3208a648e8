import pytest
import torch

from lego_drive.planner.neural import CHECKPOINT, NeuralPlanner, evaluate_iterations, iterations_to_converge, load
from lego_drive.planner.scenes import random_scenes


def test_shipped_checkpoint_loads_safely_and_plans():
    assert CHECKPOINT.is_file()
    ckpt = torch.load(CHECKPOINT, map_location="cpu", weights_only=True)
    assert {"state_dict", "config", "optimizer_config", "train", "metrics"} <= set(ckpt)
    assert ckpt["train"]["validation_data_hash"]
    model = load()
    prob, _ = random_scenes(8, seed=21)
    with torch.no_grad():
        sol = model(prob)
    assert torch.isfinite(sol.x).all() and float(sol.residuals["boundary"].max()) < 1e-3


def test_gradients_reach_the_network_through_the_optimizer():
    model = NeuralPlanner()
    with torch.no_grad():  # leave the zero init so the outputs actually depend on the weights
        model.head_term.weight.normal_(0, 0.01)
        model.head_xi.weight.normal_(0, 0.01)
    prob, _ = random_scenes(16, seed=22)
    loss, parts = model.loss(prob)
    loss.backward()
    for p in (model.head_term.weight, model.head_xi.weight, model.obstacle_net[0].weight):
        assert p.grad is not None and torch.isfinite(p.grad).all() and p.grad.abs().sum() > 0


def test_obstacle_encoding_is_permutation_invariant():
    model = NeuralPlanner()
    prob, _ = random_scenes(4, seed=23, dtype=torch.float32)
    perm = torch.tensor([3, 0, 4, 1, 2])
    shuffled = type(prob)(prob.init, prob.term, prob.obstacles[:, perm], prob.obstacle_mask[:, perm], prob.lane,
                          prob.limits)
    assert torch.allclose(model.features(prob), model.features(shuffled))


def test_iteration_evaluation_reports_both_counts():
    out = evaluate_iterations(load(), n=24, counts=(5, 20, 40))
    assert out["plain_iterations_to_target"] in out["plain"]
    assert set(out["plain"]) == set(out["neural"])
    for name in ("plain", "neural"):
        assert 0 < out[f"{name}_mean_iterations_to_converge"] <= 41
    assert out["neural_faster_scenes"] + out["neural_slower_scenes"] <= out["scenes_needing_iterations"]
    # the shipped model runs the polar step; it is also measured against the default layer
    ref = out["default_layer"]
    assert ref["collision_projection"] == "nearest" and set(ref["plain"]) == set(out["plain"])
    assert 0 < ref["plain_mean_iterations_to_converge"] <= 41
    shares = out["iterations_until_share_converged"]
    for q, ks in shares.items():
        for k in (ks["plain"], ks["neural"], ref["plain_iterations_until_share_converged"][q]):
            assert k is None or 0 <= k <= 40
    ks = [shares[q]["plain"] for q in sorted(shares, key=float)]
    ks = [k if k is not None else float("inf") for k in ks]
    assert ks == sorted(ks)  # a larger share never takes fewer iterations


def test_iterations_for_a_share_of_scenes():
    from lego_drive.planner.neural import _iterations_for_share

    conv = torch.tensor([0, 0, 3, 5, 9, 12, 12, 40, 151, 151])  # 10 scenes, limit 150
    assert _iterations_for_share(conv, 0.5, 150) == 9
    assert _iterations_for_share(conv, 0.7, 150) == 12
    assert _iterations_for_share(conv, 0.8, 150) == 40
    assert _iterations_for_share(conv, 0.9, 150) is None


def test_iterations_to_converge_reads_the_last_violation():
    trace = torch.tensor([[0.0, 0.3, 0.3, 0.3],
                          [0.0, 0.01, 0.2, 0.3],
                          [0.0, 0.0, 0.04, 0.3],
                          [0.0, 0.0, 0.0, 0.3]])  # iterations 0..3 (rows) of 4 scenes (columns)
    assert iterations_to_converge(trace, 0.05).tolist() == [0, 1, 2, 4]


@pytest.mark.slow
def test_shipped_model_beats_the_plain_start_at_its_iteration_count():
    """What the learned p_term, warm start and duals buy: more feasible scenes after the few
    iterations it was trained for (the validation set, not seen in training)."""
    model = load()
    out = evaluate_iterations(model, n=100, counts=(model.cfg.iterations,))
    k = model.cfg.iterations
    assert out["neural"][k] > out["plain"][k] + 0.02, out
