"""What changed between two grasp-trial runs of the same objects and seeds.

    python scripts/compare_trials.py BEFORE_DIR AFTER_DIR [--planner heuristic] [--out OUT]

Reads ``trials.json`` of two ``graspling grasp-trials`` runs (one setting against
another, the same ``--selection``, ``--orientations`` and ``--seed``) and prints, for
``--planner``, the first-attempt and within-3 successes of each run, the objects whose
counts differ, and every trial whose first attempt took another grasp (strategy,
width, preshaped or not) with both outcomes: a change of setting is judged on the
trials it changed. With ``--out``, writes ``compare_trials.json`` and
``compare_trials.png`` (first-attempt successes per object, side by side).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def load(folder: str, planner: str) -> dict:
    """``{(object, orientation): trial}`` of ``planner`` in ``folder/trials.json``."""
    path = Path(folder) / "trials.json"
    if not path.is_file():
        raise SystemExit(f"{path} does not exist: not a grasp-trials output folder")
    trials = json.loads(path.read_text())
    out = {(t["object"], int(t["orientation"])): t for t in trials if t["planner"] == planner}
    if not out:
        raise SystemExit(f"{path} has no trials of the planner {planner!r}")
    return out


def first_grasp(trial: dict) -> tuple | None:
    """The first attempt's grasp as ``(strategy, width in mm, preshaped)``, or None."""
    attempts = trial.get("attempts") or []
    grasp = attempts[0].get("grasp") if attempts else None
    if not grasp:
        return None
    return (attempts[0].get("strategy"), round(1000.0 * float(attempts[0].get("width") or 0.0)),
            float(grasp.get("preshape") or 0.0) > 0.0)


def compare(before: dict, after: dict) -> dict:
    """Per-object counts and the trials whose first grasp changed."""
    if set(before) != set(after):
        missing = sorted(set(before) ^ set(after))[:5]
        raise SystemExit(f"the runs hold different trials (e.g. {missing}): compare runs of the "
                         "same objects, orientations and seed")
    objects: dict[str, dict] = {}
    changed = []
    for key in sorted(before):
        b, a = before[key], after[key]
        counts = objects.setdefault(key[0], {"before_first": 0, "after_first": 0,
                                             "before_within": 0, "after_within": 0})
        counts["before_first"] += bool(b["first_success"])
        counts["after_first"] += bool(a["first_success"])
        counts["before_within"] += bool(b["success"])
        counts["after_within"] += bool(a["success"])
        grasps = first_grasp(b), first_grasp(a)
        if grasps[0] != grasps[1]:
            changed.append({"object": key[0], "orientation": key[1],
                            "before": grasps[0], "after": grasps[1],
                            "before_first": bool(b["first_success"]),
                            "after_first": bool(a["first_success"])})
    totals = {name: sum(c[name] for c in objects.values())
              for name in ("before_first", "after_first", "before_within", "after_within")}
    return {"trials": len(before), "totals": totals, "objects": objects, "changed": changed}


def plot(path: Path, result: dict, labels) -> None:
    import numpy as np

    from graspling.evaluation.reporting import pyplot, save_figure

    plt = pyplot()

    names = list(result["objects"])
    x = np.arange(len(names))
    fig, ax = plt.subplots(figsize=(max(6.0, 0.45 * len(names) + 2.0), 4.0))
    for offset, key, label in ((-0.2, "before_first", labels[0]), (0.2, "after_first", labels[1])):
        ax.bar(x + offset, [result["objects"][n][key] for n in names], width=0.4, label=label)
    ax.set_xticks(x, names, rotation=60, ha="right", fontsize=8)
    ax.set(ylabel="first attempts held", title="First attempts per object")
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)


def main() -> None:
    parser = argparse.ArgumentParser(
        description="What changed between two grasp-trial runs of the same objects and seeds.")
    parser.add_argument("before", help="a graspling grasp-trials output folder")
    parser.add_argument("after", help="another, of the same objects, orientations and seed")
    parser.add_argument("--planner", default="heuristic")
    parser.add_argument("--out", default=None, help="folder for compare_trials.json and .png")
    args = parser.parse_args()
    result = compare(load(args.before, args.planner), load(args.after, args.planner))
    t = result["totals"]
    print(f"{args.planner}, {result['trials']} trials: first attempts {t['before_first']} -> "
          f"{t['after_first']}, within all attempts {t['before_within']} -> {t['after_within']}")
    for name, c in result["objects"].items():
        if (c["before_first"], c["before_within"]) != (c["after_first"], c["after_within"]):
            print(f"  {name}: first {c['before_first']} -> {c['after_first']}, "
                  f"within {c['before_within']} -> {c['after_within']}")
    print(f"{len(result['changed'])} trials took another first grasp "
          f"(strategy, width mm, preshaped; held at the first attempt):")
    for c in result["changed"]:
        print(f"  {c['object']} #{c['orientation']}: {c['before']} {c['before_first']} -> "
              f"{c['after']} {c['after_first']}")
    if args.out:
        from graspling.evaluation.reporting import prepare_out, run_record, write_json

        out = prepare_out(args.out)
        write_json(out / "compare_trials.json",
                   {**run_record("scripts/compare_trials.py", vars(args)), **result})
        plot(out / "compare_trials.png", result, (Path(args.before).name, Path(args.after).name))
        print(f"wrote {out / 'compare_trials.json'} and {out / 'compare_trials.png'}")


if __name__ == "__main__":
    main()
