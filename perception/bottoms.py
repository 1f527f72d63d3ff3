"""Containers split by their own bottom: one object again.

The prism keeps the points at least ``PrismConfig.min_height`` (1 cm) above the
table, and the table's RANSAC band takes what lies lower. The inside bottom of a
bowl, a tray or a dish lies lower: a few millimetres above the table. Seen from
above and in front, such a container's visible points are then its near wall and
its far wall (with the part of the inside above the band), two clusters more than
the clustering tolerance apart, while the bottom between them went to the table.

What tells the bottom from the table is that it stands above the plane by its
thickness, and that the camera sees it through the container's opening, inside the
walls. So, on a raster of the band's points in the plane (cells one voxel wide):

1. a cell is raised when its points stand on average at least ``bottom_height``
   above the plane; the raised cells are split into 8-connected patches (on the
   open table, noise raises a cell here and there, not a patch);
2. a patch is a bottom when it covers at least ``bottom_min_cells`` cells, is more
   than two cells wide somewhere (not the ring of voxels at an object's foot, which
   mix its lowest centimetre with the table), and at most half the cells around it
   are low table (the open table's raised patches, from noise or a slight warp, lie
   in low table; a bottom lies in its walls and the cells they hide);
3. the clusters that come, in the plane, within the clustering tolerance of a
   bottom, or within ``reach`` of it on the camera's side, are one object when the
   bottom lies inside the convex hull of their points: they are merged, and the
   bottom's points join it. The reach on the camera's side is wider, because the
   camera does not see the strip of the bottom behind the near wall, nor the inside
   of that wall: the near wall's top lies as far from the visible bottom as its
   height hides (2.5-3.2 cm for the development set's 5 cm bowl seen from about 45
   degrees, ``scripts/bottom_gaps.py``). A neighbour beside or behind a container
   (a book holder against a cup, in rendered clutter) joins only if it touches the bottom within
   the tolerance.

A bottom that meets a single cluster is left to the table by the Euclidean
clustering: that object was not split, and its points stay as the segmentation gave
them. The convex segmentation joins containers by its own rules, so there the
bottoms merge no segments; a bottom that one segment alone comes near, inside that
segment's hull (a bowl, a plate or a tray it found whole), joins it instead
(``single``), so that the object is its walls and its bottom, as labelled in the
scenes. A bottom that a second segment also touches (fruit in a bowl) stays with
the table. The join works on the
clusters the segmentation kept: a wall fragment smaller than the clusters' minimum
size is not there to be joined, and the merged object is not held to their maximum
size (the detection constraints judge its box afterwards).
"""

from __future__ import annotations

import numpy as np

#: cells of the raster, when the detection does not downsample (m)
DEFAULT_CELL = 0.01
#: the largest share of low table cells around a bottom: the open table's raised
#: patches (noise, a slight warp) lie in low table; a bottom lies in its walls, with
#: low table only where the walls' own lowest voxels leave a gap
MAX_LOW_BORDER = 0.5
#: the least share of a bottom's cells inside the hull of the clusters it joins
MIN_ENCLOSED = 0.8


def _enclosed(region_cells: np.ndarray, object_cells: np.ndarray) -> bool:
    """Whether at least :data:`MIN_ENCLOSED` of the cells lie inside the convex hull of
    the objects' cells (all in raster units)."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = ConvexHull(np.unique(object_cells, axis=0).astype(np.float64))
    except (QhullError, ValueError):
        return False
    inside = (region_cells @ hull.equations[:, :2].T + hull.equations[:, 2]).max(axis=1) <= 0.5
    return bool(inside.mean() >= MIN_ENCLOSED)


def _bottoms(uvh_table: np.ndarray, uv_objects: np.ndarray, cell: float, bottom_height: float,
             min_cells: int) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """Steps 1 and 2 of the module on a raster of cells ``cell`` wide that covers the
    band's and the objects' points: the raster's corner, each band point's cell and,
    per bottom, the indices of its band points."""
    from scipy import ndimage

    uv = np.asarray(uvh_table[:, :2], dtype=np.float64)
    both = np.vstack([uv, np.asarray(uv_objects, dtype=np.float64).reshape(-1, 2)])
    lo = both.min(axis=0) - 2 * cell
    cells = np.floor((uv - lo) / cell).astype(np.int64)
    shape = tuple(int(v) for v in np.floor((both.max(axis=0) - lo) / cell) + 3)
    flat = cells[:, 0] * shape[1] + cells[:, 1]
    # each cell's mean height: raised cells stand a bottom's thickness above the plane
    counts = np.bincount(flat, minlength=shape[0] * shape[1]).reshape(shape)
    sums = np.bincount(flat, weights=np.asarray(uvh_table[:, 2], dtype=np.float64),
                       minlength=shape[0] * shape[1]).reshape(shape)
    occupied = counts > 0
    raised = occupied & (sums >= bottom_height * np.maximum(counts, 1))
    low = occupied & ~raised
    eight = np.ones((3, 3), dtype=bool)
    regions, n_regions = ndimage.label(raised, structure=eight)
    if n_regions == 0:
        return lo, cells, []
    sizes = np.bincount(regions.ravel(), minlength=n_regions + 1)
    wide = np.bincount(regions[ndimage.binary_erosion(raised, structure=eight)],
                       minlength=n_regions + 1) > 0
    region_of = regions[cells[:, 0], cells[:, 1]]
    members = []
    for k in np.flatnonzero((sizes >= min_cells) & wide):
        if k == 0:
            continue
        region = regions == k
        border = ndimage.binary_dilation(region, structure=eight) & ~region
        # the open table's raised patches lie in low table; a bottom in the walls
        if low[border].mean() <= MAX_LOW_BORDER:
            members.append(np.flatnonzero(region_of == k))
    return lo, cells, members


def bottom_patches(uvh_table: np.ndarray, uv_objects: np.ndarray, cell: float,
                   bottom_height: float, min_cells: int) -> list[np.ndarray]:
    """The bottoms among the table band's points (steps 1 and 2 of the module): one
    array of indices into ``uvh_table`` per bottom, whatever clusters lie around it.
    ``uv_objects`` only widens the raster to the objects' points."""
    if len(uvh_table) == 0:
        return []
    return _bottoms(uvh_table, uv_objects, cell, bottom_height, min_cells)[2]


def join_through_bottoms(uvh_table: np.ndarray, uv_objects: np.ndarray, labels: np.ndarray,
                         cell: float, reach: float, bottom_height: float,
                         min_cells: int, near: float | None = None,
                         viewer: np.ndarray | None = None, merge: bool = True,
                         single: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Merge the clusters joined by a container's bottom (see the module).

    Parameters
    ----------
    uvh_table
        ``(T, 3)`` the table band's points in the plane frame: ``u, v`` in the plane
        and height above it.
    uv_objects
        ``(N, 2)`` the segmented points above the table, in the plane.
    labels
        ``(N,)`` their cluster labels, ``-1`` for points in no cluster.
    cell
        Raster cell (m), about the voxel size of the points.
    reach, near, viewer
        How near a cluster must come to a bottom (m, in the plane): within ``near``
        (default ``reach``) in any direction, and within ``reach`` on the side of the
        ``viewer`` (the camera's ``(u, v)`` in the plane), where the near wall hides a
        strip of the bottom. A neighbour beside or behind the container is not
        joined unless it touches the bottom within ``near``.
    bottom_height, min_cells
        The least mean height (m) and size (cells) of a bottom.
    merge
        Whether the clusters that one bottom joins are merged (with the bottom's
        points); False leaves such bottoms to the table, for a segmentation that
        parts containers by its own rules.
    single
        Whether a bottom that meets one cluster only, inside that cluster's hull, joins
        it: the container was not split, but its bottom is still its own (the whole
        inside of a bowl or a plate, not only its walls).

    Returns
    -------
    labels
        The new labels of the ``N`` points: merged clusters share one label; labels
        stay ``0..K'-1`` numbered by decreasing size, ``-1`` unchanged.
    bottom
        Indices into ``uvh_table`` of the points that joined an object.
    bottom_labels
        Their labels (in the new numbering).

    Examples
    --------
    Two halves of a ring, 4 cm apart, with its bottom (the 109 points within 3 cm of
    its centre) 5 mm up between them:

    >>> import numpy as np
    >>> g = np.mgrid[-0.2:0.2:0.005, -0.2:0.2:0.005].reshape(2, -1).T
    >>> r = np.hypot(*g.T)
    >>> table = np.column_stack([g, np.where(r < 0.03, 0.005, 0.0)])[(r < 0.03) | (r > 0.06)]
    >>> ring = g[(r > 0.045) & (r < 0.06) & (np.abs(g[:, 0]) > 0.02)]
    >>> halves = (ring[:, 0] > 0).astype(np.int64)
    >>> new, bottom, _ = join_through_bottoms(table, ring, halves, 0.01, 0.04, 0.003, 9)
    >>> sorted(set(new.tolist())), len(bottom)
    ([0], 109)
    """
    from scipy.spatial import cKDTree

    labels = np.asarray(labels, dtype=np.int64)
    empty = np.zeros(0, dtype=np.int64)
    n_clusters = int(labels.max()) + 1 if len(labels) else 0
    if n_clusters < (1 if single else 2) or len(uvh_table) == 0:
        return labels, empty, empty
    lo, cells, patches = _bottoms(uvh_table, uv_objects, cell, bottom_height, min_cells)
    if not patches:
        return labels, empty, empty
    # the clusters within reach of each bottom, in the plane, point to point
    near = reach if near is None else min(near, reach)
    uv_objects = np.asarray(uv_objects, dtype=np.float64)
    object_cells = np.floor((uv_objects - lo) / cell).astype(np.int64)
    parent = np.arange(n_clusters)

    def root(k: int) -> int:
        while parent[k] != k:
            parent[k] = parent[parent[k]]
            k = int(parent[k])
        return k

    joined_bottoms = []
    for members in patches:
        points = uvh_table[members, :2]
        # the objects' points in the bottom's box grown by the reach, then their
        # distances from the bottom's points
        box = (labels >= 0) & np.all((uv_objects >= points.min(axis=0) - reach)
                                     & (uv_objects <= points.max(axis=0) + reach), axis=1)
        candidates = np.flatnonzero(box)
        distance = cKDTree(points).query(uv_objects[candidates], distance_upper_bound=reach)[0]
        # a cluster whose nearest point lies within ``near`` touches in any direction;
        # one within the reach only when its points there lie, on average, toward
        # the camera (within 60 degrees of its side), where the near wall stands
        centre = points.mean(axis=0)
        towards = None if viewer is None else np.asarray(viewer, dtype=np.float64) - centre
        touched = []
        for label in np.unique(labels[candidates[np.isfinite(distance)]]):
            mine = labels[candidates] == label
            nearest = int(np.argmin(np.where(mine, distance, np.inf)))
            gap = float(distance[nearest])
            if gap <= near:
                touched.append(int(label))
            elif towards is not None and gap <= reach:
                offset = (uv_objects[candidates[mine & np.isfinite(distance)]] - centre).mean(axis=0)
                cosine = float(offset @ towards) / max(
                    float(np.linalg.norm(offset) * np.linalg.norm(towards)), 1e-12)
                if cosine >= 0.5:
                    touched.append(int(label))
        touched = np.array(touched, dtype=np.int64)
        if not (len(touched) == 1 and single or len(touched) >= 2 and merge):
            continue
        if not _enclosed(np.unique(cells[members], axis=0), object_cells[np.isin(labels, touched)]):
            continue
        first = root(int(touched[0]))
        for other in touched[1:]:
            parent[root(int(other))] = first
        joined_bottoms.append((members, int(touched[0])))
    if not joined_bottoms:
        return labels, empty, empty
    roots = np.array([root(k) for k in range(n_clusters)])
    merged = np.where(labels >= 0, roots[np.maximum(labels, 0)], -1)
    bottom = np.concatenate([members for members, _ in joined_bottoms])
    bottom_roots = np.concatenate([np.full(len(members), roots[first], dtype=np.int64)
                                   for members, first in joined_bottoms])
    # renumber by decreasing size (the bottoms counted), as the clusters were
    size = np.bincount(np.concatenate([merged[merged >= 0], bottom_roots]), minlength=n_clusters)
    order = np.lexsort((np.arange(n_clusters), -size))
    rank = np.full(n_clusters, -1, dtype=np.int64)
    present = order[size[order] > 0]
    rank[present] = np.arange(len(present))
    new = np.where(merged >= 0, rank[np.maximum(merged, 0)], -1)
    return new, bottom, rank[bottom_roots]
