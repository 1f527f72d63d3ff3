"""NPYLM: the compiled lattice against the plain reference, sampling, Viterbi, learning, bad input."""

from __future__ import annotations

import collections
import doctest
import importlib
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from graspling.concepts import _npylm_kernels as K
from graspling.concepts import _npylm_reference as R
from graspling.concepts.npylm import NPYLM, OnlineNPYLM
from graspling.concepts.phonemes import EmptyUtterance, PhonemeInventory, UnknownPhoneme
from graspling.errors import InvalidConfig, InvalidInput, NotFitted

WORDS = ["kupu", "redo", "bokusu", "isu", "sofuto"]
CORPUS = [a + b + c for a in WORDS for b in WORDS for c in WORDS if len({a, b, c}) == 3]


@pytest.fixture(scope="module")
def model():
    return NPYLM(max_word_length=5, n_iter=3, random_state=0).fit(CORPUS)


def _prob(model):
    return lambda w, prev: model.word_probability(w, prev)


def _forward(model, text, L):
    s = int(model._query([text])[0])
    alpha = np.zeros((len(text) + 1, L + 1))
    log_scale = np.zeros(len(text) + 1)
    K.forward_table(model._state, model._chars_flat, model._sent_ptr, model._sub_flat,
                    model._sub_ptr, s, L, alpha, log_scale)
    model._forget_queries(np.array([s]))
    return alpha, log_scale


def test_forward_matches_the_plain_reference(model):
    text = "kupuisuredo"
    alpha, log_scale = _forward(model, text, 5)
    ref = R.forward_reference(text, 5, _prob(model))
    for (t, k), value in ref.items():
        assert alpha[t, k] * math.exp(log_scale[t]) == pytest.approx(value, rel=1e-9)


phoneme_strings = st.text(alphabet="kupiso", min_size=1, max_size=7)


@settings(max_examples=25, deadline=None)
@given(text=phoneme_strings)
def test_viterbi_is_the_brute_force_maximum(model, text):
    (words,), logp = model.segment_with_scores([text])
    best, best_logp = R.viterbi_reference(text, 5, _prob(model))
    assert "".join(words) == text
    assert logp[0] == pytest.approx(best_logp, rel=1e-9, abs=1e-9)
    assert R.segmentation_log_prob(words, _prob(model)) == pytest.approx(best_logp, rel=1e-9)


@settings(max_examples=25, deadline=None)
@given(text=st.text(alphabet="aeioukstnr", min_size=1, max_size=30))
def test_every_sampled_segmentation_concatenates_back(model, text):
    for words in model.sample_segmentations(text, 5):
        assert "".join(words) == text
        assert all(1 <= len(w) <= 5 for w in words)


def test_backward_samples_follow_the_exact_posterior():
    # a barely trained model and phonemes it never heard, so that many segmentations have mass
    m = NPYLM(max_word_length=3, n_iter=1, random_state=1).fit(["kupuisu", "isukupu", "kuisu"])
    text = "aeoia"
    segs = list(R.segmentations(text, 3))
    lp = np.array([R.segmentation_log_prob(ws, _prob(m)) for ws in segs])
    p = np.exp(lp - lp.max())
    p /= p.sum()
    n = 20000
    counts = collections.Counter(tuple(ws) for ws in m.sample_segmentations(text, n))
    observed = np.array([counts[tuple(ws)] for ws in segs]) / n
    assert sum(counts.values()) == n and set(counts) <= {tuple(ws) for ws in segs}
    assert p.max() < 0.9 and (p > 0.02).sum() >= 4     # the check is not about one sure answer
    # every frequency within 4.5 standard errors of its probability
    se = np.sqrt(p * (1 - p) / n) + 1e-4
    assert np.all(np.abs(observed - p) < 4.5 * se)


def test_length_distribution_is_the_character_models():
    m = NPYLM(max_word_length=4, char_order=2, n_iter=2, random_state=0).fit(CORPUS)
    inv = m.inventory_
    st_ = m._state
    ctxs, probs = np.zeros(2, np.int64), np.zeros(2)

    def p_chars(word):
        codes = inv.encode(word)
        p = 1.0
        for pos in range(len(codes) + 1):
            dish = codes[pos] if pos < len(codes) else inv.size
            K.char_contexts(codes, 0, pos, inv.size, 2, ctxs)
            p *= K.char_chain(st_, ctxs, dish, probs)
        return p

    import itertools
    for k in (1, 2):
        total = sum(p_chars("".join(t)) for t in itertools.product(inv.phonemes, repeat=k))
        assert st_.len_prob[k] == pytest.approx(total, rel=1e-9)


def test_counts_stay_consistent_after_sweeps(model):
    st_ = model._state
    n = int(st_.n_pairs[0])
    # customers of every pair = the sizes of its tables; restaurant totals = sums over its pairs
    for pair in range(n):
        sizes, node = [], st_.pair_head[pair]
        while node != -1:
            sizes.append(st_.node_size[node])
            node = st_.node_next[node]
        assert sum(sizes) == st_.pair_c[pair] and len(sizes) == st_.pair_t[pair]
        assert all(s > 0 for s in sizes)
    rc = np.bincount(st_.pair_rest[:n], weights=st_.pair_c[:n], minlength=st_.rest_c.shape[0])
    assert np.array_equal(rc, st_.rest_c)
    # every word token is one customer of a bigram restaurant: sum of words + EOS per sentence
    uni = int(model._dims[2])
    tokens = sum(len(s) + 1 for s in model.segmentations_)
    assert st_.rest_c[uni + 1:].sum() == tokens


def test_learns_the_words_of_a_small_corpus():
    m = NPYLM(max_word_length=8, n_iter=20, random_state=0).fit(CORPUS)
    assert m.segment(["kupuisusofuto", "redobokusu"]) == [["kupu", "isu", "sofuto"], ["redo", "bokusu"]]
    assert m.n_iter_ == 20


def test_same_seed_same_segmentations():
    a = NPYLM(max_word_length=6, n_iter=5, random_state=3).fit(CORPUS).segmentations_
    b = NPYLM(max_word_length=6, n_iter=5, random_state=3).fit(CORPUS).segmentations_
    assert a == b


def test_online_holds_the_window_and_keeps_old_words():
    m = OnlineNPYLM(max_word_length=6, window=10, sweeps_per_utterance=2, random_state=0)
    m.partial_fit(CORPUS[:25])
    assert m._held == list(range(15, 25))
    assert len(m.segmentations_) == 25
    uni = int(m._dims[2])
    tokens = sum(len(s) + 1 for s in m.segmentations_)
    assert m._state.rest_c[uni + 1:].sum() == tokens   # utterances out of the window still count
    assert all("".join(ws) == t for ws, t in zip(m.segmentations_, CORPUS[:25]))


def test_bad_input_is_named():
    with pytest.raises(EmptyUtterance):
        NPYLM(n_iter=1).fit(["kupu", ""])
    with pytest.raises(EmptyUtterance):
        NPYLM(n_iter=1).fit([])
    with pytest.raises(UnknownPhoneme, match="outside the phoneme inventory"):
        NPYLM(n_iter=1).fit(["kupu", "cup"])
    with pytest.raises(InvalidConfig, match="max_word_length"):
        NPYLM(max_word_length=0).fit(["kupu"])
    with pytest.raises(InvalidConfig):
        OnlineNPYLM(window=0).partial_fit(["kupu"])
    with pytest.raises(NotFitted):
        NPYLM().segment(["kupu"])
    with pytest.raises(InvalidInput, match="does not split"):
        NPYLM(max_word_length=4, n_iter=0).fit(["kupuisu"], init=[["kupu", "is"]])
    m = NPYLM(max_word_length=4, n_iter=1, random_state=0).fit(["kupuisu"])
    with pytest.raises(UnknownPhoneme):
        m.segment(["kupuxl"])


def test_another_inventory_is_used_throughout():
    inv = PhonemeInventory("abc", similar=("ab",))
    m = NPYLM(max_word_length=3, n_iter=3, inventory=inv, random_state=0).fit(["abcabc", "cab"])
    assert all("".join(ws) == t for ws, t in zip(m.segmentations_, ["abcabc", "cab"]))
    with pytest.raises(UnknownPhoneme):
        m.segment(["kupu"])


@pytest.mark.parametrize("name", ["graspling.concepts.npylm", "graspling.concepts.phonemes",
                                  "graspling.concepts.word_voting", "graspling.evaluation.speech"])
def test_docstring_examples(name):
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0


def test_capacity_keeps_ahead_of_the_pairs_sweeps_create():
    m = NPYLM(max_word_length=6, n_iter=40, random_state=2).fit(CORPUS)
    st_ = m._state
    word_pairs = int(st_.n_pairs[0]) - int(m._dims[3])
    assert st_.n_pairs[0] <= st_.pair_c.shape[0]
    assert (st_.hkeys != -1).sum() == word_pairs <= st_.hkeys.shape[0] // 2
    assert st_.rest_c.shape[0] >= int(m._dims[2]) + 1 + len(m._words)


def test_base_probability_is_the_base_measure_of_unseen_words():
    # for a word no table serves, p(w | start) = (a constant of the model) x G0(w): the ratio is
    # the same for every unseen word, whatever its length and letters
    m = NPYLM(max_word_length=4, n_iter=5, random_state=0).fit(["kupuisu", "isukupu", "kuisu"] * 3)
    unseen = ["rerere", "to", "naaaaaaa", "b"]
    g0 = m.base_probability(unseen)
    ratios = [m.word_probability(w) / g for w, g in zip(unseen, g0)]
    assert np.all(g0 > 0) and np.all(g0 < 1)
    assert np.allclose(ratios, ratios[0], rtol=1e-9)
    assert m.base_probability(["to"])[0] != m.base_probability(["toto"])[0]


def test_sampling_many_utterances_leaves_the_model_as_it_was():
    m = NPYLM(max_word_length=5, n_iter=5, random_state=0).fit(["kupuisu", "isukupu", "kuisu"])
    before = m.segmentations_
    texts = ["isukupukupu", "a", "kupuisuisu"]
    samples = m.sample_segmentations_of(texts, 4)
    assert [len(s) for s in samples] == [4, 4, 4]
    assert all("".join(ws) == t for t, per in zip(texts, samples) for ws in per)
    assert m.segmentations_ == before and len(m.segment(["kupu"])) == 1
