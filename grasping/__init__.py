"""Grasping: the bounding-box heuristic planner (object frame, three strategies,
Algorithm 1). Pure geometry, no simulator."""

from grasping.types import Grasp, GraspPlan, GraspStrategy, ObjectFrame

__all__ = ["Grasp", "GraspPlan", "GraspStrategy", "ObjectFrame"]
