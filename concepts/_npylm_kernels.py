"""Compiled kernels of the nested Pitman-Yor language model (see :mod:`graspling.concepts.npylm`).

The whole model lives in flat arrays (:class:`NPYLMState`) so that numba can
work on it without Python objects:

* restaurants (``rest_*``): the character contexts first (the empty context,
  then every context of 1 .. n-1 previous characters, dense), then the word
  unigram restaurant, then one bigram restaurant per previous word;
* a restaurant-dish pair (``pair_*``) holds the customers ``c_hw`` and tables
  ``t_hw`` of one dish in one restaurant and the head of the linked list of
  its tables (``node_*``: table sizes); character pairs are dense, word pairs
  are found through an open-addressing hash of (restaurant, word);
* discounts ``disc`` and strengths ``conc`` per depth: character depths
  0 .. n-1, then the word unigram (n) and bigram (n + 1) depths.

Seating follows the Chinese restaurant process of the hierarchical Pitman-Yor
process exactly (Teh 2006): a customer joins table k with probability
proportional to ``size_k - d`` or opens a table with probability proportional
to ``(theta + d t_h) p_parent``, and a new table sends a customer to the parent
restaurant. A new table in the word unigram restaurant sends the word's
characters (and the end-of-word mark) to the character HPYLM: the nesting of
NPYLM (Mochihashi et al. 2009).

Randomness comes from numba's own generator, seeded by :func:`seed`; run
with ``NUMBA_DISABLE_JIT=1`` the same code is plain Python (the benchmark's
reference) and draws from NumPy's global generator.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit

NPYLMState = namedtuple("NPYLMState", [
    "rest_c", "rest_t", "rest_depth",          # restaurants
    "pair_c", "pair_t", "pair_head", "pair_rest",  # restaurant-dish pairs
    "node_size", "node_next", "free",           # table pool, free[0] = head of the free list
    "hkeys", "hvals", "n_pairs",                # word-pair hash, n_pairs[0] = next pair index
    "disc", "conc", "lam", "len_prob",          # parameters; lam[0] Poisson mean; p(k | chars)
    "word_ptr", "word_chars",                   # characters of every word id
    "dims",                                     # [A, n, n_char_ctx, n_char_pairs, max_len]
])

BOS = 0   # word id of the sentence start (context only)
EOS = 1   # word id of the sentence end
_EMPTY = -1


@njit(cache=True)
def seed(value):
    np.random.seed(value)


# ---------------------------------------------------------------------------
# Hash of word pairs
# ---------------------------------------------------------------------------
@njit(cache=True, inline="always")
def _slot(r, w, mask):
    # r, w < 2**31: the products stay below 2**52, the same in numba and Python
    return (r * 1000003 + w * 7919) & mask


@njit(cache=True, inline="always")
def _probe(st, r, w):
    """The hash slot of word ``w`` in restaurant ``r``: its own, or the empty one
    where it would go."""
    mask = st.hkeys.shape[0] - 1
    key = (r << 32) | w
    i = _slot(r, w, mask)
    while st.hkeys[i] != _EMPTY and st.hkeys[i] != key:
        i = (i + 1) & mask
    return i


@njit(cache=True)
def find_pair(st, r, w):
    """Pair index of word ``w`` in restaurant ``r``, or -1."""
    i = _probe(st, r, w)
    return st.hvals[i] if st.hkeys[i] != _EMPTY else -1


@njit(cache=True)
def get_pair(st, r, w):
    """Pair index of word ``w`` in restaurant ``r``, created when new."""
    i = _probe(st, r, w)
    if st.hkeys[i] != _EMPTY:
        return st.hvals[i]
    idx = st.n_pairs[0]
    st.n_pairs[0] = idx + 1
    st.hkeys[i] = (r << 32) | w
    st.hvals[i] = idx
    st.pair_rest[idx] = r
    return idx


@njit(cache=True)
def rehash(hkeys, hvals, new_keys, new_vals):
    """Move every key of one hash table into a larger, empty one."""
    mask = new_keys.shape[0] - 1
    for j in range(hkeys.shape[0]):
        key = hkeys[j]
        if key == _EMPTY:
            continue
        r = key >> 32
        w = key & 0xFFFFFFFF
        i = _slot(r, w, mask)
        while new_keys[i] != _EMPTY:
            i = (i + 1) & mask
        new_keys[i] = key
        new_vals[i] = hvals[j]


# ---------------------------------------------------------------------------
# Chinese restaurant seating
# ---------------------------------------------------------------------------
@njit(cache=True)
def add_customer(st, pair, r, p_parent):
    """Seat one customer of ``pair`` in restaurant ``r``; True when a new table was opened."""
    depth = st.rest_depth[r]
    d = st.disc[depth]
    th = st.conc[depth]
    new_w = (th + d * st.rest_t[r]) * p_parent
    total = (st.pair_c[pair] - d * st.pair_t[pair]) + new_w
    u = np.random.random() * total
    node = st.pair_head[pair]
    while node != -1:
        u -= st.node_size[node] - d
        if u < 0.0:
            st.node_size[node] += 1
            st.pair_c[pair] += 1
            st.rest_c[r] += 1
            return False
        node = st.node_next[node]
    node = st.free[0]
    st.free[0] = st.node_next[node]
    st.node_size[node] = 1
    st.node_next[node] = st.pair_head[pair]
    st.pair_head[pair] = node
    st.pair_c[pair] += 1
    st.pair_t[pair] += 1
    st.rest_c[r] += 1
    st.rest_t[r] += 1
    return True


@njit(cache=True)
def remove_customer(st, pair, r):
    """Remove one customer of ``pair`` (a table drawn by its size); True when its table closed."""
    u = np.random.random() * st.pair_c[pair]
    prev = -1
    node = st.pair_head[pair]
    while True:
        u -= st.node_size[node]
        if u < 0.0 or st.node_next[node] == -1:
            break
        prev = node
        node = st.node_next[node]
    st.node_size[node] -= 1
    st.pair_c[pair] -= 1
    st.rest_c[r] -= 1
    if st.node_size[node] > 0:
        return False
    if prev == -1:
        st.pair_head[pair] = st.node_next[node]
    else:
        st.node_next[prev] = st.node_next[node]
    st.node_next[node] = st.free[0]
    st.free[0] = node
    st.pair_t[pair] -= 1
    st.rest_t[r] -= 1
    return True


@njit(cache=True, inline="always")
def _predictive(st, pair_c, pair_t, r, p_parent):
    # Eq. 10 of the word paper: (c_hw - d t_hw) / (theta + c_h) + (theta + d t_h) / (theta + c_h) p(w | h')
    cr = st.rest_c[r]
    if cr == 0:
        return p_parent
    depth = st.rest_depth[r]
    d = st.disc[depth]
    th = st.conc[depth]
    return (pair_c - d * pair_t + (th + d * st.rest_t[r]) * p_parent) / (th + cr)


# ---------------------------------------------------------------------------
# The character HPYLM
# ---------------------------------------------------------------------------
@njit(cache=True)
def char_contexts(chars, start, pos, A, n, out):
    """Restaurant ids of the contexts (0 .. n-1 previous characters) of position ``pos``.

    ``chars[start:pos]`` are the word's characters before ``pos``; positions
    before the word's start are the beginning-of-word symbol ``A``.
    """
    C = A + 1
    out[0] = 0
    offset = 1
    code = 0
    mult = 1
    for level in range(1, n):
        q = pos - level
        prev = chars[q] if q >= start else A
        code += prev * mult
        out[level] = offset + code
        offset += mult * C
        mult *= C


@njit(cache=True)
def char_chain(st, ctxs, dish, probs):
    """p(dish | context) at every level (root first) into ``probs``; returns the deepest."""
    A = st.dims[0]
    n = st.dims[1]
    p = 1.0 / (A + 1)
    for level in range(n):
        r = ctxs[level]
        pair = r * (A + 1) + dish
        p = _predictive(st, st.pair_c[pair], st.pair_t[pair], r, p)
        probs[level] = p
    return p


@njit(cache=True)
def _char_step(st, chars, start, pos, dish, ctxs, probs):
    char_contexts(chars, start, pos, st.dims[0], st.dims[1], ctxs)
    return char_chain(st, ctxs, dish, probs)


@njit(cache=True)
def add_word_chars(st, w, ctxs, probs):
    A = st.dims[0]
    n = st.dims[1]
    a = st.word_ptr[w]
    b = st.word_ptr[w + 1]
    for pos in range(a, b + 1):
        dish = st.word_chars[pos] if pos < b else A
        _char_step(st, st.word_chars, a, pos, dish, ctxs, probs)
        level = n - 1
        while level >= 0:
            r = ctxs[level]
            parent = probs[level - 1] if level > 0 else 1.0 / (A + 1)
            if not add_customer(st, r * (A + 1) + dish, r, parent):
                break
            level -= 1


@njit(cache=True)
def remove_word_chars(st, w, ctxs):
    A = st.dims[0]
    n = st.dims[1]
    a = st.word_ptr[w]
    b = st.word_ptr[w + 1]
    for pos in range(a, b + 1):
        dish = st.word_chars[pos] if pos < b else A
        char_contexts(st.word_chars, a, pos, A, n, ctxs)
        level = n - 1
        while level >= 0:
            r = ctxs[level]
            if not remove_customer(st, r * (A + 1) + dish, r):
                break
            level -= 1


@njit(cache=True)
def word_base(st, w, ctxs, probs):
    """G0(w): the character HPYLM's probability of the word with the Poisson length correction.

    p(c_1..c_k, EOW) Po(k; lambda) / p(k | chars) (Mochihashi et al. 2009, Sect. 4.3).
    """
    A = st.dims[0]
    a = st.word_ptr[w]
    b = st.word_ptr[w + 1]
    k = b - a
    if k == 0:   # EOS
        return 1.0 / (A + 1)
    p = 1.0
    for pos in range(a, b + 1):
        dish = st.word_chars[pos] if pos < b else A
        p *= _char_step(st, st.word_chars, a, pos, dish, ctxs, probs)
    return p * _length_correction(st, k)


@njit(cache=True, inline="always")
def _length_correction(st, k):
    if k >= st.len_prob.shape[0] or st.len_prob[k] <= 0.0:
        return 1.0
    lam = st.lam[0]
    log_po = k * math.log(lam) - lam - math.lgamma(k + 1.0)
    return math.exp(log_po) / st.len_prob[k]


@njit(cache=True)
def update_length_distribution(st):
    """p(k | character HPYLM) for k = 1 .. max_len, exactly, by a forward pass over the n-1-character states."""
    A = st.dims[0]
    n = st.dims[1]
    C = A + 1
    n_states = 1
    for _ in range(n - 1):
        n_states *= C
    mass = np.zeros(n_states)
    nxt = np.zeros(n_states)
    # state code: sum_l prev_l C^(l-1), prev_1 the last character; all BOW at the start
    start = 0
    mult = 1
    for _ in range(n - 1):
        start += A * mult
        mult *= C
    mass[start] = 1.0
    ctxs = np.zeros(n, dtype=np.int64)
    probs = np.zeros(n)
    top = C ** (n - 2) if n >= 2 else 1
    st.len_prob[:] = 0.0
    for k in range(st.len_prob.shape[0]):
        nxt[:] = 0.0
        for s in range(n_states):
            m = mass[s]
            if m == 0.0:
                continue
            # the contexts of this state at every level
            ctxs[0] = 0
            offset = 1
            mlt = 1
            for level in range(1, n):
                code = s % (mlt * C)
                ctxs[level] = offset + code
                offset += mlt * C
                mlt *= C
            if k > 0:
                st.len_prob[k] += m * char_chain(st, ctxs, A, probs)
            if k + 1 < st.len_prob.shape[0]:
                for c in range(A):
                    p = char_chain(st, ctxs, c, probs)
                    # the new character becomes the last one; the oldest drops out
                    ns = c + C * (s % top) if n > 1 else 0
                    nxt[ns] += m * p
        mass, nxt = nxt, mass
    return st.len_prob


# ---------------------------------------------------------------------------
# The word bigram HPYLM
# ---------------------------------------------------------------------------
@njit(cache=True)
def unigram_probability(st, w, g0):
    r = st.dims[2]
    pair = find_pair(st, r, w)
    if pair < 0:
        return _predictive(st, 0, 0, r, g0)
    return _predictive(st, st.pair_c[pair], st.pair_t[pair], r, g0)


@njit(cache=True)
def bigram_probability(st, u, w, p_uni):
    r = st.dims[2] + 1 + u
    if st.rest_c[r] == 0:
        return p_uni
    pair = find_pair(st, r, w)
    if pair < 0:
        return _predictive(st, 0, 0, r, p_uni)
    return _predictive(st, st.pair_c[pair], st.pair_t[pair], r, p_uni)


@njit(cache=True)
def word_probability(st, u, w):
    """p(w | u) of the nested model, from scratch (for tests and the plain reference)."""
    n = st.dims[1]
    ctxs = np.zeros(n, dtype=np.int64)
    probs = np.zeros(n)
    g0 = word_base(st, w, ctxs, probs)
    return bigram_probability(st, u, w, unigram_probability(st, w, g0))


@njit(cache=True)
def word_bases(st, ids, out):
    """G0 of every word in ``ids`` (``word_base``), written into ``out``."""
    n = st.dims[1]
    ctxs = np.zeros(n, dtype=np.int64)
    probs = np.zeros(n)
    for i in range(ids.shape[0]):
        out[i] = word_base(st, ids[i], ctxs, probs)
    return out


@njit(cache=True)
def add_word(st, u, w, ctxs, probs):
    uni = st.dims[2]
    g0 = word_base(st, w, ctxs, probs)
    p_uni = unigram_probability(st, w, g0)
    r = uni + 1 + u
    if add_customer(st, get_pair(st, r, w), r, p_uni):
        if add_customer(st, get_pair(st, uni, w), uni, g0):
            if w > EOS:
                add_word_chars(st, w, ctxs, probs)


@njit(cache=True)
def remove_word(st, u, w, ctxs):
    uni = st.dims[2]
    r = uni + 1 + u
    if remove_customer(st, find_pair(st, r, w), r):
        if remove_customer(st, find_pair(st, uni, w), uni):
            if w > EOS:
                remove_word_chars(st, w, ctxs)


# ---------------------------------------------------------------------------
# The lattice: forward filtering, backward sampling, Viterbi
# ---------------------------------------------------------------------------
@njit(cache=True)
def _word_id(sub_ids, base, L, i, k):
    return sub_ids[base + i * L + k - 1]


@njit(cache=True)
def lattice_unigrams(st, chars, c0, N, sub_ids, base, L, puni, ctxs, probs):
    """p(w) under the unigram restaurant for every substring ``w`` = s[i:i+k], k <= L."""
    A = st.dims[0]
    for i in range(N):
        prefix = 1.0
        for k in range(1, min(L, N - i) + 1):
            pos = c0 + i + k - 1
            prefix *= _char_step(st, chars, c0 + i, pos, chars[pos], ctxs, probs)
            p_eow = _char_step(st, chars, c0 + i, pos + 1, A, ctxs, probs)
            g0 = prefix * p_eow * _length_correction(st, k)
            puni[i, k] = unigram_probability(st, _word_id(sub_ids, base, L, i, k), g0)


@njit(cache=True)
def forward(st, N, sub_ids, base, L, puni, alpha, log_scale):
    """Forward filtering: alpha[t, k] = p(s[:t], last word s[t-k:t]) / Z_t (rows scaled to sum 1).

    ``log_scale[t]`` = log Z_t, so the true forward variable is
    ``alpha[t, k] * exp(log_scale[t])``; ``log_scale[N]`` plus the end term is
    the sentence's log-likelihood.
    """
    log_scale[0] = 0.0
    for t in range(1, N + 1):
        total = 0.0
        for k in range(1, min(L, t) + 1):
            i = t - k
            w = _word_id(sub_ids, base, L, i, k)
            if i == 0:
                a = bigram_probability(st, BOS, w, puni[i, k]) * math.exp(-log_scale[t - 1])
            else:
                a = 0.0
                for j in range(1, min(L, i) + 1):
                    a += alpha[i, j] * bigram_probability(
                        st, _word_id(sub_ids, base, L, i - j, j), w, puni[i, k])
                # bring row i's scale to row t-1's
                a *= math.exp(log_scale[i] - log_scale[t - 1])
            alpha[t, k] = a
            total += a
        for k in range(1, min(L, t) + 1):
            alpha[t, k] /= total
        log_scale[t] = log_scale[t - 1] + math.log(total)


@njit(cache=True)
def _eos_unigram(st, ctxs, probs):
    return unigram_probability(st, EOS, word_base(st, EOS, ctxs, probs))


@njit(cache=True)
def backward_sample(st, N, sub_ids, base, L, puni, alpha, p_eos_uni, lengths, weights):
    """Sample the word lengths of one segmentation (last word first); returns the word count."""
    t = N
    nxt = EOS
    nxt_uni = p_eos_uni
    m = 0
    while t > 0:
        total = 0.0
        K = min(L, t)
        for k in range(1, K + 1):
            w = _word_id(sub_ids, base, L, t - k, k)
            weights[k] = alpha[t, k] * bigram_probability(st, w, nxt, nxt_uni)
            total += weights[k]
        u = np.random.random() * total
        k = K
        for kk in range(1, K + 1):
            u -= weights[kk]
            if u < 0.0:
                k = kk
                break
        lengths[m] = k
        m += 1
        nxt = _word_id(sub_ids, base, L, t - k, k)
        nxt_uni = puni[t - k, k]
        t -= k
    # reverse into sentence order
    for a in range(m // 2):
        tmp = lengths[a]
        lengths[a] = lengths[m - 1 - a]
        lengths[m - 1 - a] = tmp
    return m


@njit(cache=True)
def viterbi(st, N, sub_ids, base, L, puni, p_eos_uni, score, back, lengths):
    """The most probable segmentation's word lengths into ``lengths``; returns (count, log p)."""
    for t in range(1, N + 1):
        for k in range(1, min(L, t) + 1):
            i = t - k
            w = _word_id(sub_ids, base, L, i, k)
            if i == 0:
                score[t, k] = math.log(bigram_probability(st, BOS, w, puni[i, k]))
                back[t, k] = 0
            else:
                best = -np.inf
                arg = 1
                for j in range(1, min(L, i) + 1):
                    v = score[i, j] + math.log(bigram_probability(
                        st, _word_id(sub_ids, base, L, i - j, j), w, puni[i, k]))
                    if v > best:
                        best = v
                        arg = j
                score[t, k] = best
                back[t, k] = arg
    best = -np.inf
    k = 1
    for kk in range(1, min(L, N) + 1):
        v = score[N, kk] + math.log(bigram_probability(st, _word_id(sub_ids, base, L, N - kk, kk),
                                                       EOS, p_eos_uni))
        if v > best:
            best = v
            k = kk
    m = 0
    t = N
    while t > 0:
        lengths[m] = k
        m += 1
        prev = back[t, k]
        t -= k
        k = prev
    for a in range(m // 2):
        tmp = lengths[a]
        lengths[a] = lengths[m - 1 - a]
        lengths[m - 1 - a] = tmp
    return m, best


# ---------------------------------------------------------------------------
# Sentences in and out of the model, and the blocked Gibbs sweep
# ---------------------------------------------------------------------------
@njit(cache=True)
def _sentence_words(sub_ids, base, L, seg, s0, m, out):
    t = 0
    for a in range(m):
        k = seg[s0 + a]
        out[a] = _word_id(sub_ids, base, L, t, k)
        t += k


@njit(cache=True)
def add_sentence(st, sub_ids, base, L, seg, s0, m, words, ctxs, probs):
    _sentence_words(sub_ids, base, L, seg, s0, m, words)
    u = BOS
    for a in range(m):
        add_word(st, u, words[a], ctxs, probs)
        u = words[a]
    add_word(st, u, EOS, ctxs, probs)


@njit(cache=True)
def remove_sentence(st, sub_ids, base, L, seg, s0, m, words, ctxs):
    _sentence_words(sub_ids, base, L, seg, s0, m, words)
    u = BOS
    for a in range(m):
        remove_word(st, u, words[a], ctxs)
        u = words[a]
    remove_word(st, u, EOS, ctxs)


@njit(cache=True)
def gibbs_sweep(st, chars, sent_ptr, sub_ids, sub_ptr, seg, seg_n, order, L):
    """One blocked Gibbs sweep over the sentences in ``order``.

    Each sentence's words are removed from the model, a new segmentation is
    drawn from p(w | s, rest) by forward filtering and backward sampling, and
    its words are added back. A sentence with ``seg_n == 0`` has no
    segmentation yet (it is only added). ``seg[sent_ptr[s]:]`` holds the word
    lengths of sentence s.
    """
    n = st.dims[1]
    maxn = 1
    for s in order:
        maxn = max(maxn, sent_ptr[s + 1] - sent_ptr[s])
    puni = np.zeros((maxn, L + 1))
    alpha = np.zeros((maxn + 1, L + 1))
    log_scale = np.zeros(maxn + 1)
    weights = np.zeros(L + 1)
    words = np.zeros(maxn + 1, dtype=np.int64)
    lengths = np.zeros(maxn + 1, dtype=np.int64)
    ctxs = np.zeros(n, dtype=np.int64)
    probs = np.zeros(n)
    for s in order:
        c0 = sent_ptr[s]
        N = sent_ptr[s + 1] - c0
        base = sub_ptr[s]
        if seg_n[s] > 0:
            remove_sentence(st, sub_ids, base, L, seg, c0, seg_n[s], words, ctxs)
        lattice_unigrams(st, chars, c0, N, sub_ids, base, L, puni, ctxs, probs)
        forward(st, N, sub_ids, base, L, puni, alpha, log_scale)
        m = backward_sample(st, N, sub_ids, base, L, puni, alpha, _eos_unigram(st, ctxs, probs),
                            lengths, weights)
        for a in range(m):
            seg[c0 + a] = lengths[a]
        seg_n[s] = m
        add_sentence(st, sub_ids, base, L, seg, c0, m, words, ctxs, probs)


@njit(cache=True)
def remove_sentences(st, sent_ptr, sub_ids, sub_ptr, seg, seg_n, which, L):
    n = st.dims[1]
    maxn = 1
    for s in which:
        maxn = max(maxn, sent_ptr[s + 1] - sent_ptr[s])
    words = np.zeros(maxn + 1, dtype=np.int64)
    ctxs = np.zeros(n, dtype=np.int64)
    for s in which:
        if seg_n[s] > 0:
            remove_sentence(st, sub_ids, sub_ptr[s], L, seg, sent_ptr[s], seg_n[s], words, ctxs)
            seg_n[s] = 0


@njit(cache=True)
def viterbi_segment(st, chars, sent_ptr, sub_ids, sub_ptr, which, L, out_seg, out_n, out_logp):
    """Viterbi segmentations of sentences ``which`` under the current model (unchanged)."""
    n = st.dims[1]
    maxn = 1
    for s in which:
        maxn = max(maxn, sent_ptr[s + 1] - sent_ptr[s])
    puni = np.zeros((maxn, L + 1))
    score = np.zeros((maxn + 1, L + 1))
    back = np.zeros((maxn + 1, L + 1), dtype=np.int64)
    lengths = np.zeros(maxn + 1, dtype=np.int64)
    ctxs = np.zeros(n, dtype=np.int64)
    probs = np.zeros(n)
    p_eos = _eos_unigram(st, ctxs, probs)
    for s in which:
        c0 = sent_ptr[s]
        N = sent_ptr[s + 1] - c0
        lattice_unigrams(st, chars, c0, N, sub_ids, sub_ptr[s], L, puni, ctxs, probs)
        m, lp = viterbi(st, N, sub_ids, sub_ptr[s], L, puni, p_eos, score, back, lengths)
        for a in range(m):
            out_seg[c0 + a] = lengths[a]
        out_n[s] = m
        out_logp[s] = lp


@njit(cache=True)
def sample_segment(st, chars, sent_ptr, sub_ids, sub_ptr, s, L, n_samples, out):
    """``n_samples`` segmentations of sentence ``s`` drawn from the lattice, the model unchanged.

    ``out[i, :N]`` gets 1 where a word ends at that position (the last one always).
    """
    n = st.dims[1]
    c0 = sent_ptr[s]
    N = sent_ptr[s + 1] - c0
    puni = np.zeros((N, L + 1))
    alpha = np.zeros((N + 1, L + 1))
    log_scale = np.zeros(N + 1)
    weights = np.zeros(L + 1)
    lengths = np.zeros(N + 1, dtype=np.int64)
    ctxs = np.zeros(n, dtype=np.int64)
    probs = np.zeros(n)
    lattice_unigrams(st, chars, c0, N, sub_ids, sub_ptr[s], L, puni, ctxs, probs)
    forward(st, N, sub_ids, sub_ptr[s], L, puni, alpha, log_scale)
    p_eos = _eos_unigram(st, ctxs, probs)
    for i in range(n_samples):
        m = backward_sample(st, N, sub_ids, sub_ptr[s], L, puni, alpha, p_eos, lengths, weights)
        t = 0
        for a in range(m):
            t += lengths[a]
            out[i, t - 1] = 1
    return log_scale[N]


@njit(cache=True)
def forward_table(st, chars, sent_ptr, sub_ids, sub_ptr, s, L, alpha, log_scale):
    """Forward variables of one sentence (for tests against the plain reference)."""
    n = st.dims[1]
    c0 = sent_ptr[s]
    N = sent_ptr[s + 1] - c0
    puni = np.zeros((N, L + 1))
    ctxs = np.zeros(n, dtype=np.int64)
    probs = np.zeros(n)
    lattice_unigrams(st, chars, c0, N, sub_ids, sub_ptr[s], L, puni, ctxs, probs)
    forward(st, N, sub_ids, sub_ptr[s], L, puni, alpha, log_scale)


# ---------------------------------------------------------------------------
# Hyperparameters
# ---------------------------------------------------------------------------
@njit(cache=True)
def sample_hyperparameters(st, a_d, b_d, a_th, b_th):
    """Discount and strength of every depth by Teh's (2006) auxiliary-variable sampler."""
    D = st.disc.shape[0]
    s1my = np.zeros(D)   # sum of (1 - y_ui)
    sy = np.zeros(D)     # sum of y_ui
    s1mz = np.zeros(D)   # sum of (1 - z_uwkj)
    slogx = np.zeros(D)  # sum of log x_u
    for r in range(st.rest_c.shape[0]):
        t = st.rest_t[r]
        c = st.rest_c[r]
        if c == 0:
            continue
        depth = st.rest_depth[r]
        d = st.disc[depth]
        th = st.conc[depth]
        for i in range(1, t):
            if np.random.random() < th / (th + d * i):
                sy[depth] += 1.0
            else:
                s1my[depth] += 1.0
        if c >= 2:
            x = np.random.beta(th + 1.0, c - 1.0)
            slogx[depth] += math.log(max(x, 1e-300))
    for pair in range(st.n_pairs[0]):
        if st.pair_c[pair] < 2:
            continue
        depth = st.rest_depth[st.pair_rest[pair]]
        d = st.disc[depth]
        node = st.pair_head[pair]
        while node != -1:
            for j in range(1, st.node_size[node]):
                # z = 1 with probability (j - 1) / (j - d)
                if np.random.random() >= (j - 1.0) / (j - d):
                    s1mz[depth] += 1.0
            node = st.node_next[node]
    for depth in range(D):
        st.disc[depth] = min(max(np.random.beta(a_d + s1my[depth], b_d + s1mz[depth]), 1e-4),
                             1.0 - 1e-4)
        st.conc[depth] = max(np.random.gamma(a_th + sy[depth], 1.0 / (b_th - slogx[depth])), 1e-4)


@njit(cache=True)
def unigram_table_lengths(st):
    """(sum of word lengths over the unigram restaurant's tables, number of those tables)."""
    uni = st.dims[2]
    total = 0.0
    tables = 0.0
    mask = st.hkeys.shape[0] - 1
    for i in range(mask + 1):
        key = st.hkeys[i]
        if key == _EMPTY or (key >> 32) != uni:
            continue
        w = key & 0xFFFFFFFF
        if w <= EOS:
            continue
        pair = st.hvals[i]
        t = st.pair_t[pair]
        if t > 0:
            total += t * (st.word_ptr[w + 1] - st.word_ptr[w])
            tables += t
    return total, tables


@njit(cache=True)
def add_sentences(st, sent_ptr, sub_ids, sub_ptr, seg, seg_n, which, L):
    """Add the given segmentations (``seg``/``seg_n``) of sentences ``which`` to the model."""
    n = st.dims[1]
    maxn = 1
    for s in which:
        maxn = max(maxn, sent_ptr[s + 1] - sent_ptr[s])
    words = np.zeros(maxn + 1, dtype=np.int64)
    ctxs = np.zeros(n, dtype=np.int64)
    probs = np.zeros(n)
    for s in which:
        add_sentence(st, sub_ids, sub_ptr[s], L, seg, sent_ptr[s], seg_n[s], words, ctxs, probs)
