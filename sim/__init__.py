"""Simulation: the pybullet world, the JACO-style arm and hand, the RGB-D camera, the object library and the dataset renderer.

Frames: world z up, the table top is the plane z = 0, the arm's base at the origin
facing +x, objects in front of it; camera poses are ``T_world_camera`` of the
optical frame (x right, y down, z forward). See :mod:`sim.world` and :mod:`sim.camera`.
"""

from sim.camera import (Camera, CameraConfig, NoiseConfig, RGBDFrame, back_project,
                        depth_buffer_to_metres, look_at, structured_light_noise, transform_cloud)
from sim.objects import (ObjectLibrary, ObjectSpec, builtin_library, folder_library, load_library,
                         pybullet_library)
from sim.render import RenderConfig, builtin_dataset, render_dataset, viewpoints
from sim.world import PlacedObject, TabletopWorld, WorldConfig

__all__ = ["Camera", "CameraConfig", "NoiseConfig", "ObjectLibrary", "ObjectSpec", "PlacedObject",
           "RGBDFrame", "RenderConfig", "TabletopWorld", "WorldConfig", "back_project",
           "builtin_dataset", "builtin_library", "depth_buffer_to_metres", "folder_library",
           "load_library", "look_at", "pybullet_library", "render_dataset", "structured_light_noise",
           "transform_cloud", "viewpoints"]
