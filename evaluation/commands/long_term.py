"""``graspling long-term --objects N --out DIR``: the long-term paper's learning loop, object after object.

Runs :func:`graspling.evaluation.long_term.long_term_run` (speech through the
recognition channel, the pseudo-online NPYLM, a growing lexicon, PFoMLDA with
and without edit-distance voting, word inference with and without TF-IDF) and
writes ``summary.json`` (run record, curves, final lexicon) and
``long_term.png`` (lexicon size and meaningful share, categorisation accuracy
and inferred words over time).
"""

from __future__ import annotations

import argparse
import logging
import time

from ._options import add_config_argument, load_config
from ..long_term import VARIANTS, LongTermConfig, long_term_run
from ..multimodal import save_figure
from ..reporting import prepare_out, pyplot, run_record, write_json

log = logging.getLogger(__name__)


def run(args: argparse.Namespace) -> int:
    out = prepare_out(args.out)
    cfg = load_config(args, LongTermConfig)
    if args.objects is not None:
        cfg = cfg.replace(n_objects=args.objects)
    start = time.perf_counter()

    def progress(row: dict) -> None:
        print(f"object {row['step']}: lexicon {row['lexicon_size']} words "
              f"({row['meaningful_share']:.2f} meaningful), accuracy "
              f"{row['accuracy_voting']:.3f} with voting / {row['accuracy_exact']:.3f} without "
              f"(clean words {row['accuracy_clean']:.3f}, none {row['accuracy_none']:.3f})", flush=True)

    results = long_term_run(cfg, args.seed, progress=progress)
    results["seconds"] = time.perf_counter() - start
    write_json(out / "summary.json", {**run_record("long-term", cfg, args.seed), "results": results})
    plot(results, out)
    lex = results["lexicon"]
    print(f"lexicon {lex['size']} words: {lex['exact']} said, {lex['duplicate']} misheard duplicates, "
          f"{lex['meaningless']} meaningless ({lex['meanings']} distinct meanings); "
          f"{results['seconds']:.0f} s; wrote {out / 'summary.json'}")
    return 0


def plot(results: dict, out) -> None:
    plt = pyplot()
    curve = results["curve"]
    steps = [r["step"] for r in curve]
    fig, ax = plt.subplots(1, 4, figsize=(18, 4))
    ax[0].plot(steps, [r["lexicon_size"] for r in curve], "o-", label="lexicon")
    ax[0].plot(steps, [r["lexicon_exact"] for r in curve], "s-", label="words said")
    ax[0].plot(steps, [r["lexicon_exact"] + r["lexicon_duplicate"] for r in curve], "^-",
               label="said + misheard duplicates")
    ax[0].set_title("lexicon size")
    ax[0].set_xlabel("objects taught")
    ax[0].legend(fontsize=8)
    ax[1].plot(steps, [r["meaningful_share"] for r in curve], "o-", color="k", label="of the lexicon")
    for v, style in zip(VARIANTS, ("-", "--")):
        ax[1].plot(steps, [r[f"histogram_meaningful_share_{v}"] for r in curve], style,
                   label=f"of the histograms' mass, {'with' if v == 'voting' else 'without'} voting")
    ax[1].set_ylim(0, 1)
    ax[1].set_title("share of meaningful words")
    ax[1].set_xlabel("objects taught")
    ax[1].legend(fontsize=8)
    for v, style, label in (("voting", "o-", "with voting"), ("exact", "s--", "without voting"),
                            ("clean", "g:", "clean words (reference)"),
                            ("none", "r:", "no words (reference)")):
        ax[2].plot(steps, [r[f"accuracy_{v}"] for r in curve], style, label=label)
    ax[2].set_ylim(0, 1)
    ax[2].set_title("categorisation accuracy (objects taught)")
    ax[2].set_xlabel("objects taught")
    ax[2].legend(fontsize=8)
    for kind, style in (("suitable", "o-"), ("function", "s--")):
        for name, colour in (("tfidf", "tab:green"), ("plain", "tab:red")):
            ax[3].plot(steps, [r[f"inferred_{kind}_voting_{name}"] for r in curve], style, color=colour,
                       label=f"{'suit the object' if kind == 'suitable' else 'function words'}, "
                             f"{'TF-IDF' if name == 'tfidf' else 'no TF-IDF'}")
    ax[3].set_ylim(0, 1)
    ax[3].set_ylabel("share of the inferred words")
    ax[3].set_title("words inferred for held-out objects (voting)")
    ax[3].set_xlabel("objects taught")
    ax[3].legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, out / "long_term.png")


def register(subparsers) -> None:
    p = subparsers.add_parser("long-term", help="the long-term learning loop (speech, oNPYLM, PFoMLDA)",
                              description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--objects", type=int, default=None,
                   help=f"objects taught, one after another (default {LongTermConfig().n_objects})")
    p.add_argument("--seed", type=int, default=0)
    add_config_argument(p, "long_term")
    p.set_defaults(handler=run)
