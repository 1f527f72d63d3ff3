"""Grasping: the bounding-box heuristic planner (object frame, three strategies,
Algorithm 1). Pure geometry, no simulator."""

from .config import GraspConfig
from .frame import matrix_from_quaternion, object_frame, quaternion_from_matrix
from .planner import centroid_top_grasp, plan_grasps, require_grasp
from .strategies import FALLBACK_ORDER, select_strategy
from .types import Grasp, GraspPlan, GraspStrategy, ObjectFrame

__all__ = ["FALLBACK_ORDER", "Grasp", "GraspConfig", "GraspPlan", "GraspStrategy",
           "ObjectFrame", "centroid_top_grasp", "matrix_from_quaternion", "object_frame",
           "plan_grasps", "quaternion_from_matrix", "require_grasp", "select_strategy"]
