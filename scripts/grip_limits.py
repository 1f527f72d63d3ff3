"""How wide a box the simulated JACO hand holds at a given friction, beside the
pads' tilt where the fingertips meet it.

    python scripts/grip_limits.py --out OUT [--widths 0.04,0.06,0.08,0.10,0.105,0.11]
        [--frictions 0.3,0.8] [--masses 0.1,0.3] [--orientations 3] [--seed 3] [--jobs 2]

Boxes 14 cm long, ``w`` wide and 8 cm tall, made here (no mesh data needed), of each
mass and object friction, each taken once per orientation as ``graspling
grasp-trials`` takes an object (the same world, robot, camera and checked planner,
``GraspConfig.for_jaco()``; first attempts only). The hand closes across their width.
The physics engine multiplies the object's friction by the finger pads'
(:data:`graspling.sim.jaco_model.FINGER_FRICTION`): the coefficient between them.

Beside the trials, the geometry (:class:`graspling.grasping.hand.HandGeometry`): the
proximal angle at which the fingertips close to ``w``
(:meth:`~graspling.grasping.hand.HandGeometry.distal_gap`) and how far the distal pads
are tilted there from facing the closing line
(:meth:`~graspling.grasping.hand.HandGeometry.pad_tilt`). A pad squeezing a side at a
tilt ``a`` pushes the object out of the hand along the approach unless ``tan(a)`` is
at most the coefficient between them (its friction cone).

Writes ``grip_limits.json`` (the settings, the geometry and every trial) and
``grip_limits.png``.
"""

from __future__ import annotations

import argparse
import math
import tempfile
from pathlib import Path

import numpy as np

BOX_LENGTH, BOX_HEIGHT = 0.14, 0.08


def _floats(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected numbers separated by commas, got {text!r}") from exc
    if not values or not all(math.isfinite(v) and v > 0 for v in values):
        raise argparse.ArgumentTypeError(f"expected positive numbers, got {text!r}")
    return values


def _box_name(width: float) -> str:
    return f"box_{round(width * 10000):04d}"


def _held(rows: list, width: float, friction: float, mass: float) -> tuple[int, int]:
    """How many of the trials of one box, friction and mass held, and how many there were."""
    mine = [r["success"] for r in rows
            if r["width"] == width and r["friction"] == friction and r["mass"] == mass]
    return sum(mine), len(mine)


def _pad_friction(friction: float) -> float:
    """The coefficient between the pads and an object of ``friction``."""
    from graspling.sim.jaco_model import FINGER_FRICTION

    return friction * FINGER_FRICTION


def write_box(root: Path, width: float) -> None:
    """A closed box mesh 14 x ``width`` x 8 cm centred on its origin, as
    ``root/box/NAME/mesh.obj`` (the plain layout of :func:`graspling.sim.objects.folder_library`)."""
    import open3d as o3d

    folder = root / "box" / _box_name(width)
    folder.mkdir(parents=True, exist_ok=True)
    size = np.array([BOX_LENGTH, width, BOX_HEIGHT])
    mesh = o3d.geometry.TriangleMesh.create_box(*size)
    mesh.translate(-0.5 * size)
    o3d.io.write_triangle_mesh(str(folder / "mesh.obj"), mesh, write_triangle_uvs=False)


def trials(root: str, width: float, mass: float, friction: float, orientations: int,
           seed: int) -> list[dict]:
    """The first attempts on one box in ``orientations`` orientations."""
    from graspling.evaluation.grasp_trials import GraspTrialsConfig, run_object_trials
    from graspling.sim.objects import folder_library

    spec = folder_library(root, mass=mass, friction=friction, collision_mode="hull")[_box_name(width)]
    config = GraspTrialsConfig(orientations=orientations, max_attempts=1, planners=("heuristic",))
    out = []
    for result in run_object_trials(spec, config, seed, ["heuristic"]):
        attempt = result.attempts[0] if result.attempts else {}
        out.append({"width": width, "mass": mass, "friction": friction,
                    "orientation": result.orientation, "success": bool(result.success),
                    "failure": result.failure, "strategy": attempt.get("strategy"),
                    "grasp_width": attempt.get("width")})
    return out


def geometry(widths) -> list[dict]:
    """Per width: the proximal angle at which the fingertips close to it and the
    distal pads' tilt there (degrees; None beyond the open hand's gap)."""
    from graspling.grasping.hand import HandGeometry

    hand = HandGeometry()
    thetas = np.linspace(0.0, hand.proximal_limit, 3001)
    gaps = hand.distal_gap(thetas)
    out = []
    for width in widths:
        closed = np.flatnonzero(gaps <= width)
        if len(closed) == 0 or closed[0] == 0:
            # wider than the open hand's tips, or narrower than its closed ones
            where = "wider than the open tips" if len(closed) else "narrower than the closed tips"
            out.append({"width": width, "theta": None, "pad_tilt_deg": None, "note": where})
            continue
        theta = float(thetas[closed[0]])
        out.append({"width": width, "theta": theta,
                    "pad_tilt_deg": float(np.degrees(hand.pad_tilt([theta])[0]))})
    return out


def plot(path: Path, widths, frictions, masses, rows, shape) -> None:
    from graspling.evaluation.reporting import pyplot, save_figure

    plt = pyplot()
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2))
    for friction in frictions:
        for mass in masses:
            rates = [np.divide(*_held(rows, w, friction, mass)) for w in widths]
            left.plot(np.asarray(widths) * 100, rates, marker="o",
                      label=f"friction {friction:g}, {mass:g} kg")
    left.set(xlabel="box width across the fingers (cm)", ylabel="first attempts held",
             title="14 x w x 8 cm boxes, the planner's own grasp", ylim=(-0.05, 1.05))
    left.legend(fontsize=8)
    known = [g for g in shape if g["pad_tilt_deg"] is not None]
    right.plot([g["width"] * 100 for g in known], [g["pad_tilt_deg"] for g in known],
               marker="o", color="black", label="distal pads' tilt where the tips meet the box")
    colours = plt.cm.viridis(np.linspace(0.0, 0.85, len(frictions)))
    for friction, colour in zip(frictions, colours, strict=True):
        pads = _pad_friction(friction)
        right.axhline(np.degrees(np.arctan(pads)), color=colour, linestyle="--",
                      label=f"friction cone at {pads:.2f} (object {friction:g})")
    right.set(xlabel="box width across the fingers (cm)", ylabel="degrees",
              title="The hand's geometry")
    right.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)


def main() -> None:
    parser = argparse.ArgumentParser(
        description="How wide a box the simulated JACO hand holds at a given friction.")
    parser.add_argument("--widths", type=_floats, default=[0.04, 0.06, 0.08, 0.10, 0.105, 0.11],
                        help="box widths across the fingers, m, below the box's 0.14 m length")
    parser.add_argument("--frictions", type=_floats, default=[0.3, 0.8],
                        help="the boxes' friction coefficients")
    parser.add_argument("--masses", type=_floats, default=[0.1, 0.3], help="box masses, kg")
    parser.add_argument("--orientations", type=int, default=3, help="trials per box")
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--jobs", type=int, default=2, help="parallel boxes (-1: all cores)")
    parser.add_argument("--out", required=True, help="output folder")
    args = parser.parse_args()
    if args.orientations < 1:
        parser.error("--orientations must be at least 1")
    if args.jobs == 0:
        parser.error("--jobs must not be 0")
    names = [_box_name(width) for width in args.widths]
    if len(set(names)) != len(names):
        parser.error(f"--widths must differ by at least 0.1 mm, got {args.widths}")
    if max(args.widths) >= BOX_LENGTH:
        parser.error(f"--widths must stay below the box's length ({BOX_LENGTH} m)")
    from graspling.evaluation.parallel import run_jobs
    from graspling.evaluation.reporting import prepare_out, run_record, write_json

    out = prepare_out(args.out)
    with tempfile.TemporaryDirectory() as tmp:
        for width in args.widths:
            write_box(Path(tmp), width)
        jobs = [(tmp, width, mass, friction, args.orientations, args.seed)
                for width in args.widths for friction in args.frictions for mass in args.masses]
        results = run_jobs(trials, jobs, jobs=args.jobs, progress=True, desc="grip limits",
                           unit="box")
    rows = [row for chunk in results for row in chunk]
    shape = geometry(args.widths)
    print("first attempts held, by width; the distal pads' tilt where the tips meet the box:")
    for width, where in zip(args.widths, shape, strict=True):
        cells = []
        for friction in args.frictions:
            for mass in args.masses:
                held, tried = _held(rows, width, friction, mass)
                cells.append(f"mu {friction:g} {mass:g} kg {held}/{tried}")
        tilt = (where["note"] if where["pad_tilt_deg"] is None
                else f"tilt {where['pad_tilt_deg']:.1f} deg")
        print(f"  {width * 100:5.1f} cm ({tilt}): " + "; ".join(cells))
    cones = {f"{friction:g}": {"pad_friction": _pad_friction(friction),
                               "cone_deg": float(np.degrees(np.arctan(_pad_friction(friction))))}
             for friction in args.frictions}
    print("friction cones, by object friction: " + ", ".join(
        f"{k}: {v['cone_deg']:.1f} deg (coefficient {v['pad_friction']:.2f})"
        for k, v in cones.items()))
    write_json(out / "grip_limits.json", {
        **run_record("scripts/grip_limits.py", vars(args), seed=args.seed),
        "box": {"length": BOX_LENGTH, "height": BOX_HEIGHT}, "geometry": shape,
        "friction_cones": cones, "trials": rows})
    plot(out / "grip_limits.png", args.widths, args.frictions, args.masses, rows, shape)
    print(f"wrote {out / 'grip_limits.json'} and {out / 'grip_limits.png'}")


if __name__ == "__main__":
    main()
