"""The teacher's speech and the recognition-error channel."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from rapidfuzz.distance import Levenshtein

from graspling.concepts.phonemes import (EmptyUtterance, InventoryMismatch, PhonemeInventory,
                                         UnknownPhoneme)
from graspling.errors import InvalidConfig, InvalidInput
from graspling.evaluation.speech import (ChannelConfig, RecognitionChannel, Utterance, describe,
                                         segmentation_scores, speak_about, teacher_corpus)

INV = PhonemeInventory.default()
words_strategy = st.lists(st.text(alphabet=INV.phonemes, min_size=1, max_size=6), min_size=1, max_size=5)


@settings(max_examples=60, deadline=None)
@given(words=words_strategy, rate=st.floats(0.0, 0.5), seed=st.integers(0, 2**16))
def test_hypotheses_are_distinct_ranked_and_in_the_inventory(words, rate, seed):
    u = Utterance.from_words(words)
    hyps = RecognitionChannel(ChannelConfig(error_rate=rate, n_best=5)).recognise(
        u, np.random.default_rng(seed))
    texts = [h.phonemes for h in hyps]
    assert 1 <= len(hyps) <= 5 and len(set(texts)) == len(texts)
    assert all(t and set(t) <= set(INV.phonemes) for t in texts)
    ll = [h.log_likelihood for h in hyps]
    assert ll == sorted(ll, reverse=True)
    for h in hyps:   # projected boundaries are inside the string, increasing
        assert list(h.boundaries) == sorted(set(h.boundaries))
        assert all(0 < b < len(h.phonemes) for b in h.boundaries)


@settings(max_examples=30, deadline=None)
@given(words=words_strategy, seed=st.integers(0, 2**16))
def test_without_errors_the_best_hypothesis_is_the_truth(words, seed):
    u = Utterance.from_words(words)
    best = RecognitionChannel(ChannelConfig(error_rate=0.0, n_best=3)).recognise(
        u, np.random.default_rng(seed))[0]
    assert best.phonemes == u.phonemes and best.boundaries == u.boundaries


@pytest.mark.parametrize("rate", [0.05, 0.1, 0.3])
def test_one_best_error_rate_is_the_configured_one(rate):
    corpus = teacher_corpus(400, seed=5)
    channel = RecognitionChannel(ChannelConfig(error_rate=rate, n_best=1))
    rng = np.random.default_rng(0)
    errors = sum(Levenshtein.distance(u.phonemes, channel.recognise(u, rng)[0].phonemes) for u in corpus)
    measured = errors / sum(len(u.phonemes) for u in corpus)
    # Levenshtein can only find fewer edits than were made (an insertion next to a deletion...)
    assert rate * 0.8 < measured <= rate * 1.1


def test_substitutions_prefer_similar_phonemes():
    channel = RecognitionChannel(ChannelConfig(error_rate=0.5, substitution=1.0, deletion=0.0,
                                               insertion=0.0, similar_share=1.0, n_best=1))
    rng = np.random.default_rng(0)
    u = Utterance.from_words(["kakakakakakaka"])
    heard = channel.recognise(u, rng)[0].phonemes
    assert len(heard) == len(u.phonemes) and set(heard) <= set("kago")  # k~g, a~o


def test_n_best_often_holds_the_truth_at_ten_percent():
    corpus = teacher_corpus(200, seed=9)
    channel = RecognitionChannel(ChannelConfig(error_rate=0.1, n_best=10))
    rng = np.random.default_rng(1)
    rank = [[h.phonemes for h in channel.recognise(u, rng)] for u in corpus]
    first = np.mean([r[0] == u.phonemes for r, u in zip(rank, corpus)])
    anywhere = np.mean([u.phonemes in r for r, u in zip(rank, corpus)])
    assert anywhere > first + 0.1


def test_teacher_sentences_have_function_words_and_true_boundaries():
    u = describe(["red", "cup"], np.random.default_rng(0))
    assert "".join(u.words) == u.phonemes
    assert list(u.boundaries) == np.cumsum([len(w) for w in u.words])[:-1].tolist()
    spoken = speak_about([("cup", "red", "this", "is"), ("box",)], 3, seed=0)
    assert [j for j, _ in spoken] == [0, 0, 0, 1, 1, 1]
    corpus = teacher_corpus(300, seed=0)
    function = {INV.romanise(w) for w in ("this", "is", "a", "it", "the", "look", "here")}
    assert np.mean([any(w in function for w in u.words) for u in corpus]) > 0.6
    assert teacher_corpus(50, seed=3) == teacher_corpus(50, seed=3)


def test_segmentation_scores():
    s = segmentation_scores([[2, 4]], [[2, 5]], [7])
    assert s.boundary_precision == 0.5 and s.boundary_recall == 0.5
    # words (0,2) correct, (2,4) and (4,7) not; true (0,2),(2,5),(5,7)
    assert s.token_precision == pytest.approx(1 / 3) and s.token_recall == pytest.approx(1 / 3)
    assert segmentation_scores([[1, 2]], [[1, 2]], [3]).boundary_f == 1.0


def test_bad_input_is_named():
    with pytest.raises(InvalidConfig):
        ChannelConfig(error_rate=1.5)
    with pytest.raises(InvalidConfig):
        ChannelConfig(substitution=0.5, deletion=0.2, insertion=0.2)
    with pytest.raises(InvalidConfig):
        ChannelConfig(n_best=0)
    with pytest.raises(InvalidInput):
        Utterance.from_words([])
    with pytest.raises(UnknownPhoneme):
        RecognitionChannel().recognise(Utterance.from_words(["cup"]), np.random.default_rng(0))
    with pytest.raises(InvalidInput):
        describe([], np.random.default_rng(0))
    with pytest.raises(EmptyUtterance):
        INV.check("")
    with pytest.raises(InvalidInput):
        PhonemeInventory("aab")
    with pytest.raises(InventoryMismatch):
        INV.same_as("abc")


def test_romanisation_stays_in_the_inventory():
    for word in ("plastic", "bottle", "chips", "yellow", "wool", "xylophone", "quiet"):
        r = INV.romanise(word)
        assert r and set(r) <= set(INV.phonemes)


def test_heard_words_come_from_segmentation_and_count_their_duplicates():
    from graspling.evaluation.speech import heard_word_histograms

    descriptions = [("cup", "red", "hard"), ("bear", "soft", "brown"), ("cup", "blue", "hard")] * 4
    clean = heard_word_histograms(descriptions, 0, error_rate=0.0, sweeps=30, voting_threshold=None)
    assert clean.histograms.shape == (12, len(clean.lexicon))
    # without errors every utterance joins back from its words, and the object's words are heard
    for heard, segmented in zip(clean.heard, clean.segmented):
        assert ["".join(ws) for ws in segmented] == list(heard)
    cup = INV.romanise("cup")
    assert any(cup in "".join(h) for h in clean.heard[0])
    # exact counts: each object's histogram counts its segmented words
    assert clean.histograms.sum(axis=1).tolist() == [sum(len(ws) for ws in s) for s in clean.segmented]
    noisy = heard_word_histograms(descriptions, 0, error_rate=0.2, sweeps=30, voting_threshold=0.5)
    exact = heard_word_histograms(descriptions, 0, error_rate=0.2, sweeps=30, voting_threshold=None)
    assert noisy.lexicon == exact.lexicon
    # voting adds every near word's weight on top of the word itself (weight 1)
    assert np.all(noisy.histograms >= exact.histograms - 1e-12)
    assert noisy.histograms.sum() > exact.histograms.sum()
    with pytest.raises(InvalidConfig):
        heard_word_histograms(descriptions, 0, sweeps=0)


def test_acquisition_can_take_its_words_from_speech():
    from graspling.evaluation.acquisition import Acquired, AcquireConfig, quantise

    acquired = [Acquired(f"o{j}", "cup" if j % 2 else "bear", words=("cup", "red") if j % 2 else
                         ("bear", "soft")) for j in range(6)]
    clean = quantise(acquired, AcquireConfig(), seed=0)
    assert clean["lexicon"] == ["bear", "cup", "red", "soft"]
    heard = quantise(acquired, AcquireConfig(words_from="speech", segmentation_sweeps=20), seed=0)
    assert heard["words"].shape == (6, len(heard["lexicon"])) and heard["words"].sum() > 0
    assert all(INV.check(w) == w for w in heard["lexicon"])          # phoneme words, not written ones
    with pytest.raises(InvalidConfig):
        AcquireConfig(words_from="text")
