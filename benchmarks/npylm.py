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


def timed(fn) -> tuple[float, float]:
    """(wall, CPU) seconds of ``fn()``: on a shared machine the CPU time is the one to read."""
    wall, cpu = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - wall, time.process_time() - cpu


def time_first_sweep(texts, seed: int) -> tuple[float, float]:
    """(wall, CPU) time of one sweep from the whole-utterance start (what the reference child runs)."""
    from graspling.concepts.npylm import NPYLM

    model = NPYLM(max_word_length=12, n_iter=0, random_state=seed).fit(texts)
    return timed(lambda: model.sweep(1))


def reference_child(args) -> int:
    texts = json.loads(Path(args.reference_child).read_text())
    wall, cpu = time_first_sweep(texts, args.seed)
    print(json.dumps({"seconds": wall, "cpu_seconds": cpu}))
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
    times, cpu_times = [], []
    for _ in range(args.sweeps):
        wall, cpu = timed(lambda: model.sweep(1))
        times.append(wall)
        cpu_times.append(cpu)
    seg = model.segment(texts)
    scores = segmentation_scores([np.cumsum([len(w) for w in s])[:-1].tolist() for s in seg],
                                 [h.boundaries for h in hyps], [len(t) for t in texts])

    # plain-Python reference on a subset, and the compiled kernels on the same subset
    subset = texts[:args.reference_sentences]
    runs = [time_first_sweep(subset, args.seed) for _ in range(3)]
    compiled = statistics.median(r[0] for r in runs)
    compiled_cpu = statistics.median(r[1] for r in runs)
    tmp = out / "npylm_reference_input.json"
    tmp.write_text(json.dumps(subset))
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    child = subprocess.run([sys.executable, __file__, "--reference-child", str(tmp),
                            "--seed", str(args.seed)], env=env, capture_output=True, text=True,
                           check=True)
    tmp.unlink()
    child_times = json.loads(child.stdout.strip().splitlines()[-1])
    reference, reference_cpu = child_times["seconds"], child_times["cpu_seconds"]

    # the pseudo-online step: 100 held utterances, J = 10
    online = OnlineNPYLM(max_word_length=12, window=100, sweeps_per_utterance=10,
                         random_state=args.seed)
    online.partial_fit(texts[:100])
    steps, step_cpu = [], []
    for text in texts[100:100 + args.online_steps]:
        wall, cpu = timed(lambda: online.partial_fit([text]))
        steps.append(wall)
        step_cpu.append(cpu)

    result = {
        "sentences": len(texts), "mean_phonemes": mean_len, "max_word_length": 12,
        "error_rate": args.error_rate,
        "load_average_1min": os.getloadavg()[0],
        "sweep_seconds_median": statistics.median(times), "sweep_seconds_all": times,
        "sweep_cpu_seconds_median": statistics.median(cpu_times),
        "sweeps": args.sweeps, "boundary_f": scores.boundary_f, "token_f": scores.token_f,
        "reference_sentences": len(subset), "reference_sweep_seconds": reference,
        "reference_sweep_cpu_seconds": reference_cpu,
        "compiled_sweep_seconds_same_subset": compiled, "compiled_sweep_cpu_seconds_same_subset": compiled_cpu,
        "speedup_vs_reference": reference / compiled, "speedup_vs_reference_cpu": reference_cpu / compiled_cpu,
        "online_step_seconds_median": statistics.median(steps), "online_steps": len(steps),
        "online_step_cpu_seconds_median": statistics.median(step_cpu),
        "online_window": 100, "online_sweeps_per_utterance": 10,
        "for_scale_not_measured_here": {"musyoku_cpp_epoch_s": 0.5, "nhpylm_cython_epoch_s": 33.0,
                                        "paper_online_step_s": 1.0},
    }
    write_json(out / "npylm.json", {**run_record("benchmarks/npylm.py", vars(args), args.seed),
                                    "results": result})
    plt = pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.5))
    names = ["sweep (numba)\n1,000 utt.", "online step\nJ=10, 100 held"]
    x = np.arange(2)
    ax[0].bar(x - 0.2, [result["sweep_seconds_median"], result["online_step_seconds_median"]], 0.4,
              color="tab:blue", label="wall")
    ax[0].bar(x + 0.2, [result["sweep_cpu_seconds_median"], result["online_step_cpu_seconds_median"]],
              0.4, color="tab:green", label="CPU")
    ax[0].set_xticks(x, names)
    ax[0].legend()
    ax[0].axhline(0.5, color="gray", ls="--", lw=1)
    ax[0].set_ylabel("seconds")
    ax[0].set_title("NPYLM time (targets: 0.5 s sweep, 1 s step)")
    ax[1].bar(["numba", "plain Python"], [compiled_cpu, reference_cpu], color=["tab:blue", "tab:gray"])
    ax[1].set_yscale("log")
    ax[1].set_ylabel("CPU seconds")
    ax[1].set_title(f"one sweep over {len(subset)} utterances ({reference_cpu / compiled_cpu:.0f}x)")
    fig.tight_layout()
    fig.savefig(out / "npylm.png", dpi=110)
    plt.close(fig)
    print(f"load average {result['load_average_1min']:.1f} on {os.cpu_count()} cores")
    print(f"sweep over {len(texts)} utterances ({mean_len:.1f} phonemes, L = 12): "
          f"{result['sweep_seconds_median'] * 1e3:.0f} ms wall / "
          f"{result['sweep_cpu_seconds_median'] * 1e3:.0f} ms CPU, median of {args.sweeps}; "
          f"boundary F {scores.boundary_f:.3f}, token F {scores.token_f:.3f} after {args.sweeps} sweeps "
          f"at {args.error_rate:.0%} phoneme errors")
    print(f"plain Python {reference_cpu:.2f} s vs numba {compiled_cpu * 1e3:.1f} ms CPU on {len(subset)} "
          f"utterances: {reference_cpu / compiled_cpu:.0f}x (wall {reference / compiled:.0f}x)")
    print(f"pseudo-online step (100 held, J = 10): {result['online_step_seconds_median'] * 1e3:.0f} ms "
          f"wall / {result['online_step_cpu_seconds_median'] * 1e3:.0f} ms CPU, median")
    return 0


if __name__ == "__main__":
    sys.exit(main())
