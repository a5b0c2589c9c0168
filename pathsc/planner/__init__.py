"""The UGV's planner: stages that turn a received map into a route and the next δ_k."""

from pathsc.planner.ugv import PlannerConfig, PlanResult, UgvPlanner, planner_stages

__all__ = ["PlanResult", "PlannerConfig", "UgvPlanner", "planner_stages"]
