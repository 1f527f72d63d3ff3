"""Point clouds in and out: PCD and PLY through Open3D.

Colour, normals and the mOSD ``label`` field are kept, and so is the organised
``H x W`` structure of a PCD file whose header says ``HEIGHT > 1`` (Open3D's reader
returns the points in row-major image order, NaN returns included, but forgets the
grid; we read ``WIDTH``/``HEIGHT`` from the header ourselves).
"""

from __future__ import annotations

import logging
import re
from pathlib import Path

import numpy as np

from graspling.errors import CloudError, CloudFormatError
from .types import PointCloud

log = logging.getLogger(__name__)

SUPPORTED_SUFFIXES = (".pcd", ".ply")


def _header_text(path: Path, limit: int = 4096) -> str:
    with path.open("rb") as handle:
        head = handle.read(limit)
    end = head.find(b"DATA ") if path.suffix.lower() == ".pcd" else head.find(b"end_header")
    if end < 0:
        raise CloudFormatError(f"{path}: no {path.suffix} header found")
    return head[:end + 40].decode("ascii", errors="replace")


def _pcd_header(path: Path) -> dict[str, str]:
    fields: dict[str, str] = {}
    for line in _header_text(path).splitlines():
        if not line or line.startswith("#"):
            continue
        key, _, value = line.partition(" ")
        fields[key.upper()] = value.strip()
    for key in ("FIELDS", "WIDTH", "HEIGHT", "POINTS", "DATA"):
        if key not in fields:
            raise CloudFormatError(f"{path}: PCD header lacks {key}")
    return fields


def _expected_points(path: Path) -> int:
    if path.suffix.lower() == ".pcd":
        header = _pcd_header(path)
        try:
            return int(header["POINTS"])
        except ValueError as exc:
            raise CloudFormatError(f"{path}: bad POINTS value {header['POINTS']!r}") from exc
    match = re.search(r"element vertex (\d+)", _header_text(path))
    if match is None:
        raise CloudFormatError(f"{path}: PLY header has no vertex element")
    return int(match.group(1))


def _labels(raw: np.ndarray, path: Path) -> np.ndarray:
    """A PCD ``label`` field as integers; a non-finite or fractional label is a
    corrupt file, not a label to round (a NaN would cast to an arbitrary integer)."""
    if raw.dtype.kind == "f":
        finite = np.isfinite(raw)
        if not finite.all():
            raise CloudFormatError(f"{path}: {int((~finite).sum())} label(s) are not finite numbers")
        if np.any(raw != np.round(raw)):
            raise CloudFormatError(f"{path}: the label field holds fractional values")
        if raw.size and np.abs(raw).max() >= 2.0 ** 63:
            raise CloudFormatError(f"{path}: a label is beyond the 64-bit integers")
    return raw.astype(np.int64)


def read_cloud(path: str | Path) -> PointCloud:
    """Read a PCD or PLY file into a :class:`PointCloud`.

    Parameters
    ----------
    path : str or Path
        A ``.pcd`` (ASCII, binary or binary_compressed) or ``.ply`` file.

    Returns
    -------
    PointCloud
        Points as float64; colours in [0, 1] when the file has them; normals and
        integer labels (the mOSD ``label`` field) when present. A PCD file with
        ``HEIGHT > 1`` comes back organised (``grid_shape == (H, W)``), invalid
        returns as NaN rows.

    Raises
    ------
    CloudFormatError
        The file is missing, of an unknown type, or cannot be parsed.
    """
    import open3d as o3d

    path = Path(path)
    if not path.is_file():
        raise CloudFormatError(f"cloud file not found: {path}")
    suffix = path.suffix.lower()
    if suffix not in SUPPORTED_SUFFIXES:
        raise CloudFormatError(f"{path}: unsupported cloud format {suffix!r}; "
                               f"use one of {SUPPORTED_SUFFIXES}")
    try:
        expected = _expected_points(path)
        # Open3D reports a bad file as a warning on stdout and an empty cloud; keep it
        # quiet and say what went wrong ourselves
        with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
            tcloud = o3d.t.io.read_point_cloud(str(path), remove_nan_points=False,
                                               remove_infinite_points=False)
        attrs = dict(tcloud.point.items())  # a garbled header gives undecodable names
    except (RuntimeError, UnicodeDecodeError, ValueError) as exc:
        raise CloudFormatError(f"{path}: cannot parse the file: {exc}") from exc
    if "positions" not in attrs:
        if expected == 0:
            return PointCloud(np.zeros((0, 3)))
        raise CloudFormatError(f"{path}: Open3D could not read any point "
                               f"(header promises {expected})")
    # a damaged binary body can hold signalling NaNs, which the casts turn into plain
    # NaNs (invalid returns, as an organised cloud has anyway) with a warning
    with np.errstate(invalid="ignore"):
        points = attrs["positions"].numpy().astype(np.float64)
        if len(points) != expected:
            raise CloudFormatError(f"{path}: read {len(points)} points, header promises {expected}")
        colors = None
        if "colors" in attrs:
            raw = attrs["colors"].numpy()
            colors = raw.astype(np.float64) / 255.0 if raw.dtype == np.uint8 else raw.astype(np.float64)
            colors = np.clip(colors, 0.0, 1.0)
        normals = attrs["normals"].numpy().astype(np.float64) if "normals" in attrs else None
    labels = _labels(attrs["label"].numpy().reshape(-1), path) if "label" in attrs else None
    grid_shape = None
    if suffix == ".pcd":
        header = _pcd_header(path)
        try:
            width, height = int(header["WIDTH"]), int(header["HEIGHT"])
        except ValueError as exc:
            raise CloudFormatError(f"{path}: bad WIDTH/HEIGHT in the PCD header") from exc
        if height > 1 and width * height == len(points):
            grid_shape = (height, width)
    log.debug("read %s: %d points, organised=%s", path, len(points), grid_shape)
    try:
        return PointCloud(points, colors, normals, labels, grid_shape=grid_shape)
    except CloudError as exc:  # fields of inconsistent lengths
        raise CloudFormatError(f"{path}: {exc}") from exc


def write_cloud(path: str | Path, cloud: PointCloud | np.ndarray) -> Path:
    """Write a cloud as PCD (binary) or PLY (binary) through Open3D.

    Colours, normals and labels are written when the cloud has them; an organised
    cloud written as PCD keeps its ``WIDTH``/``HEIGHT`` so that :func:`read_cloud`
    gives back the same grid.

    Raises
    ------
    CloudFormatError
        Unknown suffix, or the file cannot be written.
    """
    import open3d as o3d

    cloud = PointCloud.from_any(cloud)
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SUPPORTED_SUFFIXES:
        raise CloudFormatError(f"{path}: unsupported cloud format {suffix!r}; "
                               f"use one of {SUPPORTED_SUFFIXES}")
    path.parent.mkdir(parents=True, exist_ok=True)
    tcloud = o3d.t.geometry.PointCloud()
    tcloud.point.positions = o3d.core.Tensor(cloud.points.astype(np.float32))
    if cloud.colors is not None:
        rgb = np.round(np.clip(cloud.colors, 0.0, 1.0) * 255.0).astype(np.uint8)
        tcloud.point.colors = o3d.core.Tensor(rgb)
    if cloud.normals is not None:
        tcloud.point.normals = o3d.core.Tensor(cloud.normals.astype(np.float32))
    if cloud.labels is not None and suffix == ".pcd":
        tcloud.point.label = o3d.core.Tensor(cloud.labels.astype(np.uint32).reshape(-1, 1))
    ok = o3d.t.io.write_point_cloud(str(path), tcloud, write_ascii=False, compressed=False)
    if not ok:
        raise CloudFormatError(f"Open3D could not write {path}")
    if suffix == ".pcd" and cloud.grid_shape is not None:
        _set_pcd_grid(path, *cloud.grid_shape)
    return path


def _set_pcd_grid(path: Path, height: int, width: int) -> None:
    """Rewrite the WIDTH/HEIGHT lines of a PCD header (the data block is unchanged)."""
    data = path.read_bytes()
    end = data.find(b"DATA ")
    end = data.find(b"\n", end) + 1
    header = data[:end].decode("ascii")
    header = re.sub(r"^WIDTH .*$", f"WIDTH {width}", header, flags=re.M)
    header = re.sub(r"^HEIGHT .*$", f"HEIGHT {height}", header, flags=re.M)
    path.write_bytes(header.encode("ascii") + data[end:])
