"""The segmentation commands (segment, eval-segmentation, demo) and the scoring."""

import csv
import json

import numpy as np
import pytest

from graspling.evaluation.cli import EXIT_ERROR, main
from graspling.evaluation.segmentation_eval import aggregate, evaluate_scene
from graspling.perception import detect_objects, tabletop_scene, write_cloud
from graspling.perception.types import PointCloud
from tests.helpers import shared_path


@pytest.fixture(scope="module")
def scene_file(tmp_path_factory):
    synthetic = tabletop_scene(seed=11, n_objects=3, image_size=(200, 150))
    path = tmp_path_factory.mktemp("scenes") / "scene0.pcd"
    write_cloud(path, synthetic.cloud)
    return path, synthetic


def test_segment_writes_result_objects_and_picture(tmp_path, scene_file, capsys):
    path, synthetic = scene_file
    assert main(["segment", str(path), "--out", str(tmp_path)]) == 0
    result = json.loads((tmp_path / "result.json").read_text())
    assert result["command"] == "segment" and "preprocess" in result["config"]
    assert result["table"]["inlier_count"] > 0
    np.testing.assert_allclose(np.linalg.norm(result["table"]["normal"]), 1.0)
    assert result["n_objects"] == 3
    for obj, ply in zip(result["objects"], result["object_files"]):
        assert set(obj) >= {"id", "point_count", "centroid", "bounding_box", "kept", "reject_reason"}
        assert (tmp_path / ply).stat().st_size > 100
    png = (tmp_path / "segmentation.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    assert "3 object(s) kept" in capsys.readouterr().out


def test_segment_of_an_unorganised_cloud_draws_a_top_view(tmp_path, scene_file):
    path, synthetic = scene_file
    cloud = synthetic.cloud
    finite = np.isfinite(cloud.points).all(axis=1)
    ply = write_cloud(tmp_path / "flat.ply", PointCloud(cloud.points[finite], cloud.colors[finite]))
    assert main(["segment", str(ply), "--out", str(tmp_path / "out"), "--no-ply"]) == 0
    result = json.loads((tmp_path / "out" / "result.json").read_text())
    assert result["input"]["organized"] is False and result["n_objects"] == 3
    assert result["object_files"] == []
    assert (tmp_path / "out" / "segmentation.png").stat().st_size > 10_000


def test_segment_errors_are_one_line_exit_2(tmp_path, capsys):
    assert main(["segment", str(tmp_path / "absent.pcd"), "--out", str(tmp_path)]) == EXIT_ERROR
    assert "CloudFormatError" in capsys.readouterr().err
    write_cloud(tmp_path / "wall.pcd", np.c_[np.full(2000, 1.0), np.random.default_rng(0).random((2000, 2))])
    assert main(["segment", str(tmp_path / "wall.pcd"), "--out", str(tmp_path), "--up", "0", "0", "1"]) == EXIT_ERROR
    assert "NoTableFound" in capsys.readouterr().err


def test_scores_of_a_hand_made_segmentation():
    synthetic = tabletop_scene(seed=2, n_objects=2, image_size=(160, 120))
    scene = detect_objects(synthetic.cloud, up=synthetic.up)
    perfect = evaluate_scene(synthetic.cloud.labels, scene, len(synthetic.cloud))
    assert perfect["n_gt_objects"] == perfect["gt_found"] == perfect["detections_correct"] == 2
    assert perfect["table_iou"] > 0.95
    nothing = evaluate_scene(synthetic.cloud.labels, None, len(synthetic.cloud))
    assert nothing["table_iou"] == 0.0 and nothing["gt_found"] == 0 and nothing["n_detected"] == 0
    summary = aggregate([dict(perfect, error=None), dict(nothing, error="NoTableFound")])
    assert summary["object_recall"] == 0.5 and summary["object_precision"] == 1.0
    assert summary["scenes_without_table"] == 1


def test_iou_counts_object_parts_of_one_decade_together():
    labels = np.array([0, 1, 1, 21, 22, 22, 30, 30])
    from graspling.perception.types import TableScene, TablePlane, ObjectCandidate, OrientedBox

    def cand(idx, k):
        c = PointCloud(np.zeros((len(idx), 3)), indices=np.array(idx))
        return ObjectCandidate(c, np.zeros(3), OrientedBox(np.zeros(3), np.eye(3), np.ones(3)), k)

    scene = TableScene(TablePlane([0, 0, 1.0], 0), PointCloud(np.zeros((2, 3)), indices=np.array([1, 2])),
                       np.zeros((3, 3)), (cand([3, 4, 5], 0), cand([6], 1)))
    row = evaluate_scene(labels, scene, len(labels), min_visible_points=0)
    assert row["table_iou"] == 1.0
    assert row["best_iou_per_object"] == [1.0, 0.5]
    assert row["gt_found"] == 2


def test_eval_segmentation_writes_json_csv_and_plot(tmp_path, scene_file):
    path, _ = scene_file
    second = tabletop_scene(seed=12, n_objects=2, image_size=(200, 150))
    write_cloud(path.parent / "scene1.pcd", second.cloud)
    out = tmp_path / "eval"
    assert main(["eval-segmentation", str(path.parent), "--out", str(out)]) == 0
    result = json.loads((out / "result.json").read_text())
    assert result["scenes"] == 2 and result["object_recall"] == 1.0
    assert result["object_precision"] == 1.0 and result["table_iou_mean"] > 0.9
    rows = list(csv.DictReader((out / "scenes.csv").open()))
    assert [r["scene"] for r in rows] == ["scene0.pcd", "scene1.pcd"]
    assert (out / "evaluation.png").stat().st_size > 10_000


def test_eval_segmentation_needs_labels(tmp_path):
    write_cloud(tmp_path / "plain.pcd", np.random.default_rng(1).random((100, 3)))
    assert main(["eval-segmentation", str(tmp_path), "--out", str(tmp_path / "o")]) == EXIT_ERROR
    assert main(["eval-segmentation", str(tmp_path / "none"), "--out", str(tmp_path / "o")]) == EXIT_ERROR


@pytest.mark.slow
def test_eval_segmentation_on_real_mosd_box_scenes(tmp_path):
    folder = tmp_path / "mosd"
    folder.mkdir()
    for i in (0, 13):
        (folder / f"learn{i}.pcd").symlink_to(shared_path("scenes", "mosd", "learn", f"learn{i}.pcd"))
    assert main(["eval-segmentation", str(folder), "--out", str(tmp_path / "o")]) == 0
    result = json.loads((tmp_path / "o" / "result.json").read_text())
    # separate boxes on a table: every box found, table almost exact
    assert result["object_recall"] == 1.0 and result["object_precision"] == 1.0
    assert result["table_iou_mean"] > 0.98


def test_demo_writes_a_report(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--width", "240", "--height", "180", "--objects", "3",
                 "--skip-teach"]) == 0
    report = json.loads((out / "report.json").read_text())
    assert "teach" not in report and report["config"]["skip_teach"] is True
    out = out / "perception"
    result = json.loads((out / "result.json").read_text())
    assert result["segmentation_score"]["gt_found"] == 3
    assert len(result["views"]) == 3
    assert all(sum(v["histogram"]) > 0 for v in result["views"])
    assert (out / "segmentation.png").exists() and (out / "dictionary.npz").exists()
    second = result["tracking"][1]["objects"]
    assert sorted(r["track_id"] for r in second) == [0, 1, 2]
    assert sum(r["key_view"] for r in second) == 1
    assert "report:" in capsys.readouterr().out


def test_segment_reads_a_toml_configuration(tmp_path, scene_file):
    path, _ = scene_file
    toml = tmp_path / "detect.toml"
    toml.write_text("[detection.clustering]\nmethod = 'euclidean'\nmin_size = 100000\n"
                    "max_size = 200000\n")
    assert main(["segment", str(path), "--out", str(tmp_path / "o"), "--config", str(toml)]) == 0
    result = json.loads((tmp_path / "o" / "result.json").read_text())
    assert result["config"]["clustering"]["min_size"] == 100000
    assert result["n_candidates"] == 0  # no object is that large
    toml.write_text("[detection.clustering]\nmin_sise = 3\n")
    assert main(["segment", str(path), "--out", str(tmp_path / "o"), "--config", str(toml)]) == EXIT_ERROR


def _candidates_scene(labels_len, parts):
    from graspling.perception.types import ObjectCandidate, OrientedBox, TablePlane, TableScene

    def cand(idx, k):
        c = PointCloud(np.zeros((len(idx), 3)), indices=np.array(idx))
        return ObjectCandidate(c, np.zeros(3), OrientedBox(np.zeros(3), np.eye(3), np.ones(3)), k)

    return TableScene(TablePlane([0, 0, 1.0], 0), PointCloud(np.zeros((1, 3)), indices=np.array([0])),
                      np.zeros((3, 3)), tuple(cand(p, k) for k, p in enumerate(parts)))


def test_two_halves_of_one_object_count_once():
    # object 2 (labels 20) has 4 points; two detections each hold 2 of them (IoU 0.5 each)
    labels = np.array([1, 20, 20, 20, 20])
    row = evaluate_scene(labels, _candidates_scene(len(labels), [[1, 2], [3, 4]]), len(labels),
                         min_visible_points=0)
    assert row["n_detected"] == 2 and row["gt_found"] == 1 and row["detections_correct"] == 1
    assert aggregate([dict(row, error=None)])["object_precision"] == 0.5


def test_hungarian_prefers_the_assignment_of_larger_total_iou():
    from graspling.evaluation.segmentation_eval import match_one_to_one

    # greedy on row 0 would take column 0 (0.6) and leave row 1 with 0.1
    iou = np.array([[0.6, 0.55], [0.58, 0.1]])
    np.testing.assert_allclose(match_one_to_one(iou), [0.55, 0.58])
    assert match_one_to_one(np.zeros((2, 0))).tolist() == [0.0, 0.0]


def test_label_fields_of_the_wrong_kind_are_named(tmp_path):
    from graspling.errors import DatasetError
    from graspling.evaluation.segmentation_eval import check_labels

    with pytest.raises(DatasetError, match="no label field"):
        check_labels(None, "a.pcd")
    with pytest.raises(DatasetError, match="whole numbers"):
        check_labels(np.array([0.0, 1.5, 20.0]), "a.pcd")
    with pytest.raises(DatasetError, match="negative"):
        check_labels(np.array([0, -3, 20]), "a.pcd")
    assert check_labels(np.array([0.0, 1.0, 20.0]), "a.pcd").dtype == np.int64


def test_a_scene_without_table_is_listed_with_its_reason(tmp_path, capsys):
    # 30 points: too few for any table
    rng = np.random.default_rng(3)
    wall = PointCloud(np.c_[np.full(30, 1.0), rng.random((30, 2))], labels=np.full(30, 20))
    write_cloud(tmp_path / "wall.pcd", wall)
    out = tmp_path / "o"
    assert main(["eval-segmentation", str(tmp_path), "--out", str(out)]) == 0
    result = json.loads((out / "result.json").read_text())
    assert result["scenes_without_table"] == 1
    assert result["failed_scenes"][0]["scene"] == "wall.pcd"
    assert result["failed_scenes"][0]["reason"].startswith("NoTableFound")
    assert "wall.pcd" in capsys.readouterr().out


def test_groups_come_from_a_scene_manifest(tmp_path, scene_file):
    path, _ = scene_file
    folder = tmp_path / "rendered"
    folder.mkdir()
    (folder / "s0.pcd").symlink_to(path)
    (folder / "manifest.json").write_text(json.dumps({"scenes": [{"file": "s0.pcd", "group": "sparse"}]}))
    out = tmp_path / "o"
    assert main(["eval-segmentation", str(folder), "--out", str(out), "--jobs", "1"]) == 0
    result = json.loads((out / "result.json").read_text())
    assert set(result["groups"]) == {"sparse"} and result["groups"]["sparse"]["scenes"] == 1


def test_objects_cut_off_by_the_image_border_or_almost_hidden_are_left_out():
    from graspling.errors import InvalidInput

    # a 6 x 7 image: object 2 (labels 20) touches the left border, object 3 is inside,
    # object 4 shows a single point
    labels = np.ones((6, 7), dtype=np.int64)
    labels[2, :2] = labels[3, 0] = 20
    labels[2:4, 3:5] = 30
    labels[3, 2] = 40
    labels = labels.ravel()
    scene = _candidates_scene(len(labels), [[14, 15, 21], [17, 18, 24, 25], [23]])
    kwargs = dict(grid_shape=(6, 7), min_visible_points=2)
    row = evaluate_scene(labels, scene, len(labels), **kwargs)
    # only object 3 counts, and only its detection: the one on object 2 and the one on
    # the single-point object 4 are left out with them
    assert row["n_gt_objects"] == 1 and row["gt_found"] == 1 and row["n_detected"] == 1
    assert row["excluded_objects"] == 2 and row["excluded_detections"] == 2
    everything = evaluate_scene(labels, scene, len(labels), grid_shape=(6, 7),
                                min_visible_points=0, count_truncated=True)
    assert everything["n_gt_objects"] == 3 and everything["n_detected"] == 3
    assert everything["excluded_objects"] == 0
    # an unorganised cloud has no border: object 2 counts, a miss when nothing finds it
    missed = evaluate_scene(labels, _candidates_scene(len(labels), [[17, 18, 24, 25]]), len(labels),
                            min_visible_points=2)
    assert missed["n_gt_objects"] == 2 and missed["gt_found"] == 1 and missed["n_detected"] == 1
    with pytest.raises(InvalidInput, match="min_visible_points"):
        evaluate_scene(labels, scene, len(labels), min_visible_points=-1)


def test_an_unmatched_detection_lying_on_a_left_out_object_is_not_a_false_one():
    labels = np.array([[20, 20, 20, 1], [20, 20, 20, 1], [1, 1, 1, 1]]).ravel()
    # two halves of the truncated object: one matched, the other mostly on it
    scene = _candidates_scene(len(labels), [[0, 1, 4, 5], [2, 6]])
    row = evaluate_scene(labels, scene, len(labels), grid_shape=(3, 4), min_visible_points=0)
    assert row["n_gt_objects"] == 0 and row["n_detected"] == 0
    assert row["excluded_detections"] == 2
    counted = evaluate_scene(labels, scene, len(labels), grid_shape=(3, 4), count_truncated=True,
                             min_visible_points=0)
    assert counted["n_detected"] == 2 and counted["gt_found"] == 1
