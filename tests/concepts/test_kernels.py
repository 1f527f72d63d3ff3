"""The compiled Gibbs kernels against their plain-Python references."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from graspling.concepts import _kernels


def _problem(seed: int, n_tokens: int = 150, n_docs: int = 4, n_words: int = 11, k: int = 3):
    rng = np.random.default_rng(seed)
    word = rng.integers(n_words, size=n_tokens).astype(np.int64)
    mod = (word >= 6).astype(np.int64)              # two modalities: 6 and 5 features
    doc = np.sort(rng.integers(n_docs, size=n_tokens)).astype(np.int64)
    z = rng.integers(k, size=n_tokens).astype(np.int64)
    alpha = np.array([0.5, 1.0, 2.0])[:k]
    pi = np.array([0.2, 0.7])
    w_pi = pi * np.array([6.0, 5.0])
    return rng, word, mod, doc, z, alpha, pi, w_pi, n_docs, n_words


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_gibbs_sweeps_match_reference_assignment_for_assignment(seed):
    rng, word, mod, doc, z, alpha, pi, w_pi, n_docs, n_words = _problem(seed)
    counts = _kernels.count_assignments(word, mod, doc, z, n_docs, n_words, 2, 3)
    counts_ref = [c.copy() for c in counts]
    u = rng.random((4, word.shape[0]))
    z_fast, z_ref = z.copy(), z.copy()
    _kernels.gibbs_sweeps(word, mod, doc, z_fast, u, *counts, alpha, pi, w_pi)
    _kernels.gibbs_sweeps_reference(word, mod, doc, z_ref, u, *counts_ref, alpha, pi, w_pi)
    assert np.array_equal(z_fast, z_ref)
    assert (z_fast != z).sum() > 10        # the sweeps did move tokens
    for fast, ref in zip(counts, counts_ref):
        assert np.array_equal(fast, ref)


def test_gibbs_sweeps_keep_counts_consistent_with_assignments():
    rng, word, mod, doc, z, alpha, pi, w_pi, n_docs, n_words = _problem(5, n_tokens=400)
    n_dk, n_wk, n_mk = _kernels.count_assignments(word, mod, doc, z, n_docs, n_words, 2, 3)
    _kernels.gibbs_sweeps(word, mod, doc, z, rng.random((3, 400)), n_dk, n_wk, n_mk, alpha, pi, w_pi)
    expected = _kernels.count_assignments(word, mod, doc, z, n_docs, n_words, 2, 3)
    for got, want in zip((n_dk, n_wk, n_mk), expected):
        assert np.array_equal(got, want)


def test_gibbs_sweep_follows_the_conditional_of_eq_2():
    # one token, the rest fixed: the empirical choice frequency approaches Eq. 2
    alpha = np.array([1.0, 1.0])
    pi = np.array([0.5])
    w_pi = pi * 2
    word = np.array([0, 0, 1], dtype=np.int64)
    mod = np.zeros(3, dtype=np.int64)
    doc = np.zeros(3, dtype=np.int64)
    base = np.array([0, 1, 1], dtype=np.int64)
    # with token 0 removed: n_dk = [0, 2]; n_wk[0] = [0, 1]; n_mk = [0, 2]
    p = np.array([(0 + 1) * (0 + .5) / (0 + 1), (2 + 1) * (1 + .5) / (2 + 1)])
    p /= p.sum()
    u = np.random.default_rng(0).random(4000)
    hits = 0
    for value in u:
        z = base.copy()
        counts = _kernels.count_assignments(word, mod, doc, z, 1, 2, 1, 2)
        _kernels.gibbs_sweeps(word[:1], mod[:1], doc[:1], z[:1], np.array([[value]]),
                              *counts, alpha, pi, w_pi)
        hits += z[0] == 0
    assert abs(hits / 4000 - p[0]) < 0.02


@pytest.mark.parametrize("seed", [0, 3])
def test_infer_theta_matches_reference(seed):
    rng, word, mod, doc, z, alpha, pi, w_pi, n_docs, n_words = _problem(seed)
    _, n_wk, n_mk = _kernels.count_assignments(word, mod, doc, z, n_docs, n_words, 2, 3)
    test = _problem(seed + 100, n_tokens=60, n_docs=3)
    t_word, t_mod, t_doc = test[1], test[2], test[3]
    ptr = np.searchsorted(t_doc, np.arange(4)).astype(np.int64)
    z0 = test[4]
    u = rng.random((6, t_word.shape[0]))
    theta_fast, theta_ref = np.empty((3, 3)), np.empty((3, 3))
    z_fast, z_ref = z0.copy(), z0.copy()
    _kernels.infer_theta(t_word, t_mod, ptr, z_fast, u, n_wk, n_mk, alpha, pi, w_pi, 2, theta_fast)
    _kernels.infer_theta_reference(t_word, t_mod, ptr, z_ref, u, n_wk, n_mk, alpha, pi, w_pi, 2, theta_ref)
    assert np.array_equal(z_fast, z_ref)
    np.testing.assert_allclose(theta_fast, theta_ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(theta_fast.sum(axis=1), 1.0)


def test_infer_theta_objects_do_not_influence_each_other():
    rng, word, mod, doc, z, alpha, pi, w_pi, n_docs, n_words = _problem(7)
    _, n_wk, n_mk = _kernels.count_assignments(word, mod, doc, z, n_docs, n_words, 2, 3)
    t_word = np.array([0, 1, 2, 7, 8, 3, 3, 9], dtype=np.int64)
    t_mod = (t_word >= 6).astype(np.int64)
    z0 = np.array([0, 1, 2, 0, 1, 2, 0, 1], dtype=np.int64)
    u = rng.random((5, 8))
    both = np.empty((2, 3))
    _kernels.infer_theta(t_word, t_mod, np.array([0, 5, 8]), z0.copy(), u, n_wk, n_mk,
                         alpha, pi, w_pi, 1, both)
    second = np.empty((1, 3))
    _kernels.infer_theta(t_word[5:], t_mod[5:], np.array([0, 3]), z0[5:].copy(), u[:, 5:], n_wk, n_mk,
                         alpha, pi, w_pi, 1, second)
    np.testing.assert_allclose(both[1], second[0], rtol=0, atol=1e-12)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), n_tokens=st.integers(1, 60), k=st.integers(1, 3))
def test_kernel_and_reference_agree_on_random_problems(seed, n_tokens, k):
    rng, word, mod, doc, z, alpha, pi, w_pi, n_docs, n_words = _problem(seed, n_tokens=n_tokens, k=k)
    z = z % k
    counts = _kernels.count_assignments(word, mod, doc, z, n_docs, n_words, 2, k)
    counts_ref = [c.copy() for c in counts]
    u = rng.random((2, n_tokens))
    z_fast, z_ref = z.copy(), z.copy()
    _kernels.gibbs_sweeps(word, mod, doc, z_fast, u, *counts, alpha, pi, w_pi)
    _kernels.gibbs_sweeps_reference(word, mod, doc, z_ref, u, *counts_ref, alpha, pi, w_pi)
    assert np.array_equal(z_fast, z_ref)
    assert np.all(counts[0] >= 0) and counts[0].sum() == n_tokens


@pytest.mark.parametrize("seed", [0, 3])
def test_sequential_assign_matches_reference_and_its_evidence_is_exact_for_one_token(seed):
    rng, word, mod, doc, z, alpha, pi, w_pi, n_docs, n_words = _problem(seed, n_tokens=40, n_docs=1)
    doc = np.zeros_like(doc)
    # a model from other documents to start from
    _, w_prev, m_prev, d_prev, z_prev, *_ = _problem(seed + 10, n_tokens=200)
    _, n_wk, n_mk = _kernels.count_assignments(w_prev, m_prev, d_prev, z_prev, 4, n_words, 2, 3)
    n_dk = np.zeros((1, 3))
    order = rng.permutation(40).astype(np.int64)
    u = rng.random(40)
    fast = [n_dk.copy(), n_wk.copy(), n_mk.copy()]
    ref = [n_dk.copy(), n_wk.copy(), n_mk.copy()]
    z_fast, z_ref = np.zeros(40, np.int64), np.zeros(40, np.int64)
    ev_fast = _kernels.sequential_assign(word, mod, doc, order, z_fast, u, *fast, alpha, pi, w_pi)
    ev_ref = _kernels.sequential_assign_reference(word, mod, doc, order, z_ref, u, *ref, alpha, pi, w_pi)
    assert np.array_equal(z_fast, z_ref) and ev_fast == pytest.approx(ev_ref, rel=1e-12)
    for a, b in zip(fast, ref):
        assert np.array_equal(a, b)
    # every token was added once: the counts are the old ones plus this document's
    assert fast[0].sum() == 40 and fast[1].sum() == n_wk.sum() + 40
    w3, m3, d3 = word[:1], mod[:1], np.zeros(1, np.int64)
    # the left-to-right estimate's expectation over its own draws is the marginal: with one token it is exact
    ev1 = _kernels.sequential_assign(w3[:1], m3[:1], d3[:1], np.zeros(1, np.int64), np.zeros(1, np.int64),
                                     np.array([0.5]), np.zeros((1, 3)), n_wk.copy(), n_mk.copy(), alpha, pi, w_pi)
    one = ((alpha / alpha.sum()) * (n_wk[w3[0]] + pi[m3[0]]) / (n_mk[m3[0]] + w_pi[m3[0]])).sum()
    assert ev1 == pytest.approx(np.log(one), rel=1e-12)


def test_compiled_joint_log_likelihood_equals_the_numpy_one():
    from graspling.concepts.mlda import joint_log_likelihood

    rng, word, mod, doc, z, alpha, pi, w_pi, n_docs, n_words = _problem(7)
    n_dk, n_wk, n_mk = _kernels.count_assignments(word, mod, doc, z, n_docs, n_words, 2, 3)
    offsets = np.array([0, 6, 11])
    assert _kernels.joint_log_likelihood(n_dk, n_wk, n_mk, alpha, pi, offsets) == pytest.approx(
        joint_log_likelihood(n_dk, n_wk, n_mk, alpha, pi, offsets), rel=1e-10)


@pytest.mark.parametrize("seed", [0, 4])
def test_occupancy_sweeps_match_reference_and_one_sweep_calls(seed):
    rng, word, mod, doc, z, alpha, pi, w_pi, n_docs, n_words = _problem(seed, n_tokens=60, n_docs=1)
    doc = np.zeros_like(doc)
    counts = _kernels.count_assignments(word, mod, doc, z, 1, n_words, 2, 3)
    u = rng.random((6, 60))
    burn_in = 3
    runs = {}
    for name in ("compiled", "reference", "sweep_by_sweep"):
        z_run, c_run = z.copy(), [c.copy() for c in counts]
        occupancy = np.zeros((60, 3))
        if name == "compiled":
            _kernels.occupancy_sweeps(word, mod, doc, z_run, u, burn_in, *c_run, alpha, pi, w_pi, occupancy)
        elif name == "reference":
            _kernels.occupancy_sweeps_reference(word, mod, doc, z_run, u, burn_in, *c_run, alpha, pi, w_pi,
                                                occupancy)
        else:
            for s in range(6):
                _kernels.gibbs_sweeps(word, mod, doc, z_run, u[s:s + 1], *c_run, alpha, pi, w_pi)
                if s >= burn_in:
                    occupancy[np.arange(60), z_run] += 1.0
        runs[name] = (z_run, c_run, occupancy)
    z_fast, c_fast, occ_fast = runs["compiled"]
    for name in ("reference", "sweep_by_sweep"):
        z_other, c_other, occ_other = runs[name]
        assert np.array_equal(z_fast, z_other) and np.array_equal(occ_fast, occ_other)
        for a, b in zip(c_fast, c_other):
            assert np.array_equal(a, b)
    # every token is counted once per sweep after burn-in
    np.testing.assert_array_equal(occ_fast.sum(axis=1), 6 - burn_in)
    assert occ_fast.max() == 3 and np.unique(occ_fast).size > 2
