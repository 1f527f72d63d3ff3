"""Speed of LM-LDA: training with both cues, and inference from appearance.

Figures (median of repeats, one process), on synthetic documents of the sizes
``graspling lmlda-eval`` trains on for one fold of the built-in library (60
views in 10 classes, spin-image bags of ``--words`` tokens over 40 visual words,
a few grasps per view over the 405 grasp terms, held and failed ones apart as
the evaluation keeps them: 810 term columns; K = 25, the evaluation's 200
training sweeps):

  * ``fit`` with both cues and with appearance only (the baseline), total and
    per Gibbs sweep;
  * the class of one view from appearance (``predict``: theta inferred with
    ``transform_iter`` sweeps, then the label), and from both cues;
  * the grasp terms of one view from appearance (``predict_terms``) and the top
    five (``top_terms``), what the grasp chooser asks per view.

Usage: python benchmarks/lmlda.py [--out out/bench] [--repeats 5]
Writes lmlda.json and lmlda.png.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
from _common import median_time
from graspling.concepts import LMLDA
from graspling.grasping import GraspTerms
from graspling.evaluation.multimodal import save_figure
from graspling.evaluation.reporting import prepare_out, pyplot, run_record, write_json

#: term columns of the evaluation: the grasp terms (405: 3 strategies x 5 approaches x
#: 3 x 3 x 3 widths), once for grasps that held and once for grasps that failed
N_TERMS = 2 * GraspTerms().n_terms


def documents(n_docs: int, n_classes: int, n_words: int, words_per_view: int, seed: int = 0):
    """Views of ``n_classes`` classes: bags of visual words around a class profile, and
    two or three successful grasps among a few terms of the class."""
    rng = np.random.default_rng(seed)
    labels = np.arange(n_docs) % n_classes
    profiles = rng.dirichlet(np.full(n_words, 0.3), size=n_classes)
    grasps = [rng.choice(N_TERMS, size=4, replace=False) for _ in range(n_classes)]
    W = np.vstack([rng.multinomial(words_per_view, 0.7 * profiles[c] + 0.3 / n_words)
                   for c in labels]).astype(float)
    T = np.zeros((n_docs, N_TERMS))
    for d, c in enumerate(labels):
        for t in rng.choice(grasps[c], size=int(rng.integers(1, 4))):
            T[d, t] += 1
    return W, T, np.array([f"c{c}" for c in labels])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/bench")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--docs", type=int, default=60, help="training views")
    parser.add_argument("--words", type=int, default=300, help="spin images per view")
    parser.add_argument("--sweeps", type=int, default=200)
    args = parser.parse_args(argv)
    out = prepare_out(args.out)
    W, T, y = documents(args.docs, 10, 40, args.words)
    Wt, Tt, _ = documents(10, 10, 40, args.words, seed=1)
    params = dict(n_topics=25, term_weight=20.0, n_iter=args.sweeps, random_state=0)

    t_both = median_time(lambda: LMLDA(**params).fit(W, y, terms=T), args.repeats)
    t_app = median_time(lambda: LMLDA(**params).fit(W, y), args.repeats)
    model = LMLDA(**params).fit(W, y, terms=T)
    one, one_t = Wt[:1], Tt[:1]
    model.predict(one)      # compiled kernels warm before timing
    result = {
        "sizes": {"train_views": args.docs, "classes": 10, "visual_words": 40,
                  "tokens_per_view": args.words, "grasp_terms": N_TERMS, "topics": 25,
                  "sweeps": args.sweeps, "transform_sweeps": model.transform_iter},
        "fit_both_s": t_both, "fit_appearance_s": t_app,
        "fit_both_per_sweep_ms": 1e3 * t_both / args.sweeps,
        "predict_appearance_ms": 1e3 * median_time(lambda: model.predict(one), 5 * args.repeats),
        "predict_both_ms": 1e3 * median_time(lambda: model.predict(one, terms=one_t),
                                             5 * args.repeats),
        "predict_terms_ms": 1e3 * median_time(lambda: model.predict_terms(one), 5 * args.repeats),
        "top_terms_ms": 1e3 * median_time(lambda: model.top_terms(one, n=5), 5 * args.repeats),
        "predict_terms_10_views_ms": 1e3 * median_time(lambda: model.predict_terms(Wt),
                                                       args.repeats),
    }
    for key, value in result.items():
        print(f"{key:28s} {value:.4g}" if isinstance(value, float) else f"{key:28s} {value}")
    write_json(out / "lmlda.json", {**run_record("benchmark-lmlda", None, repeats=args.repeats),
                                    **result})
    plt = pyplot()
    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.6))
    a.bar(["both cues", "appearance"], [t_both, t_app], color=["tab:green", "tab:blue"])
    a.set_ylabel("s")
    a.set_title(f"fit: {args.docs} views, {args.sweeps} sweeps, K = 25", fontsize=9)
    names = ["predict\n(appearance)", "predict\n(both)", "predict_terms", "top_terms"]
    b.bar(names, [result[k] for k in ("predict_appearance_ms", "predict_both_ms",
                                      "predict_terms_ms", "top_terms_ms")], color="tab:orange")
    b.set_ylabel("ms per view")
    b.set_title(f"inference of one view ({model.transform_iter} sweeps)", fontsize=9)
    fig.tight_layout()
    save_figure(fig, out / "lmlda.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
