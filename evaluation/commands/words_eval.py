"""``graspling words-eval --out DIR``: words found in speech with recognition errors.

Runs the experiments of :mod:`graspling.evaluation.words_eval` (word
segmentation per phoneme error rate; word selection per (N, L) with the
categorisation accuracy it gives) and writes ``summary.json`` (run record with
the split, results, the paper's figures beside ours) and three PNGs. The
settings were chosen on the development seed 0; the default ``--seed 1`` is
the test split.
"""

from __future__ import annotations

import argparse
import logging
import time

import numpy as np

from ._options import add_config_argument, load_config
from ..multimodal import save_figure
from ..reporting import prepare_out, pyplot, run_record, write_json
from ..words_eval import (DEV_SEED, TEST_SEED, WordsEvalConfig, segmentation_experiment,
                          selection_experiment)

log = logging.getLogger(__name__)

#: The word paper's Table I (distinct words) and Fig. 9 (accuracy, (10, 1) and (10, 20)).
PAPER = {"distinct_words": {"1,1": 255, "10,1": 204, "1,20": 238, "10,20": 208},
         "accuracy": {"10,1": 0.88, "10,20": 0.90}}


def run(args: argparse.Namespace) -> int:
    out = prepare_out(args.out)
    cfg = load_config(args, WordsEvalConfig)
    if args.quick:
        cfg = cfg.replace(n_utterances=200, error_rates=(0.0, 0.1), sweeps=30, curve_every=10,
                          n_objects=22, utterances_per_object=2, selection_sweeps=20, n_best=3,
                          conditions=((1, 1), (3, 1), (1, 3), (3, 3)), mlda_iter=30, mlda_trials=1,
                          transform_iter=10)
    split = "development" if args.seed == DEV_SEED else "test"
    results: dict = {"split": split, "segmentation": [], "selection": None}
    start = time.perf_counter()
    if not args.skip_segmentation:
        for rate in cfg.error_rates:
            res = segmentation_experiment(cfg, args.seed, rate,
                                          curve=abs(rate - cfg.curve_rate) < 1e-9)
            log.info("PER %.2f: boundary F %.3f", rate, res["boundary_f"])
            print(f"phoneme error rate {rate:.2f} (measured {res['measured_error_rate']:.3f}): "
                  f"boundary P {res['boundary_precision']:.3f} R {res['boundary_recall']:.3f} "
                  f"F {res['boundary_f']:.3f}, token F {res['token_f']:.3f}")
            results["segmentation"].append(res)
    if not args.skip_selection:
        sel = selection_experiment(cfg, args.seed)
        results["selection"] = sel
        print(f"categorisation: clean words {sel['clean_words']['accuracy']:.3f}, "
              f"no words {sel['no_words']['accuracy']:.3f}")
        for key, c in sel["conditions"].items():
            print(f"(N, L) = ({key}): Levenshtein {c['levenshtein_mean']:.2f}, "
                  f"{c['distinct_words']} distinct words, accuracy {c['accuracy']:.3f} "
                  f"(with voting {c['accuracy_with_voting']:.3f}), score {c['score']}")
            for name, other in c["by_score"].items():
                if name != c["score"]:
                    print(f"    scored by {name}: Levenshtein {other['levenshtein_mean']:.2f}, "
                          f"{other['distinct_words']} distinct words, accuracy {other['accuracy']:.3f}")
    results["seconds"] = time.perf_counter() - start
    write_json(out / "summary.json", {**run_record("words-eval", cfg, args.seed, split=split),
                                      "results": results, "paper": PAPER})
    plot(results, out)
    print(f"wrote {out / 'summary.json'} ({split} split, seed {args.seed})")
    return 0


def plot(results: dict, out) -> None:
    plt = pyplot()
    seg = results["segmentation"]
    if seg:
        fig, ax = plt.subplots(1, 2, figsize=(10, 4))
        rates = [r["error_rate"] for r in seg]
        for key, label in (("boundary_precision", "precision"), ("boundary_recall", "recall"),
                           ("boundary_f", "F"), ("token_f", "token F")):
            ax[0].plot(rates, [r[key] for r in seg], "o-", label=label)
        ax[0].axhline(0.7, color="gray", ls="--", lw=1)
        ax[0].set_xlabel("phoneme error rate")
        ax[0].set_ylabel("word boundaries")
        ax[0].set_ylim(0, 1)
        ax[0].legend()
        ax[0].set_title(f"NPYLM, {seg[0]['sweeps']} sweeps, {results['split']} split")
        curves = [r for r in seg if "curve" in r]
        for r in curves:
            xs = [c["sweeps"] for c in r["curve"]]
            ax[1].plot(xs, [c["boundary_f"] for c in r["curve"]], "o-", label="boundary F")
            ax[1].plot(xs, [c["token_f"] for c in r["curve"]], "s-", label="token F")
            ax[1].set_title(f"along the sweeps, error rate {r['error_rate']:.2f}")
        ax[1].set_xlabel("sweeps")
        ax[1].set_ylim(0, 1)
        if curves:
            ax[1].legend()
        fig.tight_layout()
        save_figure(fig, out / "segmentation.png")
    sel = results["selection"]
    if sel:
        keys = list(sel["conditions"])
        cond = [sel["conditions"][k] for k in keys]
        labels = [f"({k})" for k in keys]
        fig, ax = plt.subplots(1, 3, figsize=(14, 4))
        x = np.arange(len(keys))
        others = [name for name in cond[0]["by_score"] if name != cond[0]["score"]]
        width = 0.8 / (1 + len(others))
        for panel, key, title in ((0, "levenshtein_mean", "Levenshtein distance to the spoken phonemes"),
                                  (1, "distinct_words", "distinct words selected")):
            ax[panel].bar(x, [c[key] for c in cond], width, label=f"score {cond[0]['score']}")
            for i, name in enumerate(others):
                ax[panel].bar(x + (i + 1) * width, [c["by_score"][name][key] for c in cond], width,
                              hatch="//", alpha=0.6, label=f"score {name}")
            ax[panel].set_xticks(x + width * len(others) / 2, labels)
            ax[panel].set_xlabel("(N, L)")
            ax[panel].set_title(title)
        ax[1].axhline(sel["clean_words"]["distinct_words"], color="gray", ls="--", lw=1,
                      label="words spoken")
        ax[0].legend(fontsize=8)
        ax[1].legend(fontsize=8)
        ax[2].bar(x - 0.2, [c["accuracy"] for c in cond], 0.4, label="selected words")
        ax[2].bar(x + 0.2, [c["accuracy_with_voting"] for c in cond], 0.4, label="with voting")
        ax[2].axhline(sel["clean_words"]["accuracy"], color="green", ls="--", lw=1, label="clean words")
        ax[2].axhline(sel["no_words"]["accuracy"], color="red", ls=":", lw=1, label="no words")
        ax[2].set_xticks(x, labels)
        ax[2].set_ylim(0, 1)
        ax[2].set_title(f"categorisation accuracy (MLDA), score {cond[0]['score']}")
        ax[2].legend(fontsize=8, loc="upper left", ncol=2)
        fig.tight_layout()
        save_figure(fig, out / "selection.png")


def register(subparsers) -> None:
    p = subparsers.add_parser("words-eval", help="word segmentation and selection from noisy phonemes",
                              description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--seed", type=int, default=TEST_SEED,
                   help=f"data seed (default {TEST_SEED}, the test split; {DEV_SEED} is the development split)")
    add_config_argument(p, "words_eval")
    p.add_argument("--quick", action="store_true", help="a small, fast run (for smoke tests)")
    p.add_argument("--skip-segmentation", action="store_true")
    p.add_argument("--skip-selection", action="store_true")
    p.set_defaults(handler=run)
