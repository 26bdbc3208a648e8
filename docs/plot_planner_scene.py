"""Draw one solved scene in the Frenet frame (like the paper's Figure 5): docs/planner_scene.png."""
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import Ellipse, Rectangle  # noqa: E402

from lego_drive.planner import TrajectoryOptimizer  # noqa: E402
from lego_drive.planner.scenes import random_scenes  # noqa: E402


def main(out=Path(__file__).parent / "planner_scene.png", seed: int = 7):
    opt = TrajectoryOptimizer()
    prob, kinds = random_scenes(60, seed=seed)
    sol, free = opt(prob), opt(prob, iterations=0)
    # the first scene where the inequalities matter: minimum jerk collides, the optimizer does not
    active = (free.residuals["collision_m"] > 0.3) & (sol.max_violation < 0.05)
    i = int(active.nonzero()[0, 0]) if active.any() else 0
    fig, ax = plt.subplots(figsize=(11, 3.2))
    lo, hi = prob.lane[i].tolist()
    for y in (lo, hi):
        ax.axhline(y, color="k", lw=2)
    ax.axhline((lo + hi) / 2, color="k", lw=1, ls="--")
    cfg = opt.cfg
    for k in range(opt.max_obstacles):
        if prob.obstacle_mask[i, k] < 1:
            continue
        x, y, vx, vy, ln, w = prob.obstacles[i, k].tolist()
        for j, tt in enumerate((0.0, 3.0, 6.0)):
            cx, cy = x + vx * tt, y + vy * tt
            a = (ln + cfg.ego_length_m) / 2 + cfg.obstacle_margin_m
            b = (w + cfg.ego_width_m) / 2 + cfg.obstacle_margin_m
            ax.add_patch(Rectangle((cx - ln / 2, cy - w / 2), ln, w, color="tab:blue", alpha=0.9 - 0.3 * j))
            ax.add_patch(Ellipse((cx, cy), 2 * a, 2 * b, fill=False, ec="tab:blue", ls=":", alpha=0.8 - 0.25 * j))
    ax.add_patch(Rectangle((-cfg.ego_length_m / 2, prob.init[i, 1] - cfg.ego_width_m / 2), cfg.ego_length_m,
                           cfg.ego_width_m, color="tab:red"))
    ax.plot(free.x[i], free.y[i], color="0.6", lw=1.5, label="minimum jerk, no inequalities")
    ax.plot(sol.x[i], sol.y[i], color="tab:green", lw=2.5, label=f"optimizer, {cfg.iterations} iterations")
    ax.plot(prob.term[i, 0], prob.term[i, 1], "rx", ms=12, mew=3, label="goal (p_term)")
    ax.set_xlabel("s along the lane (m)")
    ax.set_ylabel("d (m)")
    ax.set_title(f"{kinds[i]}: max violation {float(sol.max_violation[i]):.3f}, jerk cost {float(sol.cost[i]):.2f}")
    ax.set_aspect("equal")
    ax.set_xlim(-15, max(90, float(prob.term[i, 0]) + 10))
    ax.set_ylim(lo - 2, hi + 2)
    ax.legend(loc="upper left", fontsize=8, ncol=3)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
