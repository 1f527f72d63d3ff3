"""An object view as the paper represents it (Sect. 5): the histogram of visual
words of its spin images, plus an HSV colour histogram."""

from __future__ import annotations

from typing import Iterable

import numpy as np

from graspling.errors import InvalidInput
from .color import color_histogram
from .dictionary import VisualWordDictionary
from .spin_images import DescriptorConfig, compute_spin_images
from .types import ObjectCandidate, ObjectView, PointCloud


def describe_object(obj: ObjectCandidate | PointCloud | np.ndarray,
                    dictionary: VisualWordDictionary | None,
                    config: DescriptorConfig | None = None,
                    color_bins: int | tuple[int, int, int] = (8, 4, 4),
                    track_id: int | None = None, is_key_view: bool = True) -> ObjectView:
    """Describe one object: keypoints, spin images, word histogram, colour histogram.

    Parameters
    ----------
    obj : ObjectCandidate, PointCloud or (N, 3) array
    dictionary : VisualWordDictionary or None
        A fitted dictionary; with ``None`` the view has an empty histogram (length
        0) and keeps its spin images, which is what a dictionary pool is made of.
    config : DescriptorConfig, optional
    color_bins : bins of the HSV histogram (only when the cloud has colours)

    Returns
    -------
    ObjectView

    Raises
    ------
    EmptyCloud
        The object has no finite point.
    NotFitted
        The dictionary was never fitted.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(1)
    >>> pts = np.c_[rng.uniform(-0.04, 0.04, (500, 2)), rng.uniform(0.99, 1.0, 500)]
    >>> view = describe_object(pts, None)
    >>> view.histogram.shape, view.spin_images.shape[1]
    ((0,), 45)
    """
    config = config or DescriptorConfig()
    candidate = obj if isinstance(obj, ObjectCandidate) else None
    cloud = obj.cloud if candidate is not None else PointCloud.from_any(obj)
    keypoints, images = compute_spin_images(cloud, config)
    if dictionary is None:
        histogram = np.zeros(0)
    elif isinstance(dictionary, VisualWordDictionary):
        histogram = dictionary.transform(images)
    else:
        raise InvalidInput(f"dictionary must be a VisualWordDictionary, got {type(dictionary).__name__}")
    colors = None
    if cloud.colors is not None:
        if np.isfinite(cloud.points).all() and np.isfinite(cloud.colors).all():
            colors = color_histogram(cloud.colors, color_bins)   # the usual case, no copy
        else:
            finite = np.isfinite(cloud.points).all(axis=1) & np.isfinite(cloud.colors).all(axis=1)
            if finite.any():
                colors = color_histogram(cloud.colors[finite], color_bins)
    if track_id is None and candidate is not None:
        track_id = candidate.track_id
    return ObjectView(histogram, candidate, images, keypoints, colors, track_id, is_key_view)


def spin_image_pool(objects: Iterable[ObjectCandidate | PointCloud | np.ndarray],
                    config: DescriptorConfig | None = None) -> np.ndarray:
    """Stack the spin images of many objects: the feature pool the dictionary is
    clustered from (Sect. 4, "object exploration")."""
    config = config or DescriptorConfig()
    images = [compute_spin_images(o.cloud if isinstance(o, ObjectCandidate) else o, config).spin_images
              for o in objects]
    if not images:
        return np.zeros((0, config.n_bins))
    return np.vstack(images)
