"""Segmentation results and their evaluation against labelled scenes.

The labelled scenes follow the mOSD layout: per point a label, 0 invalid, 1-9 the
supporting table, and one decade per object (20-29 the first, 30-39 the second...;
the parts of one object share its decade). For each scene the table's IoU with the
table labels is measured, and detections are matched to ground-truth objects one to
one: the Hungarian assignment (:func:`scipy.optimize.linear_sum_assignment`) on the
IoU matrix, maximising the summed IoU. An object counts as found when its matched
detection reaches IoU >= 0.5 (recall), a detection as correct when it is matched to
an object at IoU >= 0.5 (precision), so two halves of one object cannot both count
(at IoU exactly 0.5 each, only one is matched). Beside them, the
segmentation errors: an object is over-segmented when two or more detections each
hold at least ``PART_SHARE`` of its points, a detection under-segmented when it
holds at least ``PART_SHARE`` of the points of each of two or more objects. Scenes
named like the mOSD files (``learn17.pcd``, ``test43.pcd``) are also reported per
scene group (boxes, stacked, occluded, cylindrical, ...).

Two kinds of labelled objects are left out of the counts, for every method alike
(:func:`excluded_objects`): objects with fewer than ``MIN_VISIBLE_POINTS`` (150) valid
points, almost hidden behind others (render-scenes tries viewpoints to show each
object with at least that many, and keeps the best it found even when one falls
short), and, in an organised cloud, objects with a labelled pixel within
``BORDER_PIXELS`` of the image border: only part of them is in view, and the
detection constraint ``C_edge`` rejects them on purpose (an object at the border of
the seen table is probably cut off). Such an object is neither a miss when nothing
finds it nor, when something does, a correct detection; the detection matched to it
is not counted either, nor an unmatched detection lying mostly on such objects. On
the rendered development seed 3 (60 scenes) this leaves out 28 of 391 objects, almost
all cut off by the border, and none of the 112 of the mOSD learn split. The command's
``--count-truncated`` and ``--min-visible-points 0`` count everything.
"""

from __future__ import annotations

import csv
import logging
import re
import time
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from graspling.errors import DatasetError, GrasplingError, InvalidInput
from graspling.perception.detection import DetectionConfig, detect_objects, scene_labels
from graspling.perception.io import read_cloud, write_cloud
from graspling.perception.types import PointCloud, TableScene

log = logging.getLogger(__name__)

IOU_THRESHOLD = 0.5
PART_SHARE = 0.1  # share of an object's points that counts as "a part of it"
# Objects with fewer valid points than this are almost hidden and left out of the
# counts: render-scenes' SceneConfig.min_visible_points, the fewest it means to show.
MIN_VISIBLE_POINTS = 150
BORDER_PIXELS = 2  # an object with a labelled pixel this near the image border is cut off

# Scene groups of the mOSD sets, by file number (from the dataset's README).
MOSD_GROUPS = {
    "learn": (("boxes", 0, 16), ("stacked", 17, 24), ("occluded", 25, 32),
              ("cylindrical", 33, 44)),
    "test": (("boxes", 0, 15), ("stacked", 16, 23), ("occluded", 24, 30),
             ("cylindrical", 31, 42), ("mixed", 43, 54), ("complex", 55, 65)),
}


def scene_group(name: str) -> str | None:
    """The mOSD group of a scene file (``"learn17.pcd"`` -> ``"stacked"``), or None."""
    match = re.fullmatch(r"(learn|test)(\d+)(\.\w+)?", Path(name).name)
    if not match:
        return None
    number = int(match.group(2))
    for group, low, high in MOSD_GROUPS[match.group(1)]:
        if low <= number <= high:
            return group
    return None


def segmentation_errors(gt: np.ndarray, pred: np.ndarray, n_gt: int, n_pred: int
                        ) -> tuple[int, int]:
    """``(over, under)``: objects split over several detections, detections spread
    over several objects (each part holding >= ``PART_SHARE`` of an object)."""
    joint = np.bincount(gt * (n_pred + 1) + pred, minlength=(n_gt + 1) * (n_pred + 1))
    joint = joint.reshape(n_gt + 1, n_pred + 1)
    inter = joint[1:, 1:]
    gt_size = joint[1:, :].sum(axis=1)[:, None]
    holds = inter >= PART_SHARE * np.maximum(gt_size, 1)
    holds &= inter > 0
    return int(np.count_nonzero(holds.sum(axis=1) >= 2)), int(np.count_nonzero(holds.sum(axis=0) >= 2))


# -- what a segmentation run writes -------------------------------------------
def scene_summary(scene: TableScene, timings: dict | None = None) -> dict:
    """The JSON-ready description of a detection result."""
    return {
        "table": {"normal": scene.plane.normal.tolist(), "offset": scene.plane.offset,
                  "inlier_count": scene.plane.inlier_count,
                  "table_points": len(scene.table_cloud),
                  "hull": scene.hull.tolist()},
        "n_candidates": len(scene.candidates),
        "n_objects": len(scene.objects),
        "objects": [c.to_dict() for c in scene.candidates],
        "timings_ms": {k: 1000 * v for k, v in (timings or {}).items()},
    }


def write_object_clouds(scene: TableScene, out: Path) -> list[str]:
    """One PLY per candidate (``objects/object_<id>.ply``); returns the paths."""
    paths = []
    for candidate in scene.candidates:
        path = out / "objects" / f"object_{candidate.cluster_id:02d}.ply"
        write_cloud(path, candidate.cloud)
        paths.append(str(path.relative_to(out)))
    return paths


def _label_colors(n: int) -> np.ndarray:
    """Distinct RGB colours: 0 black (nothing), 1 grey (table), then tab20."""
    from matplotlib import colormaps

    cmap = colormaps["tab20"]
    colors = np.zeros((n, 3))
    if n > 1:
        colors[1] = (0.6, 0.6, 0.6)
    for i in range(2, n):  # the strong tab20 colours first, then their light twins
        k = i - 2
        colors[i] = cmap((2 * k) % 20 + (k // 10) % 2)[:3]
    return colors


def plot_segmentation(cloud: PointCloud, scene: TableScene, path: str | Path,
                      title: str = "") -> Path:
    """Draw the segmentation: for an organised cloud the image-plane label map next to
    the colour image (rejected objects hatched in dark red and named), otherwise a
    top view onto the table plane. Kept objects are numbered with their cluster id."""
    from .reporting import pyplot

    plt = pyplot()
    labels = scene_labels(scene, len(cloud))
    palette = _label_colors(len(scene.candidates) + 2)
    for i, cand in enumerate(scene.candidates):
        if not cand.kept:
            palette[2 + i] = (0.45, 0.05, 0.05)
    path = Path(path)
    if cloud.grid_shape is not None:
        h, w = cloud.grid_shape
        fig, axes = plt.subplots(1, 2, figsize=(12, 4.8))
        if cloud.colors is not None:
            rgb = np.where(np.isfinite(cloud.points).all(axis=1)[:, None], cloud.colors, 0.0)
            axes[0].imshow(rgb.reshape(h, w, 3))
            axes[0].set_title("colour")
        else:
            axes[0].imshow(cloud.points[:, 2].reshape(h, w), cmap="viridis")
            axes[0].set_title("depth (m)")
            rgb = np.repeat(_normalised_depth(cloud.points[:, 2])[:, None], 3, axis=1)
        axes[1].imshow(_overlay(rgb, labels, palette, (h, w)), interpolation="nearest")
        axes[1].set_title("segments over the image (white edges), table grey, "
                          "dark red rejected", fontsize=9)
        for i, cand in enumerate(scene.candidates):
            pix = cand.cloud.grid_indices()
            r, c = np.divmod(pix, w)
            text = str(cand.cluster_id) if cand.kept else f"{cand.cluster_id}: {cand.reject_reason.split(':')[0]}"
            axes[1].text(np.median(c), np.median(r), text, color="white", fontsize=8,
                         ha="center", va="center", bbox=dict(facecolor="black", alpha=0.5, pad=1))
        for ax in axes:
            ax.set_axis_off()
    else:
        fig, ax = plt.subplots(figsize=(7, 6))
        basis = scene.plane.basis()
        origin = scene.plane.project(scene.hull.mean(axis=0, keepdims=True))[0]
        pts = scene.cloud.points if scene.cloud is not None else cloud.points

        def uv(points):
            return (np.asarray(points) - origin) @ basis[:, :2]

        table_uv = uv(scene.table_cloud.points[::max(1, len(scene.table_cloud) // 20000)])
        ax.scatter(table_uv[:, 0], table_uv[:, 1], s=1, color=palette[1], label="table")
        hull_uv = uv(scene.hull)
        ax.plot(*np.vstack([hull_uv, hull_uv[:1]]).T, color="k", lw=1)
        for i, cand in enumerate(scene.candidates):
            p = uv(cand.points)
            ax.scatter(p[:, 0], p[:, 1], s=2, color=palette[2 + i])
            c = uv(cand.centroid[None])[0]
            text = str(cand.cluster_id) if cand.kept else f"{cand.cluster_id} rejected"
            ax.text(c[0], c[1], text, fontsize=8, ha="center",
                    bbox=dict(facecolor="white", alpha=0.6, pad=1))
        ax.set_aspect("equal")
        ax.set_xlabel("u on the table (m)")
        ax.set_ylabel("v on the table (m)")
        ax.set_title("top view onto the table plane")
        del pts
    kept = len(scene.objects)
    fig.suptitle(title or f"{kept} object(s) kept, {len(scene.rejected)} rejected")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def _normalised_depth(z: np.ndarray) -> np.ndarray:
    finite = np.isfinite(z)
    out = np.zeros(len(z))
    if finite.any():
        low, high = np.percentile(z[finite], [1, 99])
        out[finite] = 1.0 - np.clip((z[finite] - low) / max(high - low, 1e-9), 0, 1)
    return out


def _overlay(rgb: np.ndarray, labels: np.ndarray, palette: np.ndarray,
             shape: tuple[int, int]) -> np.ndarray:
    """Segment colours blended over the image, the rest dimmed, and a white line where
    two segments (or a segment and the background) meet, so splits and merges show."""
    h, w = shape
    base = rgb.reshape(h, w, 3)
    lab = labels.reshape(h, w)
    colour = palette[lab]
    out = np.where((lab >= 2)[..., None], 0.35 * base + 0.65 * colour,
                   np.where((lab == 1)[..., None], 0.6 * base + 0.4 * colour, 0.45 * base))
    edge = np.zeros((h, w), dtype=bool)
    edge[:, 1:] |= (lab[:, 1:] != lab[:, :-1]) & ((lab[:, 1:] >= 2) | (lab[:, :-1] >= 2))
    edge[1:, :] |= (lab[1:, :] != lab[:-1, :]) & ((lab[1:, :] >= 2) | (lab[:-1, :] >= 2))
    out[edge] = 1.0
    return np.clip(out, 0.0, 1.0)


# -- evaluation against mOSD labels --------------------------------------------
def ground_truth(labels: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """From mOSD labels: ``valid`` (label != 0), ``table`` (1-9) and ``object_id``
    (``label // 10`` for labels >= 10, else 0)."""
    labels = np.asarray(labels, dtype=np.int64)
    valid = labels != 0
    table = (labels >= 1) & (labels <= 9)
    object_id = np.where(labels >= 10, labels // 10, 0)
    return valid, table, object_id


def _iou_matrix(gt: np.ndarray, pred: np.ndarray, n_gt: int, n_pred: int) -> np.ndarray:
    """IoU of every ground-truth object (1..n_gt) with every prediction (1..n_pred);
    id 0 is the background in both."""
    joint = np.bincount(gt * (n_pred + 1) + pred, minlength=(n_gt + 1) * (n_pred + 1))
    joint = joint.reshape(n_gt + 1, n_pred + 1)
    inter = joint[1:, 1:].astype(np.float64)
    gt_size = joint[1:, :].sum(axis=1)[:, None]
    pred_size = joint[:, 1:].sum(axis=0)[None, :]
    union = gt_size + pred_size - inter
    return np.divide(inter, union, out=np.zeros_like(inter), where=union > 0)


def excluded_objects(object_index: np.ndarray, n_objects: int, valid: np.ndarray,
                     grid_shape: tuple[int, int] | None,
                     min_visible_points: int = MIN_VISIBLE_POINTS,
                     count_truncated: bool = False) -> np.ndarray:
    """Which ground-truth objects (1..n_objects of ``object_index``, 0 the rest) are left
    out of the counts: those with fewer than ``min_visible_points`` valid points (almost
    hidden), and, in an organised cloud unless ``count_truncated``, those touching the
    image border (partly out of view, so no segmentation can give their whole extent).

    >>> index = np.zeros((6, 6), int)
    >>> index[0, 0] = 1                      # one point, on the border
    >>> index[2:4, 2:4] = 2                  # four points, inside
    >>> index[2, 5] = index[3, 5] = 3        # two points, on the border
    >>> index = index.ravel()
    >>> excluded_objects(index, 3, np.ones(36, bool), (6, 6), min_visible_points=2).tolist()
    [True, False, True]
    >>> excluded_objects(index, 3, np.ones(36, bool), None, min_visible_points=2).tolist()
    [True, False, False]
    """
    if isinstance(min_visible_points, bool) or not isinstance(min_visible_points, (int, np.integer)) \
            or min_visible_points < 0:
        raise InvalidInput(f"min_visible_points must be a non-negative integer, got "
                           f"{min_visible_points!r}")
    visible = np.bincount(object_index[valid], minlength=n_objects + 1)[1:]
    out = visible < min_visible_points
    if grid_shape is not None and not count_truncated and n_objects:
        image = object_index.reshape(grid_shape)
        edge = np.r_[image[:BORDER_PIXELS].ravel(), image[-BORDER_PIXELS:].ravel(),
                     image[:, :BORDER_PIXELS].ravel(), image[:, -BORDER_PIXELS:].ravel()]
        out[np.unique(edge[edge > 0]) - 1] = True
    return out


def evaluate_scene(labels: np.ndarray, scene: TableScene | None, n_points: int,
                   include_rejected: bool = False, grid_shape: tuple[int, int] | None = None,
                   min_visible_points: int = MIN_VISIBLE_POINTS,
                   count_truncated: bool = False) -> dict:
    """Table IoU and object matches of one scene (``scene`` None: nothing detected).

    Objects that :func:`excluded_objects` leaves out (``grid_shape`` is the image's,
    for the border test) take part in the one-to-one matching like the others but in
    no count: not as objects, and the detection matched to one (IoU >= 0.5), or
    unmatched with most of its points on such objects, not as a detection either.
    """
    valid, gt_table, gt_object = ground_truth(labels)
    gt_ids = np.unique(gt_object[valid & (gt_object > 0)])
    gt_index = np.zeros(int(gt_object.max()) + 1, dtype=np.int64)
    gt_index[gt_ids] = np.arange(1, len(gt_ids) + 1)
    gt = np.where(valid, gt_index[gt_object], 0)
    if scene is None:
        pred_table = np.zeros(n_points, dtype=bool)
        pred = np.zeros(n_points, dtype=np.int64)
        n_pred = 0
    else:
        pred_labels = scene_labels(scene, n_points)
        pred_table = pred_labels == 1
        chosen = [i for i, c in enumerate(scene.candidates) if include_rejected or c.kept]
        remap = np.zeros(len(scene.candidates) + 2, dtype=np.int64)
        remap[np.asarray(chosen, dtype=np.int64) + 2] = np.arange(1, len(chosen) + 1)
        pred = remap[pred_labels]
        n_pred = len(chosen)
    pred = np.where(valid, pred, 0)
    inter = np.count_nonzero(pred_table & gt_table & valid)
    union = np.count_nonzero((pred_table | gt_table) & valid)
    table_iou = inter / union if union else 0.0
    excluded = excluded_objects(gt, len(gt_ids), valid, grid_shape, min_visible_points,
                                count_truncated)
    iou = _iou_matrix(gt, pred, len(gt_ids), n_pred)
    matched, column = match_one_to_one(iou, return_columns=True)
    found = matched >= IOU_THRESHOLD
    # detections left out: matched to an excluded object, or unmatched and mostly on them
    on_excluded_object = np.r_[False, excluded][gt]         # label 0 maps to False
    dropped = np.zeros(n_pred, dtype=bool)
    dropped[column[excluded & found]] = True
    if excluded.any() and n_pred:
        correct = np.zeros(n_pred, dtype=bool)
        correct[column[found]] = True
        on_excluded = np.bincount(pred[on_excluded_object], minlength=n_pred + 1)[1:]
        size = np.bincount(pred, minlength=n_pred + 1)[1:]
        dropped |= ~correct & (2 * on_excluded > size)
    counted = ~excluded
    over, under = segmentation_errors(np.where(on_excluded_object, 0, gt), pred, len(gt_ids),
                                      n_pred)
    n_found = int(np.count_nonzero(found & counted))
    return {
        "table_iou": float(table_iou),
        "n_gt_objects": int(np.count_nonzero(counted)),
        "n_detected": int(n_pred - np.count_nonzero(dropped)),
        "gt_found": n_found,
        "detections_correct": n_found,  # one to one: a found object is one correct detection
        "excluded_objects": int(np.count_nonzero(excluded)),
        "excluded_detections": int(np.count_nonzero(dropped)),
        "over_segmented": over,
        "under_segmented": under,
        "best_iou_per_object": [round(float(v), 4) for v in matched[counted]],
        "mean_best_iou": float(matched[counted].mean()) if counted.any() else 0.0,
    }


def match_one_to_one(iou: np.ndarray, return_columns: bool = False):
    """Per ground-truth object (row) the IoU of the detection (column) it is assigned
    by the Hungarian method on ``iou`` (maximum summed IoU, each detection used at most
    once); 0 for an object left without a detection. With ``return_columns`` also the
    column assigned to each row (-1 for none).

    >>> match_one_to_one(np.array([[0.5, 0.5], [0.0, 0.0]])).tolist()
    [0.5, 0.0]
    """
    from scipy.optimize import linear_sum_assignment

    iou = np.asarray(iou, dtype=np.float64)
    matched = np.zeros(iou.shape[0])
    column = np.full(iou.shape[0], -1, dtype=np.int64)
    if iou.size:
        rows, cols = linear_sum_assignment(iou, maximize=True)
        matched[rows] = iou[rows, cols]
        column[rows] = cols
    return (matched, column) if return_columns else matched


def natural_key(path: Path) -> list:
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", path.name)]


def scene_files(scenes_dir: str | Path) -> list[Path]:
    scenes_dir = Path(scenes_dir)
    if not scenes_dir.is_dir():
        raise DatasetError(f"scenes folder not found: {scenes_dir}")
    files = sorted((p for p in scenes_dir.iterdir() if p.suffix.lower() in (".pcd", ".ply")),
                   key=natural_key)
    if not files:
        raise DatasetError(f"no .pcd/.ply scenes in {scenes_dir}")
    return files


def check_labels(labels: np.ndarray | None, path: Path | str) -> np.ndarray:
    """The scene's label field as integers, or :class:`DatasetError` naming the problem
    (no label field, non-integer or negative values)."""
    if labels is None:
        raise DatasetError(f"{path}: no label field; eval-segmentation needs labelled scenes "
                           "(mOSD layout: 0 invalid, 1-9 table, one decade per object)")
    labels = np.asarray(labels)
    if labels.dtype.kind not in "iu":
        if labels.dtype.kind != "f" or not np.all(np.isfinite(labels)) or \
                np.any(labels != np.round(labels)):
            raise DatasetError(f"{path}: the label field must hold whole numbers, got "
                               f"{labels.dtype} values such as {labels.ravel()[:3].tolist()}")
    labels = labels.astype(np.int64)
    if labels.size and labels.min() < 0:
        raise DatasetError(f"{path}: negative labels ({int(labels.min())}); mOSD labels are >= 0")
    return labels


def scene_groups(scenes_dir: str | Path) -> dict[str, str]:
    """Scene file name -> group, from the folder's ``manifest.json`` when it has one
    (as ``graspling render-scenes`` writes: ``{"scenes": [{"file", "group"}, ...]}``)."""
    import json

    path = Path(scenes_dir) / "manifest.json"
    if not path.is_file():
        return {}
    try:
        manifest = json.loads(path.read_text())
        return {Path(s["file"]).name: str(s["group"]) for s in manifest.get("scenes", [])
                if s.get("file") and s.get("group")}
    except (json.JSONDecodeError, AttributeError, TypeError, KeyError) as exc:
        raise DatasetError(f"{path}: not a scene manifest ({exc})") from exc


def evaluate_file(path: Path, config: DetectionConfig, include_rejected: bool = False,
                  image_dir: Path | None = None, group: str | None = None,
                  min_visible_points: int = MIN_VISIBLE_POINTS,
                  count_truncated: bool = False) -> dict:
    """Read, segment and score one labelled scene (one row of the evaluation; the last
    two arguments as :func:`evaluate_scene`'s)."""
    path = Path(path)
    cloud = read_cloud(path)
    labels = check_labels(cloud.labels, path)
    start = time.perf_counter()
    error = None
    try:
        scene = detect_objects(cloud, config)
    except GrasplingError as exc:  # a scene with no table still counts, as a miss
        scene, error = None, f"{type(exc).__name__}: {exc}"
    elapsed = time.perf_counter() - start
    row = {"scene": path.name, "group": group or scene_group(path.name),
           **evaluate_scene(labels, scene, len(cloud), include_rejected, cloud.grid_shape,
                            min_visible_points, count_truncated),
           "n_rejected": 0 if scene is None else len(scene.rejected),
           "seconds": elapsed, "error": error}
    if image_dir is not None and scene is not None:
        plot_segmentation(cloud, scene, image_dir / f"{path.stem}.png",
                          title=f"{path.name}: table IoU {row['table_iou']:.2f}, "
                                f"{row['gt_found']}/{row['n_gt_objects']} objects found")
    return row


def aggregate(rows: Sequence[dict], by_group: bool = True) -> dict:
    """Micro-averaged precision and recall over all scenes, mean table IoU, the over-
    and under-segmentation rates (per labelled object and per detection), and the
    same per scene group when the scenes have one."""
    n_gt = sum(r["n_gt_objects"] for r in rows)
    n_det = sum(r["n_detected"] for r in rows)
    found = sum(r["gt_found"] for r in rows)
    correct = sum(r["detections_correct"] for r in rows)
    return {
        "scenes": len(rows),
        "table_iou_mean": float(np.mean([r["table_iou"] for r in rows])) if rows else 0.0,
        "object_precision": correct / n_det if n_det else 0.0,
        "object_recall": found / n_gt if n_gt else 0.0,
        "gt_objects": n_gt,
        "detected_objects": n_det,
        "excluded_objects": sum(r.get("excluded_objects", 0) for r in rows),
        "excluded_detections": sum(r.get("excluded_detections", 0) for r in rows),
        "mean_best_iou": float(np.mean([v for r in rows for v in r["best_iou_per_object"]]))
        if n_gt else 0.0,
        "scenes_without_table": sum(1 for r in rows if r["error"]),
        "failed_scenes": [{"scene": r.get("scene"), "reason": r["error"]} for r in rows if r["error"]],
        "over_segmentation_rate": (sum(r.get("over_segmented", 0) for r in rows) / n_gt
                                   if n_gt else 0.0),
        "under_segmentation_rate": (sum(r.get("under_segmented", 0) for r in rows) / n_det
                                    if n_det else 0.0),
        **({"groups": _group_summaries(rows)} if by_group else {}),
    }


def _group_summaries(rows: Sequence[dict]) -> dict:
    groups: dict[str, list[dict]] = {}
    for row in rows:
        if row.get("group"):
            groups.setdefault(row["group"], []).append(row)
    return {name: aggregate(members, by_group=False) for name, members in groups.items()}


def evaluate_directory(scenes_dir: str | Path, config: DetectionConfig | None = None,
                       include_rejected: bool = False, jobs: int = 1,
                       image_dir: Path | None = None, scheduler: str | None = None,
                       progress: bool = True, min_visible_points: int = MIN_VISIBLE_POINTS,
                       count_truncated: bool = False) -> tuple[list[dict], dict]:
    """Evaluate every labelled scene of a folder; returns ``(rows, summary)``.

    ``min_visible_points`` and ``count_truncated`` say which objects are left out of
    the counts (see :func:`excluded_objects`), for every method alike.

    Scenes run as independent jobs through :func:`graspling.evaluation.parallel.run_jobs`
    (``jobs`` local processes or a Dask ``scheduler``); each job gets the file's path.
    Groups come from the folder's ``manifest.json`` (rendered scenes) or mOSD names.
    """
    from .parallel import run_jobs

    config = config or DetectionConfig()
    files = scene_files(scenes_dir)
    groups = scene_groups(scenes_dir)
    rows = run_jobs(evaluate_file, [(p, config, include_rejected, image_dir, groups.get(p.name),
                                     min_visible_points, count_truncated) for p in files],
                    jobs=jobs, scheduler=scheduler, progress=progress, desc="scenes", unit="scene")
    return rows, aggregate(rows)


CSV_COLUMNS = ("scene", "group", "table_iou", "n_gt_objects", "n_detected", "gt_found",
               "detections_correct", "excluded_objects", "excluded_detections",
               "over_segmented", "under_segmented", "mean_best_iou",
               "n_rejected", "seconds", "error")


def write_rows_csv(rows: Iterable[dict], path: Path) -> Path:
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=CSV_COLUMNS, extrasaction="ignore")
        writer.writeheader()
        for row in rows:
            writer.writerow(row)
    return path


def plot_evaluation(rows: Sequence[dict], summary: dict, path: Path) -> Path:
    """Per-scene bars: table IoU and the share of objects found, with the totals."""
    from .reporting import pyplot

    plt = pyplot()
    names = [r["scene"].rsplit(".", 1)[0] for r in rows]
    x = np.arange(len(rows))
    found = [r["gt_found"] / r["n_gt_objects"] if r["n_gt_objects"] else 0.0 for r in rows]
    fig, ax = plt.subplots(figsize=(max(8, 0.28 * len(rows)), 4.5))
    ax.bar(x - 0.2, [r["table_iou"] for r in rows], width=0.4, label="table IoU")
    ax.bar(x + 0.2, found, width=0.4, label="objects found (IoU >= 0.5)")
    ax.set_xticks(x, names, rotation=90, fontsize=7)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("fraction")
    ax.legend(loc="lower right")
    ax.set_title(f"{summary['scenes']} scenes: table IoU {summary['table_iou_mean']:.3f}, "
                 f"object precision {summary['object_precision']:.3f}, "
                 f"recall {summary['object_recall']:.3f}")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
