"""Speed of the MLDA learners: Gibbs sweep, online update, particle-filter step.

Figures (median of repeats, same process, same data):
  * one collapsed Gibbs sweep (Eq. 2) over 37,500 tokens at K = 10 with the
    numba kernel, against the plain-Python reference sweep (ratio), and tokens/s;
    for scale, naka-lab's C++ MLDA takes about 2.6 ms per such sweep;
  * one online update (Eq. 7-12) of one object (``--online-iter`` sweeps);
  * one PFoMLDA step (Algorithm 1) of one object with words, 100 particles.

Usage: python benchmarks/mlda.py [--out out/bench]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from graspling.concepts import _kernels
from graspling.concepts.mlda import MLDA, check_multimodal, tokenize
from graspling.concepts.online_mlda import OnlineMLDA
from graspling.concepts.pf_mlda import PFoMLDA
from graspling.evaluation.multimodal import make_multimodal_objects

#: tokens per object and modality: 50 objects x 750 = 37,500 tokens
WEIGHTS = (300, 200, 150, 100)


def median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/bench")
    parser.add_argument("--repeats", type=int, default=30)
    parser.add_argument("--online-iter", type=int, default=50)
    parser.add_argument("--particles", type=int, default=100)
    args = parser.parse_args(argv)

    data = make_multimodal_objects(50, seed=0)
    X = data.as_list()
    k = 10
    model = MLDA(n_components=k, weights=WEIGHTS, n_iter=5, random_state=0).fit(X)  # compiles, warms up
    word, mod, doc, z = model._word, model._mod, model._doc, model.z_.copy()
    n_tokens = int(word.shape[0])
    n_dk, n_wk, n_mk = model._n_dk.copy(), model.n_wk_.copy(), model.n_mk_.copy()
    alpha = model._alpha_vector()
    rng = np.random.default_rng(0)
    u = rng.random((1, n_tokens))

    def kernel_sweep():
        _kernels.gibbs_sweeps(word, mod, doc, z, u, n_dk, n_wk, n_mk, alpha, model._pi, model._w_pi)

    def sweep_with_draws():
        _kernels.gibbs_sweeps(word, mod, doc, z, rng.random((1, n_tokens)), n_dk, n_wk, n_mk,
                              alpha, model._pi, model._w_pi)

    kernel_sweep()
    t_kernel = median_time(kernel_sweep, args.repeats)
    t_with_draws = median_time(sweep_with_draws, args.repeats)
    ref_counts = [c.copy() for c in (n_dk, n_wk, n_mk)]
    z_ref = z.copy()
    t_reference = median_time(lambda: _kernels.gibbs_sweeps_reference(
        word, mod, doc, z_ref, u, *ref_counts, alpha, model._pi, model._w_pi), 3)

    # one online update of one object
    online = OnlineMLDA(n_components=k, weights=WEIGHTS, n_iter=args.online_iter, random_state=0)
    online.fit([x[:49] for x in X])
    last = [x[49:50] for x in X]
    t_online = median_time(lambda: online.partial_fit(last), args.repeats)

    # one particle-filter step with words
    pf = PFoMLDA(n_components=k, n_particles=args.particles, weights=WEIGHTS, n_iter=args.online_iter,
                 transform_iter=20, random_state=0)
    for j in range(5):
        pf.partial_fit([x[j:j + 1] for x in X])
    t_pf = median_time(lambda: pf.partial_fit(last), 5)

    # recognition of one unseen object (Eq. 13), for completeness
    t_transform = median_time(lambda: model.transform(last), args.repeats)

    arrays, _ = check_multimodal(last)
    tokens_last = tokenize(arrays, model._offsets, list(WEIGHTS)).n_tokens
    result = {
        "benchmark": "mlda",
        "n_tokens": n_tokens,
        "n_components": k,
        "sweep_kernel_ms": t_kernel * 1e3,
        "sweep_with_uniform_draws_ms": t_with_draws * 1e3,
        "sweep_python_reference_ms": t_reference * 1e3,
        "speedup_vs_python_reference": t_reference / t_kernel,
        "tokens_per_second": n_tokens / t_kernel,
        "naka_lab_cpp_reference_ms": 2.6,
        "ratio_vs_naka_lab_cpp": 2.6e-3 / t_with_draws,
        "online_update_ms": t_online * 1e3,
        "online_update_tokens": tokens_last,
        "online_update_sweeps": args.online_iter,
        "pf_step_ms": t_pf * 1e3,
        "pf_particles": args.particles,
        "transform_one_object_ms": t_transform * 1e3,
        "repeats": args.repeats,
    }
    for key, value in result.items():
        print(f"{key:32s} {value:.4g}" if isinstance(value, float) else f"{key:32s} {value}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "mlda.json").write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
