"""Compiled hot loops of the multimodal LDA learners, with plain-Python references.

Every kernel works on a flat token list: token ``t`` is feature ``word[t]`` (an
index into the concatenation of all modalities' codebooks), of modality
``mod[t]``, in object ``doc[t]``, currently assigned to category ``z[t]``. All
counts are float64 so that the online learner's forgotten counts (Eq. 12 of the
online MLDA paper, a fraction of a token) and the batch learner's whole counts
go through the same code.

The random numbers are drawn by the caller (``u``, uniforms in [0, 1)) and
passed in, so that the compiled kernel and its reference take exactly the same
decisions from the same draws: the tests compare them assignment for
assignment. Each kernel is compiled once at import time of first use and cached
on disk (``cache=True``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


# ---------------------------------------------------------------------------
# One or more collapsed Gibbs sweeps over all tokens (Eq. 2 / Eq. 7)
# ---------------------------------------------------------------------------
@njit(cache=True, nogil=True)
def gibbs_sweeps(word, mod, doc, z, u, n_dk, n_wk, n_mk, alpha, pi, w_pi):
    """Resample every token's category ``u.shape[0]`` times, in place.

    P(z = k) is proportional to (N_kj + alpha_k) (N_mwk + pi_m) / (N_mk + W_m pi_m)
    with the token itself removed from the counts (Eq. 2 of the online MLDA
    paper; Eq. 7 when the counts hold only one object plus forgotten history).
    The category is the first k whose running sum exceeds u * total
    (Algorithm 1, lines 7-14).
    """
    n_sweeps, n_tokens = u.shape
    n_topics = n_dk.shape[1]
    n_mod = n_mk.shape[0]
    cum = np.empty(n_topics)
    # 1 / (N_mk + W_m pi_m), kept up to date for the two entries a token moves
    # between, so the inner loop multiplies instead of dividing K times
    inv = np.empty((n_mod, n_topics))
    for m in range(n_mod):
        for k in range(n_topics):
            inv[m, k] = 1.0 / (n_mk[m, k] + w_pi[m])
    for s in range(n_sweeps):
        for t in range(n_tokens):
            w = word[t]
            m = mod[t]
            d = doc[t]
            k_old = z[t]
            n_dk[d, k_old] -= 1.0
            n_wk[w, k_old] -= 1.0
            n_mk[m, k_old] -= 1.0
            inv[m, k_old] = 1.0 / (n_mk[m, k_old] + w_pi[m])
            total = 0.0
            p_m = pi[m]
            for k in range(n_topics):
                total += (n_dk[d, k] + alpha[k]) * (n_wk[w, k] + p_m) * inv[m, k]
                cum[k] = total
            threshold = u[s, t] * total
            k_new = n_topics - 1
            for k in range(n_topics):
                if threshold < cum[k]:
                    k_new = k
                    break
            z[t] = k_new
            n_dk[d, k_new] += 1.0
            n_wk[w, k_new] += 1.0
            n_mk[m, k_new] += 1.0
            inv[m, k_new] = 1.0 / (n_mk[m, k_new] + w_pi[m])


def gibbs_sweeps_reference(word, mod, doc, z, u, n_dk, n_wk, n_mk, alpha, pi, w_pi):
    """Plain-Python twin of :func:`gibbs_sweeps` (same arithmetic, same order)."""
    n_sweeps, n_tokens = u.shape
    n_topics = n_dk.shape[1]
    inv = [[1.0 / (float(n_mk[m, k]) + float(w_pi[m])) for k in range(n_topics)]
           for m in range(n_mk.shape[0])]
    for s in range(n_sweeps):
        for t in range(n_tokens):
            w, m, d, k_old = int(word[t]), int(mod[t]), int(doc[t]), int(z[t])
            n_dk[d, k_old] -= 1.0
            n_wk[w, k_old] -= 1.0
            n_mk[m, k_old] -= 1.0
            inv[m][k_old] = 1.0 / (float(n_mk[m, k_old]) + float(w_pi[m]))
            cum = []
            total = 0.0
            for k in range(n_topics):
                total += (float(n_dk[d, k]) + float(alpha[k])) * (float(n_wk[w, k]) + float(pi[m])) \
                    * inv[m][k]
                cum.append(total)
            threshold = float(u[s, t]) * total
            k_new = n_topics - 1
            for k in range(n_topics):
                if threshold < cum[k]:
                    k_new = k
                    break
            z[t] = k_new
            n_dk[d, k_new] += 1.0
            n_wk[w, k_new] += 1.0
            n_mk[m, k_new] += 1.0
            inv[m][k_new] = 1.0 / (float(n_mk[m, k_new]) + float(w_pi[m]))


@njit(cache=True, nogil=True)
def occupancy_sweeps(word, mod, doc, z, u, burn_in, n_dk, n_wk, n_mk, alpha, pi, w_pi, occupancy):
    """:func:`gibbs_sweeps`, one sweep per row of ``u``, adding 1 to ``occupancy[t, z[t]]`` for every
    token after each sweep from sweep ``burn_in`` on (the online update's expected counts, Eq. 10-11).

    The same draws give the same assignments as ``u.shape[0]`` calls of :func:`gibbs_sweeps` with
    one row each; one call saves the per-sweep round trip from Python.
    """
    n_sweeps, n_tokens = u.shape
    for s in range(n_sweeps):
        gibbs_sweeps(word, mod, doc, z, u[s:s + 1], n_dk, n_wk, n_mk, alpha, pi, w_pi)
        if s >= burn_in:
            for t in range(n_tokens):
                occupancy[t, z[t]] += 1.0


def occupancy_sweeps_reference(word, mod, doc, z, u, burn_in, n_dk, n_wk, n_mk, alpha, pi, w_pi, occupancy):
    """Plain-Python twin of :func:`occupancy_sweeps`."""
    for s in range(u.shape[0]):
        gibbs_sweeps_reference(word, mod, doc, z, u[s:s + 1], n_dk, n_wk, n_mk, alpha, pi, w_pi)
        if s >= burn_in:
            for t in range(u.shape[1]):
                occupancy[t, int(z[t])] += 1.0


# ---------------------------------------------------------------------------
# Sequential initialisation: each token is assigned given the tokens placed
# before it (the first pass of o-LDA / incremental Gibbs), instead of at random
# ---------------------------------------------------------------------------
@njit(cache=True, nogil=True)
def sequential_assign(word, mod, doc, order, z, u, n_dk, n_wk, n_mk, alpha, pi, w_pi):
    """Assign the tokens ``order[0], order[1], ...`` one after the other, adding each to the counts.

    Token ``t`` is drawn from P(z = k) proportional to (N_kj + alpha_k)
    (N_mwk + pi_m) / (N_mk + W_m pi_m) over the counts as they stand (the
    earlier model plus the tokens of this call placed so far), with the
    uniform ``u[i]`` for the i-th token of ``order``. The tokens must not be
    in the counts yet; ``z`` receives their categories.

    Returns the sum over the tokens of log P(token | counts placed before it),
    the left-to-right estimate of log P(tokens | model) (one particle); it is
    exact for a single document whose tokens are all new to it.
    """
    n_topics = n_dk.shape[1]
    cum = np.empty(n_topics)
    alpha_sum = 0.0
    for k in range(n_topics):
        alpha_sum += alpha[k]
    log_evidence = 0.0
    for i in range(order.shape[0]):
        t = order[i]
        w = word[t]
        m = mod[t]
        d = doc[t]
        total = 0.0
        p_m = pi[m]
        wp = w_pi[m]
        for k in range(n_topics):
            total += (n_dk[d, k] + alpha[k]) * (n_wk[w, k] + p_m) / (n_mk[m, k] + wp)
            cum[k] = total
        n_d = 0.0
        for k in range(n_topics):
            n_d += n_dk[d, k]
        log_evidence += np.log(total / (n_d + alpha_sum))
        threshold = u[i] * total
        k_new = n_topics - 1
        for k in range(n_topics):
            if threshold < cum[k]:
                k_new = k
                break
        z[t] = k_new
        n_dk[d, k_new] += 1.0
        n_wk[w, k_new] += 1.0
        n_mk[m, k_new] += 1.0
    return log_evidence


def sequential_assign_reference(word, mod, doc, order, z, u, n_dk, n_wk, n_mk, alpha, pi, w_pi):
    """Plain-Python twin of :func:`sequential_assign`."""
    n_topics = n_dk.shape[1]
    alpha_sum = sum(float(a) for a in alpha)
    log_evidence = 0.0
    for i in range(len(order)):
        t = int(order[i])
        w, m, d = int(word[t]), int(mod[t]), int(doc[t])
        cum = []
        total = 0.0
        for k in range(n_topics):
            total += (float(n_dk[d, k]) + float(alpha[k])) * (float(n_wk[w, k]) + float(pi[m])) \
                / (float(n_mk[m, k]) + float(w_pi[m]))
            cum.append(total)
        n_d = sum(float(n_dk[d, k]) for k in range(n_topics))
        log_evidence += math.log(total / (n_d + alpha_sum))
        threshold = float(u[i]) * total
        k_new = n_topics - 1
        for k in range(n_topics):
            if threshold < cum[k]:
                k_new = k
                break
        z[t] = k_new
        n_dk[d, k_new] += 1.0
        n_wk[w, k_new] += 1.0
        n_mk[m, k_new] += 1.0
    return log_evidence


# ---------------------------------------------------------------------------
# Category proportions of unseen objects with the learned counts fixed (Eq. 8
# of the word-learning paper), averaged over the sweeps after burn-in: a Monte
# Carlo estimate of the integral over theta in Eq. 13 / 14 of the online paper.
# ---------------------------------------------------------------------------
@njit(cache=True, nogil=True)
def infer_theta(word, mod, doc_ptr, z, u, n_wk_fixed, n_mk_fixed, alpha, pi, w_pi,
                n_burn_in, theta_out):
    """Estimate theta of each object independently; ``z`` is updated in place.

    Object ``j`` owns tokens ``doc_ptr[j]:doc_ptr[j + 1]``. Its own assignments
    are added to the fixed training counts (N-bar in Eq. 8) but never leak into
    another object's estimate. ``theta_out`` (J, K) receives the mean of
    (N_kj + alpha_k) / (N_j + sum alpha) over sweeps ``n_burn_in..n_sweeps-1``.
    """
    n_sweeps = u.shape[0]
    n_docs = doc_ptr.shape[0] - 1
    n_topics = n_wk_fixed.shape[1]
    n_mod = n_mk_fixed.shape[0]
    local_wk = np.zeros(n_wk_fixed.shape)
    local_mk = np.zeros((n_mod, n_topics))
    local_dk = np.zeros(n_topics)
    cum = np.empty(n_topics)
    inv = np.empty((n_mod, n_topics))   # 1 / (N-bar_mk + N_mk + W_m pi_m), as in gibbs_sweeps
    alpha_sum = 0.0
    for k in range(n_topics):
        alpha_sum += alpha[k]
    n_kept = n_sweeps - n_burn_in
    for j in range(n_docs):
        start = doc_ptr[j]
        stop = doc_ptr[j + 1]
        for k in range(n_topics):
            local_dk[k] = 0.0
            theta_out[j, k] = 0.0
        for t in range(start, stop):
            local_wk[word[t], z[t]] += 1.0
            local_mk[mod[t], z[t]] += 1.0
            local_dk[z[t]] += 1.0
        n_tok = stop - start
        for m in range(n_mod):
            for k in range(n_topics):
                inv[m, k] = 1.0 / (n_mk_fixed[m, k] + local_mk[m, k] + w_pi[m])
        for s in range(n_sweeps):
            for t in range(start, stop):
                w = word[t]
                m = mod[t]
                k_old = z[t]
                local_dk[k_old] -= 1.0
                local_wk[w, k_old] -= 1.0
                local_mk[m, k_old] -= 1.0
                inv[m, k_old] = 1.0 / (n_mk_fixed[m, k_old] + local_mk[m, k_old] + w_pi[m])
                total = 0.0
                p_m = pi[m]
                for k in range(n_topics):
                    total += (local_dk[k] + alpha[k]) * (n_wk_fixed[w, k] + local_wk[w, k] + p_m) \
                        * inv[m, k]
                    cum[k] = total
                threshold = u[s, t] * total
                k_new = n_topics - 1
                for k in range(n_topics):
                    if threshold < cum[k]:
                        k_new = k
                        break
                z[t] = k_new
                local_dk[k_new] += 1.0
                local_wk[w, k_new] += 1.0
                local_mk[m, k_new] += 1.0
                inv[m, k_new] = 1.0 / (n_mk_fixed[m, k_new] + local_mk[m, k_new] + w_pi[m])
            if s >= n_burn_in:
                for k in range(n_topics):
                    theta_out[j, k] += (local_dk[k] + alpha[k]) / (n_tok + alpha_sum)
        for k in range(n_topics):
            if n_kept > 0:
                theta_out[j, k] /= n_kept
            else:
                theta_out[j, k] = (local_dk[k] + alpha[k]) / (n_tok + alpha_sum)
        # clear only what this object touched, so the next one starts from zero
        for t in range(start, stop):
            for k in range(n_topics):
                local_wk[word[t], k] = 0.0
        for m in range(n_mod):
            for k in range(n_topics):
                local_mk[m, k] = 0.0


def infer_theta_reference(word, mod, doc_ptr, z, u, n_wk_fixed, n_mk_fixed, alpha, pi, w_pi,
                          n_burn_in, theta_out):
    """Plain-Python twin of :func:`infer_theta`."""
    n_sweeps = u.shape[0]
    n_topics = n_wk_fixed.shape[1]
    alpha_sum = 0.0
    for k in range(n_topics):
        alpha_sum += float(alpha[k])
    n_kept = n_sweeps - n_burn_in
    for j in range(len(doc_ptr) - 1):
        start, stop = int(doc_ptr[j]), int(doc_ptr[j + 1])
        local_wk: dict[tuple[int, int], float] = {}
        local_mk: dict[tuple[int, int], float] = {}
        local_dk = [0.0] * n_topics
        acc = [0.0] * n_topics
        for t in range(start, stop):
            key = (int(word[t]), int(z[t]))
            local_wk[key] = local_wk.get(key, 0.0) + 1.0
            key = (int(mod[t]), int(z[t]))
            local_mk[key] = local_mk.get(key, 0.0) + 1.0
            local_dk[int(z[t])] += 1.0
        n_tok = stop - start

        def inverse(m: int, k: int) -> float:
            return 1.0 / (float(n_mk_fixed[m, k]) + local_mk.get((m, k), 0.0) + float(w_pi[m]))

        inv = {(m, k): inverse(m, k) for m in range(n_mk_fixed.shape[0]) for k in range(n_topics)}
        for s in range(n_sweeps):
            for t in range(start, stop):
                w, m, k_old = int(word[t]), int(mod[t]), int(z[t])
                local_dk[k_old] -= 1.0
                local_wk[(w, k_old)] -= 1.0
                local_mk[(m, k_old)] -= 1.0
                inv[(m, k_old)] = inverse(m, k_old)
                cum = []
                total = 0.0
                for k in range(n_topics):
                    total += (local_dk[k] + float(alpha[k])) \
                        * (float(n_wk_fixed[w, k]) + local_wk.get((w, k), 0.0) + float(pi[m])) \
                        * inv[(m, k)]
                    cum.append(total)
                threshold = float(u[s, t]) * total
                k_new = n_topics - 1
                for k in range(n_topics):
                    if threshold < cum[k]:
                        k_new = k
                        break
                z[t] = k_new
                local_dk[k_new] += 1.0
                local_wk[(w, k_new)] = local_wk.get((w, k_new), 0.0) + 1.0
                local_mk[(m, k_new)] = local_mk.get((m, k_new), 0.0) + 1.0
                inv[(m, k_new)] = inverse(m, k_new)
            if s >= n_burn_in:
                for k in range(n_topics):
                    acc[k] += (local_dk[k] + float(alpha[k])) / (n_tok + alpha_sum)
        for k in range(n_topics):
            theta_out[j, k] = acc[k] / n_kept if n_kept > 0 else \
                (local_dk[k] + float(alpha[k])) / (n_tok + alpha_sum)


@njit(cache=True, nogil=True)
def joint_log_likelihood(n_dk, n_wk, n_mk, alpha, pi, offsets):
    """Compiled twin of :func:`graspling.concepts.mlda.joint_log_likelihood` (math.lgamma)."""
    n_topics = n_wk.shape[1]
    ll = 0.0
    for m in range(n_mk.shape[0]):
        w = offsets[m + 1] - offsets[m]
        p = pi[m]
        ll += n_topics * (math.lgamma(w * p) - w * math.lgamma(p))
        for i in range(offsets[m], offsets[m + 1]):
            for k in range(n_topics):
                ll += math.lgamma(n_wk[i, k] + p)
        for k in range(n_topics):
            ll -= math.lgamma(n_mk[m, k] + w * p)
    a_sum = 0.0
    lg_alpha = 0.0
    for k in range(n_topics):
        a_sum += alpha[k]
        lg_alpha += math.lgamma(alpha[k])
    n_docs = n_dk.shape[0]
    ll += n_docs * (math.lgamma(a_sum) - lg_alpha)
    for j in range(n_docs):
        n_j = 0.0
        for k in range(n_topics):
            ll += math.lgamma(n_dk[j, k] + alpha[k])
            n_j += n_dk[j, k]
        ll -= math.lgamma(n_j + a_sum)
    return ll


def count_assignments(word, mod, doc, z, n_docs, n_words, n_mod, n_topics):
    """The count matrices N_kj, N_mwk, N_mk (Eq. 3-4) of a token assignment."""
    n_dk = np.zeros((n_docs, n_topics))
    n_wk = np.zeros((n_words, n_topics))
    n_mk = np.zeros((n_mod, n_topics))
    np.add.at(n_dk, (doc, z), 1.0)
    np.add.at(n_wk, (word, z), 1.0)
    np.add.at(n_mk, (mod, z), 1.0)
    return n_dk, n_wk, n_mk
