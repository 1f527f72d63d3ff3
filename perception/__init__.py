"""Perception: clouds in and out, filters, the table, the objects on it, and their
descriptions as bags of visual words (plus colour).

The detection chain of Sect. 5 of the Naive Bayes paper is one call::

    from perception import read_cloud, detect_objects
    scene = detect_objects(read_cloud("scene.pcd"))
    for obj in scene.objects:
        print(obj.cluster_id, len(obj.cloud), obj.box.extent)

and an object's view is ``describe_object(obj, dictionary)`` with a
:class:`VisualWordDictionary` fitted on a pool of spin images
(``spin_image_pool(objects)``).
"""

from perception.boxes import table_aligned_box
from perception.color import color_histogram
from perception.clustering import ClusteringConfig, euclidean_clusters
from perception.constraints import ConstraintConfig
from perception.convex import ConvexSegmentationConfig, convex_segments, segment_convex
from perception.describe import describe_object, spin_image_pool
from perception.detection import DetectionConfig, detect_objects, scene_labels
from perception.dictionary import VisualWordDictionary
from perception.io import read_cloud, write_cloud
from perception.preprocess import PreprocessConfig, preprocess, voxel_grid
from perception.prism import PrismConfig, TableHull, prism_mask, table_hull
from perception.spin_images import (DescriptorConfig, SpinImages, compute_spin_images,
                                    estimate_normals, spin_images, spin_images_reference,
                                    voxel_keypoints)
from perception.synthetic import SceneObject, SyntheticScene, moved, tabletop_scene
from perception.table import TableConfig, TableFit, find_table
from perception.tracking import ObjectTracker, TrackingConfig, TrackUpdate
from perception.types import (ObjectCandidate, ObjectView, OrientedBox, Plane, PointCloud,
                              TablePlane, TableScene)

__all__ = ["ClusteringConfig", "ConstraintConfig", "ConvexSegmentationConfig", "DescriptorConfig",
           "DetectionConfig", "ObjectCandidate", "ObjectTracker", "ObjectView", "OrientedBox",
           "Plane", "PointCloud", "PreprocessConfig", "PrismConfig", "SceneObject", "SpinImages",
           "SyntheticScene", "TableConfig", "TableFit", "TableHull", "TablePlane", "TableScene",
           "TrackUpdate", "TrackingConfig", "VisualWordDictionary", "color_histogram",
           "compute_spin_images", "convex_segments", "describe_object", "detect_objects",
           "estimate_normals", "euclidean_clusters", "find_table", "moved", "preprocess",
           "prism_mask", "read_cloud", "scene_labels", "segment_convex", "spin_image_pool",
           "spin_images", "spin_images_reference", "table_aligned_box", "table_hull",
           "tabletop_scene", "voxel_grid", "voxel_keypoints", "write_cloud"]
