"""Growing lexicon, edit-distance voting (Algorithm 3, Eq. 5) and word selection (Eq. 11-12)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from graspling.concepts.mlda import MLDA
from graspling.concepts.phonemes import InventoryMismatch, PhonemeInventory, UnknownPhoneme
from graspling.concepts.word_voting import Lexicon, select_words, vote_histogram, voting_weight
from graspling.errors import InvalidConfig, InvalidInput


def test_lexicon_grows_without_renumbering():
    lex = Lexicon(["kupu", "isu"])
    before = lex.histogram(["kupu", "kupu"], size=10)
    assert before[:2].tolist() == [2, 0] and before.shape == (10,)
    assert lex.add("redo") == 2 and lex.index("kupu") == 0 and len(lex) == 3
    with pytest.raises(UnknownPhoneme):
        lex.add("cup")
    with pytest.raises(InvalidInput):
        lex.histogram(["kupu"], size=2)


def test_lexicon_state_round_trip_and_inventory_check():
    lex = Lexicon(["kupu", "isu"])
    again = Lexicon.from_state(lex.get_state())
    assert again.words == lex.words
    with pytest.raises(InventoryMismatch):
        Lexicon.from_state(lex.get_state(), PhonemeInventory("kupis", similar=()))


def test_voting_weights_follow_eq5():
    assert voting_weight("kupu", "kupu") == 1.0
    assert voting_weight("kopu", "kupu") == pytest.approx(0.75)
    assert voting_weight("kup", "kupu") == pytest.approx(0.75)    # length = the longer word's
    lex = Lexicon(["kupu", "isu", "bokusu"])
    h = vote_histogram(["kopu", "isu"], lex, threshold=0.5)
    # "kopu" joins the lexicon, votes 1 for itself and 0.75 for "kupu"; "isu" votes for itself
    assert lex.words == ("kupu", "isu", "bokusu", "kopu")
    assert h.tolist() == pytest.approx([0.75, 1.0, 0.0, 1.0])
    # a far word gets nothing (weight below D)
    assert vote_histogram(["redo"], Lexicon(["bokusu"]), grow=False).tolist() == [0.0]


@settings(max_examples=40, deadline=None)
@given(heard=st.lists(st.text(alphabet="kupiso", min_size=1, max_size=6), min_size=1, max_size=6),
       vocab=st.lists(st.text(alphabet="kupiso", min_size=1, max_size=6), min_size=1, max_size=6),
       threshold=st.floats(0.0, 0.95))
def test_vote_histogram_matches_algorithm_3_word_by_word(heard, vocab, threshold):
    lex = Lexicon(vocab)
    h = vote_histogram(heard, lex, threshold=threshold)
    expected = np.zeros(len(lex))
    for w in heard:
        for i, v in enumerate(lex.words):
            weight = voting_weight(w, v)
            if weight > threshold:
                expected[i] += weight
    assert h == pytest.approx(expected)
    assert all(w in lex for w in heard)


def test_voting_refuses_a_bad_threshold():
    with pytest.raises(InvalidConfig):
        vote_histogram(["kupu"], Lexicon(), threshold=1.0)


@pytest.mark.parametrize("score", ["likelihood", "ratio"])
def test_select_words_picks_the_candidate_the_concepts_expect(score):
    rng = np.random.default_rng(0)
    labels, visual = _two_concepts(rng)
    n = len(labels)

    def utterance(word, i, j):
        # the right word and a misheard one, a different error each time (as a recogniser's)
        pos = int(rng.integers(len(word)))
        misheard = word[:pos] + "aeiou"[(i + j) % 5] * 2 + word[pos + 1:]
        right, wrong = [["zisu", word]], [["zisu", misheard]]
        return wrong + right if (i + j) % 2 else right + wrong

    candidates = _candidates(labels, utterance)
    sel = select_words(candidates, [visual],
                       lambda: MLDA(n_components=2, n_iter=60, transform_iter=20, random_state=0),
                       score=score)
    lex = sel.lexicon
    chosen_words = {lex.words[i] for i in np.flatnonzero(sel.histograms.sum(axis=0))}
    assert chosen_words == {"zisu", "kupu", "bokusu"}
    assert sel.histograms.sum() == n * 3 * 2     # Eq. 12: every utterance's words once


def test_select_words_bad_input():
    with pytest.raises(InvalidInput):
        select_words([[[]]], [np.ones((1, 2))], lambda: None)
    with pytest.raises(InvalidInput):
        select_words([[[["kupu"]]]], [np.ones((2, 2))], lambda: None)
    with pytest.raises(InvalidConfig):
        select_words([[[["kupu"]]]], [np.ones((1, 2))], lambda: None, score="best")


def _spelling(words):
    # a spelling model over 21 phonemes with a geometric length: every phoneme costs
    return np.array([(0.5 / 21) ** len(w) for w in words])


def _two_concepts(rng, n=24):
    labels = np.repeat([0, 1], n // 2)
    visual = np.vstack([rng.multinomial(100, [0.45, 0.45, 0.05, 0.05] if c == 0 else
                                        [0.05, 0.05, 0.45, 0.45]) for c in labels]).astype(float)
    return labels, visual


NAMES = {0: "kupu", 1: "bokusu"}


def _candidates(labels, utterance):
    """Three utterances per object, each ``utterance(word, i, j)``'s candidate list
    (object ``j``'s category word, utterance ``i``)."""
    return [[utterance(NAMES[c], i, j) for i in range(3)] for j, c in enumerate(labels)]


def test_base_score_does_not_merge_a_known_word_into_an_unseen_chunk():
    # every utterance is "zisu" + the object's word; the candidates are a segmentation keeping
    # "zisu" and one merging it with the (misheard, unseen) rest. Under Eq. 11 with the MLDA's
    # smoothing an unseen chunk costs the same however long, so the merge (one factor fewer)
    # wins; with the spelling model as the base measure the split wins.
    rng = np.random.default_rng(1)
    labels, visual = _two_concepts(rng)

    def utterance(word, i, j):
        misheard = word[:-1] + "aeiou"[(i + 2 * j) % 5] + "n" * (j % 3 + 1)
        return [["zisu", misheard], ["zisu" + misheard]]

    candidates = _candidates(labels, utterance)

    def model():
        return MLDA(n_components=2, n_iter=60, transform_iter=20, random_state=0)

    base = select_words(candidates, [visual], model, score="base", base=_spelling)
    plain = select_words(candidates, [visual], model, score="likelihood")
    assert all(c == 0 for picks in base.chosen for c in picks)
    assert all(c == 1 for picks in plain.chosen for c in picks)
    assert base.histograms[:, base.lexicon.index("zisu")].tolist() == [3.0] * len(labels)


def test_with_further_rounds_the_right_words_are_kept_and_the_rounds_stop_when_none_changes():
    rng = np.random.default_rng(2)
    labels, visual = _two_concepts(rng)

    def utterance(word, i, j):
        misheard = word[:1] + "aeiou"[(i + j) % 5] * 2 + word[2:]
        # the right word comes second and is outnumbered by variants in round 1's mean
        return [["zisu", misheard], ["zisu", word]]

    candidates = _candidates(labels, utterance)
    sel = select_words(candidates, [visual],
                       lambda: MLDA(n_components=2, n_iter=60, transform_iter=20, random_state=0),
                       score="base", base=_spelling, n_rounds=4)
    assert all(c == 1 for picks in sel.chosen for c in picks)
    # a round that changed nothing ends the rounds: it is the last one recorded
    assert all(n > 0 for n in sel.changes[:-1]) and (not sel.changes or sel.changes[-1] == 0)


def test_select_words_refuses_bad_settings():
    one = [[[["kupu"]]]]
    with pytest.raises(InvalidConfig):
        select_words(one, [np.ones((1, 2))], lambda: None, score="base")         # no spelling model
    with pytest.raises(InvalidConfig):
        select_words(one, [np.ones((1, 2))], lambda: None, n_rounds=0)
    with pytest.raises(InvalidConfig):
        select_words(one, [np.ones((1, 2))], lambda: None, score="base", base=_spelling,
                     concentration=0.0)
