"""Simulation: the pybullet world, the JACO-style arm and hand, the RGB-D camera, the object library and the dataset renderer.

Frames: world z up, the table top is the plane z = 0, the arm's base at the origin
facing +x, objects in front of it; camera poses are ``T_world_camera`` of the
optical frame (x right, y down, z forward). See :mod:`graspling.sim.world` and :mod:`graspling.sim.camera`.
"""

from .camera import (Camera, CameraConfig, NoiseConfig, RGBDFrame, back_project,
                        depth_buffer_to_metres, look_at, structured_light_noise, transform_cloud)
from .objects import (ObjectLibrary, ObjectSpec, builtin_library, folder_library, load_library,
                         pybullet_library)
from .render import RenderConfig, builtin_dataset, render_dataset, viewpoints
from .world import PlacedObject, TabletopWorld, WorldConfig
# the arm, its hand and the robot interface
from .arm import TOP_DOWN, ArmConfig, JacoArm, MotionRecord
from .hand import ClosingResult, FingerResult, HandConfig, JacoHand
from .motion import JointTrajectory, MotionLimits, PathTrajectory, plan_joint_motion, plan_path_motion
from .robot import ExecutionResult, FailureReason, GraspStage, RobotConfig, SimulatedRobot

__all__ = ["Camera", "CameraConfig", "NoiseConfig", "ObjectLibrary", "ObjectSpec", "PlacedObject",
           "RGBDFrame", "RenderConfig", "TabletopWorld", "WorldConfig", "back_project",
           "builtin_dataset", "builtin_library", "depth_buffer_to_metres", "folder_library",
           "load_library", "look_at", "pybullet_library", "render_dataset", "structured_light_noise",
           "transform_cloud", "viewpoints",
           "TOP_DOWN", "ArmConfig", "JacoArm", "MotionRecord", "ClosingResult", "FingerResult",
           "HandConfig", "JacoHand", "JointTrajectory", "MotionLimits", "PathTrajectory",
           "plan_joint_motion", "plan_path_motion",
           "ExecutionResult", "FailureReason", "GraspStage", "RobotConfig", "SimulatedRobot"]
