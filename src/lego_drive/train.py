"""Training LeGo-Drive: the goal module, then Decoupled or E2E through the planner; and the cascade.

- goal module: mask head on BCE (+ soft Dice: goal masks cover about 1 % of a frame, BCE alone
  learns "no mask") for `mask_only_epochs`, then also the goal head: smooth L1 on the goal
  pixel, with a cross-entropy on the heatmap to a Gaussian at the true pixel to start it.
- Decoupled: the goal module goes on with those losses for `planner_epochs`; then, frozen,
  its goals feed the NeuralPlanner, trained for `planner_epochs` on L_planner = ||max(0, g)||_2.
- E2E: from the same goal module, `planner_epochs` of L_goal (MSE between the goal and the
  trajectory's end, Frenet frame) + L_planner, back-propagated through the unrolled optimizer
  into the goal network, with the goal module's own losses kept (so both goal modules see the
  same supervised epochs; E2E adds the planner's gradient).
- cascade (the ST-P3 + GLC row): a mask-only goal network (the goal is its mask's centroid)
  trained for all the epochs, and the plain optimizer.
- with `absent_batch` > 0, every step of the goal network's phases (all models alike) also sees
  that many absent commands (`lego_drive.data.absent`: a place the frame does not show), and the
  goal network's presence head learns, by BCE, 1 for the batch's commands and 0 for those, in
  one forward batch (as a batch of their own, BatchNorm's statistics gave them away: a training
  loss of 0.03 and chance on the training frames in eval mode): the stored commands alone teach
  that a goal is always in view. The masks are not taught on absent
  commands (taught to stay empty there, the mask's IoU fell to 0.13 by epoch 5 against 0.45).

Adam, weight decay 5e-4, batch 16, polynomial learning-rate decay; per-epoch metrics to CSV;
a `last.pt` after every epoch to resume from; `checkpoint.pt` records config, dataset hash,
metrics and training time, and loads with `torch.load(weights_only=True)`.
"""
from __future__ import annotations

import csv
import json
import math
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import torch
import torch.nn.functional as F

from lego_drive.data.absent import draw_absent
from lego_drive.data.dataset import LegoDriveDataset
from lego_drive.data.records import read_manifest
from lego_drive.goal_net import GoalNet, GoalNetConfig
from lego_drive.model import SEEN_CONFIDENCE, LeGoDrive, build_problem, goal_confidence
from lego_drive.planner import OptimizerConfig
from lego_drive.planner import neural

CHECKPOINT_SCHEMA = 1
SHIPPED_DIR = Path(__file__).resolve().parent / "models"  # lego_drive_<mode>.pt ship here
MODES = ("goal", "decoupled", "e2e", "cascade")
HEAD_STRIDE = 4  # the mask and heatmap heads work at 1/4 of the frame
SMOOTH_L1_PULL_PER_CELL = math.sqrt(2) / 2  # |d smooth_l1 / d (u, v)| of one sample, saturated, in cells


class TrainError(ValueError):
    pass


@dataclass(frozen=True)
class TrainConfig:
    preset: str = "cpu-small"
    width_px: int = 224
    height_px: int = 160
    batch: int = 16
    lr: float = 1e-3
    weight_decay: float = 5e-4
    poly_power: float = 0.2
    mask_only_epochs: int = 2
    goal_epochs: int = 12  # the shared goal module
    planner_epochs: int = 2  # Decoupled: more goal module, then the planner; E2E: joint
    planner_lr: float = 3e-4
    # E2E: the planner's gradient on each sample's goal pixel is clipped to this multiple of the
    # largest pull the smooth L1 has on it (1 heatmap cell off or more); 0 leaves it unclipped.
    e2e_px_grad_clip: float = 1.0
    heat_weight: float = 0.5
    dice_weight: float = 1.0
    # absent commands (lego_drive.data.absent: a place the frame does not show) beside each batch of
    # the goal network's phases, for its presence head (goal_net.presence_head, which preset() sets
    # with it); 0 trains on the stored commands alone
    absent_batch: int = 0
    presence_weight: float = 0.5
    grad_clip: float = 2.0
    seed: int = 0
    threads: int = 2
    goal_net: GoalNetConfig = field(default_factory=lambda: GoalNetConfig(
        width_px=224, height_px=160, channels=(16, 24, 32, 48, 64), d_model=48, head_channels=32))


PRESETS = {
    "cpu-small": TrainConfig(),
    "paper": TrainConfig(preset="paper", width_px=256, height_px=192, lr=6e-5, mask_only_epochs=10, goal_epochs=70,
                         planner_epochs=30, goal_net=GoalNetConfig(width_px=256, height_px=192)),
    "tiny": TrainConfig(preset="tiny", width_px=96, height_px=64, mask_only_epochs=1, goal_epochs=2, planner_epochs=1,
                        batch=8, goal_net=GoalNetConfig(width_px=96, height_px=64, channels=(8, 8, 16, 16, 24),
                                                        d_model=16, head_channels=8, text_tokens=2, layers=1,
                                                        heads=2)),
}


def preset(name: str, **overrides) -> TrainConfig:
    """A preset with fields overridden; absent commands bring the presence head they train."""
    if name not in PRESETS:
        raise TrainError(f"unknown preset {name!r}; presets: {', '.join(PRESETS)}")
    cfg = replace(PRESETS[name], **overrides)
    if cfg.absent_batch > 0 and "goal_net" not in overrides:
        cfg = replace(cfg, goal_net=replace(cfg.goal_net, presence_head=True))
    return cfg


# -- data in memory -----------------------------------------------------------------------
class SplitTensors:
    """A split at the working resolution, decoded once: frames (uint8) and per-command targets."""

    def __init__(self, root: Path, split: str, cfg: TrainConfig, text_encoder, limit: int | None = None,
                 absent: bool = False):
        ds = LegoDriveDataset(root, split, cfg.width_px, cfg.height_px)
        items = ds.items[:limit] if limit else ds.items
        self.ids, self.texts, frames, fidx = [], [], {}, []
        stride = 4
        cols: dict[str, list] = {}
        for k in range(len(items)):
            it = ds[k]
            fi = items[k][0]
            if fi not in frames:
                frames[fi] = len(frames)
                cols.setdefault("image", []).append((it["image"] * 255).round().to(torch.uint8))
            fidx.append(frames[fi])
            q = F.avg_pool2d(it["mask"][None], stride)[0]
            cols.setdefault("mask_q", []).append(q)
            for key in ("goal_px", "goal_ego", "lanes", "lanes_valid", "obstacles", "obstacles_valid",
                        "ego_speed_mps", "road_m", "K", "T_cam_from_ego"):
                cols.setdefault(key, []).append(it[key])
            cols.setdefault("stops", []).append(torch.tensor(it["stops"]))
            cols.setdefault("type", []).append(torch.tensor(it["type"]))
            cols.setdefault("val_only", []).append(torch.tensor(it["val_only_wording"]))
            self.ids.append(it["id"])
            self.texts.append(it["text"])
        self.images = torch.stack(cols.pop("image"))
        self.frame_of = torch.tensor(fidx)
        self.t = {k: torch.stack(v) for k, v in cols.items()}
        self.emb = text_encoder.encode(self.texts)
        self.records = ds.records
        self.items = items
        # absent commands (one per frame, seeded by the training seed), on the frames held here
        drawn = draw_absent(ds.records, cfg.seed, split) if absent else []
        drawn = [d for d in drawn if d[0] in frames]
        self.absent_ids = [f"{ds.records[i]['id']}/absent" for i, _, _ in drawn]
        self.absent_steps = [step for _, step, _ in drawn]
        self.absent_texts = [text for _, _, text in drawn]
        self.absent_frame = torch.tensor([frames[i] for i, _, _ in drawn], dtype=torch.long)
        self.absent_emb = text_encoder.encode(self.absent_texts) if drawn else None

    def __len__(self) -> int:
        return len(self.ids)

    def batch(self, idx) -> tuple[dict, torch.Tensor]:
        idx = torch.as_tensor(idx)
        b = {k: v[idx] for k, v in self.t.items()}
        b["image"] = self.images[self.frame_of[idx]].float() / 255.0
        return b, self.emb[idx]

    def absent_batch(self, idx) -> tuple[torch.Tensor, torch.Tensor]:
        """Images and text embeddings of the absent commands `idx`."""
        idx = torch.as_tensor(idx)
        return self.images[self.absent_frame[idx]].float() / 255.0, self.absent_emb[idx]


@torch.no_grad()
def absent_confidence(model: LeGoDrive, split: SplitTensors, batch: int = 64) -> torch.Tensor:
    """(A,) the model's `goal_confidence` on each of the split's absent commands (eval mode)."""
    model.eval()
    n = len(split.absent_ids)
    out = [model.goal_net(*split.absent_batch(range(i, min(i + batch, n)))) for i in range(0, n, batch)]
    return torch.cat([goal_confidence(o["mask_logits"], o.get("presence_logit")) for o in out]) if out \
        else torch.zeros(0)


# -- losses -------------------------------------------------------------------------------
def goal_module_loss(out, batch: dict, cfg: TrainConfig, with_goal: bool) -> tuple[torch.Tensor, dict]:
    logits = out.mask_logits
    target = batch["mask_q"]
    bce = F.binary_cross_entropy_with_logits(logits, target)
    p = torch.sigmoid(logits)
    dice = 1.0 - (2 * (p * target).flatten(1).sum(1) + 1.0) / (p.flatten(1).sum(1) + target.flatten(1).sum(1) + 1.0)
    loss = bce + cfg.dice_weight * dice.mean()
    parts = {"bce": float(bce.detach()), "dice": float(dice.mean().detach())}
    if with_goal:
        stride = cfg.width_px / logits.shape[3]
        l1 = F.smooth_l1_loss(out.goal_px / stride, batch["goal_px"] / stride)
        heat = out.heat_logits.flatten(1)
        h, w = out.heat_logits.shape[2:]
        us = (torch.arange(w) + 0.5) * stride - 0.5
        vs = (torch.arange(h) + 0.5) * stride - 0.5
        du = (us[None, None, :] - batch["goal_px"][:, 0, None, None]) / stride
        dv = (vs[None, :, None] - batch["goal_px"][:, 1, None, None]) / stride
        g = torch.exp(-(du ** 2 + dv ** 2) / 2.0).flatten(1)
        g = g / g.sum(1, keepdim=True).clamp(min=1e-9)
        ce = -(g * torch.log_softmax(heat, dim=1)).sum(1).mean()
        loss = loss + l1 + cfg.heat_weight * ce
        parts.update(goal_l1=float(l1.detach()), heat_ce=float(ce.detach()))
    return loss, parts


def presence_loss(present_logit: torch.Tensor, absent_logit: torch.Tensor) -> torch.Tensor:
    """BCE of the presence head: 1 for commands whose goal is in view, 0 for absent ones, each set
    weighed alike whatever its size."""
    return 0.5 * (F.binary_cross_entropy_with_logits(present_logit, torch.ones_like(present_logit)) +
                  F.binary_cross_entropy_with_logits(absent_logit, torch.zeros_like(absent_logit)))


def planner_losses(out) -> tuple[torch.Tensor, torch.Tensor]:
    l_goal = ((out.end_sd - out.goal_sd) ** 2).sum(1).mean()
    return l_goal, out.violation.mean()


# -- the loop -----------------------------------------------------------------------------
def _poly(optim, total: int, power: float):
    return torch.optim.lr_scheduler.LambdaLR(optim, lambda k: max(1.0 - k / max(total, 1), 0.0) ** power)


def _epochs_plan(mode: str, cfg: TrainConfig, init: bool) -> list[str]:
    """The phase of every epoch: 'mask', 'goal' (mask + goal heads), 'planner' (frozen goal), 'joint'."""
    pre = [] if init else ["mask"] * cfg.mask_only_epochs + ["goal"] * (cfg.goal_epochs - cfg.mask_only_epochs)
    if mode == "goal":
        return pre
    if mode == "decoupled":
        return pre + ["goal"] * cfg.planner_epochs + ["planner"] * cfg.planner_epochs
    if mode == "e2e":
        return pre + ["joint"] * cfg.planner_epochs
    if mode == "cascade":
        return ["mask"] * (cfg.goal_epochs + cfg.planner_epochs)
    raise TrainError(f"unknown mode {mode!r}; modes: {', '.join(MODES)}")


def build_model(mode: str, cfg: TrainConfig) -> LeGoDrive:
    torch.manual_seed(cfg.seed)
    goal_net = GoalNet(cfg.goal_net)
    if mode == "cascade":
        return LeGoDrive(goal_net, None, goal_from="mask_centroid")
    return LeGoDrive(goal_net, neural.load())  # every planner starts from the shipped NeuralPlanner


def save_checkpoint(path: Path, model: LeGoDrive, mode: str, cfg: TrainConfig, extra: dict) -> None:
    ck = {"schema": CHECKPOINT_SCHEMA, "kind": "lego-drive", "mode": mode, "config": json.loads(json.dumps(asdict(cfg))),
          "goal_from": model.goal_from, "goal_net": model.goal_net.state_dict(),
          "planner": model.planner.state_dict() if model.planner is not None else None,
          "planner_config": asdict(model.planner.cfg) if model.planner is not None else None,
          "optimizer_config": json.loads(json.dumps(asdict(model.planner.opt.cfg if model.planner is not None
                                                            else model.plain.cfg))), **extra}
    tmp = path.with_suffix(".tmp")
    torch.save(ck, tmp)
    tmp.replace(path)


def _config_from(d: dict) -> TrainConfig:
    g = dict(d["goal_net"])
    g["channels"] = tuple(g["channels"])
    return TrainConfig(**{**d, "goal_net": GoalNetConfig(**g)})


def shipped_checkpoint(mode: str = "e2e") -> Path:
    """Where the package's checkpoint of `mode` ships (it may not be there: only E2E ships)."""
    return SHIPPED_DIR / f"lego_drive_{mode}.pt"


def load_checkpoint(path: str | Path) -> tuple[LeGoDrive, dict]:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path}")
    ck = torch.load(path, map_location="cpu", weights_only=True)
    if not isinstance(ck, dict) or ck.get("kind") != "lego-drive":
        raise TrainError(f"{path} is not a LeGo-Drive checkpoint")
    if ck.get("schema") != CHECKPOINT_SCHEMA:
        raise TrainError(f"{path} has checkpoint schema {ck.get('schema')}, this code reads {CHECKPOINT_SCHEMA}")
    cfg = _config_from(ck["config"])
    goal_net = GoalNet(cfg.goal_net)
    goal_net.load_state_dict(ck["goal_net"])
    planner = None
    if ck["planner"] is not None:
        oc = dict(ck["optimizer_config"])
        oc["partial_indices"] = tuple(oc.get("partial_indices", ()))
        planner = neural.NeuralPlanner(neural.NeuralPlannerConfig(**ck["planner_config"]), OptimizerConfig(**oc))
        planner.load_state_dict(ck["planner"])
    model = LeGoDrive(goal_net, planner, goal_from=ck["goal_from"])
    model.eval()
    return model, ck


@torch.no_grad()
def quick_val(model: LeGoDrive, val: SplitTensors, batch: int = 64) -> dict:
    """Mask IoU (threshold from the config) and goal-pixel error at the working resolution; with a
    presence head and absent commands in `val`, the share of val commands it finds
    (`val_present_found`) and of absent ones (`val_absent_found`: should fall, the other stay)."""
    model.eval()
    inter = union = 0.0
    errs, found = [], []
    for i in range(0, len(val), batch):
        b, e = val.batch(range(i, min(i + batch, len(val))))
        out = model(b, e, plan=False)
        pred = torch.sigmoid(out.mask_logits) > model.goal_net.cfg.mask_threshold
        gt = b["mask_q"] > 0.5
        inter += float((pred & gt).sum())
        union += float((pred | gt).sum())
        errs.append((out.goal_px - b["goal_px"]).norm(dim=1))
        if out.presence_logit is not None:
            found.append(out.presence_logit.sigmoid() >= SEEN_CONFIDENCE)
    res = {"val_mask_iou": round(inter / max(union, 1.0), 4), "val_goal_px_err": round(float(torch.cat(errs).mean()), 3)}
    if found and val.absent_ids:
        res["val_present_found"] = round(float(torch.cat(found).float().mean()), 4)
        absent_found = absent_confidence(model, val, batch) >= SEEN_CONFIDENCE
        res["val_absent_found"] = round(float(absent_found.float().mean()), 4)
    return res


@dataclass
class _Optimizers:
    """The goal network's optimizer and schedule, and the planner's (None for a cascade)."""

    goal: torch.optim.Optimizer
    goal_sched: object
    plan: torch.optim.Optimizer | None = None
    plan_sched: object = None

    @staticmethod
    def build(model, cfg: TrainConfig, phases: list[str], steps_per_epoch: int) -> "_Optimizers":
        goal = torch.optim.Adam(model.goal_net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
        opts = _Optimizers(goal, _poly(goal, steps_per_epoch * sum(p != "planner" for p in phases), cfg.poly_power))
        if model.planner is not None:
            opts.plan = torch.optim.Adam(model.planner.parameters(), lr=cfg.planner_lr, weight_decay=cfg.weight_decay)
            opts.plan_sched = _poly(opts.plan, steps_per_epoch * sum(p in ("planner", "joint") for p in phases),
                                    cfg.poly_power)
        return opts

    def state(self) -> dict:
        return {"goal_opt": self.goal.state_dict(), "goal_sched": self.goal_sched.state_dict(),
                "plan_opt": self.plan.state_dict() if self.plan else None,
                "plan_sched": self.plan_sched.state_dict() if self.plan_sched else None}

    def load(self, ck: dict) -> None:
        self.goal.load_state_dict(ck["goal_opt"])
        self.goal_sched.load_state_dict(ck["goal_sched"])
        if self.plan is not None and ck.get("plan_opt"):
            self.plan.load_state_dict(ck["plan_opt"])
            self.plan_sched.load_state_dict(ck["plan_sched"])


def _with_absent(loss: torch.Tensor, parts: dict, out, cfg: TrainConfig) -> torch.Tensor:
    """`loss` plus the presence head's on the batch and on the absent commands run beside it (`out`
    of `model(..., absent=...)`), if any, weighed by `presence_weight`."""
    if out.absent_presence_logit is None:
        return loss
    lp = presence_loss(out.presence_logit, out.absent_presence_logit)
    parts["presence"] = float(lp.detach())
    return loss + cfg.presence_weight * lp


def _train_step(model, phase: str, b: dict, e, cfg: TrainConfig, opts: _Optimizers,
                absent=None) -> tuple[torch.Tensor, dict]:
    """One batch of `phase` ("mask"/"goal": the goal network; "planner": the planner on frozen goals;
    "joint": both, end to end), with `absent` commands (images, embeddings) beside it in the goal
    network's phases; the loss and its parts."""
    if phase in ("mask", "goal"):
        o = model(b, e, plan=False, absent=absent)
        loss, parts = goal_module_loss(o, b, cfg, with_goal=phase == "goal")
        loss = _with_absent(loss, parts, o, cfg)
        opts.goal.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.goal_net.parameters(), cfg.grad_clip)
        opts.goal.step()
        opts.goal_sched.step()
    elif phase == "planner":
        with torch.no_grad():
            g = model(b, e, plan=False)
        prob, _ = build_problem(b, g.goal_ego, torch.as_tensor(b["stops"]))
        sol = model.planner(prob, gate=False)
        loss = model.planner.opt.violation_norm(sol.coeffs, prob).mean()
        parts = {"l_planner": float(loss.detach())}
        opts.plan.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.planner.parameters(), cfg.grad_clip)
        opts.plan.step()
        opts.plan_sched.step()
    else:  # joint
        o = model(b, e, absent=absent)
        sup, parts = goal_module_loss(o, b, cfg, with_goal=True)
        l_goal, l_plan = planner_losses(o)
        loss = _with_absent(sup + l_goal + l_plan, parts, o, cfg)
        parts.update(l_goal=float(l_goal.detach()), l_planner=float(l_plan.detach()))
        opts.goal.zero_grad()
        opts.plan.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
        opts.goal.step()
        opts.plan.step()
        opts.goal_sched.step()
        opts.plan_sched.step()
    return loss, parts


def _absent_order(tr: SplitTensors, cfg: TrainConfig, epoch: int, steps: int) -> torch.Tensor | None:
    """(steps, absent_batch) indices of the absent commands each step of `epoch` trains on: a fresh
    seeded permutation per epoch (so a resumed run draws what an uninterrupted one would), cycled."""
    n = len(tr.absent_ids)
    if cfg.absent_batch <= 0 or n == 0:
        return None
    gen = torch.Generator().manual_seed(cfg.seed * 1_000_003 + epoch + 1)
    need = steps * cfg.absent_batch
    perm = torch.cat([torch.randperm(n, generator=gen) for _ in range(math.ceil(need / n))])
    return perm[:need].view(steps, cfg.absent_batch)


def _same_config(stored, cfg: TrainConfig) -> bool:
    """Whether a checkpoint's stored config is `cfg`; a field added since it was written takes its
    default there (a run begun before the field resumes)."""
    try:
        return _config_from(stored) == cfg
    except (KeyError, TypeError, AttributeError):
        return False


def _resume(last: Path, model, mode: str, cfg: TrainConfig, opts: _Optimizers) -> tuple[list, int, float]:
    """(history, first epoch to run, seconds spent) from `last` if it is this run's, else a fresh start."""
    if not last.is_file():
        return [], 0, 0.0
    ck = torch.load(last, map_location="cpu", weights_only=True)
    if not _same_config(ck.get("config"), cfg) or ck.get("mode") != mode:
        return [], 0, 0.0
    model.goal_net.load_state_dict(ck["goal_net"])
    if model.planner is not None and ck["planner"] is not None:
        model.planner.load_state_dict(ck["planner"])
    opts.load(ck)
    torch.set_rng_state(ck["rng"])
    return ck["history"], ck["epoch"] + 1, ck["train_seconds"]


def _initial_model(mode: str, cfg: TrainConfig, init: str | None) -> tuple[LeGoDrive, float]:
    """The model to train, its goal network from `init`'s if given; the seconds `init` took to train."""
    model = build_model(mode, cfg)
    init_seconds = 0.0
    if init:
        src, src_ck = load_checkpoint(init)
        model.goal_net.load_state_dict(src.goal_net.state_dict())
        init_seconds = float(src_ck.get("total_train_seconds", src_ck.get("train_seconds", 0.0)))
    if mode == "e2e" and cfg.e2e_px_grad_clip > 0:
        model.planner_px_grad_max = cfg.e2e_px_grad_clip * SMOOTH_L1_PULL_PER_CELL / HEAD_STRIDE
    return model, init_seconds


def train(mode: str, data: str | Path, out: str | Path, cfg: TrainConfig = TrainConfig(), init: str | None = None,
          resume: bool = True, progress: bool = True, text_encoder=None, limit: int | None = None,
          val_limit: int | None = 400, max_epochs: int | None = None) -> dict:
    """Train one model into `out` (checkpoint.pt, last.pt, metrics.csv, config.json); return its summary.

    With `max_epochs`, stop after that many epochs of this call (a later call resumes from last.pt)."""
    if mode not in MODES:
        raise TrainError(f"unknown mode {mode!r}; modes: {', '.join(MODES)}")
    if cfg.absent_batch < 0 or (cfg.absent_batch > 0) != cfg.goal_net.presence_head:
        raise TrainError(f"absent_batch {cfg.absent_batch} with presence_head {cfg.goal_net.presence_head}: the "
                         f"presence head is trained on absent commands, so both or neither (preset() sets both)")
    torch.set_num_threads(cfg.threads)
    torch.set_flush_denormal(True)  # trained weights make denormal intermediates: 15-20 % slower steps without
    data, out = Path(data), Path(out)
    manifest = read_manifest(data)
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.json").write_text(json.dumps({"mode": mode, "init": init, **asdict(cfg)}, indent=2))
    if text_encoder is None:
        from lego_drive.text import MiniLMEncoder

        text_encoder = MiniLMEncoder()
    t_load = time.perf_counter()
    tr = SplitTensors(data, "train", cfg, text_encoder, limit, absent=cfg.absent_batch > 0)
    va = SplitTensors(data, "val", cfg, text_encoder, val_limit, absent=cfg.absent_batch > 0)
    load_s = time.perf_counter() - t_load
    model, init_seconds = _initial_model(mode, cfg, init)
    phases = _epochs_plan(mode, cfg, init is not None)
    steps_per_epoch = math.ceil(len(tr) / cfg.batch)
    opts = _Optimizers.build(model, cfg, phases, steps_per_epoch)
    last = out / "last.pt"
    history, start, spent = _resume(last, model, mode, cfg, opts) if resume else ([], 0, 0.0)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(phases) * steps_per_epoch, initial=start * steps_per_epoch, desc=f"train {mode}",
                   unit="step")
    gen = torch.Generator().manual_seed(cfg.seed)
    for _ in range(start):
        torch.randperm(len(tr), generator=gen)  # the same order of batches as an uninterrupted run
    stop = len(phases) if max_epochs is None else min(len(phases), start + max_epochs)
    for epoch in range(start, stop):
        phase = phases[epoch]
        t0 = time.perf_counter()
        order = torch.randperm(len(tr), generator=gen)
        absent_order = _absent_order(tr, cfg, epoch, steps_per_epoch) if phase != "planner" else None
        sums: dict[str, float] = {}
        model.train()
        if phase == "planner":
            model.goal_net.eval()
        for k in range(steps_per_epoch):
            b, e = tr.batch(order[k * cfg.batch:(k + 1) * cfg.batch])
            absent = None if absent_order is None else tr.absent_batch(absent_order[k])
            loss, parts = _train_step(model, phase, b, e, cfg, opts, absent)
            for key, v in parts.items():
                sums[key] = sums.get(key, 0.0) + v
            if bar:
                bar.set_postfix(phase=phase, loss=f"{float(loss.detach()):.3f}")
                bar.update()
        spent += time.perf_counter() - t0
        history.append({"epoch": epoch, "phase": phase, **{k: round(v / steps_per_epoch, 5) for k, v in sums.items()},
                        **quick_val(model, va), "epoch_seconds": round(time.perf_counter() - t0, 1)})
        _write_csv(out / "metrics.csv", history)
        save_checkpoint(last, model, mode, cfg, {"epoch": epoch, "history": history, "train_seconds": spent,
                                                 "rng": torch.get_rng_state(), **opts.state()})
    if bar:
        bar.close()
    if stop < len(phases):
        return {"mode": mode, "epochs_done": stop, "epochs": len(phases), "resumable": str(last)}
    summary = {"mode": mode, "epochs": len(phases), "train_seconds": round(spent, 1),
               "total_train_seconds": round(spent + init_seconds, 1),
               "data_load_seconds": round(load_s, 1), "train_samples": len(tr), "init": init,
               "final": history[-1] if history else {}}
    save_checkpoint(out / "checkpoint.pt", model, mode, cfg, {
        "dataset_hash": manifest["content_hash"], "metrics": json.loads(json.dumps(history)),
        "train_seconds": round(spent, 1), "total_train_seconds": round(spent + init_seconds, 1),
        "summary": json.loads(json.dumps(summary))})
    return summary


def _write_csv(path: Path, rows: list[dict]) -> None:
    keys = sorted({k for r in rows for k in r}, key=lambda k: (k not in ("epoch", "phase"), k))
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)


def train_all(data: str | Path, out: str | Path, cfg: TrainConfig = TrainConfig(), progress: bool = True,
              modes: tuple[str, ...] = ("decoupled", "e2e", "cascade"), **kw) -> dict:
    """The shared goal module once, then each model from it (the cascade from scratch) into out/<mode>/."""
    from lego_drive.text import MiniLMEncoder

    te = kw.pop("text_encoder", None) or MiniLMEncoder()
    out = Path(out)
    res = {"goal": train("goal", data, out / "goal", cfg, progress=progress, text_encoder=te, **kw)}
    for m in modes:
        init = None if m == "cascade" else str(out / "goal" / "checkpoint.pt")
        res[m] = train(m, data, out / m, cfg, init=init, progress=progress, text_encoder=te, **kw)
    (out / "summary.json").write_text(json.dumps(res, indent=2))
    return res
