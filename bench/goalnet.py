"""Goal network and model speed: forward ms at the working resolution on 1 thread (target <= 30 ms),
the full model step (goal network + pixel -> ego + NeuralPlanner, text embedding cached) ms, and
training throughput in frames per second for the goal module, Decoupled's planner phase and E2E,
at batch 16 on 2 threads, on real frames of the dataset (`data/legodrive`, made if missing: small).
"""
from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from common import emit, single_thread  # noqa: E402

import torch  # noqa: E402

from lego_drive.model import build_problem  # noqa: E402
from lego_drive.text import MiniLMEncoder  # noqa: E402
from lego_drive.train import SplitTensors, build_model, goal_module_loss, planner_losses, preset  # noqa: E402


def _data() -> Path:
    root = Path("data/legodrive")
    if not (root / "manifest.json").is_file():
        from scenario_suite.dataset.make import DatasetRequest, make_dataset

        root = Path("runs/bench-dataset")
        if not (root / "manifest.json").is_file():
            make_dataset(root, DatasetRequest(train=64, val=64), workers=2, progress=False)
    return root


def main() -> None:
    single_thread()
    cfg = preset("cpu-small")
    te = MiniLMEncoder()
    val = SplitTensors(_data(), "val", cfg, te, limit=96)
    model = build_model("e2e", cfg)
    model.eval()
    out = {"resolution": f"{cfg.width_px}x{cfg.height_px}",
           "goal_net_params": sum(p.numel() for p in model.goal_net.parameters())}
    with torch.no_grad():
        b1, e1 = val.batch([0])
        for _ in range(3):
            model(b1, e1)
        fw, step = [], []
        for k in range(30):
            b, e = val.batch([k])
            t0 = time.perf_counter()
            model.goal_net(b["image"], e)
            fw.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            model(b, e)
            step.append(time.perf_counter() - t0)
    out["goal_net_forward_ms_1_thread"] = round(1000 * statistics.median(fw), 2)
    out["model_step_ms_1_thread"] = round(1000 * statistics.median(step), 2)
    t0 = time.perf_counter()
    te.encode([f"Stop at the cafe number {i}" for i in range(20)])
    out["text_embed_ms_per_new_text"] = round(1000 * (time.perf_counter() - t0) / 20, 2)
    torch.set_num_threads(2)
    model.train()
    opt = torch.optim.Adam(model.parameters(), 1e-4)
    for phase in ("goal", "planner", "e2e"):
        ts = []
        for k in range(6):
            b, e = val.batch(range(16 * (k % 6), 16 * (k % 6 + 1)))
            t0 = time.perf_counter()
            if phase == "goal":
                loss, _ = goal_module_loss(model(b, e, plan=False), b, cfg, True)
            elif phase == "planner":
                with torch.no_grad():
                    g = model(b, e, plan=False)
                prob, _ = build_problem(b, g.goal_ego, b["stops"])
                loss = model.planner.opt.violation_norm(model.planner(prob, gate=False).coeffs, prob).mean()
            else:
                o = model(b, e)
                sup, _ = goal_module_loss(o, b, cfg, True)
                lg, lp = planner_losses(o)
                loss = sup + lg + lp
            opt.zero_grad()
            loss.backward()
            opt.step()
            ts.append(time.perf_counter() - t0)
        out[f"train_frames_per_s_{phase}"] = round(16 / statistics.median(ts[1:]), 1)
    out["target_forward_ms"] = 30
    out["meets_target"] = out["goal_net_forward_ms_1_thread"] <= 30
    emit("goalnet", **out)


if __name__ == "__main__":
    main()
