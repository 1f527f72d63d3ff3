"""Perception: clouds in and out, filters, the table, the objects on it, and their
descriptions as bags of visual words (plus colour).

The detection chain of Sect. 5 of the Naive Bayes paper is one call::

    from perception import read_cloud, detect_objects
    scene = detect_objects(read_cloud("scene.pcd"))
    for obj in scene.objects:
        print(obj.cluster_id, len(obj.cloud), obj.box.extent)
"""

from perception.boxes import table_aligned_box
from perception.clustering import ClusteringConfig, euclidean_clusters
from perception.constraints import ConstraintConfig
from perception.detection import DetectionConfig, detect_objects
from perception.io import read_cloud, write_cloud
from perception.preprocess import PreprocessConfig, preprocess, voxel_grid
from perception.prism import PrismConfig, TableHull, prism_mask, table_hull
from perception.synthetic import SyntheticScene, tabletop_scene
from perception.table import TableConfig, TableFit, find_table
from perception.types import (ObjectCandidate, ObjectView, OrientedBox, Plane, PointCloud,
                              TablePlane, TableScene)

__all__ = ["ClusteringConfig", "ConstraintConfig", "DetectionConfig", "ObjectCandidate",
           "ObjectView", "OrientedBox", "Plane", "PointCloud", "PreprocessConfig", "PrismConfig",
           "SyntheticScene", "TableConfig", "TableFit", "TableHull", "TablePlane", "TableScene",
           "detect_objects", "euclidean_clusters", "find_table", "prism_mask", "preprocess",
           "read_cloud", "table_aligned_box", "table_hull", "tabletop_scene", "voxel_grid",
           "write_cloud"]
