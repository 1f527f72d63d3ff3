"""``graspling mlda-eval --out DIR``: the multimodal categorisation experiments.

Sect. 5.3-5.5 of the online MLDA paper on the synthetic multimodal object set
(:mod:`graspling.evaluation.multimodal`; 50 objects, 11 categories), or on objects acquired
in simulation by ``graspling acquire`` (``--data DIR/histograms.npz``):

* accuracy against the number of objects given words (5, 20, 35, all) for VB
  batch (scikit-learn's LatentDirichletAllocation on the concatenated
  histograms), Gibbs batch MLDA, Gibbs online MLDA and PFoMLDA (Fig. 11-12);
* accuracy while learning one object at a time, for forgetting factors
  0.0-1.0, PFoMLDA and batch Gibbs (Fig. 14), and the same curves, mean and
  spread over the trials, for batch, the configured online learner and
  PFoMLDA alone (``accuracy_vs_objects_seen.png``);
* precision and recall of recalled words against the threshold coefficient A,
  without and with TF-IDF weighting (Fig. 15);
* the MDS map of theta over the course of online learning (Fig. 13).

Writes ``summary.json`` (run record, per-trial and mean results, the paper's
figures beside ours) and one PNG per experiment. The data are not the paper's:
the numbers are to be read for their trends, not compared digit for digit.
"""

from __future__ import annotations

import argparse
import logging
import time

import numpy as np

from ..multimodal import (MLDAEvalConfig, accuracy_vs_words_trial, fit_config_to,
                          forgetting_trial, likelihood_trace, load_object_set, majority_share,
                          make_multimodal_objects, mds_snapshots, save_figure, word_recall_trial)
from ..parallel import add_parallel_arguments, child_seeds, run_jobs
from ..reporting import prepare_out, pyplot, run_record, write_json
from ._options import add_config_argument, load_config

log = logging.getLogger(__name__)

METHODS = ("vb_batch", "gibbs_batch", "gibbs_online", "pfomlda")
LABELS = {"vb_batch": "VB batch (sklearn LDA)", "gibbs_batch": "Gibbs batch MLDA",
          "gibbs_online": "Gibbs online MLDA", "pfomlda": "PFoMLDA"}
COLOURS = {"vb_batch": "tab:gray", "gibbs_batch": "tab:blue", "gibbs_online": "tab:orange",
           "pfomlda": "tab:green"}

#: The paper's figures (real robot, 50 real objects): Fig. 12 (5 / 20 / 39 objects with words),
#: Sect. 5.3 (online 90.8% with words on 35), Sect. 5.4 (lambda 0: 66.8%, 0.1: 73.0%, PF 83.1%
#: with words on 15), Sect. 5.5 (A = 0.3: recall and precision about 60%, 45 words).
PAPER = {
    "fig12_accuracy": {"words_given": [5, 20, 39],
                       "vb_batch": [0.64, 0.76, 0.84], "gibbs_batch": [0.76, 0.82, 1.00],
                       "gibbs_online": [0.69, 0.85, 0.92]},
    "online_with_35_words": 0.908,
    "batch_with_all_words": 1.00,
    "forgetting_final_accuracy": {"lambda=0.0": 0.668, "lambda=0.1": 0.730, "pfomlda": 0.831},
    "word_recall_A_0.3": {"precision": 0.6, "recall": 0.6, "n_estimated": 45},
    "word_recall_A_0.5": {"n_estimated": 30},
}


def _mean_std(values) -> dict:
    a = np.asarray(values, dtype=float)
    return {"mean": float(a.mean()), "std": float(a.std())}


def _pf_setting(cfg) -> str:
    """The particle filter's setting for a plot's legend: its evidence, and its
    forgetting factors' interval when that is not all of [0, 1]."""
    low, high = (float(v) for v in cfg.pf_forgetting_range)
    interval = "" if (low, high) == (0.0, 1.0) else f", lambda in [{low:g}, {high:g}]"
    return f"evidence {cfg.pf_evidence}{interval}"


def _pf_note(cfg) -> str:
    low, high = (float(v) for v in cfg.pf_forgetting_range)
    prior = f" Its particles' forgetting factors lie in [{low:g}, {high:g}]."
    if cfg.pf_evidence == "all":
        return ("PFoMLDA weights its particles by every object's likelihood under each particle before "
                f"it learns the object (evidence 'all', init '{cfg.pf_init}'; see concepts.pf_mlda)."
                + prior)
    return ("PFoMLDA weights its particles by the taught words' likelihood from perception, before "
            f"learning, on worded objects only (evidence 'words', Eq. 14, init '{cfg.pf_init}')."
            + prior)


def run(args: argparse.Namespace) -> int:
    out = prepare_out(args.out)
    overrides = {}
    if args.trials is not None:
        overrides["trials"] = args.trials
    if args.quick:
        overrides.update(trials=1, batch_iter=100, online_iter=30, transform_iter=20, n_particles=10,
                         forgetting_factors=(0.0, 0.1, 0.5, 1.0), forgetting_every=10,
                         threshold_step=0.05)
    cfg = load_config(args, MLDAEvalConfig)
    cfg = cfg.replace(**overrides) if overrides else cfg
    if args.data:
        data = load_object_set(args.data)
        cfg = fit_config_to(cfg, data)
        source = f"objects from {args.data}"
    else:
        # the synthetic set has as many categories as the learners are given (K)
        data = make_multimodal_objects(cfg.n_objects, seed=args.seed, n_categories=cfg.n_categories)
        source = "synthetic set"
    seeds = child_seeds(args.seed, cfg.trials)
    timings = {}
    progress = not args.no_progress

    def parallel(function, desc):
        return run_jobs(function, [(data, cfg, s) for s in seeds], jobs=args.jobs, scheduler=args.scheduler,
                        progress=progress, desc=desc, unit="trial")

    start = time.perf_counter()
    words = parallel(accuracy_vs_words_trial, "accuracy vs words")
    timings["accuracy_vs_words"] = time.perf_counter() - start
    start = time.perf_counter()
    forgetting = parallel(forgetting_trial, "one object at a time")
    timings["forgetting"] = time.perf_counter() - start
    start = time.perf_counter()
    recall = parallel(word_recall_trial, "word recall")
    timings["word_recall"] = time.perf_counter() - start
    start = time.perf_counter()
    mds = mds_snapshots(data, cfg, seeds[0])
    timings["mds"] = time.perf_counter() - start
    start = time.perf_counter()
    trace = likelihood_trace(data, cfg, seeds[0])
    timings["likelihood_trace"] = time.perf_counter() - start

    acc_summary = {str(n): {m: _mean_std([t[n][m]["accuracy"] for t in words]) for m in METHODS}
                   for n in cfg.word_counts}
    checkpoints = forgetting[0]["checkpoints"]
    curve_names = list(forgetting[0]["curves"])
    curves = {name: np.mean([t["curves"][name] for t in forgetting], axis=0) for name in curve_names}
    curve_spread = {name: np.std([t["curves"][name] for t in forgetting], axis=0) for name in curve_names}
    grid = np.array(recall[0]["A"])
    recall_mean = {kind: {key: np.mean([t[kind][key] for t in recall], axis=0)
                          for key in ("precision", "recall", "n_estimated")}
                   for kind in ("plain", "tfidf")}

    files = [
        _plot_accuracy(out, cfg, acc_summary, source),
        _plot_matrices(out, cfg, data, words[0], source),
        _plot_forgetting(out, checkpoints, curves, cfg, source),
        _plot_objects_seen(out, checkpoints, curves, curve_spread, cfg, majority_share(data.labels), source),
        _plot_recall(out, grid, recall_mean, data.n_categories, source),
        _plot_mds(out, data, mds, source),
        _plot_likelihood(out, trace, source),
    ]

    def at(A):
        i = int(np.argmin(np.abs(grid - A)))
        return {kind: {key: float(recall_mean[kind][key][i]) for key in recall_mean[kind]}
                for kind in recall_mean}

    summary = {
        **run_record("mlda-eval", cfg, seed=args.seed, trials=cfg.trials, timings_s=timings),
        "data": {"synthetic": not args.data, "source": source, "n_objects": data.n_objects,
                 "n_categories": data.n_categories,
                 "category_names": data.category_names, "sizes": data.sizes,
                 "lexicon_size": len(data.lexicon),
                 "majority_share": majority_share(data.labels)},
        "note": (f"Data: {source}, not the paper's 50 real objects: the "
                 "trends compare, the numbers do not. The paper averages 100 trials; "
                 f"this run averages {cfg.trials}. Every learner, VB included, gives each modality the "
                 f"same token weight per object {list(cfg.weights)}. A constant predictor scores the "
                 "majority share (data.majority_share). "
                 + _pf_note(cfg)),
        "accuracy_vs_words": acc_summary,
        "forgetting": {"checkpoints": checkpoints,
                       "mean_accuracy": {k: v.tolist() for k, v in curves.items()},
                       "std_accuracy": {k: v.tolist() for k, v in curve_spread.items()},
                       "online_forgetting_factor": cfg.forgetting_factor,
                       "final_accuracy": {k: float(v[-1]) for k, v in curves.items()},
                       "words_given_to": cfg.forgetting_words},
        "word_recall": {"at_A_0.3": at(0.3), "at_A_0.5": at(0.5),
                        "function_word_share": {k: _mean_std([t["function_word_share"][k] for t in recall])
                                                for k in ("plain", "tfidf")},
                        "examples_at_A_0.5": {k: recall[0][k]["words_at_A_0.5"] for k in ("plain", "tfidf")}},
        "likelihood": {k: trace[k] for k in ("accuracy", "best_init", "accuracy_selected",
                                               "accuracy_mean", "rank_correlation")},
        "mds": [{"n_learned": f["n_learned"], "accuracy": f["accuracy"]} for f in mds["frames"]],
        "paper": PAPER,
        "per_trial": {"accuracy_vs_words": [{str(n): {m: t[n][m]["accuracy"] for m in METHODS}
                                             for n in cfg.word_counts} for t in words]},
        "figures": [f.name for f in files],
    }
    path = write_json(out / "summary.json", summary)
    print(f"wrote {path}")
    for n in cfg.word_counts:
        row = "  ".join(f"{m} {acc_summary[str(n)][m]['mean']:.3f}" for m in METHODS)
        print(f"words on {n:2d} objects: {row}")
    finals = summary["forgetting"]["final_accuracy"]
    print("final accuracy (words on %d): " % cfg.forgetting_words
          + "  ".join(f"{k} {v:.3f}" for k, v in finals.items()))
    print(f"data: {source}; a constant predictor scores {majority_share(data.labels):.3f}")
    print(f"batch restarts: mean accuracy {trace['accuracy_mean']:.3f}, kept by likelihood "
          f"{trace['accuracy_selected']:.3f} (rank correlation likelihood/accuracy "
          f"{trace['rank_correlation']:.2f})")
    a3 = summary["word_recall"]["at_A_0.3"]
    print(f"word recall at A=0.3: plain P {a3['plain']['precision']:.2f} R {a3['plain']['recall']:.2f}; "
          f"TF-IDF P {a3['tfidf']['precision']:.2f} R {a3['tfidf']['recall']:.2f}")
    return 0


# -- figures -----------------------------------------------------------------------
def _plot_accuracy(out, cfg, acc_summary, source):
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    xs = list(cfg.word_counts)
    for m in METHODS:
        mean = [acc_summary[str(n)][m]["mean"] for n in xs]
        std = [acc_summary[str(n)][m]["std"] for n in xs]
        name = LABELS[m] + (f" (lambda {cfg.forgetting_factor:g})" if m == "gibbs_online" else "")
        ax.errorbar(xs, mean, yerr=std, marker="o", capsize=3, color=COLOURS[m], label=f"{name} (ours)")
    paper = PAPER["fig12_accuracy"]
    px = [5, 20, max(xs)]
    for m in ("vb_batch", "gibbs_batch", "gibbs_online"):
        ax.plot(px, paper[m], linestyle=":", marker="s", mfc="none", color=COLOURS[m],
                label=f"{LABELS[m]}{' (lambda 0.1)' if m == 'gibbs_online' else ''} (paper Fig. 12, real objects)")
    ax.plot([35], [PAPER["online_with_35_words"]], marker="*", ms=12, color=COLOURS["gibbs_online"],
            linestyle="none", label="online, paper Sect. 5.3 (90.8%)")
    ax.set_xlabel("objects given words")
    ax.set_ylabel("categorisation accuracy (Eq. 16)")
    ax.set_ylim(0, 1.05)
    ax.set_title(f"Accuracy vs words given ({source}, {cfg.trials} trials)", fontsize=9)
    ax.legend(fontsize=7, loc="lower right")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return save_figure(fig, out / "accuracy_vs_words.png")


def _plot_matrices(out, cfg, data, trial, source):
    from graspling.concepts.clustering_metrics import match_categories

    plt = pyplot()
    cols = list(cfg.word_counts)
    fig, axes = plt.subplots(len(METHODS), len(cols), figsize=(2.2 * len(cols), 2.6 * len(METHODS)),
                             squeeze=False)
    for r, m in enumerate(METHODS):
        for c, n in enumerate(cols):
            labels = np.array(trial[n][m]["labels"])
            mapping = match_categories(data.labels, labels)
            matched = np.array([mapping.get(int(k), -1) for k in labels])
            grid = np.zeros((data.n_objects, data.n_categories))
            ok = matched >= 0
            grid[np.flatnonzero(ok), matched[ok]] = 1.0
            ax = axes[r, c]
            ax.imshow(grid, aspect="auto", cmap="gray_r", interpolation="nearest")
            ax.set_title(f"{m}, {n} words\nAcc {trial[n][m]['accuracy']:.2f}", fontsize=8)
            ax.set_xticks([])
            ax.set_yticks([])
            if c == 0:
                ax.set_ylabel("object")
            if r == len(METHODS) - 1:
                ax.set_xlabel("category")
    fig.suptitle(f"Categorisation of each object, first trial, {source} "
                 "(cf. Fig. 12; ground truth is block diagonal)", fontsize=9)
    fig.tight_layout()
    return save_figure(fig, out / "categorisation_matrices.png", dpi=110)


def _plot_forgetting(out, checkpoints, curves, cfg, source):
    plt = pyplot()
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 4.5), gridspec_kw={"width_ratios": [2, 1]})
    lambdas = [k for k in curves if k.startswith("lambda=")]
    cmap = plt.get_cmap("viridis")
    for i, name in enumerate(lambdas):
        ax.plot(checkpoints, curves[name], color=cmap(i / max(1, len(lambdas) - 1)), lw=1, label=name)
    ax.plot(checkpoints, curves["gibbs_online"], color=COLOURS["gibbs_online"], lw=2.5,
            label=f"online, lambda {cfg.forgetting_factor:g} (configured)")
    ax.plot(checkpoints, curves["pfomlda"], color="tab:red", lw=2.5, label=f"PFoMLDA ({_pf_setting(cfg)})")
    ax.plot(checkpoints, curves["gibbs_batch"], color="black", lw=2, ls="--", label="Gibbs batch")
    ax.set_xlabel("objects learned")
    ax.set_ylabel("accuracy on all objects")
    ax.set_ylim(0, 1.05)
    ax.set_title(f"Accuracy vs objects seen, words on {cfg.forgetting_words} (cf. Fig. 14)\n{source}",
                 fontsize=9)
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    lam_values = [float(k.split("=")[1]) for k in lambdas]
    ax2.plot(lam_values, [curves[k][-1] for k in lambdas], marker="o", label="online (ours)")
    ax2.plot([cfg.forgetting_factor], [curves["gibbs_online"][-1]], "D", color=COLOURS["gibbs_online"],
             label=f"online, lambda {cfg.forgetting_factor:g} (configured)")
    ax2.axhline(curves["pfomlda"][-1], color="tab:red", label=f"PFoMLDA, {_pf_setting(cfg)} (ours)")
    paper = PAPER["forgetting_final_accuracy"]
    ax2.plot([0.0, 0.1], [paper["lambda=0.0"], paper["lambda=0.1"]], "s", mfc="none", color="k",
             label="online, paper (real objects)")
    ax2.axhline(paper["pfomlda"], color="tab:red", ls=":", label="PFoMLDA, paper")
    ax2.set_xlabel("forgetting factor lambda")
    ax2.set_ylabel("final accuracy")
    ax2.set_ylim(0, 1.05)
    ax2.legend(fontsize=7)
    ax2.grid(alpha=0.3)
    fig.tight_layout()
    return save_figure(fig, out / "accuracy_vs_forgetting.png")


def _plot_objects_seen(out, checkpoints, curves, spread, cfg, majority, source):
    """Accuracy on all objects against the number learned: batch, the configured online
    learner and PFoMLDA, mean and +- one standard deviation over the trials."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    xs = np.asarray(checkpoints)
    for name, label, colour in (
            ("gibbs_batch", "Gibbs batch MLDA (refitted on the objects seen)", COLOURS["gibbs_batch"]),
            ("gibbs_online", f"Gibbs online MLDA (lambda {cfg.forgetting_factor:g})", COLOURS["gibbs_online"]),
            ("pfomlda", f"PFoMLDA ({_pf_setting(cfg)})", COLOURS["pfomlda"])):
        mean, std = np.asarray(curves[name]), np.asarray(spread[name])
        ax.plot(xs, mean, marker="o", ms=3, color=colour, label=label)
        ax.fill_between(xs, mean - std, mean + std, color=colour, alpha=0.15, lw=0)
    ax.axhline(majority, color="gray", ls=":", lw=1, label=f"constant predictor ({majority:.2f})")
    ax.set_xlabel("objects seen")
    ax.set_ylabel("accuracy on all objects (Eq. 16)")
    ax.set_ylim(0, 1.05)
    ax.set_title(f"Accuracy vs objects seen, words on {cfg.forgetting_words}, {cfg.trials} trials "
                 f"(mean +- std)\n{source}", fontsize=9)
    ax.legend(fontsize=7, loc="lower right")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return save_figure(fig, out / "accuracy_vs_objects_seen.png")


def _plot_recall(out, grid, recall_mean, n_test, source):
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for kind, ls in (("plain", "-"), ("tfidf", "--")):
        ax.plot(grid, recall_mean[kind]["precision"], ls, color="tab:blue", label=f"precision ({kind})")
        ax.plot(grid, recall_mean[kind]["recall"], ls, color="tab:orange", label=f"recall ({kind})")
    ax.set_xlabel("threshold coefficient A (Eq. 17)")
    ax.set_ylabel("precision / recall (Eq. 18-19)")
    ax.set_ylim(0, 1.05)
    ax.axvline(0.3, color="gray", lw=0.8, ls=":")
    ax.axvline(0.5, color="gray", lw=0.8, ls=":")
    ax.plot([0.3, 0.3], [0.6, 0.6], "k*", ms=10, label="paper at A=0.3 (~60%/60%)")
    ax2 = ax.twinx()
    ax2.plot(grid, recall_mean["plain"]["n_estimated"], color="tab:green", lw=1, label="words estimated (plain)")
    ax2.plot(grid, recall_mean["tfidf"]["n_estimated"], color="tab:green", lw=1, ls="--",
             label="words estimated (TF-IDF)")
    ax2.set_ylabel(f"number of estimated words ({n_test} test objects, one per category)")
    lines = ax.get_legend_handles_labels()
    lines2 = ax2.get_legend_handles_labels()
    ax.legend(lines[0] + lines2[0], lines[1] + lines2[1], fontsize=7, loc="center right")
    ax.set_title(f"Words recalled for unseen objects from perception (cf. Fig. 15)\n{source}", fontsize=9)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return save_figure(fig, out / "word_recall.png")


def _plot_mds(out, data, mds, source):
    plt = pyplot()
    frames = mds["frames"]
    fig, axes = plt.subplots(1, len(frames), figsize=(3.3 * len(frames), 3.6), squeeze=False)
    cmap = plt.get_cmap("tab20")
    for ax, frame in zip(axes[0], frames):
        xy = frame["xy"]
        for c in range(data.n_categories):
            sel = data.labels == c
            ax.scatter(xy[sel, 0], xy[sel, 1], s=18, color=cmap(c / data.n_categories),
                       label=data.category_names[c])
        ax.set_title(f"after {frame['n_learned']} objects (Acc {frame['accuracy']:.2f})", fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
    axes[0][-1].legend(fontsize=6, loc="center left", bbox_to_anchor=(1.0, 0.5))
    fig.suptitle(f"MDS of theta over online learning (cf. Fig. 13), {source}", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, out / "mds_theta.png")


def _plot_likelihood(out, trace, source):
    plt = pyplot()
    curves = np.asarray(trace["log_likelihoods"])
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for r, curve in enumerate(curves):
        kept = r == trace["best_init"]
        ax.plot(np.arange(1, curve.size + 1), curve, lw=2.2 if kept else 1, color="tab:red" if kept else None,
                label=f"restart {r}: Acc {trace['accuracy'][r]:.2f}" + (" (kept)" if kept else ""))
    ax.set_xlabel("Gibbs sweep")
    ax.set_ylabel("joint log-likelihood log P(w, z)")
    ax.set_title(f"Batch MLDA restarts, all words given ({source})\nkept by likelihood "
                 f"{trace['accuracy_selected']:.2f}, mean of restarts {trace['accuracy_mean']:.2f}",
                 fontsize=9)
    lo = np.percentile(curves[:, curves.shape[1] // 10:], 1)
    ax.set_ylim(lo, curves.max() + 0.05 * (curves.max() - lo))
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return save_figure(fig, out / "likelihood_per_sweep.png")


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "mlda-eval", help="multimodal categorisation experiments (MLDA batch, online, PFoMLDA)",
        description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--seed", type=int, default=0, help="seed of the object set and the trials")
    parser.add_argument("--trials", type=int, default=None, help="trials per setting (default 5)")
    add_parallel_arguments(parser, "trials")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_config_argument(parser, "mlda_eval")
    parser.add_argument("--quick", action="store_true", help="one small trial (for smoke tests)")
    parser.add_argument("--data", default=None,
                        help="histograms.npz written by graspling acquire (default: the synthetic set)")
    parser.set_defaults(handler=run)
