"""Grasping: the bounding-box heuristic planner (object frame, three strategies,
Algorithm 1), the feasibility checks against the hand's geometry and an antipodal
sampler as a second planner. Pure geometry, no simulator."""

from .antipodal import AntipodalConfig, plan_antipodal
from .config import GraspConfig
from .feasibility import Feasibility, ObjectModel, check_grasp, check_grasps
from .hand import HandGeometry
from .frame import matrix_from_quaternion, object_frame, quaternion_from_matrix
from .planner import centroid_top_grasp, plan_grasps, require_grasp
from .strategies import FALLBACK_ORDER, select_strategy
from .terms import GraspTerms
from .types import Grasp, GraspPlan, GraspStrategy, ObjectFrame

__all__ = ["FALLBACK_ORDER", "AntipodalConfig", "Feasibility", "Grasp", "GraspConfig",
           "GraspPlan", "GraspStrategy", "GraspTerms", "HandGeometry", "ObjectFrame", "ObjectModel",
           "centroid_top_grasp", "check_grasp", "check_grasps", "plan_antipodal", "matrix_from_quaternion", "object_frame",
           "plan_grasps", "quaternion_from_matrix", "require_grasp", "select_strategy"]
