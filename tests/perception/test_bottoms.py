"""A container split by its own bottom is one object again; other clusters stay apart."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from graspling.errors import InvalidConfig
from graspling.perception import ClusteringConfig, DetectionConfig, detect_objects
from graspling.perception.bottoms import join_through_bottoms
from graspling.perception.prism import PrismConfig

CELL, REACH, HEIGHT, MIN_CELLS = 0.01, 0.04, 0.003, 9


def _grid(step=0.005, half=0.2):
    return np.mgrid[-half:half:step, -half:half:step].reshape(2, -1).T


def _ring_scene(bottom=0.005, gap=0.02):
    """The band's points (u, v, height) around a ring of radius 4.5-6 cm cut into two
    halves ``2 gap`` apart, with its inside ``bottom`` up; the halves' points and labels."""
    g = _grid()
    r = np.hypot(*g.T)
    heights = np.where(r < 0.03, bottom, 0.0)
    table = np.column_stack([g, heights])[(r < 0.03) | (r > 0.06)]
    ring = g[(r > 0.045) & (r < 0.06) & (np.abs(g[:, 0]) > gap)]
    return table, ring, (ring[:, 0] > 0).astype(np.int64)


def test_the_halves_of_a_container_around_its_bottom_are_joined():
    table, ring, halves = _ring_scene()
    labels, bottom, bottom_labels = join_through_bottoms(table, ring, halves, CELL, REACH,
                                                         HEIGHT, MIN_CELLS)
    assert set(labels.tolist()) == {0}
    # the bottom is the raised inside, and it joins the merged object
    assert np.all(table[bottom, 2] == 0.005) and len(bottom) == np.count_nonzero(table[:, 2] > 0)
    assert set(bottom_labels.tolist()) == {0}


def test_a_cluster_away_from_the_bottom_keeps_its_own_label_and_its_rank_by_size():
    table, ring, halves = _ring_scene()
    far = _grid()[:400] + np.array([0.1, 0.0])          # a larger object, 10 cm away
    far = far[np.hypot(*far.T) > 0.1][:200]
    # numbered by size: the far object 0, the halves 1 and 2
    points = np.vstack([ring, far])
    labels = np.concatenate([halves + 1, np.zeros(len(far), dtype=np.int64)])
    assert len(far) > len(ring) / 2 and len(ring) < 2 * len(far)
    new, bottom, bottom_labels = join_through_bottoms(table, points, labels, CELL, REACH, HEIGHT,
                                                      MIN_CELLS)
    joined = new[:len(ring)]
    assert len(set(joined.tolist())) == 1 and set(bottom_labels.tolist()) == set(joined.tolist())
    assert set(new[len(ring):].tolist()) == {1 - joined[0]}
    # the joined halves with their bottom outnumber the far object: they come first
    assert joined[0] == 0 and len(bottom) > 0


def test_a_bottom_at_the_table_s_height_joins_nothing():
    # the table seen between two objects, cut off from the rest, is no bottom
    table, ring, halves = _ring_scene(bottom=0.0)
    labels, bottom, _ = join_through_bottoms(table, ring, halves, CELL, REACH, HEIGHT,
                                             MIN_CELLS)
    assert np.array_equal(labels, halves) and len(bottom) == 0


def test_a_raised_patch_of_open_table_between_two_objects_joins_nothing():
    # two boxes 6 cm apart with a 3 mm warp of the table between them: the patch lies in
    # low table, not inside walls
    g = _grid()
    patch = (np.abs(g[:, 0]) < 0.03) & (np.abs(g[:, 1]) < 0.03)
    boxes = (np.abs(np.abs(g[:, 0]) - 0.06) < 0.025) & (np.abs(g[:, 1]) < 0.025)
    table = np.column_stack([g, np.where(patch, 0.004, 0.0)])[~boxes]
    objects = g[boxes]
    halves = (objects[:, 0] > 0).astype(np.int64)
    labels, bottom, _ = join_through_bottoms(table, objects, halves, CELL, REACH, HEIGHT,
                                             MIN_CELLS)
    assert np.array_equal(labels, halves) and len(bottom) == 0


def test_a_bottom_too_small_or_one_cluster_changes_nothing():
    table, ring, halves = _ring_scene()
    labels, bottom, _ = join_through_bottoms(table, ring, halves, CELL, REACH, HEIGHT, 200)
    assert np.array_equal(labels, halves) and len(bottom) == 0
    whole = np.zeros(len(ring), dtype=np.int64)
    labels, bottom, _ = join_through_bottoms(table, ring, whole, CELL, REACH, HEIGHT,
                                             MIN_CELLS)
    assert np.array_equal(labels, whole) and len(bottom) == 0


def test_a_bottom_inside_one_cluster_joins_it_when_asked():
    table, ring, halves = _ring_scene()
    whole = np.zeros(len(ring), dtype=np.int64)
    labels, bottom, bottom_labels = join_through_bottoms(table, ring, whole, CELL, REACH,
                                                         HEIGHT, MIN_CELLS, single=True)
    assert np.array_equal(labels, whole)
    assert len(bottom) == np.count_nonzero(table[:, 2] > 0) and set(bottom_labels.tolist()) == {0}
    # without merging, two halves keep their labels and the bottom stays with the table
    labels, bottom, _ = join_through_bottoms(table, ring, halves, CELL, REACH, HEIGHT,
                                             MIN_CELLS, merge=False, single=True)
    assert np.array_equal(labels, halves) and len(bottom) == 0
    # a cluster that does not enclose the raised patch does not take it
    one_half = ring[halves == 1]
    labels, bottom, _ = join_through_bottoms(table, one_half, np.zeros(len(one_half), np.int64),
                                             CELL, REACH, HEIGHT, MIN_CELLS, single=True)
    assert len(bottom) == 0


def test_convex_detection_gives_a_whole_bowl_its_bottom():
    rng = np.random.default_rng(3)
    cloud = _bowl_cloud(rng) + np.array([0.6, 0.0, -0.8])
    config = DetectionConfig(clustering=ClusteringConfig(method="convex", min_size=5))
    found = detect_objects(cloud, config, up=(0, 0, 1))
    assert len(found.objects) == 1
    points = found.objects[0].points - np.array([0.6, 0.0, -0.8])
    assert np.count_nonzero(points[:, 2] < 0.01) > 100


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(2, 5), st.floats(0.0, 0.008))
def test_joining_only_merges_whole_clusters(seed, n_clusters, bottom):
    """Whatever the input: a dropped point stays dropped, every old cluster lands in one
    new one, labels are 0..K'-1 by decreasing size, and the bottom points are distinct
    band points that are raised."""
    rng = np.random.default_rng(seed)
    table, ring, _ = _ring_scene(bottom=bottom)
    table = table + np.column_stack([np.zeros((len(table), 2)), rng.normal(0, 0.001, len(table))])
    labels = rng.integers(-1, n_clusters, len(ring))
    labels[:n_clusters] = np.arange(n_clusters)
    # numbered by decreasing size, as the segmentation gives them
    rank = np.argsort(np.argsort(-np.bincount(labels[labels >= 0]), kind="stable"))
    labels = np.where(labels >= 0, rank[np.maximum(labels, 0)], -1)
    new, points, point_labels = join_through_bottoms(table, ring, labels, CELL, REACH,
                                                     HEIGHT, MIN_CELLS)
    assert np.array_equal(new < 0, labels < 0)
    for k in range(n_clusters):
        assert len(np.unique(new[labels == k])) == 1
    sizes = np.bincount(np.concatenate([new[new >= 0], point_labels]))
    assert np.all(sizes > 0) and np.all(np.diff(sizes) <= 0)
    assert len(np.unique(points)) == len(points)
    assert set(point_labels.tolist()) <= set(new[new >= 0].tolist())


def _bowl_cloud(rng, bottom=0.006):
    """A table at z = 0 seen from above and in front (-x), with a flared bowl 11 cm
    across: the outside of its near wall, the inside of its far wall and its bottom."""
    g = rng.uniform(-0.25, 0.25, (40_000, 2))
    r = np.hypot(*g.T)
    table = np.column_stack([g, rng.normal(0, 0.0015, len(g))])[r > 0.058]
    angle = rng.uniform(-np.pi, np.pi, 12_000)
    z = rng.uniform(0.0, 0.05, len(angle))
    radius = 0.03 + 0.5 * z             # the wall flares out from a 3 cm foot
    wall = np.column_stack([radius * np.cos(angle), radius * np.sin(angle), z])
    near = np.cos(angle) < -0.2
    # the camera sees the near wall's outside above 3.5 cm, the far wall's inside and the
    # bottom but for the strip behind the near wall (3 cm and more from that wall)
    seen_wall = wall[(near & (z > 0.035)) | (~near & (np.cos(angle) > 0.3))]
    b = rng.uniform(-0.03, 0.03, (4000, 2))
    floor = np.column_stack([b, bottom + rng.normal(0, 0.0015, len(b))])[
        (np.hypot(*b.T) < 0.03) & (b[:, 0] > -0.01)]
    return np.vstack([table, seen_wall, floor])


def test_detection_finds_a_bowl_whose_bottom_lies_in_the_table_band():
    rng = np.random.default_rng(3)
    # in the sensor's frame: the camera 0.8 m above the table, 0.6 m before the bowl (-x)
    cloud = _bowl_cloud(rng) + np.array([0.6, 0.0, -0.8])
    config = DetectionConfig(clustering=ClusteringConfig(min_size=5))
    found = detect_objects(cloud, config, up=(0, 0, 1))
    assert len(found.objects) == 1
    points = found.objects[0].points - np.array([0.6, 0.0, -0.8])
    # the whole bowl, from its near wall to its far one, bottom included
    assert points[:, 0].min() < -0.04 and points[:, 0].max() > 0.04
    assert np.count_nonzero(points[:, 2] < 0.01) > 100
    # without the join, the same cloud gives the two walls apart
    apart = detect_objects(cloud, DetectionConfig(
        clustering=ClusteringConfig(min_size=5), prism=PrismConfig(bottom_height=None)),
        up=(0, 0, 1))
    assert len(apart.objects) == 2


@pytest.mark.parametrize("kwargs", [dict(bottom_height=0.0),
                                    dict(bottom_height=-0.001), dict(bottom_reach=0.0),
                                    dict(bottom_min_cells=0),
                                    dict(bottom_min_cells=True), dict(bottom_min_cells=2.5)])
def test_a_bad_bottom_setting_is_a_named_error(kwargs):
    with pytest.raises(InvalidConfig, match="bottom"):
        PrismConfig(**kwargs)


def test_the_bottom_patches_are_the_raised_inside_whatever_the_clusters():
    from graspling.perception.bottoms import bottom_patches

    table, ring, _ = _ring_scene()
    patches = bottom_patches(table, ring, CELL, HEIGHT, MIN_CELLS)
    assert len(patches) == 1
    np.testing.assert_array_equal(np.sort(patches[0]), np.flatnonzero(table[:, 2] > 0))
    assert bottom_patches(_ring_scene(bottom=0.0)[0], ring, CELL, HEIGHT, MIN_CELLS) == []
