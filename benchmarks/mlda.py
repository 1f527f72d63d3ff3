"""Speed of the MLDA learners: Gibbs sweeps, restarts, online update, particle-filter step.

Figures (median of repeats, same process, same data; ratios are against a
baseline run in this same benchmark run):

  * one collapsed Gibbs sweep (Eq. 2) at the real data set's sizes (50
    objects x 780 tokens over 500/50/15 words, weights 280/340/160, K = 10)
    and at 37,500 tokens, with the numba kernel against the plain-Python
    reference sweep (the naive version, ratio), and with the uniforms drawn;
  * ``MLDA.fit`` with restarts (``--restarts`` x 100 sweeps, the joint
    log-likelihood computed after every sweep) at the real sizes: time per
    sweep, and the time 100 restarts x 100 sweeps take at that rate. The
    lab's C++ MLDA took 11.1-11.3 s for 100 x 100 on the real set on the
    issue's machine: quoted for scale, not measured here;
  * one online update (Eq. 7-12) of one object; one PFoMLDA step (Algorithm 1)
    of one worded object with 100 particles, after five objects; recognition
    of one object;
  * PFoMLDA with 100 particles over a whole run in the forgetting experiment's
    order and word share (the 50 objects of the 37,500-token set in a random
    order, words on 15 of them; K and the modality weights of the sweep
    figures above, not mlda-eval's), for
    each ``evidence`` option with the init it is run with: mean, median and
    slowest time per object. With ``init="mixture"`` the first few objects
    are the slowest (a chain from each of the K categories while they are
    still alike).

Usage: python benchmarks/mlda.py [--out out/bench] [--restarts 10]
Writes mlda.json and mlda.png.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
from _common import median_time
from graspling.concepts import _kernels
from graspling.concepts.mlda import MLDA
from graspling.concepts.online_mlda import OnlineMLDA
from graspling.concepts.pf_mlda import PFoMLDA
from graspling.evaluation.multimodal import make_multimodal_objects, save_figure
from graspling.evaluation.reporting import prepare_out, pyplot, run_record, write_json

#: the real set's settings: tokens per object of visual / audio / haptic (780 in all)
REAL_WEIGHTS = (280, 340, 160)
REAL_SIZES = (500, 50, 15)
#: tokens per object and modality with words: 50 objects x 750 = 37,500 tokens
WEIGHTS_37500 = (300, 200, 150, 100)
#: the issue's side-by-side run of the lab's program (-O2), 100 restarts x 100 sweeps
LAB_CPP_100x100_S = (11.1, 11.3)


def real_sized_set(seed: int = 0) -> list[np.ndarray]:
    """Synthetic counts of the real set's sizes: 50 objects in 10 categories, 500/50/15 bins."""
    rng = np.random.default_rng(seed)
    labels = np.repeat(np.arange(10), 5)
    out = []
    for bins in REAL_SIZES:
        protos = rng.dirichlet(np.full(bins, 0.2), size=10)
        out.append(np.vstack([rng.multinomial(600, 0.5 * protos[c] + 0.5 / bins) for c in labels]).astype(float))
    return out


def sweep_figures(X, weights, k, repeats, rng) -> dict:
    model = MLDA(n_components=k, alpha=5.0, pi=0.1, weights=weights, n_iter=5, random_state=0).fit(X)
    word, mod, doc, z = model._word, model._mod, model._doc, model.z_.copy()
    n_tokens = int(word.shape[0])
    n_dk, n_wk, n_mk = model._n_dk.copy(), model.n_wk_.copy(), model.n_mk_.copy()
    alpha = model._alpha_vector()
    u = rng.random((1, n_tokens))

    def kernel_sweep():
        _kernels.gibbs_sweeps(word, mod, doc, z, u, n_dk, n_wk, n_mk, alpha, model._pi, model._w_pi)

    def sweep_with_draws():
        _kernels.gibbs_sweeps(word, mod, doc, z, rng.random((1, n_tokens)), n_dk, n_wk, n_mk,
                              alpha, model._pi, model._w_pi)

    kernel_sweep()
    t_kernel = median_time(kernel_sweep, repeats)
    t_draws = median_time(sweep_with_draws, repeats)
    ref = [c.copy() for c in (n_dk, n_wk, n_mk)]
    z_ref = z.copy()
    t_reference = median_time(lambda: _kernels.gibbs_sweeps_reference(
        word, mod, doc, z_ref, u, *ref, alpha, model._pi, model._w_pi), 2)
    return {"n_tokens": n_tokens, "sweep_kernel_ms": t_kernel * 1e3, "sweep_with_draws_ms": t_draws * 1e3,
            "sweep_python_reference_ms": t_reference * 1e3,
            "speedup_vs_python_reference": t_reference / t_kernel, "tokens_per_second": n_tokens / t_kernel}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/bench")
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--restarts", type=int, default=10, help="MLDA restarts of 100 sweeps to time")
    parser.add_argument("--online-iter", type=int, default=50)
    parser.add_argument("--particles", type=int, default=100)
    args = parser.parse_args(argv)
    out = prepare_out(args.out)
    rng = np.random.default_rng(0)
    k = 10

    real = real_sized_set()
    result: dict = {"real_sizes": sweep_figures(real, REAL_WEIGHTS, k, args.repeats, rng)}
    data = make_multimodal_objects(50, seed=0)
    X = data.as_list()
    result["tokens_37500"] = sweep_figures(X, WEIGHTS_37500, k, args.repeats, rng)

    # restarts x 100 sweeps on the real sizes, likelihood after every sweep included
    start = time.perf_counter()
    MLDA(n_components=k, alpha=5.0, pi=0.1, weights=REAL_WEIGHTS, n_iter=100, n_init=args.restarts,
         random_state=0).fit(real)
    t_fit = time.perf_counter() - start
    per_sweep = t_fit / (100 * args.restarts)
    result["restarts"] = {"restarts": args.restarts, "sweeps_each": 100, "fit_s": t_fit,
                          "per_sweep_ms": per_sweep * 1e3, "projected_100x100_s": per_sweep * 1e4,
                          "lab_cpp_100x100_s_quoted": list(LAB_CPP_100x100_S),
                          "lab_cpp_per_sweep_ms_quoted": [t / 10 for t in LAB_CPP_100x100_S]}

    # one online update of one object (real sizes)
    online = OnlineMLDA(n_components=k, alpha=5.0, pi=0.1, weights=REAL_WEIGHTS, n_iter=args.online_iter,
                        random_state=0)
    online.fit([x[:49] for x in real])
    last = [x[49:50] for x in real]
    t_online = median_time(lambda: online.partial_fit(last), args.repeats)

    # one particle-filter step of a worded object with the default evidence (the words'; "all"
    # scores every object), after five objects
    pf = PFoMLDA(n_components=k, n_particles=args.particles, weights=WEIGHTS_37500, n_iter=args.online_iter,
                 transform_iter=20, random_state=0)
    for j in range(5):
        pf.partial_fit([x[j:j + 1] for x in X])
    last_worded = [x[49:50] for x in X]
    t_pf = median_time(lambda: pf.partial_fit(last_worded), 3)

    # whole runs in the forgetting experiment's order and word share, one object at a time
    pf_runs = {}
    n_objects, n_worded, target_s = data.n_objects, 15, 1.0
    worded = data.as_list(np.random.default_rng(1).permutation(n_objects)[:n_worded])
    order = np.random.default_rng(2).permutation(n_objects)
    for evidence, init in (("all", "mixture"), ("words", "sequential")):
        run = PFoMLDA(n_components=k, n_particles=args.particles, weights=WEIGHTS_37500, n_iter=args.online_iter,
                      transform_iter=20, evidence=evidence, init=init, random_state=0)
        times = []
        for j in order:
            start = time.perf_counter()
            run.partial_fit([x[j:j + 1] for x in worded])
            times.append(time.perf_counter() - start)
        pf_runs[f"{evidence}/{init}"] = {"mean_ms": float(np.mean(times)) * 1e3,
                                         "median_ms": float(np.median(times)) * 1e3,
                                         "max_ms": float(np.max(times)) * 1e3,
                                         "slowest_object_index": int(np.argmax(times)),
                                         "objects_over_target": int(np.sum(np.array(times) > target_s))}
    result["pf_run_per_object"] = {"particles": args.particles, "objects": n_objects,
                                   "worded": n_worded, **{
        f"{name} {key}": value for name, figures in pf_runs.items() for key, value in figures.items()}}

    model = MLDA(n_components=k, alpha=5.0, pi=0.1, weights=REAL_WEIGHTS, n_iter=20, random_state=0).fit(real)
    t_transform = median_time(lambda: model.transform(last), args.repeats)
    result.update({"online_update_ms": t_online * 1e3, "online_update_sweeps": args.online_iter,
                   "online_target_ms": 50.0, "pf_step_ms": t_pf * 1e3, "pf_particles": args.particles,
                   "pf_target_ms": target_s * 1e3, "transform_one_object_ms": t_transform * 1e3})

    for section, values in result.items():
        if isinstance(values, dict):
            print(section)
            for key, value in values.items():
                print(f"  {key:34s} {value:.4g}" if isinstance(value, float) else f"  {key:34s} {value}")
        else:
            print(f"{section:36s} {values:.4g}" if isinstance(values, float) else f"{section:36s} {values}")
    record = {**run_record("benchmark-mlda", None, repeats=args.repeats, restarts=args.restarts), **result}
    write_json(out / "mlda.json", record)
    _plot(out, result)
    return 0


def _plot(out, result) -> None:
    plt = pyplot()
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    names = ["kernel", "kernel + draws", "fit (with likelihood)"]
    real = result["real_sizes"]
    values = [real["sweep_kernel_ms"], real["sweep_with_draws_ms"], result["restarts"]["per_sweep_ms"]]
    ax.bar(names, values, color=["tab:blue", "tab:blue", "tab:green"])
    lo, hi = result["restarts"]["lab_cpp_per_sweep_ms_quoted"]
    ax.axhspan(lo, hi, color="tab:red", alpha=0.3, label="lab's C++ (quoted, other machine)")
    ax.set_ylabel("ms per Gibbs sweep")
    ax.set_title(f"One sweep, real set's sizes ({real['n_tokens']} tokens, K = 10)", fontsize=9)
    ax.legend(fontsize=7)
    run = result["pf_run_per_object"]
    ax2.bar(["online update", "PF step / 10", "PF run all mean / 10", "PF run all slowest / 10"],
            [result["online_update_ms"], result["pf_step_ms"] / 10, run["all/mixture mean_ms"] / 10,
             run["all/mixture max_ms"] / 10], color=["tab:orange", "tab:purple", "tab:purple", "tab:purple"])
    ax2.tick_params(axis="x", labelsize=7)
    ax2.axhline(50, color="tab:orange", ls=":", label="online target 50 ms")
    ax2.axhline(100, color="tab:purple", ls=":", label="PF target 1 s (/10)")
    ax2.set_ylabel("ms")
    ax2.set_title(f"Online update, PFoMLDA step ({result['pf_particles']} particles)", fontsize=9)
    ax2.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, out / "mlda.png")


if __name__ == "__main__":
    sys.exit(main())
