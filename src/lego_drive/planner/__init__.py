"""Differentiable Frenet-frame trajectory optimizer (Shrestha et al. 2023 form) and its helpers."""
from lego_drive.planner.optimizer import OptimizerConfig, PlanningProblem, Solution, TrajectoryOptimizer

__all__ = ["OptimizerConfig", "PlanningProblem", "Solution", "TrajectoryOptimizer"]
