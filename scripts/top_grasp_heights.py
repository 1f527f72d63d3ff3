"""Success of top-grasp attempts by how high on the object they hold, from grasp trials.

    python scripts/top_grasp_heights.py TRIALS_DIR [TRIALS_DIR ...] [--planner heuristic]

Reads every ``TRIALS_DIR/trials.json`` of ``graspling grasp-trials`` and, for every
attempt of a top grasp by ``--planner``, takes the grasp point's height in the object's
box as a share of the box (0 bottom, 1 top); prints the attempts and the share that
held per height band.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

BANDS = ((0.0, 0.3), (0.3, 0.45), (0.45, 0.55), (0.55, 0.65), (0.65, 0.8), (0.8, 1.01))


def attempts(folders, planner: str) -> list[tuple[float, bool]]:
    out = []
    for folder in folders:
        for trial in json.loads((Path(folder) / "trials.json").read_text()):
            if trial["planner"] != planner:
                continue
            for attempt in trial["attempts"]:
                grasp = attempt.get("grasp")
                if not grasp or attempt.get("strategy") != "top":
                    continue
                frame = attempt.get("object_frame") or trial["object_frame"]
                T, extent = np.array(frame["T_world_object"]), np.array(frame["extent"])
                local = T[:3, :3].T @ (np.array(grasp["position"]) - T[:3, 3])
                out.append(((local[2] + extent[2] / 2) / extent[2], attempt.get("failure") is None))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folders", nargs="+")
    parser.add_argument("--planner", default="heuristic")
    args = parser.parse_args()
    rows = attempts(args.folders, args.planner)
    print(f"{len(rows)} top-grasp attempts")
    for lo, hi in BANDS:
        held = [ok for share, ok in rows if lo <= share < hi]
        rate = f"{np.mean(held):.2f}" if held else "  - "
        print(f"  height {lo:.2f}-{min(hi, 1.0):.2f} of the box: {len(held):4d} attempts, {rate} held")


if __name__ == "__main__":
    main()
