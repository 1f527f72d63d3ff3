"""Grasp trials (Sect. 8.3): object choice, summaries, outputs, and one real trial."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from graspling.evaluation.grasp_trials import (OCRTOC_DEV_SELECTION, OCRTOC_EXTRA_SELECTION,
                                               OCRTOC_OTHER_SELECTION, OCRTOC_SELECTION,
                                               GraspTrialsConfig, TrialResult, contact_sheet,
                                               execute_first_reachable, object_group,
                                               run_object_trials, select_objects, success_plot,
                                               summarise, write_csv)
from graspling.errors import InvalidConfig, InvalidInput
from tests.helpers import shared_path


def make(object_, orientation, planner="heuristic", success=True, strategy="top",
         failure=None, category="mug"):
    return TrialResult(object=object_, category=category, orientation=orientation,
                       yaw_deg=60.0 * orientation, planner=planner, success=success,
                       stage="done" if success else "close", failure=failure, message="",
                       chosen_strategy=strategy, strategy=strategy, width=0.07, candidates=3,
                       points=500, planning_ms=0.8,
                       image=np.full((30, 40, 3), 120, np.uint8))


@pytest.fixture
def results():
    out = []
    for k in range(6):
        out.append(make("mug_1", k, success=k != 2, failure=None if k != 2 else "empty_hand"))
        out.append(make("plate_1", k, success=False, strategy="vertical_side",
                        failure="unreachable" if k < 4 else "slipped", category="plate"))
        out.append(make("mug_1", k, planner="centroid_top", strategy="centroid_top",
                        success=k % 2 == 0, failure=None if k % 2 == 0 else "slipped"))
    return out


def test_builtin_selection_is_round_robin_over_categories():
    from graspling.sim.objects import builtin_library

    library = builtin_library()
    chosen = select_objects(library, 21)
    assert len(chosen) == 21 and len({s.name for s in chosen}) == 21
    categories = [s.category for s in chosen]
    assert set(categories) == set(library.categories)
    counts = {c: categories.count(c) for c in set(categories)}
    assert max(counts.values()) - min(counts.values()) <= 1
    assert [s.name for s in chosen[:2]] == [library.of_category(categories[0])[0].name,
                                           library.of_category(categories[1])[0].name]
    assert len(select_objects(library, 100)) == len(library)


def test_ocrtoc_selection_names_21_real_objects():
    from graspling.sim.objects import folder_library

    root = shared_path("meshes", "ocrtoc")
    library = folder_library(root)
    chosen = select_objects(library, 21)
    assert [s.name for s in chosen] == list(OCRTOC_SELECTION)
    assert len(set(OCRTOC_SELECTION)) == 21
    # the development selection: 21 others of the same groups, none of the test's
    dev = select_objects(library, 21, "dev")
    assert [s.name for s in dev] == list(OCRTOC_DEV_SELECTION)
    assert len(set(OCRTOC_DEV_SELECTION)) == 21 and not set(OCRTOC_DEV_SELECTION) & set(OCRTOC_SELECTION)
    assert ({object_group(s.category) for s in dev} == {object_group(s.category) for s in chosen}
            == {"boxes", "containers", "cylinders", "flat objects", "fruit"})
    # the extra development selection: 21 further objects, in neither of the others
    extra = select_objects(library, 21, "extra")
    assert [s.name for s in extra] == list(OCRTOC_EXTRA_SELECTION)
    assert len(set(OCRTOC_EXTRA_SELECTION)) == 21
    assert not set(OCRTOC_EXTRA_SELECTION) & (set(OCRTOC_SELECTION) | set(OCRTOC_DEV_SELECTION))
    assert "tools" in {object_group(s.category) for s in extra}
    # the 8 others, in none of the three
    others = select_objects(library, 21, "others")
    assert [s.name for s in others] == list(OCRTOC_OTHER_SELECTION)
    assert len(set(OCRTOC_OTHER_SELECTION)) == 8 and not set(OCRTOC_OTHER_SELECTION) & (
        set(OCRTOC_SELECTION) | set(OCRTOC_DEV_SELECTION) | set(OCRTOC_EXTRA_SELECTION))
    with pytest.raises(InvalidConfig, match="selection"):
        select_objects(library, 21, "holdout")


def test_the_command_offers_every_named_selection():
    from graspling.evaluation.commands.grasp_trials import SELECTIONS
    from graspling.evaluation.grasp_trials import OCRTOC_SELECTIONS

    assert SELECTIONS == tuple(OCRTOC_SELECTIONS)


def test_summary_counts_per_object_strategy_and_failure(results):
    summary = summarise(results, "heuristic")
    assert summary["trials"] == 12 and summary["successes"] == 5
    assert summary["success_rate"] == pytest.approx(5 / 12)
    assert summary["per_object"]["mug_1"] == {"trials": 6, "successes": 5,
                                              "success_rate": pytest.approx(5 / 6),
                                              "first_attempt_successes": 0,
                                              "first_attempt_rate": 0.0}
    assert summary["per_strategy"]["vertical_side"]["successes"] == 0
    assert summary["per_failure_reason"] == {"empty_hand": 1, "slipped": 2, "unreachable": 4}
    assert summary["objects_grasped_at_least_once"] == 1
    baseline = summarise(results, "centroid_top")
    assert baseline["trials"] == 6 and baseline["successes"] == 3


def test_csv_has_one_row_per_trial(results, tmp_path):
    path = write_csv(tmp_path / "trials.csv", results)
    rows = list(csv.DictReader(open(path)))
    assert len(rows) == len(results)
    assert rows[0]["object"] == "mug_1" and rows[0]["success"] == "True"
    assert set(TrialResult.CSV_FIELDS) == set(rows[0])


def test_contact_sheet_frames_successes_green_and_failures_red(results, tmp_path):
    import cv2

    path = contact_sheet(tmp_path / "sheet.png", results, "heuristic")
    sheet = cv2.cvtColor(cv2.imread(str(path)), cv2.COLOR_BGR2RGB)
    h, w = 30, 40
    # at least 640 px wide, so that the title fits
    assert sheet.shape == (40 + 2 * (h + 4), max(150 + 6 * (w + 4), 640), 3)
    ok = sheet[40 + 1, 150 + 1]            # mug_1, 0 deg: success
    bad = sheet[40 + 1, 150 + 2 * (w + 4) + 1]   # mug_1, 120 deg: failure
    assert ok[1] > 150 and ok[0] < 80
    assert bad[0] > 180 and bad[1] < 80
    with pytest.raises(InvalidInput):
        contact_sheet(tmp_path / "none.png", results, "nobody")


def test_success_plot_bars_are_the_per_object_rates(results, tmp_path):
    import matplotlib.image

    path = success_plot(tmp_path / "rate.png",
                        {"heuristic": summarise(results), "centroid_top": summarise(results, "centroid_top")})
    image = np.round(matplotlib.image.imread(path)[..., :3] * 255).astype(int)
    assert image.shape == (528, 880, 3)  # 8 x 4.8 in at 110 dpi
    blue = np.all(np.abs(image - [31, 119, 180]) < 8, axis=-1).sum()    # heuristic bars
    orange = np.all(np.abs(image - [255, 127, 14]) < 8, axis=-1).sum()  # baseline bars
    # equal-width bars: the painted areas go as the rates, mug_1 5/6 (plate_1 0) against 1/2
    assert orange > 1000 and blue / orange == pytest.approx((5 / 6) / (1 / 2), rel=0.03)


def test_success_plot_ticks_the_first_attempt_rate_on_each_bar(results, tmp_path):
    import dataclasses

    import matplotlib.image

    # mug_1 held in 5 of 6 trials, 3 of them at the first attempt
    firsts = [dataclasses.replace(r, first_success=r.success and r.orientation < 4)
              for r in results if r.planner == "heuristic"]
    path = success_plot(tmp_path / "rate.png", {"heuristic": summarise(firsts)})
    image = np.round(matplotlib.image.imread(path)[..., :3] * 255).astype(int)
    rows, cols = np.nonzero(np.all(np.abs(image - [31, 119, 180]) < 8, axis=-1))
    left = cols < cols.min() + 0.5 * (cols.max() - cols.min())      # mug_1's bar, not the legend
    rows, cols = rows[left & (rows > 60)], cols[left & (rows > 60)]
    top, bottom = rows.min(), rows.max()
    # the tick: a dark line across the bar at 3/6 of the axis, which the bar's 5/6 spans
    tick = int(round(bottom - (3 / 6) / (5 / 6) * (bottom - top)))
    band = image[tick - 3:tick + 4, cols.min() + 2:cols.max() - 1]
    assert np.all(band.max(axis=-1) < 60, axis=-1).any()
    assert not np.all(image[top + 3:tick - 4, cols.min() + 2:cols.max() - 1].max(axis=-1) < 60,
                      axis=-1).any()


def test_memory_record_goes_to_the_working_memory(results, tmp_path):
    from graspling.memory import MemoryStore

    with MemoryStore(tmp_path / "memory") as store:
        for result in results[:3]:
            store.working.record_grasp(result.memory_record())
        stored = store.working.grasp_trials()
    assert [r["success"] for r in stored] == [r.success for r in results[:3]]
    assert stored[1]["failure"] == "unreachable" and stored[1]["object"] == "plate_1"


@pytest.mark.parametrize("values", [{"orientations": 0}, {"lift_height": -1.0},
                                    {"object_xy": (0.4,)}, {"jobs": 1.5},
                                    {"grasp": {"palm_width": 0.3}},
                                    {"robot": {"approach_speed": 0.0}}])
def test_invalid_trial_config(values):
    with pytest.raises(InvalidConfig):
        GraspTrialsConfig.from_dict(values)


def test_the_trials_robot_is_configured_with_the_trials():
    from graspling.sim.robot import RobotConfig

    config = GraspTrialsConfig.from_dict({"robot": {"kinematic_free_motion": False,
                                                    "approach_speed": 0.04}})
    assert config.robot == RobotConfig(kinematic_free_motion=False, approach_speed=0.04)
    assert config.to_dict()["robot"]["kinematic_free_motion"] is False
    assert GraspTrialsConfig().robot == RobotConfig()
    with pytest.raises(InvalidConfig, match="robot"):
        GraspTrialsConfig(robot={"approach_speed": 0.04})


def test_cli_registers_the_commands():
    from graspling.evaluation.cli import build_parser

    parser = build_parser()
    args = parser.parse_args(["grasp-trials", "--objects", "builtin", "--orientations", "2",
                              "--seed", "3", "--out", "x"])
    assert args.orientations == 2 and args.seed == 3 and callable(args.handler)
    assert callable(parser.parse_args(["serve-meal", "--out", "y"]).handler)
    args = parser.parse_args(["grasp-trials", "--planner", "antipodal", "--planner", "heuristic",
                              "--attempts", "1", "--jobs", "2", "--scheduler", "tcp://h:8786",
                              "--out", "x"])
    assert args.planner == ["antipodal", "heuristic"] and args.attempts == 1
    assert args.jobs == 2 and args.scheduler == "tcp://h:8786"
    assert args.friction is None
    assert parser.parse_args(["grasp-trials", "--friction", "0.3", "--out", "x"]).friction == 0.3


def test_trials_run_through_the_shared_parallel_switch(monkeypatch):
    # the objects go to evaluation.parallel.run_jobs with the scheduler address
    import graspling.evaluation.parallel as parallel
    from graspling.evaluation.grasp_trials import run_grasp_trials
    from graspling.sim.objects import builtin_library

    seen = {}

    def fake(function, arguments, jobs=1, scheduler=None, on_result=None, **kwargs):
        arguments = list(arguments)
        seen.update(jobs=jobs, scheduler=scheduler, n=len(arguments), planners=arguments[0][3])
        results = [[make(a[0].name, 0)] for a in arguments]
        for i, r in enumerate(results):
            on_result(i, r)
        return results

    monkeypatch.setattr(parallel, "run_jobs", fake)
    results = run_grasp_trials(builtin_library(), GraspTrialsConfig(n_objects=3, jobs=2,
                                                                    planners=("heuristic",)),
                               scheduler="tcp://h:8786")
    assert seen == {"jobs": 2, "scheduler": "tcp://h:8786", "n": 3, "planners": ("heuristic",)}
    assert len(results) == 3


@pytest.mark.slow
def test_one_object_two_orientations_in_simulation():
    from graspling.sim.objects import builtin_library

    spec = builtin_library()["can_1"]
    config = GraspTrialsConfig(orientations=2)
    results = run_object_trials(spec, config, seed=0, planners=("heuristic", "centroid_top"))
    assert [(r.orientation, r.planner) for r in results] == [
        (0, "heuristic"), (0, "centroid_top"), (1, "heuristic"), (1, "centroid_top")]
    heuristic = [r for r in results if r.planner == "heuristic"]
    # a 6.6 cm can standing upright: a centred top grasp of its diameter, lifted and placed
    assert all(r.chosen_strategy == "top" and r.strategy == "top" for r in heuristic)
    assert all(abs(r.width - 0.066) < 0.01 for r in heuristic)
    assert all(r.success for r in heuristic), [r.message for r in heuristic]
    assert all(r.image is not None and r.image.shape == (150, 200, 3) for r in results)
    # planning speed is measured in benchmarks/grasping.py, not asserted here


@pytest.mark.slow
def test_a_trial_runs_as_in_a_fresh_world_whatever_ran_before():
    """A planner's trial gives the same physics after another planner's trials as
    alone (every trial has a world of its own, its contact pairs in a fixed order):
    one planner's change cannot move another's figures. In one shared world the
    mug's final position moved by about 5 mm, and after a failed grasp of the bowl
    and the park that followed it the next trial's motion changed."""
    from graspling.sim.objects import builtin_library

    spec = builtin_library()["mug_1"]
    config = GraspTrialsConfig(orientations=2)
    alone = run_object_trials(spec, config, seed=4, planners=("centroid_top",))
    after = run_object_trials(spec, config, seed=4, planners=("heuristic", "centroid_top"))
    after = [r for r in after if r.planner == "centroid_top"]
    for one, other in zip(alone, after, strict=True):
        assert (one.success, one.message, one.simulated_s) == (other.success, other.message,
                                                               other.simulated_s)
        assert one.sensed_grip == other.sensed_grip and one.grasp == other.grasp


@pytest.mark.slow
def test_a_failed_grasp_does_not_change_the_next_trial():
    """The case the ordered pairs alone did not mend: in one shared world, the
    baseline's trial of the OCRTOC bowl in orientation 3 came out otherwise (a success
    at the first attempt against a failure alone) after the heuristic's failed grasp
    of it and the park that followed. Every trial now has a world of its own."""
    from graspling.sim.objects import folder_library

    spec = folder_library(shared_path("meshes", "ocrtoc"))["bowl"]
    config = GraspTrialsConfig(orientations=4, search_after_failure=False)
    alone = run_object_trials(spec, config, seed=11, planners=("centroid_top",))
    after = [r for r in run_object_trials(spec, config, seed=11,
                                          planners=("heuristic", "centroid_top"))
             if r.planner == "centroid_top"]
    for one, other in zip(alone, after, strict=True):
        assert (one.success, one.first_success, one.message, one.simulated_s) == (
            other.success, other.first_success, other.message, other.simulated_s)


def test_the_world_orders_its_contact_pairs_only_when_asked():
    from graspling.sim.world import WorldConfig

    assert WorldConfig().deterministic_pairs is False
    with pytest.raises(InvalidConfig, match="deterministic_pairs"):
        WorldConfig(deterministic_pairs=1)


@pytest.mark.slow
def test_a_bowl_wider_than_the_hand_is_lifted_by_its_rim():
    # the OCRTOC bowl is 16 cm across: wider than the hand's 12 cm every way, so the
    # paper's heuristics have nothing. At a plain mesh folder's friction (0.8), seen
    # from here, the centroid grasp passes the checks and goes first, the open
    # fingertips round its rim; without it, the rim grasp reaches into it preshaped
    # and lifts it, but the bowl swings from the pinch of its wall and lands off its place
    import dataclasses

    from graspling.sim.objects import folder_library

    spec = dataclasses.replace(folder_library(shared_path("meshes", "ocrtoc"))["bowl"],
                               friction=0.8)
    config = GraspTrialsConfig(orientations=1, max_attempts=1)
    [result] = run_object_trials(spec, config, seed=3, planners=["heuristic"])
    assert result.success, result.message
    assert result.strategy == "top" and result.grasp["preshape"] == 0.0
    assert result.width > 0.15                      # across the whole bowl
    rim_only = config.replace(grasp=config.grasp.replace(centroid_grasp=False))
    [result] = run_object_trials(spec, rim_only, seed=3, planners=["heuristic"])
    assert result.strategy == "top" and result.grasp["preshape"] > 0.5
    assert result.width < 0.03                      # across the wall, not the bowl
    assert result.success or result.failure == "not_set_down", result.message


def test_a_failed_grasp_is_the_same_grasp_of_the_moved_object():
    from graspling.evaluation.grasp_trials import _same_grasp
    from graspling.grasping import GraspConfig, plan_grasps
    from graspling.perception.synthetic import box_surface

    jaco = GraspConfig.for_jaco()
    box = (0.05, 0.16, 0.20)                 # tall: top grasps, slices along its length
    here = plan_grasps(box_surface(box, xy=(0.45, 0.0)), (0.0, 0.0, 1.0), config=jaco)
    # the object pushed 18 cm away and turned by the failed attempt: the same grasps
    there = plan_grasps(box_surface(box, xy=(0.30, 0.10), yaw=0.3), (0.0, 0.0, 1.0), config=jaco)
    assert _same_grasp(here.best, there.best) and _same_grasp(here.best, here.best.turned())
    # another slice of the same box is another grasp
    others = [g for g in there.grasps if abs(g.position[2] - there.best.position[2]) < 1e-9
              and np.linalg.norm(g.position - there.best.position) > 0.04]
    assert others and not any(_same_grasp(here.best, g) for g in others)


def test_turned_hand_must_be_a_bool():
    with pytest.raises(InvalidConfig, match="turned_hand"):
        GraspTrialsConfig(turned_hand=1)


@pytest.mark.slow
def test_flat_book_vertical_side_grasp_is_an_empty_hand_not_a_slip():
    # without the hand checks, the tilted vertical side grasp is executed: one finger
    # closes on the book's top, the other stops on the table; the lift leaves the book
    # behind, which is an empty hand (never held)
    from graspling.grasping import GraspConfig
    from graspling.sim.objects import builtin_library

    spec = builtin_library()["book_1"]
    unchecked = GraspTrialsConfig(orientations=1, max_attempts=1,
                                  grasp=GraspConfig(vertical_side_tilt_deg=70.0))
    [result] = run_object_trials(spec, unchecked, 0, ["heuristic"])
    assert result.strategy == "vertical_side"
    assert not result.success and not result.cannot_take
    assert result.failure == "empty_hand"
    assert "only 1 finger(s) closed on the object" in result.message
    # with the checks, that grasp is never tried: its lower finger would meet the table
    [checked] = run_object_trials(spec, GraspTrialsConfig(orientations=1, max_attempts=1), 0,
                                  ["heuristic"])
    assert checked.strategy != "vertical_side"


class _ReachOnlyTurned:
    """A robot stand-in whose arm reaches a grasp only with the hand rolled (closing
    along -y in the world) and records what it executes."""

    def __init__(self):
        self.checked, self.executed = [], []

    def check_reachable(self, grasp, place_position=None, lift_height=0.15):
        self.checked.append(grasp)
        return None if grasp.closing[1] < 0 else "joint 5 beyond its limit at the pre-grasp"

    def execute_grasp(self, grasp, place_position=None, lift_height=0.15, object_id=None):
        self.executed.append(grasp)
        return "executed"


def _top_grasp():
    from graspling.grasping import plan_grasps

    rng = np.random.default_rng(0)
    t = rng.uniform(0, 2 * np.pi, 1500)
    can = np.column_stack([0.45 + 0.03 * np.cos(t), 0.03 * np.sin(t), rng.uniform(0, 0.1, 1500)])
    grasp = plan_grasps(can, (0.0, 0.0, 1.0)).best
    return grasp if grasp.closing[1] > 0 else grasp.turned()


def test_a_grasp_out_of_reach_is_executed_with_the_hand_turned():
    grasp = _top_grasp()
    robot = _ReachOnlyTurned()
    index, chosen, place, outcome = execute_first_reachable(
        robot, [grasp, grasp.turned()], (0.35, -0.3), grasp.position, 0.15)
    assert index == 1 and outcome == "executed" and robot.executed == [chosen]
    assert chosen.closing[1] < 0 and np.allclose(chosen.position, grasp.position)


def test_no_reachable_grasp_is_refused_before_any_motion():
    grasp = _top_grasp()
    robot = _ReachOnlyTurned()
    index, chosen, reasons, outcome = execute_first_reachable(
        robot, [grasp], (0.35, -0.3), grasp.position, 0.15)
    assert (index, chosen, outcome) == (-1, None, None) and robot.executed == []
    assert reasons == ["joint 5 beyond its limit at the pre-grasp"]


def test_object_groups_cover_the_report_groups():
    from graspling.evaluation.grasp_trials import object_group

    assert object_group("food_box") == "boxes" and object_group("chips_can") == "cylinders"
    assert object_group("round_plate") == "flat objects" and object_group("mug") == "containers"
    assert object_group("apple") == "fruit" and object_group("widget") == "other"
    assert object_group("clamp") == "tools" and object_group("screwdriver") == "tools"


def test_planners_must_be_known_and_distinct():
    with pytest.raises(InvalidConfig, match="planners"):
        GraspTrialsConfig(planners=("heuristic", "magic"))
    with pytest.raises(InvalidConfig, match="planners"):
        GraspTrialsConfig(planners=("heuristic", "heuristic"))
    assert GraspTrialsConfig(baseline=False).run_planners == ("heuristic", "paper", "antipodal")


def test_the_segmentation_method_is_checked_before_any_trial():
    with pytest.raises(InvalidConfig, match="segmentation"):
        GraspTrialsConfig(segmentation="watershed")
    with pytest.raises(InvalidConfig, match="selection"):
        GraspTrialsConfig(selection="holdout")
    assert GraspTrialsConfig(segmentation="convex").segmentation == "convex"


def test_summary_separates_first_attempt_from_within_attempts():
    first = make("mug_1", 0)
    first = TrialResult(**{**first.__dict__, "first_success": True, "n_attempts": 1})
    second = make("mug_1", 1)
    second = TrialResult(**{**second.__dict__, "first_success": False, "n_attempts": 2})
    refused = TrialResult(**{**make("plate_1", 0, success=False, failure="no_grasp_planned",
                                    category="plate").__dict__,
                             "cannot_take": True, "message": "no feasible grasp: too flat"})
    summary = summarise([first, second, refused], "heuristic")
    assert summary["successes"] == 2 and summary["first_attempt_successes"] == 1
    assert summary["success_rate"] == pytest.approx(2 / 3)
    assert summary["first_attempt_rate"] == pytest.approx(1 / 3)
    assert summary["cannot_take"] == [{"object": "plate_1", "orientation": 0,
                                       "reason": "no feasible grasp: too flat"}]


def test_a_trial_reports_why_its_first_attempt_failed_beside_its_last_outcome(tmp_path):
    """The headline rate is the first attempt's: a trial that slipped first and held at
    the second says "slipped" as its first failure, not its last outcome's nothing."""
    retried = TrialResult(**{**make("bottle_1", 0).__dict__, "n_attempts": 2, "attempts": (
        {"success": False, "failure": "slipped", "message": "object rose 0.002 m"},
        {"success": True, "message": "grasped, carried and released"})})
    first = TrialResult(**{**make("bottle_1", 1).__dict__, "first_success": True, "attempts": (
        {"success": True, "message": "grasped, carried and released"},)})
    refused = TrialResult(**{**make("plate_1", 0, success=False, failure="no_grasp_planned",
                                    category="plate").__dict__,
                             "cannot_take": True, "message": "no feasible grasp: too flat"})
    assert (retried.first_failure, retried.first_message) == ("slipped", "object rose 0.002 m")
    assert retried.failure is None and retried.success
    assert (first.first_failure, first.first_message) == (None, "")
    # a trial recorded without its attempts falls back on its outcome
    assert (refused.first_failure, refused.first_message) == ("no_grasp_planned",
                                                             "no feasible grasp: too flat")
    silent = TrialResult(**{**make("bottle_1", 2).__dict__, "attempts": ({"success": False},)})
    summary = summarise([retried, first, refused, silent], "heuristic")
    assert summary["per_first_attempt_failure_reason"] == {"no_grasp_planned": 1, "slipped": 1,
                                                           "unknown": 1}
    assert summary["per_failure_reason"] == {"no_grasp_planned": 1}
    rows = list(csv.DictReader(open(write_csv(tmp_path / "trials.csv", [retried, first]))))
    assert [row["first_failure"] for row in rows] == ["slipped", ""]
    assert rows[0]["first_message"] == "object rose 0.002 m" and rows[0]["failure"] == ""


def test_summary_counts_the_attempts_the_grip_reflex_firmed():
    held = TrialResult(**{**make("bottle_1", 0).__dict__, "attempts": (
        {"success": False, "failure": "slipped", "grip_firmed": True},
        {"success": True, "grip_firmed": True})})
    plain = TrialResult(**{**make("bottle_1", 1).__dict__, "attempts": (
        {"success": True, "grip_firmed": False}, {"success": False, "failure": "slipped"})})
    assert summarise([held, plain], "heuristic")["grip_reflex"] == {"attempts": 2, "succeeded": 1}


@pytest.mark.slow
def test_after_a_failed_grasp_the_robot_looks_for_the_object_where_it_fell():
    """An object 30 cm from where it stood (a slipped grasp dropped it there) is out of
    the first look's window and radius: before any grasp failed that is "not
    detected"; after one failed, the robot looks over its whole image and plans on
    the object where it lies, unless ``search_after_failure`` is off."""
    from graspling.evaluation.grasp_trials import NOT_DETECTED, _attempt
    from graspling.grasping import GraspConfig, plan_grasps
    from graspling.perception.synthetic import box_surface
    from graspling.sim.objects import builtin_library
    from graspling.sim.robot import RobotConfig, SimulatedRobot
    from graspling.sim.world import TabletopWorld, WorldConfig

    spec = builtin_library()["can_1"]
    failed = [plan_grasps(box_surface((0.066, 0.066, 0.12), xy=(0.45, 0.0)), (0.0, 0.0, 1.0),
                          config=GraspConfig.for_jaco()).best]
    fell_at = (0.40, 0.30)
    with TabletopWorld(WorldConfig(seed=5, deterministic_pairs=True)) as world:
        robot = SimulatedRobot(world, config=RobotConfig(return_to_park=False))
        try:
            robot.reset(observe=False, step=False)
            placed = world.add_object(spec, xy=fell_at, yaw=0.0, seed=5)
            near = np.array([0.45, 0.0])

            def attempt(config, failed_before):
                config = GraspTrialsConfig.from_dict(dict(config, max_ranked_grasps=1))
                return _attempt(world, robot, "centroid_top", config, placed, near,
                                failed_before, seed=5)

            first = attempt({}, [])
            assert first["failure"] == NOT_DETECTED and "within 0.15 m" in first["message"]
            off = attempt({"search_after_failure": False}, failed)
            assert off["failure"] == NOT_DETECTED
            lies = np.asarray(world.object_pose(placed)[:2, 3])
            assert np.linalg.norm(lies - near) > 0.25
            again = attempt({}, failed)
            assert again.get("failure") != NOT_DETECTED, again
            assert again["points"] > 100
            # the grasp planned (and tried) is over the object where it fell (the centroid
            # of its seen side, within its 3.3 cm radius of its axis)
            position = np.asarray(again["grasp"]["position"][:2])
            assert np.linalg.norm(position - lies) < 0.033, again["message"]
        finally:
            robot.close()


def test_search_after_failure_must_be_a_bool():
    with pytest.raises(InvalidConfig, match="search_after_failure"):
        GraspTrialsConfig(search_after_failure="yes")


def test_after_a_slip_the_checked_planners_count_on_less_friction():
    from dataclasses import replace

    from graspling.evaluation.grasp_trials import _after_slip
    from graspling.grasping import Grasp, GraspConfig, GraspStrategy

    config = GraspTrialsConfig(slip_friction_factor=0.8)
    grasp = Grasp(GraspStrategy.TOP, np.zeros(3), np.array([0.0, 1.0, 0.0, 0.0]), 0.11,
                  np.array([0.0, 0.0, 0.1]), np.array([0.0, 1.0, 0.0, 0.0]), friction_demand=0.6)

    def slipped(demand=0.6, failure="slipped"):
        return {"failure": failure, "grasp_object": replace(grasp, friction_demand=demand)}

    after = _after_slip(config, config, "heuristic", slipped())
    assert after.grasp.grip_friction == pytest.approx(0.48)
    # a second slip lowers it further, never raises it
    lower = _after_slip(after, config, "heuristic", slipped(0.5))
    assert lower.grasp.grip_friction == pytest.approx(0.4)
    # other failures, other planners, pads facing the palm, or the setting off: unchanged
    for planner, record, trial in (("heuristic", slipped(failure="empty_hand"), config),
                                   ("centroid_top", slipped(), config),
                                   ("lmlda", slipped(), config),
                                   ("antipodal", slipped(), config),
                                   ("heuristic", slipped(0.0), config),
                                   ("heuristic", slipped(float("nan")), config),
                                   ("heuristic", slipped(), GraspTrialsConfig(
                                       slip_friction_factor=None)),
                                   ("heuristic", slipped(), GraspTrialsConfig(
                                       slip_friction_factor=0.0))):
        assert _after_slip(trial, trial, planner, record) is trial
    for bad in (1.5, -0.2, float("nan")):
        with pytest.raises(InvalidConfig, match="slip_friction_factor"):
            GraspTrialsConfig(slip_friction_factor=bad)
    # on by default, at half the slipped grasp's demand
    default = GraspTrialsConfig()
    assert _after_slip(default, default, "heuristic", slipped()).grasp.grip_friction \
        == pytest.approx(0.3)
    # the paper's settings predict no contacts, so no demand (NaN): their slips
    # change nothing, and the default factor is accepted with them
    from graspling.grasping import plan_grasps
    from graspling.perception.synthetic import box_surface

    plan = plan_grasps(box_surface((0.06, 0.06, 0.12), xy=(0.45, 0.0)), (0.0, 0.0, 1.0),
                       config=GraspConfig())
    assert plan.grasps and all(np.isnan(g.friction_demand) for g in plan.grasps)
    paper = GraspTrialsConfig(grasp=GraspConfig())
    assert _after_slip(paper, paper, "heuristic", slipped(float("nan"))) is paper
