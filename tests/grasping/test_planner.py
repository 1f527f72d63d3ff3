"""The grasp planner on synthetic objects of known size (Sect. 7)."""

from __future__ import annotations

import numpy as np
import pytest

from graspling.errors import CloudError, GraspPlanningError, InvalidConfig, InvalidInput
from graspling.grasping import (GraspConfig, GraspStrategy, centroid_top_grasp, matrix_from_quaternion,
                      plan_grasps, require_grasp, select_strategy)
from graspling.grasping.strategies import slice_count
from graspling.perception.types import TablePlane
from graspling.perception.synthetic import box_surface, cylinder_surface, plate_surface

TABLE = TablePlane(normal=[0.0, 0.0, 1.0], offset=0.0)


def local_of(plan, point):
    frame = plan.object_frame
    return frame.rotation.T @ (np.asarray(point) - frame.origin)


# -- object frame -----------------------------------------------------------
def test_frame_x_is_long_axis_pointing_away_from_base():
    yaw = np.deg2rad(30)
    points = box_surface((0.16, 0.06, 0.05), xy=(0.4, 0.2), yaw=yaw)
    plan = plan_grasps(points, TABLE)
    frame = plan.object_frame
    x, y, z = frame.rotation.T
    assert abs(abs(x @ [np.cos(yaw), np.sin(yaw), 0.0]) - 1.0) < 1e-3
    assert x @ (frame.origin - 0.0) > 0                      # away from the base at 0
    np.testing.assert_allclose(z, [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(np.cross(z, x), y, atol=1e-12)
    np.testing.assert_allclose(frame.extent, [0.16, 0.06, 0.05], atol=2e-3)
    np.testing.assert_allclose(frame.origin, [0.4, 0.2, 0.025], atol=2e-3)


def test_frame_x_sign_follows_arm_base():
    points = box_surface((0.16, 0.06, 0.05), xy=(0.5, 0.0))
    for base, sign in [((0.0, 0.0, 0.0), 1.0), ((1.0, 0.0, 0.0), -1.0)]:
        x = plan_grasps(points, TABLE, arm_base=base).object_frame.rotation[:, 0]
        assert x[0] * sign > 0.99


def test_box_reaches_down_to_table_only_when_offset_known():
    points = box_surface((0.06, 0.06, 0.20), xy=(0.5, 0.0))
    seen = points[points[:, 2] > 0.08]        # the camera saw only the upper part
    with_table = plan_grasps(seen, TABLE).object_frame
    normal_only = plan_grasps(seen, [0, 0, 1]).object_frame
    assert with_table.extent[2] == pytest.approx(0.20, abs=1e-3)
    assert with_table.origin[2] == pytest.approx(0.10, abs=1e-3)
    assert normal_only.extent[2] == pytest.approx(0.12, abs=2e-3)
    off = plan_grasps(seen, TABLE, config=GraspConfig(box_to_table=False)).object_frame
    assert off.extent[2] == pytest.approx(0.12, abs=2e-3)


def test_tilted_table_normal_is_the_frame_z():
    normal = np.array([0.0, 0.2, 1.0]) / np.linalg.norm([0.0, 0.2, 1.0])
    angle = np.arctan2(0.2, 1.0)
    rot = np.array([[1, 0, 0], [0, np.cos(angle), np.sin(angle)], [0, -np.sin(angle), np.cos(angle)]])
    points = cylinder_surface(0.03, 0.15) @ rot.T
    np.testing.assert_allclose(rot @ [0, 0, 1], normal, atol=1e-12)
    plan = plan_grasps(points, normal)
    np.testing.assert_allclose(plan.object_frame.rotation[:, 2], normal, atol=1e-12)
    assert plan.chosen_strategy is GraspStrategy.TOP
    np.testing.assert_allclose(plan.best.approach, -normal, atol=1e-12)


# -- Algorithm 1 ------------------------------------------------------------
@pytest.mark.parametrize("extent, expected", [
    ((0.07, 0.07, 0.20), GraspStrategy.TOP),
    ((0.25, 0.24, 0.03), GraspStrategy.VERTICAL_SIDE),
    ((0.15, 0.05, 0.08), GraspStrategy.HORIZONTAL_SIDE),
    ((0.10, 0.10, 0.10), GraspStrategy.HORIZONTAL_SIDE),   # ties fall to the else branch
    ((0.10, 0.05, 0.10), GraspStrategy.HORIZONTAL_SIDE),
])
def test_algorithm_1(extent, expected):
    assert select_strategy(np.array(extent)) is expected


# -- the three strategies on objects of known size ---------------------------
def test_can_gets_centred_top_grasp_of_its_diameter():
    points = cylinder_surface(0.033, 0.12, xy=(0.45, -0.1))
    plan = plan_grasps(points, TABLE)
    best = plan.best
    assert plan.chosen_strategy is GraspStrategy.TOP and best.strategy is GraspStrategy.TOP
    assert best.width == pytest.approx(0.066, abs=2e-3)
    np.testing.assert_allclose(best.position[:2], [0.45, -0.1], atol=2e-3)
    assert best.position[2] == pytest.approx(0.12 - GraspConfig().finger_depth, abs=1e-6)
    np.testing.assert_allclose(best.approach, [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(best.pre_grasp_position, best.position + [0, 0, 0.10], atol=1e-12)
    assert local_of(plan, best.position)[0] == pytest.approx(0.0, abs=1e-9)  # centred slice


def test_plate_gets_vertical_side_grasp_at_its_rim():
    points = plate_surface(0.12, 0.025, xy=(0.5, 0.05))
    plan = plan_grasps(points, TABLE)
    best = plan.best
    assert plan.chosen_strategy is GraspStrategy.VERTICAL_SIDE
    assert best.strategy is GraspStrategy.VERTICAL_SIDE
    local = local_of(plan, best.position)
    assert local[0] == pytest.approx(0.0, abs=1e-9)
    # the centred slice's rim is at y = +0.12; held rim_depth in from it
    assert local[1] == pytest.approx(0.12 - GraspConfig().rim_depth, abs=3e-3)
    # closing along z: the width is the rim's rise above the well (table hides the rest)
    assert best.width == pytest.approx(0.8 * 0.025, abs=1.5e-3)
    np.testing.assert_allclose(np.abs(best.closing), [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(best.approach, -plan.object_frame.rotation[:, 1], atol=1e-12)


def test_lying_box_gets_horizontal_side_grasp_along_x():
    points = box_surface((0.10, 0.05, 0.07), xy=(0.5, 0.0))
    plan = plan_grasps(points, TABLE)
    best = plan.best
    assert plan.chosen_strategy is GraspStrategy.HORIZONTAL_SIDE
    assert best.width == pytest.approx(0.10, abs=2e-3)
    np.testing.assert_allclose(best.position, [0.5, 0.0, 0.035], atol=2e-3)
    np.testing.assert_allclose(np.abs(best.closing), [1, 0, 0], atol=2e-2)
    assert abs(best.approach[1]) == pytest.approx(1.0, abs=2e-3)


def test_long_box_falls_back_to_top_grasp():
    points = box_surface((0.20, 0.04, 0.08), xy=(0.5, 0.0))
    plan = plan_grasps(points, TABLE)
    assert plan.chosen_strategy is GraspStrategy.HORIZONTAL_SIDE
    assert plan.best.strategy is GraspStrategy.TOP
    assert plan.rejected["horizontal_side"]["wider_than_gripper"] >= 1
    assert plan.best.width == pytest.approx(0.04, abs=2e-3)
    no_fallback = plan_grasps(points, TABLE, config=GraspConfig(fallback=False))
    assert not no_fallback and "wider than gripper" in no_fallback.reason


def test_centre_too_wide_ranks_the_others_by_palm_fit():
    rng = np.random.default_rng(3)
    centre = box_surface((0.06, 0.15, 0.25), n=3000, rng=rng)
    arms = np.concatenate([box_surface((0.07, w, 0.25), n=1500, xy=(0.5 + dx, 0.0), rng=rng)
                           for dx, w in [(-0.065, 0.03), (0.065, 0.06)]])
    points = np.concatenate([centre, arms])
    plan = plan_grasps(points, TABLE)
    assert plan.chosen_strategy is GraspStrategy.TOP
    widths = np.array([g.width for g in plan.grasps])
    assert np.all(widths <= 0.12)
    xs = np.array([local_of(plan, g.position)[0] for g in plan.grasps])
    assert np.all(np.abs(xs) > 0.03)                        # the wide centre is gone
    fit = np.abs(widths - 0.05)
    assert np.all(np.diff(fit) >= -1e-12)                   # ranked by palm fit
    assert plan.best.width == pytest.approx(0.06, abs=3e-3)
    scores = [g.score for g in plan.grasps]
    assert scores == sorted(scores, reverse=True)


def test_candidates_at_box_limits_are_rejected():
    points = box_surface((0.06, 0.05, 0.25), xy=(0.5, 0.0))
    plan = plan_grasps(points, TABLE)
    n = slice_count(plan.object_frame.extent[0], GraspConfig())
    assert n in (3, 5)  # about 0.06 / 0.02, made odd
    assert plan.rejected["top"] == {"at_box_limit": 2}
    assert len(plan.grasps) == n - 2
    assert local_of(plan, plan.best.position)[0] == pytest.approx(0.0, abs=1e-9)


def test_orientation_quaternion_matches_gripper_axes():
    for points in [cylinder_surface(0.03, 0.15), plate_surface(0.12, 0.03),
                   box_surface((0.10, 0.05, 0.07), yaw=0.7)]:
        for grasp in plan_grasps(points, TABLE).grasps:
            rotation = matrix_from_quaternion(grasp.orientation)
            np.testing.assert_allclose(rotation, grasp.rotation_matrix(), atol=1e-9)
            np.testing.assert_allclose(rotation[:, 2], grasp.approach, atol=1e-9)
            np.testing.assert_allclose(rotation[:, 1], grasp.closing, atol=1e-9)
            np.testing.assert_allclose(grasp.pre_grasp_orientation, grasp.orientation)


def test_pre_grasp_distance_is_configurable():
    points = cylinder_surface(0.03, 0.15)
    best = plan_grasps(points, TABLE, config=GraspConfig(pre_grasp_distance=0.2)).best
    np.testing.assert_allclose(best.pre_grasp_position - best.position, [0, 0, 0.2], atol=1e-12)


def test_plan_serialises():
    plan = plan_grasps(cylinder_surface(0.03, 0.15), TABLE)
    data = plan.to_dict()
    assert data["chosen_strategy"] == "top"
    assert len(data["grasps"]) == len(plan.grasps)
    assert data["grasps"][0]["width"] == pytest.approx(plan.best.width)


# -- the baseline -------------------------------------------------------------
def test_centroid_top_grasp_is_at_the_centroid():
    points = box_surface((0.20, 0.04, 0.08), xy=(0.5, 0.1))
    plan = centroid_top_grasp(points, TABLE)
    assert len(plan.grasps) == 1 and plan.best.strategy is GraspStrategy.CENTROID_TOP
    np.testing.assert_allclose(plan.best.position, points.mean(axis=0), atol=1e-12)
    np.testing.assert_allclose(plan.best.approach, [0, 0, -1], atol=1e-12)
    assert plan.best.width == pytest.approx(0.04, abs=2e-3)


# -- bad input ----------------------------------------------------------------
def test_too_few_points_gives_empty_plan_with_reason():
    plan = plan_grasps(np.random.default_rng(0).uniform(0, 0.1, (5, 3)), TABLE)
    assert not plan and plan.best is None and "too few points" in plan.reason
    with pytest.raises(GraspPlanningError, match="too few points"):
        require_grasp(plan)
    assert "too few points" in centroid_top_grasp(np.zeros((0, 3)), TABLE).reason


def test_non_finite_points_are_dropped():
    points = cylinder_surface(0.03, 0.15)
    noisy = np.concatenate([points, np.full((50, 3), np.nan), [[np.inf, 0, 0]]])
    a, b = plan_grasps(points, TABLE), plan_grasps(noisy, TABLE)
    np.testing.assert_allclose(a.best.position, b.best.position)
    assert "too few points" in plan_grasps(np.full((100, 3), np.nan), TABLE).reason


def test_one_line_cloud_is_degenerate():
    t = np.linspace(0, 0.1, 200)
    line = np.column_stack([0.5 + t, np.zeros_like(t), np.full_like(t, 0.05)])
    plan = plan_grasps(line, [0, 0, 1])
    assert not plan and "degenerate" in plan.reason and "line" in plan.reason
    vertical = np.column_stack([np.full_like(t, 0.5), np.zeros_like(t), t])
    assert "degenerate" in plan_grasps(vertical, [0, 0, 1]).reason


def test_flat_patch_on_table_is_degenerate():
    rng = np.random.default_rng(1)
    patch = np.column_stack([rng.uniform(0.4, 0.5, 500), rng.uniform(-0.05, 0.05, 500),
                             np.zeros(500)])
    plan = plan_grasps(patch, TABLE)
    assert not plan and "flat" in plan.reason
    assert plan.object_frame is not None and np.all(np.isfinite(plan.object_frame.T_world_object))


def test_object_wider_than_gripper_everywhere_gives_reason():
    plan = plan_grasps(box_surface((0.30, 0.25, 0.20)), TABLE)
    assert not plan
    assert "wider than gripper" in plan.reason
    assert set(plan.rejected) == {"top", "horizontal_side", "vertical_side"}


@pytest.mark.parametrize("points", [np.zeros((10, 2)), np.zeros((3, 3, 3, 3)),
                                    np.array([["a", "b", "c"]] * 20)])
def test_bad_shapes_raise_cloud_error(points):
    with pytest.raises(CloudError):
        plan_grasps(points, TABLE)


def test_bad_normal_base_and_config_raise():
    points = cylinder_surface(0.03, 0.15)
    with pytest.raises(CloudError, match="normal"):
        plan_grasps(points, [0, 0, 0])
    with pytest.raises(CloudError, match="normal"):
        plan_grasps(points, [0, 1])
    with pytest.raises(InvalidInput, match="arm_base"):
        plan_grasps(points, TABLE, arm_base=(0, np.nan, 0))
    with pytest.raises(InvalidInput, match="GraspConfig"):
        plan_grasps(points, TABLE, config={"palm_width": 0.05})
    with pytest.raises(CloudError, match="metres"):
        plan_grasps(points * 1e6, TABLE)


@pytest.mark.parametrize("values", [{"gripper_max_width": -1}, {"palm_width": 0.2},
                                    {"max_slices": 2}, {"min_points": 1.5},
                                    {"pre_grasp_distance": float("nan")}, {"fallback": 1},
                                    {"no_such_option": 1}])
def test_invalid_config_is_rejected(values):
    with pytest.raises(InvalidConfig):
        GraspConfig.from_dict(values)


def test_config_from_toml(tmp_path):
    path = tmp_path / "grasp.toml"
    path.write_text("[grasping]\npalm_width = 0.04\nslice_width = 0.01\n")
    config = GraspConfig.from_toml(path, "grasping")
    assert config.palm_width == 0.04 and config.slice_width == 0.01
    assert config.gripper_max_width == 0.12


# -- settings for the hand at a table -------------------------------------------
def test_side_grasp_min_height_moves_the_grasp_up_or_falls_back():
    points = box_surface((0.10, 0.05, 0.09), xy=(0.5, 0.0))
    plan = plan_grasps(points, TABLE, config=GraspConfig(side_grasp_min_height=0.05))
    assert plan.best.strategy is GraspStrategy.HORIZONTAL_SIDE
    assert all(g.position[2] >= 0.05 - 1e-9 for g in plan.grasps)
    assert plan.rejected["horizontal_side"]["too_close_to_table"] >= 1
    low = box_surface((0.10, 0.05, 0.06), xy=(0.5, 0.0))
    plan = plan_grasps(low, TABLE, config=GraspConfig(side_grasp_min_height=0.07))
    assert plan.chosen_strategy is GraspStrategy.HORIZONTAL_SIDE
    assert plan.best.strategy is GraspStrategy.TOP


@pytest.mark.parametrize("tilt", [0.0, 30.0, 70.0])
def test_vertical_side_tilt_turns_approach_and_closing_in_the_yz_plane(tilt):
    points = plate_surface(0.12, 0.025, xy=(0.5, 0.05))
    plan = plan_grasps(points, TABLE, config=GraspConfig(vertical_side_tilt_deg=tilt))
    best = plan.best
    R = plan.object_frame.rotation
    t = np.deg2rad(tilt)
    np.testing.assert_allclose(R.T @ best.approach, [0, -np.cos(t), -np.sin(t)], atol=1e-9)
    np.testing.assert_allclose(R.T @ best.closing, [0, -np.sin(t), np.cos(t)], atol=1e-9)
    assert best.pre_grasp_position[2] > best.position[2] - 1e-12
    np.testing.assert_allclose(matrix_from_quaternion(best.orientation), best.rotation_matrix(),
                               atol=1e-9)


def test_jaco_preset_keeps_paper_values_and_adds_hand_settings():
    config = GraspConfig.for_jaco()
    assert config.gripper_max_width == 0.12 and config.palm_width == 0.05
    assert config.embrace_width == 0.13 and config.box_axis == "auto"
    assert GraspConfig().embrace_width is None and GraspConfig().box_axis == "pca"
    assert config.vertical_side_tilt_deg == 70.0
    assert config.check_feasibility and config.ranking == "quality"
    assert not GraspConfig().check_feasibility and GraspConfig().ranking == "paper"
    assert GraspConfig.for_jaco(palm_width=0.04).palm_width == 0.04
    with pytest.raises(InvalidConfig):
        GraspConfig(vertical_side_tilt_deg=95.0)


# -- the hand rolled half a turn ------------------------------------------------
@pytest.mark.parametrize("tilt", [0.0, 70.0])
def test_turned_grasp_holds_the_same_point_along_the_same_line(tilt):
    points = plate_surface(radius=0.10, height=0.02, xy=(0.45, 0.05))
    # the geometry of the turn, without the hand checks (which find this plate too flat)
    plan = plan_grasps(points, TABLE, config=GraspConfig(vertical_side_tilt_deg=tilt))
    grasp = require_grasp(plan)
    turned = grasp.turned()
    assert turned.strategy is grasp.strategy and turned.width == grasp.width
    np.testing.assert_allclose(turned.position, grasp.position)
    np.testing.assert_allclose(turned.pre_grasp_position, grasp.pre_grasp_position)
    np.testing.assert_allclose(turned.approach, grasp.approach)
    np.testing.assert_allclose(turned.closing, -grasp.closing)
    # the quaternion is the gripper frame (x, y = closing, z = approach) of the turned grasp
    for q in (turned.orientation, turned.pre_grasp_orientation):
        np.testing.assert_allclose(matrix_from_quaternion(q), turned.rotation_matrix(), atol=1e-9)
    np.testing.assert_allclose(np.abs(turned.turned().orientation @ grasp.orientation), 1.0, atol=1e-12)


def test_the_strategy_bonus_follows_how_clearly_algorithm_1_chose():
    from graspling.grasping.strategies import selection_margin
    from graspling.perception.synthetic import box_surface

    # a box a millimetre wider than tall is "flat" by Algorithm 1, but barely
    assert selection_margin(np.array([0.09, 0.088, 0.087])) < 0.05
    assert selection_margin(np.array([0.20, 0.20, 0.02])) > 1.0
    table = TablePlane(normal=[0.0, 0.0, 1.0], offset=0.0)
    points = box_surface((0.12, 0.08, 0.079), xy=(0.45, 0.0), rng=np.random.default_rng(1))
    # (the rim rule off, so that the solid box keeps its vertical side candidates)
    full = plan_grasps(points, table, config=GraspConfig.for_jaco(strategy_margin=0.0,
                                                                  min_rim_drop=0.0))
    scaled = plan_grasps(points, table, config=GraspConfig.for_jaco(min_rim_drop=0.0))
    chosen = scaled.chosen_strategy
    best_of = lambda plan: max(g.score for g in plan.grasps if g.strategy is chosen)
    # the chosen strategy's grasps score nearly the whole bonus less when the choice is marginal
    assert best_of(full) - best_of(scaled) > 0.8 * GraspConfig.for_jaco().strategy_bonus



def test_a_vertical_side_grasp_holds_a_tall_object_low_enough_not_to_tip_it():
    """A cup seen with its flanks edge on: the middle slices hold only rim points, and a
    grasp at their middle would pinch the rim's top, where the closing fingers tip a
    cup as tall as it is wide over. The grasp comes down to half the cup's span across
    the fingers above the table; a flat dish's rim stays where it is."""
    from graspling.grasping.strategies import strategy_axes, strategy_candidates

    rng = np.random.default_rng(0)

    def hollow(height, width):
        x = rng.uniform(-0.05, 0.05, 6000)
        y = rng.choice([-width / 2, width / 2], 6000) + rng.normal(0, 0.001, 6000)
        z = rng.uniform(-height / 2, height / 2, 6000)
        flank = np.abs(x) < 0.02
        z[flank] = rng.uniform(height / 2 - 0.01, height / 2, np.count_nonzero(flank))
        return np.column_stack([x, y, z]), np.array([0.1, width, height])

    config = GraspConfig.for_jaco()
    closing = np.abs(strategy_axes(GraspStrategy.VERTICAL_SIDE, config)[1])
    for (height, width), lowered in (((0.07, 0.075), True), ((0.03, 0.12), False)):
        local, extent = hollow(height, width)
        candidates = strategy_candidates(GraspStrategy.VERTICAL_SIDE, local, extent, config)
        middle = np.abs(candidates.positions[:, 0]) < 0.01
        assert middle.any()
        above_table = candidates.positions[middle, 2] + height / 2
        rim = height - 0.005                  # the middle of the rim's points
        if lowered:
            np.testing.assert_allclose(above_table, 0.5 * float(closing @ extent), atol=1e-9)
            assert np.all(above_table < rim - 0.015)
        else:
            np.testing.assert_allclose(above_table, rim, atol=0.002)
    # without the table under the box (box_to_table off), or as the paper does
    # (tip_guard off), the rim's middle is kept
    local, extent = hollow(0.07, 0.075)
    for off in (dict(box_to_table=False), dict(tip_guard=False)):
        kept = strategy_candidates(GraspStrategy.VERTICAL_SIDE, local, extent,
                                   GraspConfig.for_jaco(**off))
        middle = np.abs(kept.positions[:, 0]) < 0.01
        np.testing.assert_allclose(kept.positions[middle, 2] + 0.035, 0.065, atol=0.002)
    assert not GraspConfig().tip_guard
