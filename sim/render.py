"""The view-dataset renderer: many views of every object, cropped by Graspling's
own detection chain, written in the Washington RGB-D Object Dataset's layout.

Capture follows the Washington dataset's: the object stands on a turntable (here:
settled on a large table at the origin) and the camera looks at it from several
elevations (30, 45 and 60 deg above the table by default) at evenly spaced
azimuths. Each view is rendered with the structured-light noise model, the object
is cut out by :func:`graspling.perception.detect_objects` (RANSAC table, prism, Euclidean
clusters, as on the robot), and the candidate overlapping the ground-truth mask
most is written with :func:`graspling.perception.write_cloud`. Views therefore carry the
pipeline's real segmentation errors; the ground-truth mask is stored next to each
view (``*_mask.png``) with the crop's IoU, precision and recall in the manifest.

Layout::

    OUT/manifest.json
    OUT/contact_sheet.png
    OUT/<category>/<category>_<instance>/<category>_<instance>_<E>_<A>.pcd
    OUT/<category>/<category>_<instance>/<category>_<instance>_<E>_<A>_mask.png
    OUT/<category>/<category>_<instance>/views.json    (per-object cache record)

``E`` and ``A`` are the elevation and azimuth in whole degrees. Clouds are in the
camera's optical frame (x right, y down, z forward), as a Kinect gives them.

Everything is deterministic for a seed: object yaw, tilt and sensor noise come from
``numpy.random.SeedSequence([seed, crc32(object name), view])``. A second run with
the same configuration finds each object's ``views.json`` with the same key and
skips that object.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import logging
import math
import os
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable

import numpy as np

from graspling.config import StageConfig, require_positive
from graspling.errors import (DatasetError, GrasplingError, InvalidConfig, ObjectLoadError,
                              ObjectNotSettled)
from .builtin_objects import GENERATOR_VERSION, default_cache_dir
from .camera import CameraConfig, NoiseConfig, look_at, region_window
from .objects import ObjectLibrary, ObjectSpec, load_library
from .world import TabletopWorld, WorldConfig

log = logging.getLogger(__name__)

#: Bump when the rendering of a view changes, so that caches are not reused.
RENDERER_VERSION = 3


def _detection_default():
    from graspling.perception import ClusteringConfig, DetectionConfig

    # Objects seen from 0.8 m cover as few as ~30 voxels of 1 cm (a marker from
    # above), below the default 100 of a full Kinect scene.
    return DetectionConfig(clustering=ClusteringConfig(min_size=15))


@dataclass(frozen=True)
class RenderConfig(StageConfig):
    """How views are taken.

    ``elevations_deg`` are the camera's angles above the table (the Washington
    dataset's 30/45/60 deg); ``distance`` the camera's distance (m) to the object's
    centre; ``views_per_object`` are split evenly over the elevations, the azimuths
    of each elevation evenly spaced over a full turn and offset between elevations.
    ``region_only`` renders just the window of the image that holds the object's box
    plus ``region_margin`` times its size of table around it (at least 40 px) instead
    of the whole frame: the pixels are the ones the full frame has there (the same
    projection, see :func:`graspling.sim.camera.window_projection_matrix`), and the
    crop sees the same table around the object, for a fraction of the render, noise
    and detection work. Masks are still written at the full image size.
    """

    views_per_object: int = 18
    elevations_deg: tuple[float, ...] = (30.0, 45.0, 60.0)
    distance: float = 0.8
    camera: CameraConfig = field(default_factory=CameraConfig)
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    detection: object = field(default_factory=_detection_default)
    table_size: float = 3.0           # a table large enough to fill every view
    random_yaw: bool = True           # drop each object at a seeded random yaw
    preview: bool = True              # write a thumbnail of each object's first view
    region_only: bool = True          # render only the object's region of the image
    region_margin: float = 0.6        # border around the object's box, times its size

    def validate(self) -> None:
        if not isinstance(self.views_per_object, int) or self.views_per_object < 1:
            raise InvalidConfig(f"RenderConfig.views_per_object must be a positive int, "
                                f"got {self.views_per_object!r}")
        if not self.elevations_deg or not all(5.0 <= e <= 89.0 for e in self.elevations_deg):
            raise InvalidConfig(f"RenderConfig.elevations_deg must be angles in [5, 89] deg, "
                                f"got {self.elevations_deg!r}")
        require_positive("RenderConfig", distance=self.distance, table_size=self.table_size)
        if self.distance < self.camera.min_range:
            raise InvalidConfig(f"RenderConfig.distance {self.distance} m is nearer than the camera's "
                                f"min_range {self.camera.min_range} m")

    def to_dict(self) -> dict:
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        for name, value in out.items():
            if hasattr(value, "to_dict"):
                out[name] = value.to_dict()
        out["elevations_deg"] = list(self.elevations_deg)
        return out

    def world_config(self) -> WorldConfig:
        half = self.table_size / 2
        return WorldConfig(table_size=(self.table_size, self.table_size), table_near_edge_x=-half,
                           floor=False, camera=self.camera, noise=self.noise,
                           camera_eye=(-self.distance, 0.0, self.distance), camera_target=(0.0, 0.0, 0.0))


@dataclass(frozen=True)
class Viewpoint:
    """One camera placement of the turntable capture (degrees)."""

    index: int
    elevation: float
    azimuth: float

    @property
    def tag(self) -> str:
        return f"{int(round(self.elevation))}_{int(round(self.azimuth)) % 360:03d}"


def viewpoints(views: int, elevations: Iterable[float] = (30.0, 45.0, 60.0)) -> list[Viewpoint]:
    """Turntable viewpoints: ``views`` split evenly over the elevations.

    Examples
    --------
    >>> [v.tag for v in viewpoints(6, (30, 60))]
    ['30_000', '30_120', '30_240', '60_060', '60_180', '60_300']
    """
    elevations = list(elevations)
    n_el = min(len(elevations), views)
    counts = [views // n_el + (j < views % n_el) for j in range(n_el)]
    out: list[Viewpoint] = []
    for j, (elevation, count) in enumerate(zip(elevations[:n_el], counts)):
        step = 360.0 / count
        phase = step * j / n_el
        for k in range(count):
            # whole degrees, so that the file name says exactly where the camera was
            out.append(Viewpoint(len(out), float(elevation), float(round(phase + k * step) % 360)))
    return out


def instance_folder(spec: ObjectSpec) -> str:
    """The Washington-style instance name ``<category>_<instance>``."""
    prefix = f"{spec.category}_"
    return spec.instance if spec.instance.startswith(prefix) else prefix + spec.instance


def _object_seed(seed: int, name: str) -> list[int]:
    return [int(seed), zlib.crc32(name.encode())]


def _object_key(spec: ObjectSpec, config: RenderConfig, seed: int) -> str:
    payload = json.dumps({"spec": spec.fingerprint(), "config": config.to_dict(), "seed": int(seed),
                          "generator": GENERATOR_VERSION, "renderer": RENDERER_VERSION},
                         sort_keys=True, default=str)
    return hashlib.sha1(payload.encode()).hexdigest()[:20]


def _mask_scores(candidate_pixels: np.ndarray, truth: np.ndarray) -> dict:
    truth_pixels = np.flatnonzero(truth.reshape(-1))
    both = np.intersect1d(candidate_pixels, truth_pixels, assume_unique=False).size
    union = np.union1d(candidate_pixels, truth_pixels).size
    return {"overlap": int(both),
            "iou": both / union if union else 0.0,
            "precision": both / candidate_pixels.size if candidate_pixels.size else 0.0,
            "recall": both / truth_pixels.size if truth_pixels.size else 0.0}


def render_object(spec: ObjectSpec, out: str | Path, config: RenderConfig | None = None,
                  seed: int = 0) -> dict:
    """Render, crop and write every view of one object; returns its manifest entry.

    Reuses the object's earlier output when its ``views.json`` has the same key.
    A view where detection finds no table, or no candidate on the object, is listed
    with ``status`` ``"no_table"`` / ``"missed"`` and no cloud.
    """
    import cv2
    from graspling.perception import detect_objects, write_cloud

    config = config or RenderConfig()
    out = Path(out)
    folder_name = instance_folder(spec)
    folder = out / spec.category / folder_name
    record_path = folder / "views.json"
    key = _object_key(spec, config, seed)
    if record_path.exists():
        try:
            record = json.loads(record_path.read_text())
        except json.JSONDecodeError:
            record = {}
        if record.get("key") == key and all((out / v["file"]).exists() for v in record.get("views", [])
                                            if v.get("file")):
            record["cached"] = True
            return record
    folder.mkdir(parents=True, exist_ok=True)
    sequence = np.random.SeedSequence(_object_seed(seed, spec.name))
    object_rng = np.random.default_rng(sequence.spawn(1)[0])
    yaw = float(object_rng.uniform(0, 2 * np.pi)) if config.random_yaw else 0.0
    view_seeds = sequence.spawn(config.views_per_object + 1)[1:]
    entry = {"name": spec.name, "category": spec.category, "instance": folder_name,
             "folder": str(folder.relative_to(out)), "key": key, "spec": spec.to_dict(), "views": []}
    with TabletopWorld(config.world_config()) as world:
        placed = world.add_object(spec, xy=(0.0, 0.0), yaw=yaw,
                                  seed=int(object_rng.integers(2**31)))
        T_world_object = placed.T_world_object
        low, high = (np.asarray(v) for v in _aabb(world, placed.body_id))
        target = (low + high) / 2
        corners = np.array([[x, y, z] for x in (low[0], high[0]) for y in (low[1], high[1])
                            for z in (low[2], high[2])])
        entry.update(T_world_object=T_world_object.tolist(), yaw=yaw,
                     extent=(high - low).tolist(), settle_steps=placed.settle_steps)
        for view, view_seed in zip(viewpoints(config.views_per_object, config.elevations_deg), view_seeds):
            e, a = math.radians(view.elevation), math.radians(view.azimuth)
            eye = target + config.distance * np.array([math.cos(e) * math.cos(a),
                                                       math.cos(e) * math.sin(a), math.sin(e)])
            world.set_camera_pose(look_at(eye, target))
            window = None
            if config.region_only:
                window = region_window(config.camera, world.camera.T_world_camera, corners,
                                       margin=config.region_margin)
            frame = world.camera.capture(world.client, rng=np.random.default_rng(view_seed),
                                         window=window)
            T_world_camera = frame.T_world_camera
            truth = frame.mask(placed.body_id)
            stem = f"{folder_name}_{view.tag}"
            mask_rel = f"{entry['folder']}/{stem}_mask.png"
            cv2.imwrite(str(out / mask_rel), _full_mask(truth, frame.window, config.camera))
            item = {"elevation": view.elevation, "azimuth": view.azimuth, "mask": mask_rel,
                    "window": list(frame.window) if frame.window else None,
                    "T_world_camera": T_world_camera.tolist(),
                    "T_camera_object": (np.linalg.inv(T_world_camera) @ T_world_object).tolist(),
                    "truth_pixels": int(truth.sum()), "file": None}
            up = T_world_camera[:3, :3].T @ np.array([0.0, 0.0, 1.0])
            try:
                scene = detect_objects(frame.cloud, config.detection, up=up)
            except GrasplingError as exc:  # NoTableFound, EmptyCloud: a real failure of the view
                item.update(status="no_table", reason=f"{type(exc).__name__}: {exc}")
                entry["views"].append(item)
                continue
            best, best_scores = None, None
            for candidate in scene.candidates:
                scores = _mask_scores(candidate.cloud.grid_indices(), truth)
                if best_scores is None or (scores["overlap"], scores["iou"]) > (best_scores["overlap"],
                                                                                best_scores["iou"]):
                    best, best_scores = candidate, scores
            if best is None or best_scores["overlap"] == 0:
                item.update(status="missed", candidates=len(scene.candidates))
                entry["views"].append(item)
                continue
            cloud = dataclasses.replace(best.cloud, labels=None)
            file_rel = f"{entry['folder']}/{stem}.pcd"
            write_cloud(out / file_rel, cloud)
            item.update(status="ok", file=file_rel, points=len(cloud), kept=bool(best.kept),
                        reject_reason=best.reject_reason, candidates=len(scene.candidates),
                        **{k: best_scores[k] for k in ("iou", "precision", "recall")})
            entry["views"].append(item)
            if config.preview and view.index == 0:
                _write_preview(out / entry["folder"] / "preview.png", frame.rgb, truth,
                               best.cloud.grid_indices())
    entry["camera"] = {"intrinsics": config.camera.intrinsics.tolist(), "width": config.camera.width,
                       "height": config.camera.height}
    _write_json(record_path, entry)
    entry["cached"] = False
    return entry


def _jsonable(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, (set, frozenset)):
        return sorted(value)
    return str(value)


def _write_json(path: Path, data) -> Path:
    """Atomic JSON (temp file then rename): a killed run never leaves half a record."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".tmp{os.getpid()}")
    tmp.write_text(json.dumps(data, indent=1, default=_jsonable) + "\n")
    os.replace(tmp, path)
    return path


def _run_record(config: dict, seed: int, **extra) -> dict:
    """What ran with which settings (the same block as evaluation.reporting.run_record;
    sim sits below evaluation and does not import it)."""
    import datetime
    import platform
    import sys

    from graspling import __version__

    return {"command": "render-dataset", "graspling_version": __version__,
            "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "argv": sys.argv, "python": platform.python_version(), "seed": seed, "config": config,
            **extra}


def _full_mask(truth: np.ndarray, window, camera: CameraConfig) -> np.ndarray:
    """The ground-truth mask as a full-size 8-bit image (0 / 255), from a window's."""
    if window is None:
        return truth.astype(np.uint8) * 255
    u0, v0, w, h = window
    full = np.zeros((camera.height, camera.width), dtype=np.uint8)
    full[v0:v0 + h, u0:u0 + w] = truth.astype(np.uint8) * 255
    return full


def _aabb(world: TabletopWorld, body: int):
    import pybullet as p

    return p.getAABB(body, -1, physicsClientId=world.client)


def _write_preview(path: Path, rgb: np.ndarray, truth: np.ndarray, crop_pixels: np.ndarray,
                   size: int = 160) -> None:
    """A square thumbnail around the object: crop pixels tinted green, truth outlined red."""
    import cv2

    h, w = truth.shape
    crop = np.zeros(h * w, dtype=bool)
    crop[crop_pixels] = True
    crop = crop.reshape(h, w)
    image = rgb.copy()
    image[crop] = (0.5 * image[crop] + 0.5 * np.array([40, 200, 40])).astype(np.uint8)
    contours, _ = cv2.findContours(truth.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    cv2.drawContours(image, contours, -1, (230, 30, 30), 1)
    rows, cols = np.nonzero(truth | crop)
    if len(rows) == 0:
        rows, cols = np.array([h // 2]), np.array([w // 2])
    half = int(max(np.ptp(rows), np.ptp(cols)) * 0.65) + 8
    cy, cx = int(rows.mean()), int(cols.mean())
    y0, y1 = max(cy - half, 0), min(cy + half, h)
    x0, x1 = max(cx - half, 0), min(cx + half, w)
    thumb = cv2.resize(image[y0:y1, x0:x1], (size, size), interpolation=cv2.INTER_AREA)
    cv2.imwrite(str(path), thumb[..., ::-1])


def _render_task(spec: ObjectSpec, out: str, config: RenderConfig, seed: int,
                 threads: int | None = None) -> dict:
    """One object's views (on a worker: perception kept to ``threads`` threads)."""
    from graspling.perception import limit_threads

    logging.getLogger("graspling.perception").setLevel(logging.WARNING)
    try:
        with limit_threads(threads) if threads is not None else contextlib.nullcontext():
            return render_object(spec, out, config, seed)
    except (ObjectLoadError, ObjectNotSettled) as exc:
        # One bad mesh must not sink a whole library: the object is listed as failed
        # (with the named error) and retried on the next run.
        log.warning("render-dataset: skipping %s: %s", spec.name, exc)
        return {"name": spec.name, "category": spec.category, "instance": instance_folder(spec),
                "views": [], "failed": f"{type(exc).__name__}: {exc}"}


def render_dataset(source: str | Path | ObjectLibrary = "builtin", out: str | Path = "out/dataset",
                   views_per_object: int | None = None, seed: int = 0, jobs: int = 1,
                   config: RenderConfig | None = None, categories: Iterable[str] | None = None,
                   progress: bool = True) -> Path:
    """Render a whole object library into a Washington-layout view dataset.

    Parameters
    ----------
    source : "builtin", "pybullet", a folder path, or an ObjectLibrary
    out : path
        Output folder (created); earlier output with the same configuration is reused.
    views_per_object : int, optional
        Overrides ``config.views_per_object``.
    seed : int
    jobs : int
        joblib workers (``-1`` all cores); the backend follows joblib's
        ``parallel_config`` (so a Dask cluster works by configuration).
    config : RenderConfig, optional
    categories : iterable of str, optional
        Only these categories of the library.

    Returns
    -------
    Path
        The output folder, holding ``manifest.json``.

    Raises
    ------
    DatasetError
        The library is empty or no view of any object could be cropped.

    Notes
    -----
    Objects that cannot be loaded or placed (:class:`ObjectLoadError`,
    :class:`ObjectNotSettled`) are skipped with a warning and listed, with the
    error, under ``summary.failed_objects`` of the manifest.
    """
    from joblib import Parallel, delayed
    from tqdm.auto import tqdm

    config = config or RenderConfig()
    if views_per_object is not None:
        config = config.replace(views_per_object=int(views_per_object))
    library = load_library(source)
    if categories is not None:
        library = library.select(categories=categories)
    if len(library) == 0:
        raise DatasetError(f"object library {library.name!r} has no objects to render")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    specs = list(library)
    # beside other workers, each keeps perception's cropping to one thread
    tasks = (delayed(_render_task)(spec, str(out), config, seed, 1) for spec in specs)
    results: dict[str, dict] = {}
    bar = tqdm(total=len(specs), desc="render-dataset", unit="object", disable=not progress)
    if jobs == 1:
        for spec in specs:
            results[spec.name] = _render_task(spec, str(out), config, seed)
            bar.update(1)
    else:
        for entry in Parallel(n_jobs=jobs, return_as="generator_unordered")(tasks):
            results[entry["name"]] = entry
            bar.update(1)
    bar.close()
    entries = [results[spec.name] for spec in specs]
    views = [v for e in entries for v in e["views"]]
    written = [v for v in views if v.get("file")]
    failed = {e["name"]: e["failed"] for e in entries if e.get("failed")}
    if not written:
        detail = f"; failures: {failed}" if failed else ""
        raise DatasetError(f"no view of the {len(specs)} objects of {library.name!r} could be cropped{detail}")
    ious = np.array([v["iou"] for v in written])
    summary = {"objects": len(entries), "categories": len(library.categories), "views": len(views),
               "written": len(written),
               "missed": sum(v.get("status") == "missed" for v in views),
               "no_table": sum(v.get("status") == "no_table" for v in views),
               "cached_objects": sum(bool(e.get("cached")) for e in entries),
               "failed_objects": failed,
               "mean_iou": float(ious.mean()), "median_iou": float(np.median(ious))}
    manifest = _run_record(config.to_dict(), seed,
                          source=str(source) if not isinstance(source, ObjectLibrary) else library.name,
                          layout="category/category_instance/category_instance_E_A.pcd",
                          frames={"world": "z up, table top z = 0, object at the origin",
                                  "cloud": "camera optical frame: x right, y down, z forward"},
                          summary=summary,
                          objects=[{k: v for k, v in e.items() if k != "cached"} for e in entries])
    _write_json(out / "manifest.json", manifest)
    if config.preview:
        contact_sheet(out)
    log.info("render-dataset: %d views of %d objects (%d written, mean IoU %.3f) in %s",
             len(views), len(entries), len(written), summary["mean_iou"], out)
    return out


def contact_sheet(out: str | Path, columns: int = 6) -> Path | None:
    """Compose the objects' preview thumbnails into ``contact_sheet.png``."""
    import cv2

    out = Path(out)
    previews = sorted(out.glob("*/*/preview.png"))
    if not previews:
        return None
    tiles = []
    for path in previews:
        tile = cv2.imread(str(path))
        tile = cv2.copyMakeBorder(tile, 0, 18, 0, 0, cv2.BORDER_CONSTANT, value=(255, 255, 255))
        cv2.putText(tile, path.parent.name[:22], (3, tile.shape[0] - 5), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                    (0, 0, 0), 1, cv2.LINE_AA)
        tiles.append(tile)
    h, w = tiles[0].shape[:2]
    rows = math.ceil(len(tiles) / columns)
    sheet = np.full((rows * h, min(columns, len(tiles)) * w, 3), 255, dtype=np.uint8)
    for i, tile in enumerate(tiles):
        r, c = divmod(i, columns)
        sheet[r * h:(r + 1) * h, c * w:(c + 1) * w] = cv2.resize(tile, (w, h))
    path = out / "contact_sheet.png"
    cv2.imwrite(str(path), sheet)
    return path


#: Views per object of the built-in dataset: 18 (6 azimuths x 3 elevations) keeps
#: the 30 objects' 540 views to a few minutes on 2 cores.
BUILTIN_VIEWS = 18


def builtin_dataset(cache_dir: str | Path | None = None, views_per_object: int = BUILTIN_VIEWS,
                    seed: int = 0, jobs: int = -1, progress: bool = True) -> Path:
    """The built-in objects rendered once into a cache; returns the dataset folder.

    The folder is ``<cache>/datasets/builtin-g<generator>-r<renderer>-v<views>-s<seed>``
    under ``$GRASPLING_CACHE`` or ``~/.cache/graspling`` unless ``cache_dir`` says;
    a second call with the same arguments finds every object cached and returns
    at once.
    """
    root = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    out = root / "datasets" / f"builtin-g{GENERATOR_VERSION}-r{RENDERER_VERSION}-v{views_per_object}-s{seed}"
    manifest = out / "manifest.json"
    if manifest.exists():
        try:
            summary = json.loads(manifest.read_text()).get("summary", {})
        except json.JSONDecodeError:
            summary = {}
        if summary.get("views") == summary.get("objects", -1) * views_per_object and \
                summary.get("objects", 0) > 0:
            return out
    return render_dataset("builtin", out, views_per_object=views_per_object, seed=seed, jobs=jobs,
                          progress=progress)
