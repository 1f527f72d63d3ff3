"""Perception: clouds in and out, filters, the table, the objects on it, and their
descriptions as bags of visual words (plus colour)."""

from perception.types import (ObjectCandidate, ObjectView, OrientedBox, Plane, PointCloud,
                              TablePlane, TableScene)

__all__ = ["ObjectCandidate", "ObjectView", "OrientedBox", "Plane", "PointCloud",
           "TablePlane", "TableScene"]
