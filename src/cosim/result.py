"""An episode's result: one dataclass, filled by the closed loop, serialised once (`to_dict`).

Fields that only some episodes have (the goal of an episode that never started, the
collision partner of one that had none) are None and left out of the dict, so results.jsonl
rows say what happened and nothing else.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields
from pathlib import Path

# result fields that measure the machine, not the episode: excluded when results are compared
TIMING_KEYS = ("wall_seconds", "loop_wall_seconds", "mean_plan_ms", "plan_ms_p50", "plan_ms_p99")
# what success was judged against: the scenario's steps, or the agent's reading of free text
JUDGED_AGAINST = ("scenario", "agent_understanding")
# "blocked": no progress for infractions.BLOCKED_AFTER_S; "crash": the suite's worker or agent died
TERMINATIONS = ("goal_reached", "timeout", "collision", "blocked", "agent_timeout", "refused", "step_ungroundable",
                "error", "crash")


def _opt(default=None):
    """A field left out of the dict while None."""
    return field(default=default, metadata={"omit_none": True})


def _after_loop():
    """A field written when the loop ends (None is a value then: "no obstacle was ever seen")."""
    return field(default=None, metadata={"after_loop": True})


@dataclass
class EpisodeResult:
    # what was run
    town: str
    command: str
    traffic: str
    weather: str
    seed: int
    agent: str
    transport: str
    track: str
    goal_hint: bool
    judged_against: str
    # how it ended
    success: bool = False
    success_2m: bool = False  # reached within 2 m (the paper's tighter radius)
    termination: str = "error"
    error: str = ""
    refusal: str | None = _opt()  # why the agent refused the command (only refused results carry it)
    traceback: str | None = _opt()
    final_goal_distance_m: float | None = None
    collisions: int = 0
    collided_with: list | None = _opt()
    offroad: bool = False
    sim_seconds: float = 0.0
    wall_seconds: float = 0.0
    loop_wall_seconds: float | None = _opt()
    # the command's steps and the goals grounded for them
    command_kind: str | None = _opt()
    paper_type: str | None = _opt()
    mode: str | None = _opt()
    steps: list | None = _opt()
    steps_completed: int | None = _opt()
    spawn: dict | None = _opt()  # {"lane", "pos_m"}
    goal: dict | None = _opt()  # the first goal: {"x_m", "y_m", "lane", "landmark"}
    goals: list | None = _opt()  # every goal, when there was more than one step
    passed_on_target_lane: bool | None = _opt()
    speed_near_goal_mps: float | None = _opt()
    # infractions and scores (cosim.infractions)
    red_light_runs: int | None = _opt()
    infractions: dict | None = _opt()
    route_completion: float | None = _opt()
    driving_score: float | None = _opt()
    min_obstacle_distance_m: float | None = _after_loop()  # centre to centre, over the observations
    # the agent
    n_plans: int | None = _opt()
    agent_reads_frames: bool | None = _opt()
    mean_plan_ms: float | None = _opt()
    plan_ms_p50: float | None = _opt()
    plan_ms_p99: float | None = _opt()
    rejected_messages: int | None = _opt()
    rejected_reasons: dict | None = _opt()
    # comfort (cosim.comfort)
    mean_abs_jerk_mps3: float | None = _opt()
    mean_abs_accel_mps2: float | None = _opt()
    mean_abs_lat_accel_mps2: float | None = _opt()
    mean_speed_mps: float | None = _opt()
    smoothness_mps2: float | None = _opt()
    video_frames: int | None = _opt()
    extra: dict = field(default_factory=dict)  # fields a caller adds (a suite's episode id)

    @staticmethod
    def of(cfg, agent: str, transport: str) -> "EpisodeResult":
        """The result of an episode about to run `cfg` (an EpisodeConfig): nothing has happened yet."""
        place = cfg.town if cfg.net is None else (cfg.net_name or Path(cfg.net).name)
        return EpisodeResult(place, cfg.command, cfg.traffic, cfg.weather, cfg.seed, agent, transport,
                             cfg.track or "privileged", cfg.goal_hint, cfg.judged_against)

    def to_dict(self) -> dict:
        out = {}
        loop_ran = self.n_plans is not None
        for f in fields(self):
            if f.name == "extra":
                continue
            v = getattr(self, f.name)
            if v is None and (f.metadata.get("omit_none") or (f.metadata.get("after_loop") and not loop_ran)):
                continue
            out[f.name] = v
        out.update(self.extra)
        return out
