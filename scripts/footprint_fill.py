"""How much of its smallest-area rectangle each object's seen footprint fills.

    python scripts/footprint_fill.py --library builtin --objects book_2 plate_1 \\
        [--orientations 6] [--seed 3] [--selection dev] --out OUT

Places each object as a grasp trial does (same positions, yaws and seeds), looks at
it once and prints :func:`graspling.grasping.frame.footprint_fill` of the points seen
on it, per orientation; ``box_axis="min_area"`` keeps the rectangle's axis from
:data:`graspling.grasping.frame.BOX_FILL` up. Writes ``footprint_fill.json`` and
``footprint_fill.png`` to ``--out``.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from graspling.evaluation import grasp_trials as gt
from graspling.evaluation.parallel import child_seeds
from graspling.evaluation.reporting import prepare_out, pyplot, run_record, write_json
from graspling.grasping.frame import BOX_FILL, footprint_fill
from graspling.sim.objects import load_library
from graspling.sim.robot import RobotConfig, SimulatedRobot
from graspling.sim.world import TabletopWorld, WorldConfig


def fills(library: str, names: list[str], orientations: int, seed: int, selection: str
          ) -> dict[str, list[float]]:
    specs = {spec.name: spec for spec in gt.select_objects(load_library(library), 10 ** 6, selection)}
    config = gt.GraspTrialsConfig(orientations=orientations, selection=selection)
    near = np.asarray(config.object_xy)
    result: dict[str, list[float]] = {}
    with TabletopWorld(WorldConfig(seed=seed)) as world:
        robot = SimulatedRobot(world, config=RobotConfig(return_to_park=False))
        for name in names:
            if name not in specs:
                raise SystemExit(f"no object {name!r} in {library} ({selection} selection)")
            result[name] = []
            for orientation, child in enumerate(child_seeds(seed, orientations)):
                world.reset()
                world.reseed(child)
                robot.reset(observe=False, step=False)
                world.add_object(specs[name], xy=config.object_xy,
                                 yaw=math.radians(orientation * config.yaw_step_deg), seed=child)
                seen, plane = gt.observe_seen(robot.observe(gt.view_window(world, config, near)),
                                              robot.body, near, config)
                result[name].append(footprint_fill(seen.points, plane.normal))
        robot.close()
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--library", default="builtin")
    parser.add_argument("--objects", nargs="+", required=True)
    parser.add_argument("--orientations", type=int, default=6)
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--selection", default="test")
    parser.add_argument("--out", default="out/footprint_fill")
    args = parser.parse_args()
    result = fills(args.library, args.objects, args.orientations, args.seed, args.selection)
    for name, values in result.items():
        print(f"{name:24s} " + " ".join(f"{v:.3f}" for v in values))
    out = prepare_out(args.out)
    write_json(out / "footprint_fill.json",
               {**run_record("footprint-fill", vars(args), args.seed), "box_fill": BOX_FILL,
                "fills": result})
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(max(4.0, 0.6 * len(result) + 2), 3.8))
    for i, values in enumerate(result.values()):
        ax.scatter(np.full(len(values), i), values, color="tab:blue")
    ax.axhline(BOX_FILL, color="k", linestyle="--", label=f"BOX_FILL {BOX_FILL}")
    ax.set_xticks(range(len(result)), list(result), rotation=45, ha="right")
    ax.set_ylabel("hull area / smallest rectangle")
    ax.legend(loc="lower left", bbox_to_anchor=(0.0, 1.0), frameon=False)
    fig.tight_layout()
    fig.savefig(out / "footprint_fill.png", dpi=100)
    print(f"wrote {out / 'footprint_fill.json'} and footprint_fill.png")


if __name__ == "__main__":
    main()
