"""Simulation steps per second with the JACO-style arm and five objects.

In one tabletop world (``sim.world.TabletopWorld``) with five built-in objects
settled on the table, this times (median of repeats, each ``--steps`` physics
steps at 240 Hz):

- ``objects_only``: the world with the five objects, no arm (the baseline);
- ``arm_holding``: the same world with the arm holding a pose (motors on);
- ``arm_moving``: the arm tracking a ruckig trajectory, one position target per
  step (planning excluded), as in every motion of a grasp;
- ``arm_moving_monitored``: the same with the approach's contact monitor run
  after every step.

It also times one IK solve and one ruckig plan, a 15 cm straight line of the gripper
(waypoints by Newton steps against the general IK at each, in the same run), and one
whole ``execute_grasp``
(a box picked from above and put down), in real seconds against simulated
seconds. Prints the figures and writes ``sim_arm.json`` to ``--out``.

    .venv/bin/python benchmarks/sim_arm.py --out out/bench
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import statistics
import sys
import time
from pathlib import Path
from unittest import mock

import numpy as np
import pybullet as pb
from graspling.errors import IKFailure, MotionError
from graspling.evaluation.reporting import pyplot, run_record, write_json
from graspling.grasping.types import Grasp, GraspStrategy
from graspling.sim.arm import TOP_DOWN, ArmConfig, JacoArm
from graspling.sim.motion import plan_joint_motion
from graspling.sim.objects import builtin_library
from graspling.sim.robot import SimulatedRobot
from graspling.sim.world import TabletopWorld, WorldConfig

logger = logging.getLogger("benchmarks.sim_arm")

OBJECTS = (("box_2", (0.45, 0.00)), ("can_1", (0.35, 0.22)), ("mug_1", (0.60, -0.20)),
           ("bottle_1", (0.62, 0.18)), ("ball_1", (0.32, -0.25)))


def median_rate(fn, steps: int, repeats: int) -> dict:
    """Steps per second of ``fn(steps)`` (median over repeats, after one warm-up), by
    the wall clock and by this process's CPU time (steady on a loaded machine)."""
    fn(min(steps, 50))
    wall, cpu = [], []
    for _ in range(repeats):
        start, start_cpu = time.perf_counter(), time.process_time()
        fn(steps)
        wall.append(steps / (time.perf_counter() - start))
        cpu.append(steps / max(time.process_time() - start_cpu, 1e-9))
    return {"steps_per_second": statistics.median(wall), "steps_per_cpu_second": statistics.median(cpu),
            "samples": wall}


def build_world(cache: Path, with_arm: bool):
    world = TabletopWorld(WorldConfig())
    library = builtin_library(cache_dir=cache)
    placed = [world.add_object(library[name], xy=xy, yaw=0.3 * i) for i, (name, xy) in enumerate(OBJECTS)]
    arm = JacoArm(world.client, config=ArmConfig()) if with_arm else None
    return world, arm, placed


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/bench")
    parser.add_argument("--steps", type=int, default=1200)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--cache", default="out/cache/builtin_objects")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    cache = Path(args.cache)
    results: dict[str, dict] = {}

    world, _, _ = build_world(cache, with_arm=False)
    results["objects_only"] = median_rate(world.step, args.steps, args.repeats)
    world.close()

    world, arm, placed = build_world(cache, with_arm=True)
    arm.reset(arm.config.rest_pose)
    results["arm_holding"] = median_rate(world.step, args.steps, args.repeats)

    # a long back-and-forth motion, sampled at 240 Hz, replayed step by step
    q_a = arm.inverse_kinematics([0.35, -0.25, 0.25], TOP_DOWN, seed=arm.config.rest_pose)
    q_b = arm.inverse_kinematics([0.55, 0.25, 0.20], TOP_DOWN, seed=q_a)
    trajectory = plan_joint_motion(q_a, q_b, arm.limits)
    _, q_ref, qd_ref, _ = trajectory.sample(arm.time_step)
    robot = SimulatedRobot(world, arm)
    # the monitor follows the centre of mass, as the robot tracks it
    monitor = robot._approach_monitor(placed[0].body_id, robot._position(placed[0].body_id))

    def moving(n: int, check=None) -> None:
        arm.reset(q_a)
        for k in range(n):
            i = k % len(q_ref)
            arm._command(q_ref[i], qd_ref[i])
            world.step(1)
            if check is not None:
                check()

    results["arm_moving"] = {**median_rate(moving, args.steps, args.repeats),
                             "trajectory_seconds": trajectory.duration}
    results["arm_moving_monitored"] = median_rate(lambda n: moving(n, monitor), args.steps, args.repeats)

    # planning costs
    rng = np.random.default_rng(args.seed)
    targets = [np.array([rng.uniform(0.3, 0.6), rng.uniform(-0.3, 0.3), rng.uniform(0.05, 0.3)])
               for _ in range(20)]
    ik_times, plan_times = [], []
    for target in targets:
        start = time.perf_counter()
        q = arm.inverse_kinematics(target, TOP_DOWN, seed=arm.config.rest_pose)
        ik_times.append(time.perf_counter() - start)
        start = time.perf_counter()
        plan_joint_motion(arm.config.rest_pose, q, arm.limits)
        plan_times.append(time.perf_counter() - start)
    results["ik_ms"] = {"median": statistics.median(ik_times) * 1e3, "max": max(ik_times) * 1e3}
    # the straight lines of a grasp (15 cm up from each target): waypoints by Newton
    # steps from the last one, against the general IK at every waypoint (the naive
    # version), both in this run
    lines = []
    for target in targets:
        try:
            q = arm.inverse_kinematics(target, TOP_DOWN, seed=arm.config.rest_pose)
            arm.plan_linear(target + [0.0, 0.0, 0.15], TOP_DOWN, 0.08, start=q)
        except (IKFailure, MotionError):
            continue            # out of reach at the top: not a line of a grasp
        lines.append((q, target))
    line_ms = {}
    # the naive version: no Newton steps, so every waypoint goes to the general IK
    general_ik = mock.patch.object(JacoArm, "_newton", lambda self, *a, **k: None)
    for name, patch in (("newton", contextlib.nullcontext()), ("general_ik", general_ik)):
        with patch:
            times = []
            for _ in range(3):
                start = time.process_time()
                for q, target in lines:
                    arm.plan_linear(target + [0.0, 0.0, 0.15], TOP_DOWN, 0.08, start=q)
                times.append((time.process_time() - start) / len(lines) * 1e3)
        line_ms[name] = statistics.median(times)
    results["straight_line_ms"] = {**line_ms, "lines": len(lines),
                                   "speedup": line_ms["general_ik"] / line_ms["newton"]}
    results["ruckig_plan_ms"] = {"median": statistics.median(plan_times) * 1e3,
                                 "max": max(plan_times) * 1e3}

    # one whole grasp: a box from above, put down 20 cm to the side
    box = placed[0]
    lo, hi = (np.array(v) for v in pb.getAABB(box.body_id, -1, physicsClientId=world.client))
    centre = (lo + hi) / 2
    size = hi - lo
    turn = pb.getQuaternionFromEuler([0, 0, np.pi / 2 if size[0] < size[1] else 0.0])
    orientation = np.array(pb.multiplyTransforms([0, 0, 0], turn, [0, 0, 0], TOP_DOWN)[1])
    position = np.array([centre[0], centre[1], hi[2] - min(0.03, size[2] / 2)])
    grasp = Grasp(GraspStrategy.TOP, position, orientation, float(min(size[:2])),
                  position + [0, 0, 0.15], orientation)
    robot.reset()
    result = robot.execute_grasp(grasp, place_position=position + [0.0, -0.2, 0.0])
    simulated = sum(result.timings.values())
    results["execute_grasp"] = {"success": result.success, "failure": result.failure,
                                "wall_seconds": result.wall_time, "simulated_seconds": simulated,
                                "real_time_factor": simulated / result.wall_time,
                                "timings": result.timings}
    world.close()
    out = Path(args.out)
    if result.closing is not None:
        # the hand's haptic record of this grasp: torque and contact force per finger
        plt = pyplot()
        fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
        for finger in result.closing.fingers:
            axes[0].plot(finger.times, finger.proximal_torque, label=f"finger {finger.finger} ({finger.stopped_by})")
            axes[1].plot(finger.times, finger.contact_force, label=f"finger {finger.finger}")
        axes[0].axhline(robot.hand.config.torque_threshold, color="k", lw=0.8, ls="--", label="stop threshold")
        axes[0].set(xlabel="time since the close began (s)", ylabel="proximal joint torque (N m)")
        axes[1].set(xlabel="time since the close began (s)", ylabel="contact normal force (N)")
        for ax in axes:
            ax.legend(fontsize=8)
        fig.suptitle(f"closing on {OBJECTS[0][0]}")
        fig.tight_layout()
        out.mkdir(parents=True, exist_ok=True)
        fig.savefig(out / "sim_arm_closing.png", dpi=90)
        plt.close(fig)

    base = results["objects_only"]["steps_per_cpu_second"]
    print(f"{'scene':<24}{'steps/s':>10}{'steps/cpu-s':>13}{'x real time':>13}{'vs no arm':>11}")
    for key in ("objects_only", "arm_holding", "arm_moving", "arm_moving_monitored"):
        r = results[key]
        r["ratio_to_objects_only"] = r["steps_per_cpu_second"] / base
        r["real_time_factor"] = r["steps_per_cpu_second"] / 240.0
        print(f"{key:<24}{r['steps_per_second']:>10.0f}{r['steps_per_cpu_second']:>13.0f}"
              f"{r['real_time_factor']:>13.1f}{r['ratio_to_objects_only']:>11.2f}")
    print(f"IK {results['ik_ms']['median']:.2f} ms median, ruckig plan "
          f"{results['ruckig_plan_ms']['median']:.3f} ms median")
    line = results["straight_line_ms"]
    print(f"15 cm straight line: {line['newton']:.1f} CPU ms with Newton waypoints, "
          f"{line['general_ik']:.1f} with the general IK at each ({line['speedup']:.1f}x)")
    g = results["execute_grasp"]
    print(f"execute_grasp: success={g['success']} {g['simulated_seconds']:.1f} s simulated in "
          f"{g['wall_seconds']:.2f} s ({g['real_time_factor']:.1f}x real time)")
    write_json(out / "sim_arm.json", {
        **run_record("benchmarks/sim_arm.py", {"arm": ArmConfig().to_dict(),
                                               "objects": [n for n, _ in OBJECTS]},
                     seed=args.seed, steps=args.steps, repeats=args.repeats),
        "results": results})
    print(f"wrote {out / 'sim_arm.json'}")
    return 0


if __name__ == "__main__":
    logging.basicConfig(level=logging.WARNING)
    sys.exit(main())
