"""The hand checks: swept volume against the cloud and the table, every finger
meeting the object, quality terms; the checked planner and the antipodal sampler."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from graspling.errors import InvalidConfig
from graspling.grasping import (AntipodalConfig, GraspConfig, GraspStrategy, HandGeometry,
                                ObjectModel, centroid_top_grasp, check_grasp, plan_antipodal,
                                plan_grasps)
from graspling.grasping.feasibility import CLEARANCE_SCALE
from graspling.grasping.planner import _prepare, _table_height, friction_demands
from graspling.grasping.strategies import rim_candidates
from graspling.perception.synthetic import (bowl_surface, box_surface, cylinder_surface,
                                           lying_cylinder_surface, plate_surface)
from graspling.perception.types import TablePlane

TABLE = TablePlane(normal=[0.0, 0.0, 1.0], offset=0.0)
JACO = GraspConfig.for_jaco()


def model_of(points, config=JACO):
    config, frame, local, reason = _prepare(points, TABLE, (0.0, 0.0, 0.0), config)
    assert reason is None
    return ObjectModel(frame, local, _table_height(frame, local, TABLE), config.hand)


def test_hand_opening_and_paths_follow_the_finger_geometry():
    hand = HandGeometry()
    # the open distal joints are about 13 cm apart: the pads leave a 12 cm gap (Sect. 7)
    assert 0.11 < hand.max_opening < 0.125
    theta = np.linspace(0.0, hand.proximal_limit, 20)
    tips = np.array([hand.fingertip(0, t) for t in theta])
    # finger 1 closes from +y towards -y and curls forward past the grasp point
    assert tips[0, 1] > 0.09 and tips[-1, 1] < 0.0
    assert tips[:, 2].max() > 0.01
    with pytest.raises(InvalidConfig):
        HandGeometry(sides=(1, 1, 1))


def test_finger_surfaces_reach_below_the_centre_line_by_the_phalanx_section():
    hand = HandGeometry()
    down = np.array([0.0, 0.0, -1.0])          # a top grasp: the world's up, gripper frame
    theta = np.linspace(0.0, hand.proximal_limit, 12)
    drops = hand.finger_drops(0, theta, down)
    # never more than the phalanx's widest half section, never negative
    assert np.all(drops >= 0.0) and np.all(drops <= max(hand.back_offsets) + 1e-12)
    # a distal phalanx pointing straight down meets the table with its end: no drop
    a2 = hand.proximal_angle0 + theta + hand.distal_angle0 + hand.distal_coupling * theta
    upright = int(np.argmin(np.abs(a2 - np.pi / 2)))
    assert drops[upright, -1] < 0.002
    # lying on its side (horizontal side grasp, x up) it reaches down half its width
    side = hand.finger_drops(1, [0.0], np.array([1.0, 0.0, 0.0]))
    assert np.all(side >= 0.9 * hand.finger_half_width)
    # sampled across its width: the outer lines, dilated by the half thickness,
    # reach the finger's edges
    points, _, _, offsets = hand.finger_lines(1, [0.3])
    across = (points[0] - hand.finger_points(1, [0.3])[0][np.arange(points.shape[1]) % 12]) \
        @ np.asarray(hand.finger_planes[1]) / np.linalg.norm(hand.finger_planes[1])
    np.testing.assert_allclose(across, offsets, atol=1e-12)
    assert np.abs(offsets).max() + hand.finger_half_thickness == pytest.approx(hand.finger_half_width)


def test_closing_path_moves_no_finger_point_more_than_a_voxel_per_angle():
    points = box_surface((0.05, 0.04, 0.06), n=1500, rng=np.random.default_rng(0))
    model = model_of(points)
    # every point of every finger, between neighbouring closing angles
    step = np.linalg.norm(np.diff(model.paths, axis=1), axis=-1)
    assert step.max() <= model.voxel
    assert len(model.thetas) == model.hand.closing_steps(model.voxel)
    # at the old 24 angles the fingertips jumped more than two voxels
    coarse = ObjectModel(model.frame, model.local, model.table, model.hand, angle_steps=24)
    assert np.linalg.norm(np.diff(coarse.paths, axis=1), axis=-1).max() > 2 * model.voxel
    with pytest.raises(InvalidConfig, match="closing_steps.spacing"):
        model.hand.closing_steps(0.0)
    for bad in (0, 1, 2.5, True):
        with pytest.raises(InvalidConfig, match="angle_steps"):
            ObjectModel(model.frame, model.local, model.table, model.hand, angle_steps=bad)


def test_can_top_grasp_meets_the_can_on_both_sides():
    plan = plan_grasps(cylinder_surface(0.033, 0.12, xy=(0.45, 0.0)), TABLE, config=JACO)
    best = plan.best
    assert best.strategy is GraspStrategy.TOP and abs(best.width - 0.066) < 0.005
    verdict = check_grasp(best, model_of(cylinder_surface(0.033, 0.12, xy=(0.45, 0.0))))
    assert verdict.ok
    # finger 1 on one side of the can, fingers 2 and 3 on the other, along the closing line
    along = (verdict.contacts - best.position) @ best.closing
    assert along[0] > 0.02 and along[1] < -0.02 and along[2] < -0.02
    assert verdict.antipodal > 0.8


def test_a_plate_is_too_flat_for_the_fingers_before_any_motion():
    plan = plan_grasps(plate_surface(0.10, 0.02, xy=(0.45, 0.0)), TABLE, config=JACO)
    assert not plan and "no feasible grasp" in plan.reason
    assert "table" in plan.reason
    # the paper's planner, without the checks, does plan a vertical side grasp
    assert plan_grasps(plate_surface(0.10, 0.02, xy=(0.45, 0.0)), TABLE).best.strategy \
        is GraspStrategy.VERTICAL_SIDE


def test_low_object_vertical_side_grasp_is_rejected_for_the_table():
    points = box_surface((0.10, 0.10, 0.03), xy=(0.45, 0.0))
    # without the rim rule, which would refuse these grasps before the hand checks
    plan = plan_grasps(points, TABLE, config=JACO.replace(min_rim_drop=0.0))
    assert plan.rejected["vertical_side"].get("approach_hits_table", 0) \
        + plan.rejected["vertical_side"].get("finger_hits_table", 0) > 0
    # what is left is a top grasp whose fingers clear the table
    assert plan.best is not None and plan.best.strategy is GraspStrategy.TOP


def test_rim_grasps_need_a_rim():
    # a solid low box has no rim to pinch; a plate's rim stands above its well
    box = plan_grasps(box_surface((0.10, 0.10, 0.03), xy=(0.45, 0.0)), TABLE, config=JACO)
    assert box.rejected["vertical_side"].get("no_rim", 0) > 0
    from graspling.grasping.frame import object_frame
    from graspling.grasping.strategies import rim_drops, slice_count, slice_statistics

    for points, solid in ((box_surface((0.10, 0.10, 0.03), xy=(0.45, 0.0)), True),
                          (plate_surface(0.09, 0.03, xy=(0.45, 0.0)), False)):
        frame, local = object_frame(points, np.array([0.0, 0.0, 1.0]), 0.0, np.zeros(3), True)
        n = slice_count(frame.extent[0], JACO)
        _, mins, maxs = slice_statistics(local, 0, frame.extent[0], n)
        drops = rim_drops(local, 0, frame.extent[0], n, mins, maxs, JACO.rim_depth)
        middle = drops[n // 2]
        assert (middle < JACO.min_rim_drop) if solid else (middle >= JACO.min_rim_drop)


def test_preshape_angle_leaves_the_asked_room_between_the_fingertips():
    hand = HandGeometry()
    for width in (0.005, 0.02, 0.05, 0.08):
        theta = hand.preshape_angle(width, 0.015)
        assert 0.0 < theta < hand.proximal_limit
        room, closer = hand.distal_gap([theta, theta + 0.02])
        assert room >= width + 0.03 > closer
    # no room even open: the open hand, not a made-up angle
    assert hand.preshape_angle(0.2, 0.015) == 0.0


def test_pad_tilt_follows_the_distal_phalanx_from_open_to_square_and_past():
    hand = HandGeometry()
    thetas = np.linspace(0.0, hand.proximal_limit, 200)
    tilt = hand.pad_tilt(thetas)
    # open, the pads face partly forward (away from the palm); closing turns them in
    assert tilt[0] > np.radians(30.0) and np.all(np.diff(tilt) < 0) and tilt[-1] < 0.0
    # square to the closing line where the pad's normal (finger_normals, computed
    # from the phalanx's direction) has no component along the approach
    square = thetas[np.argmin(np.abs(tilt))]
    assert abs(hand.finger_normals(0, [square])[0, -1][2]) < 0.02
    # the wider the object, the more tilted the pads that meet it: a box nearly as
    # wide as the opening is met with its pads outside a 0.3 friction cone
    gaps = hand.distal_gap(thetas)
    meet = [thetas[np.flatnonzero(gaps <= width)[0]] for width in (0.06, 0.09, 0.11)]
    tilts = hand.pad_tilt(meet)
    assert np.all(np.diff(tilts) > 0) and np.tan(tilts[-1]) > 0.3 > np.tan(tilts[0])


def test_a_bowl_wider_than_the_hand_is_taken_across_its_wall():
    points = bowl_surface(0.08, 0.06, xy=(0.45, 0.0))
    # 16 cm across: without rim grasps, every grasp is wider than the hand or hits the table
    assert not plan_grasps(points, TABLE, config=JACO.replace(rim_grip=None, centroid_grasp=False))
    # (seen whole, its centroid grasp also passes the checks; the rim grasps alone here)
    best = plan_grasps(points, TABLE, config=JACO.replace(centroid_grasp=False)).best
    assert best.strategy is GraspStrategy.TOP and 0.0 < best.preshape < 1.0
    radial = float(np.hypot(*(best.position[:2] - [0.45, 0.0])))
    assert 0.06 < radial < 0.08                      # at the rim, not over the middle
    verdict = check_grasp(best, model_of(points))
    assert verdict.ok
    # one side's fingers meet the wall from the cavity, the other's from outside
    reach = np.hypot(verdict.contacts[:, 0] - 0.45, verdict.contacts[:, 1])
    assert reach.min() < radial < reach.max()
    # the paper's planner has no such grasp
    assert all(g.preshape == 0.0 for g in plan_grasps(points, TABLE).grasps)
    with pytest.raises(InvalidConfig):
        GraspConfig(rim_grip=0.02)                   # needs the checks


def _rim_sides(config):
    """For each rim grasp of a 16 cm bowl: how much farther from the bowl's axis the
    pair's knuckles stand than the single finger's (positive: the pair outside)."""
    points = bowl_surface(0.08, 0.06, xy=(0.45, 0.0))
    rims = [g for g in plan_grasps(points, TABLE, config=config).grasps if g.preshape > 0.0]
    knuckles = np.asarray(config.hand.knuckles)
    sides = []
    for grasp in rims:
        world = grasp.position + knuckles @ grasp.rotation_matrix().T
        reach = np.hypot(world[:, 0] - 0.45, world[:, 1])
        sides.append(float(reach[1:].mean() - reach[0]))
    return np.array(sides)


def test_rim_grasps_put_the_finger_pair_outside_the_wall():
    config = JACO.replace(centroid_grasp=False, rim_pair_outside=True)
    sides = _rim_sides(config)
    # rim grasps at both ends of the slices, every one with the pair outside
    assert len(sides) >= 4 and np.all(sides > 0.02)
    # in the top grasps' one orientation half of them have the pair in the cavity
    single = _rim_sides(config.replace(rim_pair_outside=False))
    assert np.any(single > 0.02) and np.any(single < -0.02)
    with pytest.raises(InvalidConfig):
        GraspConfig(rim_pair_outside=1)


def test_box_wider_than_the_hand_every_way_is_a_reasoned_no_grasp():
    plan = plan_grasps(box_surface((0.20, 0.20, 0.20), xy=(0.45, 0.0)), TABLE, config=JACO)
    assert not plan and "wider than gripper" in plan.reason
    assert not plan_antipodal(box_surface((0.20, 0.20, 0.20), xy=(0.45, 0.0)), TABLE)


def test_a_barely_seen_object_is_a_reasoned_no_grasp():
    points = cylinder_surface(0.03, 0.1, n=40, xy=(0.45, 0.0))
    plan = plan_grasps(points, TABLE, config=JACO)
    assert not plan and "too few points" in plan.reason
    assert not plan_antipodal(points, TABLE) and "too few points" in plan_antipodal(points, TABLE).reason


def test_paper_ranking_keeps_algorithm_1_order_among_feasible_grasps():
    config = GraspConfig.for_jaco(ranking="paper")
    plan = plan_grasps(box_surface((0.06, 0.06, 0.15), xy=(0.45, 0.0)), TABLE, config=config)
    assert plan.chosen_strategy is GraspStrategy.TOP
    strategies = [g.strategy for g in plan.grasps]
    assert strategies[0] is GraspStrategy.TOP
    # one strategy's grasps come together, Algorithm 1's first
    assert strategies == sorted(strategies, key=lambda s: strategies.index(s))
    with pytest.raises(InvalidConfig, match="check_feasibility"):
        GraspConfig(ranking="quality")


def test_antipodal_grasps_close_across_the_can():
    plan = plan_antipodal(cylinder_surface(0.033, 0.12, xy=(0.45, 0.0)), TABLE)
    assert plan and all(g.strategy is GraspStrategy.ANTIPODAL for g in plan.grasps)
    best = plan.best
    assert abs(best.width - 0.066) < 0.01
    assert abs(best.closing[2]) < 0.3          # a horizontal closing line
    again = plan_antipodal(cylinder_surface(0.033, 0.12, xy=(0.45, 0.0)), TABLE)
    np.testing.assert_allclose(again.best.position, best.position)   # seeded
    with pytest.raises(InvalidConfig):
        AntipodalConfig(samples=0)


@settings(max_examples=25, deadline=None)
@given(sx=st.floats(0.01, 0.25), sy=st.floats(0.01, 0.25), sz=st.floats(0.005, 0.3),
       yaw=st.floats(0.0, 3.2), n=st.integers(0, 600))
def test_random_boxes_never_give_a_nan_pose(sx, sy, sz, yaw, n):
    rng = np.random.default_rng(n)
    points = box_surface((sx, sy, sz), n=max(n, 1), xy=(0.45, 0.05), yaw=yaw, rng=rng)[:n]
    for plan in (plan_grasps(points, TABLE, config=JACO), plan_antipodal(points, TABLE)):
        if not plan:
            assert plan.reason
        for grasp in plan.grasps:
            assert np.all(np.isfinite(grasp.position)) and np.all(np.isfinite(grasp.orientation))
            assert np.all(np.isfinite(grasp.pre_grasp_position))


@settings(max_examples=20, deadline=None)
@given(sx=st.floats(0.015, 0.2), sy=st.floats(0.015, 0.15), sz=st.floats(0.01, 0.25),
       yaw=st.floats(0.0, 3.2), cylinder=st.booleans(), seed=st.integers(0, 1000))
def test_compiled_sweep_equals_the_numpy_reference(sx, sy, sz, yaw, cylinder, seed):
    from graspling.grasping.feasibility import check_grasp_reference
    from graspling.grasping.planner import _depth_variants, _world_grasp
    from graspling.grasping.strategies import FALLBACK_ORDER, strategy_axes, strategy_candidates

    rng = np.random.default_rng(seed)
    points = (cylinder_surface(sx / 2, sz, n=800, xy=(0.45, 0.0), rng=rng) if cylinder
              else box_surface((sx, sy, sz), n=800, xy=(0.45, 0.05), yaw=yaw, rng=rng))
    config, frame, local, reason = _prepare(points, TABLE, (0.0, 0.0, 0.0), JACO)
    if reason is not None:
        return
    model = ObjectModel(frame, local, _table_height(frame, local, TABLE), JACO.hand)
    for strategy in FALLBACK_ORDER[GraspStrategy.TOP]:
        candidates = strategy_candidates(strategy, local, frame.extent, JACO)
        approach, closing = strategy_axes(strategy, JACO)
        for position, width, score, *_ in _depth_variants(strategy, candidates, JACO):
            grasp = _world_grasp(strategy, frame, position, approach, closing, width, score, JACO)
            # open, and preshaped as a rim grasp is
            for shaped in (grasp, dataclasses.replace(grasp, preshape=0.7)):
                fast, slow = check_grasp(shaped, model), check_grasp_reference(shaped, model)
                assert (fast.ok, fast.reason) == (slow.ok, slow.reason)
                if fast.ok:
                    np.testing.assert_allclose(fast.contacts, slow.contacts, atol=1e-12)
                    np.testing.assert_allclose(fast.contact_angles, slow.contact_angles)
                    assert fast.antipodal == pytest.approx(slow.antipodal, abs=1e-12)
                    assert fast.clearance == pytest.approx(slow.clearance, abs=1e-12)


def test_antipodal_far_contact_completed_through_the_unseen_side():
    from graspling.grasping.antipodal import _far_side

    # one camera sees the box's -y face and its top; the +y face is hidden
    points = box_surface((0.06, 0.05, 0.10), n=4000, xy=(0.45, 0.0), rng=np.random.default_rng(0))
    seen = points[(points[:, 1] < -0.024) | (points[:, 2] > 0.099)]
    config, frame, local, reason = _prepare(seen, TABLE, (0.0, 0.0, 0.0), JACO)
    model = ObjectModel(frame, local, _table_height(frame, local, TABLE), JACO.hand)
    start = frame.rotation.T @ (np.array([0.45, -0.025, 0.05]) - frame.origin)
    normal = frame.rotation.T @ np.array([0.0, -1.0, 0.0])
    far = _far_side(model, start, normal, 0.12)
    # the hidden face, within a voxel; either sign of the normal finds it
    assert far is not None
    np.testing.assert_allclose(frame.rotation @ far + frame.origin, [0.45, 0.025, 0.05], atol=0.004)
    np.testing.assert_allclose(_far_side(model, start, -normal, 0.12), far)
    # wider than the opening: no far contact
    assert _far_side(model, start, normal, 0.03) is None


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 9), st.integers(1, 9), st.integers(2, 12), st.integers(0, 5),
       st.floats(0.5, 3.2), st.integers(0, 2**31 - 1))
def test_column_dilation_equals_the_euclidean_distance_transform(nx, ny, depth, floor, radius,
                                                                 seed):
    from scipy import ndimage

    from graspling.grasping.feasibility import dilated_columns

    floor = min(floor, depth - 1)
    rng = np.random.default_rng(seed)
    top = rng.integers(-1, depth, (nx, ny))
    top[rng.random((nx, ny)) < 0.3] = -1                 # empty columns
    levels = np.arange(depth)
    filled = (levels <= top[..., None]) & (levels >= floor)
    expected = (ndimage.distance_transform_edt(~filled) <= radius) if filled.any() else filled
    np.testing.assert_array_equal(dilated_columns(top, floor, depth, radius), expected)


@settings(max_examples=80, deadline=None)
@given(st.integers(4, 400), st.floats(0.002, 0.03), st.floats(0.001, 0.02),
       st.integers(1, 12), st.booleans(), st.integers(0, 2**31 - 1))
def test_bucketed_neighbours_equal_a_kd_trees(n, spread, cell, k, clumped, seed):
    """The grid search of ObjectModel.normal_alignment against scipy's k-d tree: the
    same nearest points in the same order, for queries inside, beside and far
    outside the cloud, on spread and on clumped clouds."""
    from scipy.spatial import cKDTree

    from graspling.grasping._kernels import bucket_points, seen_neighbours

    rng = np.random.default_rng(seed)
    points = rng.normal(0.0, spread, (n, 3))
    if clumped:                                        # a few tight clusters, far apart
        points = points * 0.05 + rng.normal(0.0, 3 * spread, (5, 3))[rng.integers(0, 5, n)]
    queries = np.concatenate([points[rng.integers(0, n, 20)] + rng.normal(0.0, cell, (20, 3)),
                              rng.normal(0.0, 4 * spread, (20, 3)),
                              [[1.0, -1.0, 0.5]]])
    k = min(k, n)
    radius = 2.0 * cell
    lo, dims, starts, order = bucket_points(points, cell)
    seen, neighbours = seen_neighbours(points, lo, dims, cell, starts, order, queries, k, radius)
    distance, expected = cKDTree(points).query(queries, k=k)
    distance = distance.reshape(len(queries), k)
    expected = expected.reshape(len(queries), k)
    np.testing.assert_array_equal(seen, distance[:, 0] <= radius)
    np.testing.assert_array_equal(neighbours[~seen], -1)
    # the same points at the same distances (ties, if any, in either order)
    got = np.linalg.norm(points[neighbours[seen]] - queries[seen, None], axis=-1)
    np.testing.assert_allclose(got, distance[seen], rtol=0, atol=1e-15)
    same = np.isclose(np.diff(distance[seen], axis=1), 0.0, atol=1e-15)
    untied = ~np.concatenate([same, np.zeros((len(got), 1), bool)], axis=1) & \
        ~np.concatenate([np.zeros((len(got), 1), bool), same], axis=1)
    np.testing.assert_array_equal(neighbours[seen][untied], expected[seen][untied])


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 300), st.floats(0.001, 0.01), st.floats(0.0, 0.02), st.floats(-0.2, 0.05),
       st.integers(0, 2**31 - 1))
def test_column_tops_equal_the_filled_grid(n, voxel, pad, table, seed):
    """The one-pass height map of ObjectModel against the boolean grid it replaces."""
    from graspling.grasping._kernels import column_tops

    rng = np.random.default_rng(seed)
    local = rng.normal(0.0, 0.05, (n, 3))
    lo, shape, top = column_tops(local, pad, voxel, table)
    expected_lo = local.min(axis=0) - pad
    expected_lo[2] = min(expected_lo[2], table)
    expected_shape = np.maximum(np.ceil((local.max(axis=0) + pad - expected_lo) / voxel)
                                .astype(int), 1)
    np.testing.assert_array_equal(lo, expected_lo)
    np.testing.assert_array_equal(shape, expected_shape)
    index = np.floor((local - expected_lo) / voxel).astype(int)
    grid = np.zeros(expected_shape, dtype=bool)
    grid[index[:, 0], index[:, 1], index[:, 2]] = True
    expected_top = np.where(grid.any(axis=2),
                            expected_shape[2] - 1 - np.argmax(grid[:, :, ::-1], axis=2), -1)
    np.testing.assert_array_equal(top, expected_top)


def test_object_models_share_the_hands_paths_read_only():
    """The hand's closing paths are computed once per hand and voxel, and no model can
    change them under another."""
    hand = HandGeometry()
    rng = np.random.default_rng(0)
    models = []
    for size in (0.05, 0.08):
        cloud = box_surface((size, 0.04, 0.1), n=800, rng=rng)
        _, frame, local, _ = _prepare(cloud, TablePlane([0.0, 0.0, 1.0], 0.0), (0.0, 0.0, 0.0),
                                      GraspConfig.for_jaco())
        models.append(ObjectModel(frame, local, _table_height(frame, local, TABLE), hand))
    first, second = models
    assert first.paths is second.paths and first.thetas is second.thetas
    with pytest.raises(ValueError):
        first.paths[0, 0, 0, 0] = 1.0
    with pytest.raises(ValueError):
        first.travel[0, 0] = 1.0
    for array in (first.thetas, first.palm, *(a for rest in first._sections for a in rest
                                              if isinstance(a, np.ndarray))):
        assert not array.flags.writeable
    assert isinstance(first._sections, tuple)


@pytest.mark.parametrize("local", [np.zeros((0, 3)), np.array([[0.0, 0.0, 0.01], [np.nan, 0.0, 0.0]]),
                                   np.zeros((5, 2))])
def test_object_model_refuses_empty_or_non_finite_points(local):
    """The compiled grid builders index without bounds checks: bad points are refused
    before they reach them."""
    from graspling.errors import CloudError

    points = box_surface((0.05, 0.04, 0.1), n=400, rng=np.random.default_rng(1))
    _, frame, _, _ = _prepare(points, TABLE, (0.0, 0.0, 0.0), JACO)
    with pytest.raises(CloudError, match="ObjectModel"):
        ObjectModel(frame, local, 0.0, HandGeometry())


def test_many_grasps_checked_at_once_get_the_verdicts_of_one_at_a_time():
    from graspling.grasping.feasibility import check_grasp_reference, check_grasps
    from graspling.grasping.planner import _depth_variants, _world_grasp
    from graspling.grasping.strategies import FALLBACK_ORDER, strategy_axes, strategy_candidates

    # a lying box: top and side grasps (two orientations), open and preshaped, one batch
    points = box_surface((0.10, 0.05, 0.07), n=3000, xy=(0.45, 0.05), yaw=-0.3,
                         rng=np.random.default_rng(3))
    config, frame, local, _ = _prepare(points, TABLE, (0.0, 0.0, 0.0), JACO)
    model = ObjectModel(frame, local, _table_height(frame, local, TABLE), JACO.hand)
    grasps = []
    for strategy in FALLBACK_ORDER[GraspStrategy.TOP]:
        candidates = strategy_candidates(strategy, local, frame.extent, JACO)
        approach, closing = strategy_axes(strategy, JACO)
        for position, width, score, *_ in _depth_variants(strategy, candidates, JACO):
            grasp = _world_grasp(strategy, frame, position, approach, closing, width, score, JACO)
            grasps += [grasp, dataclasses.replace(grasp, preshape=0.6)]
    batch = check_grasps(grasps, model, min_contact_alignment=0.4)
    assert len(batch) == len(grasps) > 20
    assert {v.ok for v in batch} == {True, False}
    for grasp, verdict in zip(grasps, batch):
        alone = check_grasp(grasp, model, min_contact_alignment=0.4)
        assert (verdict.ok, verdict.reason, verdict.message) == (alone.ok, alone.reason,
                                                                 alone.message)
        if verdict.ok:
            np.testing.assert_array_equal(verdict.contacts, alone.contacts)
            assert (verdict.antipodal, verdict.centred, verdict.clearance) == (
                alone.antipodal, alone.centred, alone.clearance)
            np.testing.assert_array_equal(verdict.incline, alone.incline)
            slow = check_grasp_reference(grasp, model)
            np.testing.assert_allclose(verdict.contacts, slow.contacts, atol=1e-12)
    assert check_grasps([], model) == []


def test_a_lying_marker_is_taken_by_its_fingertips():
    points = lying_cylinder_surface(0.0075, 0.14, xy=(0.45, 0.0), rng=np.random.default_rng(1))
    # 1.5 cm thick: every top grasp's fingers reach the table half-way through closing
    plain = plan_grasps(points, TABLE, config=JACO.replace(low_grip=None))
    assert not plain and plain.rejected["top"].get("finger_hits_table", 0) > 0
    plan = plan_grasps(points, TABLE, config=JACO)
    best = plan.best
    assert best is not None and best.strategy is GraspStrategy.TOP and best.preshape > 0.0
    # preshaped past the fingers' lowest point: the tips stand clear of the marker
    room, _ = JACO.hand.distal_gap([best.preshape, best.preshape + 0.01])
    assert room >= 0.015 + 2 * JACO.low_grip - 1e-3
    verdict = check_grasp(best, model_of(points), table_margin=JACO.table_margin)
    assert verdict.ok
    # lowered until the fingers touch down: no clearance left, contacts on the sides
    assert verdict.clearance < 0.05
    assert np.all(verdict.contacts[:, 2] < 0.015) and np.ptp(verdict.contacts[:, 1]) > 0.01
    with pytest.raises(InvalidConfig):
        GraspConfig(low_grip=0.01)                   # needs the checks
    with pytest.raises(InvalidConfig):
        GraspConfig.for_jaco(low_grip=-0.01)


def test_a_marker_whose_cap_a_plain_top_grasp_can_take_is_still_taken_at_its_middle():
    # a 1.5 cm marker with a 4 cm thick cap at one end: plain top grasps take the cap,
    # 6 cm off the box centre; the fingertip grasps of the thin body join them. Held
    # to the box centre (the paper's proxy of the centre of mass), the centred one
    # ranks first, its fingers' touch-down on the table not held against it
    body = lying_cylinder_surface(0.0075, 0.14, xy=(0.45, 0.0), rng=np.random.default_rng(1))
    cap = lying_cylinder_surface(0.02, 0.04, n=1500, xy=(0.54, 0.0), rng=np.random.default_rng(2))
    marker = np.concatenate([body, cap])
    plan = plan_grasps(marker, TABLE, config=JACO.replace(mass_centre="box"))
    top = [g for g in plan.grasps if g.strategy is GraspStrategy.TOP]
    plain = [g for g in top if g.preshape == 0.0]
    assert plain and all(g.position[0] > 0.52 for g in plain)
    centre = plan.object_frame.T_world_object[0, 3]
    best = plan.best
    assert best.preshape > 0.0 and abs(best.position[0] - centre) < 0.01
    assert best.score > max(g.score for g in plain)
    # but the cap holds twice the body's volume: measured from the seen solid's
    # centroid (for_jaco's), the grasp of the cap is the one nearest the weight
    solid = plan_grasps(marker, TABLE, config=JACO)
    assert solid.best.preshape == 0.0 and solid.best.position[0] > 0.52
    # a 5 cm can: its lowest depths reach the table, but every slice has a depth
    # that clears it, so none is taken by the fingertips
    can = plan_grasps(cylinder_surface(0.033, 0.05, xy=(0.45, 0.0)), TABLE, config=JACO)
    assert can.rejected["top"].get("finger_hits_table", 0) > 0
    assert can and all(g.preshape == 0.0 for g in can.grasps)


def test_a_low_box_is_held_as_low_as_the_fingers_clear_the_table():
    # 3.8 cm tall: the first depth that clears the table leaves the fingers about
    # 3 mm above it, more than the table's noise, so no higher depth is preferred
    points = box_surface((0.20, 0.05, 0.038), xy=(0.45, 0.0))
    plan = plan_grasps(points, TABLE, config=JACO)
    first = plan.grasps[0]
    same_slice = [g for g in plan.grasps if g.strategy is first.strategy
                  and np.allclose(g.position[:2], first.position[:2], atol=1e-3)]
    assert first.strategy is GraspStrategy.TOP and len(same_slice) > 1
    assert first.position[2] == min(g.position[2] for g in same_slice)


def test_a_low_wide_box_is_met_by_the_fingertips_at_its_foot():
    # 5 cm across and 1.5 cm tall: the preshaped fingers still go down when they reach
    # its sides, so they touch the table there, below its top edge, not on it
    points = box_surface((0.10, 0.05, 0.015), xy=(0.45, 0.0))
    plain = plan_grasps(points, TABLE, config=JACO.replace(low_grip=None))
    assert plain.rejected["top"].get("finger_hits_table", 0) > 0
    assert not [g for g in plain.grasps if g.strategy is GraspStrategy.TOP]
    plan = plan_grasps(points, TABLE, config=JACO)
    low = [g for g in plan.grasps if g.strategy is GraspStrategy.TOP and g.preshape > 0.0]
    assert low
    model = model_of(points)
    for grasp in low:
        verdict = check_grasp(grasp, model, table_margin=JACO.table_margin)
        # the fingers come down to within a quarter millimetre of the table
        assert verdict.ok and verdict.clearance * CLEARANCE_SCALE < 2.5e-4
        assert np.all(verdict.contacts[:, 2] < 0.015 - 0.003)


def test_a_book_as_wide_as_the_hand_is_taken_below_the_distal_joints():
    # 12.4 cm across: wider than the 12 cm between the open distal joints; held with
    # its top below them, it meets the splayed distal phalanges further out
    points = box_surface((0.18, 0.124, 0.03), xy=(0.45, 0.0), yaw=0.4)
    narrow = plan_grasps(points, TABLE, config=JACO.replace(embrace_width=None))
    assert not [g for g in narrow.grasps if g.strategy is GraspStrategy.TOP]
    assert narrow.rejected["top"]["wider_than_gripper"] > 0
    plan = plan_grasps(points, TABLE, config=JACO)
    best = plan.best
    assert best.strategy is GraspStrategy.TOP and 0.12 < best.width < 0.13
    verdict = check_grasp(best, model_of(points))
    assert verdict.ok
    along = (verdict.contacts - best.position) @ best.closing
    assert along[0] > 0.055 and along[1] < -0.055 and along[2] < -0.055   # on its outer faces
    with pytest.raises(InvalidConfig):
        GraspConfig(embrace_width=0.13)                                   # needs the checks
    with pytest.raises(InvalidConfig, match="embrace_width"):
        GraspConfig.for_jaco(embrace_width=0.10)                          # below the 12 cm: no effect


def test_a_round_plate_wider_than_the_embrace_is_not_held_by_a_chord():
    # 15.5 cm across: chords of 12-13 cm near its edge are no grasp for the fingertips
    points = plate_surface(0.0775, 0.023, xy=(0.45, 0.0))
    plan = plan_grasps(points, TABLE, config=JACO)
    assert not [g for g in plan.grasps if g.width > JACO.gripper_max_width]
    assert plan.rejected["top"]["wider_than_gripper"] > 0
    # with the limit simply raised, the checks would let such a chord through
    raised = plan_grasps(points, TABLE, config=JACO.replace(gripper_max_width=0.13))
    assert [g for g in raised.grasps if g.width > JACO.gripper_max_width]


def test_a_dish_wider_than_every_slice_gets_the_centroid_grasp_checked():
    # 13.4 cm across and 4.3 cm tall, a soap dish's size: every top slice through its
    # middle is wider than the open hand, but the fingers reach round its rim from
    # above its centroid
    points = bowl_surface(0.067, 0.043, bottom_radius=0.055, xy=(0.45, 0.0))
    config, frame, local, _ = _prepare(points, TABLE, (0.0, 0.0, 0.0), JACO)
    centroid = frame.origin + frame.rotation @ local.mean(axis=0)
    plan = plan_grasps(points, TABLE, config=JACO)
    wide = [g for g in plan.grasps if g.width > JACO.embrace_width]
    assert wide and all(g.strategy is GraspStrategy.TOP for g in wide)
    model = model_of(points)
    for grasp in wide:
        # at the centroid, or above or below it by the top grasps' depth steps
        offset = frame.rotation.T @ (grasp.position - centroid)
        assert np.allclose(offset[:2], 0.0, atol=1e-9)
        steps = offset[2] / JACO.depth_step
        assert abs(steps - round(steps)) < 1e-6 and abs(steps) <= JACO.depth_steps
        assert grasp.width == pytest.approx(float(np.ptp(local[:, 1])))
        assert check_grasp(grasp, model, table_margin=JACO.table_margin).ok
    # the baseline plans the same pose unchecked, which the checks pass here
    baseline = centroid_top_grasp(points, TABLE, config=JACO).best
    same = [g for g in wide if np.allclose(g.position, baseline.position, atol=1e-12)]
    assert len(same) == 1
    np.testing.assert_allclose(baseline.orientation, same[0].orientation, atol=1e-12)
    off = plan_grasps(points, TABLE, config=JACO.replace(centroid_grasp=False))
    assert not [g for g in off.grasps if g.width > JACO.embrace_width]


def _at_centroid(points, plan):
    # the plan's grasps above or below the points' centroid
    config, frame, local, _ = _prepare(points, TABLE, (0.0, 0.0, 0.0), JACO)
    centroid = frame.origin + frame.rotation @ local.mean(axis=0)
    return [g for g in plan.grasps
            if np.allclose((frame.rotation.T @ (g.position - centroid))[:2], 0.0, atol=1e-9)]


def test_the_centroid_grasp_is_for_hollow_objects_wider_than_the_hand():
    # a solid box as wide gets none: no rim the fingers could close under
    box = box_surface((0.14, 0.14, 0.045), xy=(0.45, 0.0))
    assert not _at_centroid(box, plan_grasps(box, TABLE, config=JACO))
    # nor does a bowl the slices fit, 10 cm across, hollow as it is
    bowl = bowl_surface(0.05, 0.05, bottom_radius=0.04, xy=(0.45, 0.0))
    config, frame, local, _ = _prepare(bowl, TABLE, (0.0, 0.0, 0.0), JACO)
    assert len(rim_candidates(local, frame.extent, JACO, JACO.rim_depth, JACO.rim_grip))
    plan = plan_grasps(bowl, TABLE, config=JACO)
    assert plan.grasps and not _at_centroid(bowl, plan)
    dish = bowl_surface(0.067, 0.043, bottom_radius=0.055, xy=(0.45, 0.0))
    assert _at_centroid(dish, plan_grasps(dish, TABLE, config=JACO))


def test_the_centroid_grasp_needs_the_checks_and_a_cavity_depth():
    with pytest.raises(InvalidConfig, match="centroid_grasp"):
        GraspConfig.for_jaco(centroid_grasp=1)                            # not a bool
    with pytest.raises(InvalidConfig, match="centroid_grasp"):
        GraspConfig(centroid_grasp=True)                                  # needs the checks
    with pytest.raises(InvalidConfig, match="centroid_grasp"):
        GraspConfig.for_jaco(rim_grip=None)                               # says what is hollow


def test_a_tilted_rim_pinch_is_not_embraced():
    # a deep bowl 22 cm across: the tilted vertical side grasp closes mostly across its
    # width, so the box does not fit between the open fingers along the closing line
    points = bowl_surface(0.11, 0.125, xy=(0.45, 0.0))
    plan = plan_grasps(points, TABLE, config=JACO)
    assert not [g for g in plan.grasps
                if g.strategy is GraspStrategy.VERTICAL_SIDE and g.width > JACO.gripper_max_width]


def test_a_deep_top_grasp_whose_fingers_meet_the_top_edge_is_refused():
    # a 7.4 cm can held 6 cm below its top: the fingers, still open wide, first meet
    # its top rim; edge_margin keeps only the depths where they meet its side
    points = cylinder_surface(radius=0.037, height=0.11, xy=(0.45, 0.0))
    config, frame, local, _ = _prepare(points, TABLE, (0.0, 0.0, 0.0), JACO)
    model = ObjectModel(frame, local, _table_height(frame, local, TABLE), JACO.hand)
    top = float(local[:, 2].max())

    def below_top(plan):
        return [top - float(check_grasp(g, model, table_margin=0.0).local_contacts[:, 2].max())
                for g in plan.grasps if g.strategy is GraspStrategy.TOP and g.preshape == 0.0]

    assert JACO.finger_depth == 0.06 and JACO.edge_margin == 0.01
    loose = plan_grasps(points, TABLE, config=JACO.replace(edge_margin=None))
    assert min(below_top(loose)) < 0.005
    strict = plan_grasps(points, TABLE, config=JACO)
    assert below_top(strict) and min(below_top(strict)) >= 0.01 - 1e-9
    assert strict.rejected["top"].get("finger_meets_top_edge", 0) > 0
    # a 3 cm book's edges are all there is: its top grasps stay
    book = box_surface((0.18, 0.12, 0.03), xy=(0.45, 0.0))
    kept = plan_grasps(book, TABLE, config=JACO)
    assert [g for g in kept.grasps if g.strategy is GraspStrategy.TOP]
    assert "finger_meets_top_edge" not in kept.rejected["top"]
    with pytest.raises(InvalidConfig, match="edge_margin"):
        GraspConfig(edge_margin=-0.01)


def test_the_edge_rule_judges_each_slice_by_its_own_depths():
    # a can beside a 3 cm book: the can's slices have depths that meet its side, the
    # book's only its top edges, and the book's keep theirs
    points = np.vstack([cylinder_surface(radius=0.035, height=0.11, xy=(0.40, 0.0)),
                        box_surface((0.14, 0.12, 0.03), xy=(0.505, 0.0))])
    config, frame, local, _ = _prepare(points, TABLE, (0.0, 0.0, 0.0), JACO)
    model = ObjectModel(frame, local, _table_height(frame, local, TABLE), JACO.hand)
    plan = plan_grasps(points, TABLE, config=JACO)
    assert plan.rejected["top"].get("finger_meets_top_edge", 0) > 0
    book_top = float(local[local[:, 0] > 0.02, 2].max())
    on_book_edge = []
    for grasp in plan.grasps:
        if grasp.strategy is not GraspStrategy.TOP or grasp.preshape > 0.0:
            continue
        x = float(frame.rotation[:, 0] @ (np.asarray(grasp.position) - frame.origin))
        contacts = check_grasp(grasp, model, table_margin=0.0).local_contacts
        if x > 0.02 and book_top - float(contacts[:, 2].max()) < JACO.edge_margin:
            on_book_edge.append(grasp)
    assert on_book_edge


# -- the faces under the contacts ----------------------------------------------------
def test_contact_normals_are_the_observed_faces_and_nan_off_the_cloud():
    model = model_of(box_surface((0.08, 0.06, 0.10), n=4000, xy=(0.45, 0.0),
                                 rng=np.random.default_rng(2)))
    half = 0.5 * np.asarray(model.frame.extent)
    side, top, far = [half[0], 0.0, 0.0], [0.0, 0.0, half[2]], [0.5, 0.5, 0.5]
    normals = model.contact_normals(np.array([side, top, far]))
    assert abs(normals[0, 0]) > 0.99 and abs(normals[1, 2]) > 0.99
    assert np.isnan(normals[2]).all()
    np.testing.assert_allclose(model.normal_alignment(np.array([side, far]), [0.0, 0.0, 1.0]),
                               [abs(normals[0, 2]), 0.5])


@pytest.mark.parametrize("degrees", [0.0, 20.0, 45.0, 70.0])
def test_a_lying_cylinders_face_slopes_by_the_angle_from_its_equator(degrees):
    radius = 0.02
    model = model_of(lying_cylinder_surface(radius, 0.16, n=8000, xy=(0.45, 0.0),
                                            rng=np.random.default_rng(4)))
    # the frame's x lies along the cylinder; a point on its seen side at that angle
    # above the equator (the frame's z is up, the axis at mid-height of the box)
    axis_z = model.table + radius
    t = np.radians(degrees)
    for sign in (1.0, -1.0):
        point = np.array([0.0, sign * radius * np.cos(t), axis_z + radius * np.sin(t)])
        normal = model.contact_normals(point[None])[0]
        assert abs(normal[2]) == pytest.approx(np.sin(t), abs=0.06)


def test_grasps_pressing_on_sloped_faces_are_the_last_resort():
    from graspling.grasping.feasibility import CONTACT_SLOPE

    # a lying tube 2.8 cm thick: some fingertip grasps meet it above or below its equator
    points = lying_cylinder_surface(0.014, 0.16, n=4000, xy=(0.45, 0.0), yaw=0.3,
                                    rng=np.random.default_rng(5))
    model = model_of(points)
    plain = plan_grasps(points, TABLE, config=JACO)
    inclines = [check_grasp(g, model, table_margin=JACO.table_margin).incline for g in plain.grasps]
    limit = float(np.nanmedian(inclines))
    assert np.nanmin(inclines) <= limit < np.nanmax(inclines)
    upright = plan_grasps(points, TABLE, config=JACO.replace(max_contact_incline=limit))
    kept = [check_grasp(g, model, table_margin=JACO.table_margin).incline for g in upright.grasps]
    assert upright.grasps and all(not (incline > limit) for incline in kept)
    assert sum(counts.get(CONTACT_SLOPE, 0) for counts in upright.rejected.values()) == \
        sum(incline > limit for incline in inclines)
    assert CONTACT_SLOPE in upright.messages
    # where every grasp presses on a slope, the slopes are all there is: the plan stays
    last = plan_grasps(points, TABLE, config=JACO.replace(max_contact_incline=1e-6))
    assert [g.to_dict() for g in last.grasps] == [g.to_dict() for g in plain.grasps]
    for bad in (0.0, -0.2, 1.5, True, "0.5"):
        with pytest.raises(InvalidConfig, match="max_contact_incline"):
            GraspConfig.for_jaco(max_contact_incline=bad)


def test_the_pads_need_friction_only_while_they_face_forward():
    hand = HandGeometry()
    thetas = np.linspace(0.0, hand.proximal_limit, 200)
    demand = hand.friction_demand(thetas)
    tilt = hand.pad_tilt(thetas)
    assert np.allclose(demand[tilt > 0], np.tan(tilt[tilt > 0]))
    assert np.all(demand[tilt <= 0] == 0.0) and np.all(np.diff(demand) <= 0)
    # the open hand's pads need more friction than a 0.3 cone gives
    assert demand[0] > 1.0
    # at the contacts: the distal pads' demand where the tips press; a proximal
    # phalanx met by an object while the hand is still open needs more
    angles = np.array([[0.2, 0.3, 0.4]])
    tips = np.stack([hand.finger_points(f, [a])[0, -1] for f, a in enumerate(angles[0])])[None]
    knuckles = np.stack([hand.finger_points(f, [a])[0, 1] for f, a in enumerate(angles[0])])[None]
    assert np.allclose(hand.friction_demand(angles, tips), hand.friction_demand(angles))
    assert np.all(hand.friction_demand(angles, knuckles) > hand.friction_demand(angles, tips))


def test_grasps_needing_more_friction_than_counted_on_go_last():
    # a box 11 cm across its short side: its slices are met by pads tilted forward,
    # so some of its grasps need more friction than others
    points = box_surface((0.16, 0.11, 0.07), xy=(0.45, 0.0), yaw=0.2)
    model = model_of(points)
    plain = plan_grasps(points, TABLE, config=JACO)

    def demands(plan):
        verdicts = [check_grasp(g, model, table_margin=JACO.table_margin) for g in plan.grasps]
        assert all(v.ok for v in verdicts)
        demands = friction_demands(plan.grasps, verdicts, JACO.hand)
        # each grasp carries the demand at its predicted contacts
        assert np.allclose(demands, [g.friction_demand for g in plan.grasps])
        return demands.tolist()

    before = demands(plain)
    limit = float(np.median(before))
    assert min(before) <= limit < max(before)
    tiered = plan_grasps(points, TABLE, config=JACO.replace(grip_friction=limit))
    after = demands(tiered)
    # the same grasps, those within the limit first, each part in the plain order
    assert sorted(g.to_dict()["position"] for g in tiered.grasps) == \
        sorted(g.to_dict()["position"] for g in plain.grasps)
    over = [d > limit for d in after]
    assert over == sorted(over) and not over[0] and over[-1]
    keys = [tuple(g.position) + (g.width,) for g in plain.grasps]
    for part in (False, True):
        ranks = [keys.index(tuple(g.position) + (g.width,))
                 for g, o in zip(tiered.grasps, over) if o is part]
        assert ranks == sorted(ranks)
    # off, or counting on more friction than any grasp needs: the plain plan
    loose = plan_grasps(points, TABLE, config=JACO.replace(grip_friction=10.0))
    assert [g.to_dict() for g in loose.grasps] == [g.to_dict() for g in plain.grasps]
    for bad in (0.0, -0.1, float("nan"), True, "0.4"):
        with pytest.raises(InvalidConfig, match="grip_friction"):
            GraspConfig.for_jaco(grip_friction=bad)
    with pytest.raises(InvalidConfig, match="grip_friction"):
        GraspConfig(grip_friction=0.4)                    # needs the checks


def test_the_centre_of_mass_proxy_is_the_seen_solids_unless_hollow():
    from graspling.grasping.planner import _mass_centre, _rims

    # a low bar 16 cm long with a block 6 cm tall at its far end: the filled columns'
    # centroid lies 1.8 cm towards the block (96 cm^3 of bar, 36 more of block)
    bar = box_surface((0.16, 0.03, 0.02), xy=(0.45, 0.0), rng=np.random.default_rng(0))
    block = box_surface((0.03, 0.03, 0.06), xy=(0.515, 0.0), rng=np.random.default_rng(1))
    points = np.concatenate([bar, block])
    config, frame, local, _ = _prepare(points, TABLE, (0.0, 0.0, 0.0), JACO)
    table = _table_height(frame, local, TABLE)
    solid = ObjectModel(frame, local, table, JACO.hand, mass_centre="columns")
    assert solid.centre_of_mass[0] == pytest.approx(0.018, abs=0.003)
    assert abs(solid.centre_of_mass[1]) < 0.002
    assert np.all(ObjectModel(frame, local, table, JACO.hand).centre_of_mass == 0.0)   # the box
    # the ranking follows: the best grasp lies nearer the block than the box centre
    near = plan_grasps(points, TABLE, config=JACO).best
    boxed = plan_grasps(points, TABLE, config=JACO.replace(mass_centre="box")).best
    assert near.position[0] > boxed.position[0]
    # a hollow bowl keeps the box centre, whatever its seen walls say
    bowl = bowl_surface(0.08, 0.06, xy=(0.45, 0.0))
    config, frame, local, _ = _prepare(bowl, TABLE, (0.0, 0.0, 0.0), JACO)
    assert _mass_centre(JACO, _rims(frame, local, JACO)) == "box"
    assert _mass_centre(JACO, _rims(*_prepare(points, TABLE, (0.0, 0.0, 0.0), JACO)[1:3], JACO)) \
        == "columns"
    for bad in ("centroid", None, 1):
        with pytest.raises(InvalidConfig, match="mass_centre"):
            GraspConfig.for_jaco(mass_centre=bad)
    with pytest.raises(InvalidConfig, match="mass_centre"):
        ObjectModel(frame, local, None, JACO.hand, mass_centre="middle")
