"""How well the table's height is known in real scans, and how noisy its points are.

    python scripts/table_plane_noise.py --folder ../shared/data/scenes/mosd/learn \\
        [--scenes 20] [--fits 8] --out OUT

For each scene: the table found (:func:`graspling.perception.find_table`) on
``--fits`` random halves of the preprocessed cloud with as many RANSAC seeds, the
spread of the plane's height at the table's centre over those fits (how well the
plane is known), and the RMS distance of the table's points from the plane (the
sensor's depth noise on it). ``grasping.feasibility.CLEARANCE_SCALE`` quotes these
figures. Writes ``table_plane_noise.json`` and ``table_plane_noise.png`` to ``--out``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from graspling.evaluation.reporting import prepare_out, pyplot, run_record, write_json
from graspling.perception import TableConfig, find_table, preprocess, read_cloud


def scene_noise(path: Path, fits: int, seed: int) -> dict[str, float]:
    points = preprocess(read_cloud(path)).downsampled.points
    rng = np.random.default_rng(seed)
    planes = []
    for k in range(fits):
        half = points[rng.random(len(points)) < 0.5]
        plane = find_table(half, TableConfig(seed=seed + k)).plane
        planes.append((plane.normal, plane.offset))
    normal, offset = planes[0]
    distance = points @ normal + offset
    table = points[np.abs(distance) <= TableConfig().distance_threshold]
    centre = table.mean(axis=0)
    heights = [float(centre @ n + d) for n, d in planes]
    residual = table @ normal + offset
    return {"height_spread_m": float(np.std(heights)),
            "inlier_rms_m": float(np.sqrt(np.mean(residual ** 2))),
            "table_points": int(len(table))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--folder", required=True, help="a folder of .pcd scenes")
    parser.add_argument("--scenes", type=int, default=20, help="the first N scenes by name")
    parser.add_argument("--fits", type=int, default=8)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="out/table_plane_noise")
    args = parser.parse_args()
    paths = sorted(Path(args.folder).glob("*.pcd"))[:args.scenes]
    if not paths:
        raise SystemExit(f"no .pcd files in {args.folder}")
    result = {path.name: scene_noise(path, args.fits, args.seed) for path in paths}
    for name, row in result.items():
        print(f"{name:24s} height spread {1e3 * row['height_spread_m']:.3f} mm, "
              f"points' RMS {1e3 * row['inlier_rms_m']:.2f} mm")
    spread = np.array([row["height_spread_m"] for row in result.values()])
    rms = np.array([row["inlier_rms_m"] for row in result.values()])
    summary = {"height_spread_median_m": float(np.median(spread)), "height_spread_max_m": float(spread.max()),
               "inlier_rms_median_m": float(np.median(rms)), "inlier_rms_max_m": float(rms.max())}
    print(f"median height spread {1e3 * summary['height_spread_median_m']:.3f} mm "
          f"(max {1e3 * summary['height_spread_max_m']:.3f}); median points' RMS "
          f"{1e3 * summary['inlier_rms_median_m']:.2f} mm (max {1e3 * summary['inlier_rms_max_m']:.2f})")
    out = prepare_out(args.out)
    write_json(out / "table_plane_noise.json",
               {**run_record("table-plane-noise", vars(args), args.seed), "summary": summary,
                "scenes": result})
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.0, 3.6))
    ax.scatter(1e3 * rms, 1e3 * spread, color="tab:blue")
    ax.set_xlabel("table points' RMS distance from the plane (mm)")
    ax.set_ylabel("plane height spread over fits (mm)")
    ax.set_title(f"{len(result)} scenes of {Path(args.folder).name}")
    fig.tight_layout()
    fig.savefig(out / "table_plane_noise.png", dpi=100)
    print(f"wrote {out / 'table_plane_noise.json'} and table_plane_noise.png")


if __name__ == "__main__":
    main()
