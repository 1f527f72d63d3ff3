"""Planning time of the grasp planners per object, and the time of whole trials.

For synthetic objects of realistic size and point count (a can, a bottle, a
mug-sized box, a lying box, a plate, a long box that needs the fallback, a lying
marker that only fingertip grasps can take) this
times, median of repeats (wall and CPU): the paper's ``plan_grasps`` against two
baselines in the same process (the same planner with the per-slice statistics of
the plain per-slice loop, ``slice_statistics_reference``, and the centroid-top
baseline grasp); the planner with all the hand checks and the quality ranking
(``GraspConfig.for_jaco()``, target under 20 ms); and the antipodal sampler.

``--trials N`` also runs N whole grasp trials (look, plan, reach checks, execute,
up to three attempts) of the checked planner and N of the baseline on built-in
objects, one process, as the protocol runs them (each trial in a world of its
own, the planners taking turns), and reports wall seconds per trial, CPU
seconds per pair of trials with the worlds' set-up (and the share of pybullet's
physics steps in them), and the extrapolation to the
protocol's 126 + 126 trials on two cores (the machine may be shared: the CPU
figure is the one to compare). The same trials run again with every motion driven
through the physics (the approach, the retreat, the withdrawal after a failure,
the park and the fingers' opening after a release too, which the trials set along
their paths where the hand touches nothing): the ratio of the two CPU figures is
the gain of that, and the successes of both are printed side by side.

Prints a table and writes ``grasping.json`` and ``grasping.png`` to ``--out``.

    .venv/bin/python benchmarks/grasping.py --out out/bench [--trials 6]
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import statistics
import sys
import time
from pathlib import Path
from unittest import mock

import graspling.grasping.strategies as strategies
import numpy as np
from graspling.evaluation.reporting import run_record, write_json
from graspling.grasping import GraspConfig, centroid_top_grasp, plan_antipodal, plan_grasps
from graspling.perception.synthetic import (box_surface, cylinder_surface,
                                           lying_cylinder_surface, plate_surface)
from graspling.perception.types import TablePlane

logger = logging.getLogger("benchmarks.grasping")


def objects(n_points: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    return {
        "can": cylinder_surface(0.033, 0.12, n=n_points, rng=rng),
        "bottle": cylinder_surface(0.035, 0.25, n=n_points, rng=rng, xy=(0.6, 0.1)),
        "cereal_box": box_surface((0.19, 0.07, 0.28), n=n_points, rng=rng, yaw=0.4),
        "lying_box": box_surface((0.10, 0.05, 0.07), n=n_points, rng=rng, yaw=-0.3),
        "plate": plate_surface(0.12, 0.025, n=n_points, rng=rng, xy=(0.45, -0.1)),
        "long_box_fallback": box_surface((0.20, 0.04, 0.08), n=n_points, rng=rng),
        # every top grasp's fingers reach the table: the fingertip grasps are checked too
        "lying_marker": lying_cylinder_surface(0.0075, 0.14, n=n_points, rng=rng, xy=(0.45, 0.0)),
    }


def median_time(fn, repeats: int, cpu: bool = False):
    fn()  # warm caches
    samples, cpus = [], []
    for _ in range(repeats):
        start, start_cpu = time.perf_counter(), time.process_time()
        fn()
        samples.append(time.perf_counter() - start)
        cpus.append(time.process_time() - start_cpu)
    if cpu:
        return statistics.median(samples), statistics.median(cpus)
    return statistics.median(samples)


def _trials(n: int, seed: int, configs: dict) -> dict:
    """``n`` trials of the checked planner and ``n`` of the baseline under each of
    ``configs`` (name -> GraspTrialsConfig), object by object, the configurations
    taking turns on each object (so that a machine whose speed drifts slows them
    alike): per configuration the results per planner, the CPU seconds, and the
    CPU seconds and count of pybullet's physics steps among them."""
    import pybullet

    from graspling.evaluation.grasp_trials import run_object_trials
    from graspling.sim.objects import builtin_library

    physics = {"cpu": 0.0, "steps": 0}
    step = pybullet.stepSimulation

    def timed_step(*args, **kwargs):
        start = time.process_time()
        try:
            return step(*args, **kwargs)
        finally:
            physics["cpu"] += time.process_time() - start
            physics["steps"] += 1

    library = builtin_library()
    names = ["can_1", "box_1", "mug_1", "bottle_1", "bowl_1", "ball_1", "cup_1", "marker_1"]
    planners = ("heuristic", "centroid_top")
    out = {name: {"per": {planner: [] for planner in planners}, "cpu": 0.0, "trials": 0,
                  "physics_cpu": 0.0, "physics_steps": 0}
           for name in configs}
    orientations = next(iter(configs.values())).orientations
    for k in range(-(-n // orientations)):
        spec = library[names[k % len(names)]]
        for name, config in configs.items():
            physics.update(cpu=0.0, steps=0)
            start_cpu = time.process_time()
            with mock.patch.object(pybullet, "stepSimulation", timed_step):
                results = run_object_trials(spec, config, seed + k, planners)
            out[name]["cpu"] += time.process_time() - start_cpu
            out[name]["physics_cpu"] += physics["cpu"]
            out[name]["physics_steps"] += physics["steps"]
            out[name]["trials"] += config.orientations
            for result in results:
                out[name]["per"][result.planner].append(result)
    return out


def whole_trials(n: int, seed: int) -> dict:
    """Wall and CPU seconds of ``n`` trials of the checked planner and of the baseline,
    run as the protocol runs them: each trial in a world of its own (its set-up
    counted), the two planners taking turns; and the same trials with every motion
    driven through the physics (``RobotConfig.kinematic_free_motion`` off: the
    approach, the retreat, the withdrawal, the park and the opening too), the naive
    version the ratio is taken against."""
    from graspling.evaluation.grasp_trials import GraspTrialsConfig
    from graspling.sim.robot import RobotConfig

    config = GraspTrialsConfig(orientations=min(6, n))
    configs = {"fast": config,
               "driven": dataclasses.replace(config, robot=RobotConfig(kinematic_free_motion=False))}
    # warm up (compiled kernels loaded, the IK seed bank built) so that neither timed
    # run pays for it
    _trials(1, seed + 1000, {name: dataclasses.replace(c, orientations=1)
                             for name, c in configs.items()})
    runs = _trials(n, seed, configs)
    fast, driven = runs["fast"], runs["driven"]
    out = {planner: {"trials": len(rs), "successes": sum(r.success for r in rs),
                     "first_successes": sum(r.first_success for r in rs),
                     "wall_s_per_trial": sum(r.wall_s for r in rs) / len(rs)}
           for planner, rs in fast["per"].items()}
    out["all_driven"] = {planner: {"successes": sum(r.success for r in rs),
                                   "first_successes": sum(r.first_success for r in rs)}
                         for planner, rs in driven["per"].items()}
    # one trial of each planner, world set-up included (the CPU of this process: the
    # physics and planning run in it)
    per_pair = fast["cpu"] / fast["trials"]
    out["cpu_s_per_trial_pair"] = per_pair
    out["all_driven_cpu_s_per_trial_pair"] = driven["cpu"] / driven["trials"]
    out["speedup_vs_all_driven"] = out["all_driven_cpu_s_per_trial_pair"] / per_pair
    # where the time goes: pybullet's physics steps against everything else (look,
    # plan, IK, set motions, set-up)
    out["physics_cpu_s_per_trial_pair"] = fast["physics_cpu"] / fast["trials"]
    out["physics_steps_per_trial_pair"] = fast["physics_steps"] / fast["trials"]
    out["physics_share"] = fast["physics_cpu"] / fast["cpu"]
    out["protocol_126_plus_baseline_cpu_s"] = 126 * per_pair
    out["protocol_126_plus_baseline_on_2_cores_s"] = 126 * per_pair / 2.0
    out["target_s"] = 180.0
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/bench")
    parser.add_argument("--repeats", type=int, default=50)
    parser.add_argument("--points", type=int, nargs="+", default=[1000, 5000, 20000])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--trials", type=int, default=0,
                        help="also time this many whole trials per planner (0: none)")
    args = parser.parse_args(argv)
    table = TablePlane([0.0, 0.0, 1.0], 0.0)
    config = GraspConfig()
    checked = GraspConfig.for_jaco()
    rows = []
    print(f"{'object':<20}{'points':>8}{'strategy':>17}{'plan ms':>10}"
          f"{'naive ms':>10}{'speed-up':>10}{'centroid ms':>13}{'checked ms':>12}{'cpu':>8}"
          f"{'antipodal cpu':>14}")
    for n_points in args.points:
        rng = np.random.default_rng(args.seed)
        for name, points in objects(n_points, rng).items():
            plan = plan_grasps(points, table, config=config)
            fast = median_time(lambda: plan_grasps(points, table, config=config), args.repeats)
            with mock.patch.object(strategies, "slice_statistics",
                                   strategies.slice_statistics_reference):
                naive_plan = plan_grasps(points, table, config=config)
                naive = median_time(lambda: plan_grasps(points, table, config=config),
                                    args.repeats)
            assert np.allclose(naive_plan.best.position, plan.best.position)
            baseline = median_time(lambda: centroid_top_grasp(points, table, config=config),
                                   args.repeats)
            checked_plan = plan_grasps(points, table, config=checked)
            checked_wall, checked_cpu = median_time(
                lambda: plan_grasps(points, table, config=checked), max(3, args.repeats // 5), cpu=True)
            antipodal, antipodal_cpu = median_time(lambda: plan_antipodal(points, table),
                                                   max(3, args.repeats // 10), cpu=True)
            row = {"object": name, "points": n_points,
                   "chosen_strategy": plan.chosen_strategy.value,
                   "strategy": plan.best.strategy.value, "candidates": len(plan.grasps),
                   "plan_ms": fast * 1e3, "naive_loop_ms": naive * 1e3,
                   "speedup_vs_naive": naive / fast, "centroid_baseline_ms": baseline * 1e3,
                   "checked_plan_ms": checked_wall * 1e3, "checked_plan_cpu_ms": checked_cpu * 1e3,
                   "checked_strategy": checked_plan.best.strategy.value if checked_plan else None,
                   "checked_reason": checked_plan.reason,
                   "antipodal_ms": antipodal * 1e3, "antipodal_cpu_ms": antipodal_cpu * 1e3}
            rows.append(row)
            print(f"{name:<20}{n_points:>8}{row['strategy']:>17}{row['plan_ms']:>10.3f}"
                  f"{row['naive_loop_ms']:>10.3f}{row['speedup_vs_naive']:>10.2f}"
                  f"{row['centroid_baseline_ms']:>13.3f}{row['checked_plan_ms']:>12.2f}"
                  f"{row['checked_plan_cpu_ms']:>8.2f}{row['antipodal_cpu_ms']:>14.2f}")
    worst = max(r["plan_ms"] for r in rows)
    typical = [r["plan_ms"] for r in rows if r["points"] <= 5000]
    worst_checked = max(r["checked_plan_ms"] for r in rows)
    worst_checked_cpu = max(r["checked_plan_cpu_ms"] for r in rows)
    summary = {"max_plan_ms": worst,
               "max_plan_ms_up_to_5000_points": max(typical) if typical else None,
               "target_ms": 5.0, "meets_target": worst < 5.0,
               "max_checked_plan_ms": worst_checked, "max_checked_plan_cpu_ms": worst_checked_cpu,
               "checked_target_ms": 20.0, "checked_meets_target": worst_checked_cpu < 20.0,
               "max_antipodal_ms": max(r["antipodal_ms"] for r in rows),
               "max_antipodal_cpu_ms": max(r["antipodal_cpu_ms"] for r in rows)}
    print(f"worst planning time {worst:.3f} ms (target < 5 ms): "
          f"{'met' if summary['meets_target'] else 'NOT met'}; with all checks "
          f"{worst_checked:.1f} ms wall, {worst_checked_cpu:.1f} ms CPU (target < 20 ms): "
          f"{'met' if summary['checked_meets_target'] else 'NOT met'}")
    if args.trials:
        summary["whole_trials"] = whole_trials(args.trials, args.seed)
        w = summary["whole_trials"]
        steps = max(w["physics_steps_per_trial_pair"], 1)
        step_ms = 1e3 * w["physics_cpu_s_per_trial_pair"] / steps
        print(f"whole trials: heuristic {w['heuristic']['wall_s_per_trial']:.2f} s, baseline "
              f"{w['centroid_top']['wall_s_per_trial']:.2f} s wall per trial; a pair "
              f"{w['cpu_s_per_trial_pair']:.2f} CPU s with the world's set-up, "
              f"{w['all_driven_cpu_s_per_trial_pair']:.2f} with every motion driven "
              f"({w['speedup_vs_all_driven']:.2f}x); 126 + 126 trials "
              f"on 2 cores: {w['protocol_126_plus_baseline_on_2_cores_s']:.0f} s "
              f"(target < 180 s); physics steps {100 * w['physics_share']:.0f}% of the CPU "
              f"({w['physics_steps_per_trial_pair']:.0f} steps per pair, {step_ms:.2f} ms each)")
    out = Path(args.out)
    write_json(out / "grasping.json", {
        **run_record("benchmarks/grasping.py", config.to_dict(), seed=args.seed,
                     repeats=args.repeats, trials=args.trials),
        "summary": summary, "rows": rows})
    _plot(out / "grasping.png", rows, summary.get("whole_trials"))
    print(f"wrote {out / 'grasping.json'}")
    return 0


def _plot(path: Path, rows: list[dict], trials: dict | None = None) -> None:
    """Planning times per object; with ``trials`` (the whole-trial figures) a second
    panel: the protocol's 126 + 126 trials on two cores, extrapolated from the CPU
    per pair of trials, as run and with every motion driven, against 180 s."""
    from graspling.evaluation.reporting import pyplot

    plt = pyplot()
    if trials:
        fig, (ax, side) = plt.subplots(1, 2, figsize=(11, 4),
                                       gridspec_kw={"width_ratios": [4, 1]})
    else:
        fig, ax = plt.subplots(figsize=(9, 4))
    labels = [f"{r['object']}\n{r['points']}" for r in rows]
    x = np.arange(len(rows))
    for k, (key, name) in enumerate((("plan_ms", "paper planner"),
                                     ("checked_plan_cpu_ms", "with all checks (CPU)"),
                                     ("antipodal_cpu_ms", "antipodal sampler (CPU)"))):
        ax.bar(x + (k - 1) * 0.27, [r[key] for r in rows], 0.27, label=name)
    ax.axhline(20.0, color="k", lw=0.8, ls="--", label="20 ms target")
    ax.set_yscale("log")
    ax.set_xticks(x)
    ax.set_xticklabels(labels, rotation=70, fontsize=6)
    ax.set_ylabel("ms per object")
    ax.legend(fontsize=7)
    if trials:
        seconds = [63 * trials["cpu_s_per_trial_pair"],
                   63 * trials["all_driven_cpu_s_per_trial_pair"]]
        side.bar([0, 1], seconds, color=["tab:blue", "tab:gray"])
        # the physics steps' part of the run as it is
        side.bar([0], [63 * trials["physics_cpu_s_per_trial_pair"]], 0.5, color="tab:orange",
                 label=f"physics steps ({100 * trials['physics_share']:.0f}%)")
        side.axhline(trials["target_s"], color="k", lw=0.8, ls="--",
                     label=f"{trials['target_s']:.0f} s target")
        side.set_xticks([0, 1])
        side.set_xticklabels(["as run", "every motion\ndriven"], fontsize=7)
        side.set_ylabel("126 + 126 trials on 2 cores (s)")
        side.set_title(f"whole trials ({trials['speedup_vs_all_driven']:.2f}x)", fontsize=8)
        # below the axes: the bars fill the panel's height
        side.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.22))
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
