"""Whether the gripper's straight lines keep going forward, and how long they take.

    python scripts/linear_motion_durations.py --library builtin [--selection dev] \\
        [--orientations 6] [--seed 3] --out OUT

Runs the heuristic's grasp trials of a library in this process (one object after
another, as ``grasp-trials --jobs 1`` does) and records every straight line the arm
plans (:meth:`graspling.sim.arm.JacoArm.plan_linear`: approach, lift, put down,
retreat): its length, speed, planned duration, and how far the planned gripper
(forward kinematics of the planned joints every 10 ms) ever moves back along the
line. Prints the share of lines that turn back by more than 1 mm and of those over
1.5 times their length over speed, writes ``linear_motion_durations.json`` and
``linear_motion_durations.png`` (the histograms of both).
"""

from __future__ import annotations

import argparse

import numpy as np

from graspling.evaluation import grasp_trials as gt
from graspling.evaluation.reporting import prepare_out, pyplot, run_record, write_json
from graspling.sim import arm as arm_module
from graspling.sim.objects import load_library

#: a line counts as slow above this many times its length over speed
SLOW = 1.5
#: a line counts as turning back when the gripper moves back along it this far (m)
BACK = 1e-3


def measure(library: str, selection: str, orientations: int, seed: int) -> list[dict]:
    """Every straight line planned in the trials: object, orientation, length, speed
    and planned duration."""
    lines: list[dict] = []
    current: dict = {}
    plan_linear = arm_module.JacoArm.plan_linear

    def recording(self, position, orientation, speed, start=None, **kwargs):
        segments = plan_linear(self, position, orientation, speed, start=start, **kwargs)
        joints = self._target if start is None else np.asarray(start, float)
        start_point = self.forward_kinematics(joints)[0]
        offset = np.asarray(position, float) - start_point
        length = float(np.linalg.norm(offset))
        back = 0.0
        if length > 0:
            along = [float((self.forward_kinematics(q)[0] - start_point) @ offset) / length
                     for segment in segments for q in segment.sample(0.01)[1]]
            back = float(np.max(np.maximum.accumulate(along) - along))
        lines.append(dict(current, length_m=length, speed_m_s=float(speed), back_m=back,
                          duration_s=float(sum(segment.duration for segment in segments))))
        return segments

    run_trial = gt.run_trial

    def tagged(world, robot, watcher, spec, orientation, *args, **kwargs):
        current.update(object=spec.name, orientation=orientation)
        return run_trial(world, robot, watcher, spec, orientation, *args, **kwargs)

    config = gt.GraspTrialsConfig(orientations=orientations, selection=selection)
    specs = gt.select_objects(load_library(library), config.n_objects, config.selection)
    arm_module.JacoArm.plan_linear, gt.run_trial = recording, tagged
    try:
        for index, spec in enumerate(specs):
            gt.run_object_trials(spec, config, seed + index, ["heuristic"])
    finally:
        arm_module.JacoArm.plan_linear, gt.run_trial = plan_linear, run_trial
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--library", default="builtin")
    parser.add_argument("--selection", default="test")
    parser.add_argument("--orientations", type=int, default=6)
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--out", default="out/linear_motion_durations")
    args = parser.parse_args()
    lines = measure(args.library, args.selection, args.orientations, args.seed)
    long = [line for line in lines if line["length_m"] > 0.01]
    ratios = np.array([line["duration_s"] / (line["length_m"] / line["speed_m_s"]) for line in long])
    backs = np.array([line["back_m"] for line in long])
    summary = {"lines": int(len(ratios)), "turning_back_share": float(np.mean(backs > BACK)),
               "worst_back_m": float(backs.max()), "back_above_m": BACK,
               "slow_share": float(np.mean(ratios > SLOW)), "median_ratio": float(np.median(ratios)),
               "max_ratio": float(ratios.max()), "slow_above": SLOW}
    print(f"{summary['lines']} straight lines over 1 cm: {100 * summary['turning_back_share']:.1f}% "
          f"turn back by more than {1e3 * BACK:.0f} mm (worst {1e3 * summary['worst_back_m']:.1f} mm); "
          f"median {summary['median_ratio']:.2f} x length / speed, {100 * summary['slow_share']:.1f}% "
          f"over {SLOW} x, worst {summary['max_ratio']:.2f} x")
    out = prepare_out(args.out)
    write_json(out / "linear_motion_durations.json",
               {**run_record("linear-motion-durations", vars(args), args.seed), "summary": summary,
                "lines": lines})
    plt = pyplot()
    fig, (left, right) = plt.subplots(1, 2, figsize=(10.0, 3.6))
    left.hist(1e3 * backs, bins=np.linspace(0.0, max(5.0, 1e3 * float(backs.max())) + 0.5, 40),
              color="tab:red")
    left.axvline(1e3 * BACK, color="k", linestyle="--", label=f"{1e3 * BACK:.0f} mm")
    left.set_xlabel("largest move back along the line (mm)")
    left.set_ylabel("straight lines")
    left.set_yscale("log")
    left.legend(frameon=False)
    right.hist(ratios, bins=np.linspace(0.8, max(2.0, float(ratios.max())) + 0.1, 40), color="tab:blue")
    right.axvline(SLOW, color="k", linestyle="--", label=f"{SLOW} x")
    right.set_xlabel("planned duration / (length / speed)")
    right.legend(frameon=False)
    fig.suptitle(f"{args.library}: {summary['lines']} lines, "
                 f"{100 * summary['turning_back_share']:.1f}% turn back, "
                 f"{100 * summary['slow_share']:.1f}% slow")
    fig.tight_layout()
    fig.savefig(out / "linear_motion_durations.png", dpi=100)
    print(f"wrote {out / 'linear_motion_durations.json'} and linear_motion_durations.png")


if __name__ == "__main__":
    main()
