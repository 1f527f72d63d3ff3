"""Speed of NPYLM word segmentation: a blocked Gibbs sweep and the pseudo-online step.

Figures (same process and data unless said):
  * one blocked Gibbs sweep over 1,000 teacher utterances of about 18
    phonemes with L = 12 (numba lattice), median of ``--sweeps`` sweeps, and
    the token / boundary F of the Viterbi segmentation after them; for scale,
    musyoku's C++ NPYLM takes about 0.5 s per epoch on such a corpus, PyPI's
    Cython nhpylm about 33 s;
  * the same kernels run as plain Python (``NUMBA_DISABLE_JIT=1``, in a child
    process) over the first ``--reference-sentences`` utterances, against the
    compiled kernels on exactly those utterances from the same starting
    segmentation: the speed-up ratio;
  * the pseudo-online step (Algorithm 2 of the long-term paper): one new
    utterance segmented and the 100 held ones resampled J = 10 times (the
    paper: about 1 s), median over ``--online-steps`` steps.

Usage: python benchmarks/npylm.py [--out out/bench]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np


def corpus(n: int, seed: int, error_rate: float):
    """``n`` recognised teacher utterances of 14-24 phonemes (1-best at ``error_rate``)."""
    from graspling.evaluation.speech import ChannelConfig, RecognitionChannel, teacher_corpus

    pool = [u for u in teacher_corpus(4 * n, seed) if 14 <= len(u.phonemes) <= 24][:n]
    channel = RecognitionChannel(ChannelConfig(error_rate=error_rate, n_best=1))
    rng = np.random.default_rng(seed)
    return [channel.recognise(u, rng)[0] for u in pool]


def time_first_sweep(texts, seed: int) -> float:
    """Wall time of one sweep from the whole-utterance start (what the reference child runs)."""
    from graspling.concepts.npylm import NPYLM

    model = NPYLM(max_word_length=12, n_iter=0, random_state=seed).fit(texts)
    start = time.perf_counter()
    model.sweep(1)
    return time.perf_counter() - start


def reference_child(args) -> int:
    texts = json.loads(Path(args.reference_child).read_text())
    print(json.dumps({"seconds": time_first_sweep(texts, args.seed)}))
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/bench")
    parser.add_argument("--sentences", type=int, default=1000)
    parser.add_argument("--sweeps", type=int, default=30)
    parser.add_argument("--error-rate", type=float, default=0.1)
    parser.add_argument("--reference-sentences", type=int, default=100)
    parser.add_argument("--online-steps", type=int, default=20)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--reference-child", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.reference_child:
        return reference_child(args)

    from graspling.concepts.npylm import NPYLM, OnlineNPYLM
    from graspling.evaluation.reporting import run_record, write_json, pyplot
    from graspling.evaluation.speech import segmentation_scores

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    hyps = corpus(args.sentences, args.seed, args.error_rate)
    texts = [h.phonemes for h in hyps]
    mean_len = float(np.mean([len(t) for t in texts]))

    # compile (cached on disk after the first run), then time the sweeps
    NPYLM(max_word_length=12, n_iter=2, random_state=0).fit(texts[:20])
    model = NPYLM(max_word_length=12, n_iter=0, random_state=args.seed).fit(texts)
    times = []
    for _ in range(args.sweeps):
        start = time.perf_counter()
        model.sweep(1)
        times.append(time.perf_counter() - start)
    seg = model.segment(texts)
    scores = segmentation_scores([np.cumsum([len(w) for w in s])[:-1].tolist() for s in seg],
                                 [h.boundaries for h in hyps], [len(t) for t in texts])

    # plain-Python reference on a subset, and the compiled kernels on the same subset
    subset = texts[:args.reference_sentences]
    compiled = statistics.median(time_first_sweep(subset, args.seed) for _ in range(3))
    tmp = out / "npylm_reference_input.json"
    tmp.write_text(json.dumps(subset))
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    child = subprocess.run([sys.executable, __file__, "--reference-child", str(tmp),
                            "--seed", str(args.seed)], env=env, capture_output=True, text=True,
                           check=True)
    tmp.unlink()
    reference = json.loads(child.stdout.strip().splitlines()[-1])["seconds"]

    # the pseudo-online step: 100 held utterances, J = 10
    online = OnlineNPYLM(max_word_length=12, window=100, sweeps_per_utterance=10,
                         random_state=args.seed)
    online.partial_fit(texts[:100])
    steps = []
    for text in texts[100:100 + args.online_steps]:
        start = time.perf_counter()
        online.partial_fit([text])
        steps.append(time.perf_counter() - start)

    result = {
        "sentences": len(texts), "mean_phonemes": mean_len, "max_word_length": 12,
        "error_rate": args.error_rate,
        "sweep_seconds_median": statistics.median(times), "sweep_seconds_all": times,
        "sweeps": args.sweeps, "boundary_f": scores.boundary_f, "token_f": scores.token_f,
        "reference_sentences": len(subset), "reference_sweep_seconds": reference,
        "compiled_sweep_seconds_same_subset": compiled, "speedup_vs_reference": reference / compiled,
        "online_step_seconds_median": statistics.median(steps), "online_steps": len(steps),
        "online_window": 100, "online_sweeps_per_utterance": 10,
        "for_scale_not_measured_here": {"musyoku_cpp_epoch_s": 0.5, "nhpylm_cython_epoch_s": 33.0,
                                        "paper_online_step_s": 1.0},
    }
    write_json(out / "npylm.json", {**run_record("benchmarks/npylm.py", vars(args), args.seed),
                                    "results": result})
    plt = pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.5))
    ax[0].bar(["sweep (numba)\n1,000 utt.", "online step\nJ=10, 100 held"],
              [result["sweep_seconds_median"], result["online_step_seconds_median"]],
              color=["tab:blue", "tab:green"])
    ax[0].axhline(0.5, color="gray", ls="--", lw=1)
    ax[0].set_ylabel("seconds")
    ax[0].set_title("NPYLM time (targets: 0.5 s sweep, 1 s step)")
    ax[1].bar(["numba", "plain Python"], [compiled, reference], color=["tab:blue", "tab:gray"])
    ax[1].set_yscale("log")
    ax[1].set_title(f"one sweep over {len(subset)} utterances ({reference / compiled:.0f}x)")
    fig.tight_layout()
    fig.savefig(out / "npylm.png", dpi=110)
    plt.close(fig)
    print(f"sweep over {len(texts)} utterances ({mean_len:.1f} phonemes, L = 12): "
          f"{result['sweep_seconds_median'] * 1e3:.0f} ms median of {args.sweeps}; "
          f"boundary F {scores.boundary_f:.3f}, token F {scores.token_f:.3f} after {args.sweeps} sweeps "
          f"at {args.error_rate:.0%} phoneme errors")
    print(f"plain Python {reference:.2f} s vs numba {compiled * 1e3:.1f} ms on {len(subset)} "
          f"utterances: {reference / compiled:.0f}x")
    print(f"pseudo-online step (100 held, J = 10): {result['online_step_seconds_median'] * 1e3:.0f} ms median")
    return 0


if __name__ == "__main__":
    sys.exit(main())
