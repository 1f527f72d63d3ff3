"""Perception: clouds in and out, filters, the table, the objects on it, and their
descriptions as bags of visual words (plus colour).

The detection chain of Sect. 5 of the Naive Bayes paper is one call::

    from . import read_cloud, detect_objects
    scene = detect_objects(read_cloud("scene.pcd"))
    for obj in scene.objects:
        print(obj.cluster_id, len(obj.cloud), obj.box.extent)

and an object's view is ``describe_object(obj, dictionary)`` with a
:class:`VisualWordDictionary` fitted on a pool of spin images
(``spin_image_pool(objects)``).
"""

from .boxes import table_aligned_box
from .color import color_histogram
from .clustering import ClusteringConfig, euclidean_clusters
from .constraints import ConstraintConfig
from .convex import ConvexSegmentationConfig, convex_segments, segment_convex
from .describe import describe_object, spin_image_pool
from .detection import DetectionConfig, detect_objects, scene_labels
from .dictionary import VisualWordDictionary
from .io import read_cloud, write_cloud
from .preprocess import PreprocessConfig, preprocess, voxel_grid
from .prism import PrismConfig, TableHull, prism_mask, table_hull
from .spin_images import (DescriptorConfig, SpinImages, compute_spin_images,
                                    estimate_normals, spin_images, spin_images_reference,
                                    voxel_keypoints)
from .synthetic import (SceneObject, SyntheticScene, box_surface, cylinder_surface, moved,
                        plate_surface, tabletop_scene)
from .table import TableConfig, TableFit, find_table
from .threads import limit_threads, set_thread_limit, thread_limit
from .tracking import ObjectTracker, TrackingConfig, TrackUpdate
from .types import (ObjectCandidate, ObjectView, OrientedBox, Plane, PointCloud,
                              TablePlane, TableScene)

__all__ = ["ClusteringConfig", "ConstraintConfig", "ConvexSegmentationConfig",
           "DescriptorConfig", "DetectionConfig", "ObjectCandidate", "ObjectTracker",
           "ObjectView", "OrientedBox", "Plane", "PointCloud", "PreprocessConfig",
           "PrismConfig", "SceneObject", "SpinImages", "SyntheticScene", "TableConfig",
           "TableFit", "TableHull", "TablePlane", "TableScene", "TrackUpdate",
           "TrackingConfig", "VisualWordDictionary", "box_surface", "color_histogram",
           "compute_spin_images", "convex_segments", "cylinder_surface", "describe_object",
           "detect_objects", "estimate_normals", "euclidean_clusters", "find_table",
           "limit_threads", "moved", "plate_surface", "preprocess", "prism_mask", "read_cloud",
           "scene_labels", "segment_convex", "set_thread_limit", "spin_image_pool",
           "spin_images", "spin_images_reference", "table_aligned_box", "table_hull",
           "tabletop_scene", "thread_limit", "voxel_grid", "voxel_keypoints", "write_cloud"]
