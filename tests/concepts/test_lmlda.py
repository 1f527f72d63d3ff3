"""LM-LDA: two cues in one topic space, classification from either, the missing cue generated."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.base import clone

from graspling.concepts import LMLDA, MissingModality
from graspling.errors import EmptyView, InvalidConfig, InvalidInput, UnknownCategory, UnknownTerm
from graspling.memory import MemoryStore


def two_cue_data(n_per_class=10, seed=0):
    """Four classes. Words: classes 0/1 look alike and so do 2/3 (shared appearance
    words, a few words of their own); terms: 0/2 and 1/3 are grasped alike."""
    rng = np.random.default_rng(seed)
    V, R = 24, 6
    words, terms, labels = [], [], []
    for c in range(4):
        p = np.full(V, 0.01)
        group = 0 if c < 2 else 12
        p[group:group + 8] += 0.10                 # the look shared with the sibling class
        p[group + 8 + 2 * (c % 2): group + 10 + 2 * (c % 2)] += 0.08   # its own words
        q = np.full(R, 0.02)
        q[3 * (c % 2): 3 * (c % 2) + 2] += 0.45    # the grasps shared across groups
        q[2 + 3 * (c % 2)] += 0.2 if c < 2 else 0.0
        for _ in range(n_per_class):
            words.append(rng.multinomial(80, p / p.sum()))
            terms.append(rng.multinomial(8, q / q.sum()))
            labels.append(f"c{c}")
    return np.array(words, float), np.array(terms, float), np.array(labels)


@pytest.fixture(scope="module")
def fitted():
    X, T, y = two_cue_data()
    return LMLDA(n_topics=8, n_iter=150, random_state=0).fit(X, y, terms=T), (X, T, y)


def test_classifies_unseen_documents_from_both_cues_and_from_appearance(fitted):
    model, _ = fitted
    X, T, y = two_cue_data(n_per_class=8, seed=1)
    both = np.mean(model.predict(X, terms=T) == y)
    seen_only = np.mean(model.predict(X) == y)
    assert both >= 0.9
    assert seen_only >= 0.75          # four classes: chance is 0.25
    proba = model.predict_proba(X[:5], terms=T[:5])
    assert proba.shape == (5, 4) and np.allclose(proba.sum(axis=1), 1.0)


def test_the_terms_alone_tell_the_grasp_groups_apart(fitted):
    model, _ = fitted
    X, T, y = two_cue_data(n_per_class=8, seed=2)
    group = np.char.add("g", (np.char.lstrip(y, "c").astype(int) % 2).astype(str))
    predicted = np.char.add("g", (np.char.lstrip(model.predict(None, terms=T), "c").astype(int)
                                  % 2).astype(str))
    assert np.mean(predicted == group) >= 0.9


def test_the_missing_cue_is_generated_from_appearance(fitted):
    model, _ = fitted
    X, T, y = two_cue_data(n_per_class=6, seed=3)
    proba = model.predict_terms(X)
    assert proba.shape == (len(X), 6) and np.allclose(proba.sum(axis=1), 1.0)
    best = proba.argmax(axis=1)
    odd = np.char.lstrip(y, "c").astype(int) % 2 == 1
    assert np.mean(np.isin(best[~odd], [0, 1, 2])) >= 0.9   # the even classes' grasps
    assert np.mean(np.isin(best[odd], [3, 4, 5])) >= 0.9
    top = model.top_terms(X[:2], n=3)
    assert len(top) == 2 and len(top[0]) == 3 and top[0][0][0] == best[0]


def test_a_class_gives_the_grasps_of_its_kind(fitted):
    model, (X, T, y) = fitted
    # the even classes hold grasps 0-2, the odd ones 3-5 (two_cue_data)
    for c in model.classes_:
        proba = model.class_terms(c)
        assert proba.shape == (6,) and np.isclose(proba.sum(), 1.0)
        own = [0, 1, 2] if int(c[1:]) % 2 == 0 else [3, 4, 5]
        assert proba[own].sum() >= 0.8


def test_views_with_nothing_observed_terms_outside_the_vocabulary_and_unseen_classes_are_named(
        fitted):
    model, (X, T, y) = fitted
    blank = X[:3].copy()
    blank[1] = 0
    with pytest.raises(EmptyView, match=r"view\(s\) \[1\] have no visual words"):
        model.predict(blank)
    with pytest.raises(EmptyView, match="no visual words"):
        model.predict_terms(blank)
    with pytest.raises(EmptyView, match="no grasp terms"):
        model.predict(None, terms=np.zeros((2, T.shape[1])))
    # both cues given: a view with words but no terms is still a view
    assert model.predict(blank[[0]], terms=np.zeros((1, T.shape[1]))).shape == (1,)
    with pytest.raises(EmptyView, match="visual words and grasp terms"):
        model.predict(blank, terms=np.zeros((3, T.shape[1])))
    appearance = LMLDA(n_topics=4, n_iter=20, random_state=0).fit(X, y)
    with pytest.raises(EmptyView):
        appearance.predict(blank)
    with pytest.raises(UnknownTerm, match="term vocabulary has 6"):
        model.predict(X[:2], terms=np.ones((2, 7)))
    with pytest.raises(UnknownTerm):
        LMLDA.from_state(model.get_state()).predict(X[:2], terms=np.ones((2, 5)))
    with pytest.raises(UnknownCategory, match="never seen"):
        model.class_terms("c9")
    with pytest.raises(UnknownCategory):
        model.class_terms(0)
    assert all(issubclass(e, InvalidInput) for e in (EmptyView, UnknownTerm))


def test_same_seed_same_answers_and_the_memory_round_trip(fitted, tmp_path):
    model, (X, T, y) = fitted
    again = LMLDA(n_topics=8, n_iter=150, random_state=0).fit(X, y, terms=T)
    assert np.array_equal(again.class_topics_, model.class_topics_)
    with MemoryStore(tmp_path / "m") as store:
        model.save(store.perceptual)
    with MemoryStore(tmp_path / "m") as store:
        loaded = LMLDA.load(store.perceptual)
    assert np.array_equal(loaded.predict_proba(X[:6]), model.predict_proba(X[:6]))
    assert np.array_equal(loaded.predict_terms(X[:6]), model.predict_terms(X[:6]))
    assert clone(model).get_params() == model.get_params()


def test_appearance_only_training_is_the_baseline():
    X, T, y = two_cue_data()
    model = LMLDA(n_topics=8, n_iter=100, random_state=0).fit(X, y)
    assert not model.has_terms_
    assert model.predict(X[:3]).shape == (3,)
    with pytest.raises(MissingModality, match="without terms"):
        model.predict_terms(X[:3])
    with pytest.raises(MissingModality, match="needs words"):
        model.predict(None, terms=T[:3])


def test_bad_input_is_named():
    X, T, y = two_cue_data(n_per_class=3)
    with pytest.raises(InvalidConfig, match="n_topics"):
        LMLDA(n_topics=0).fit(X, y, terms=T)
    with pytest.raises(InvalidConfig, match="larger than the number of training documents"):
        LMLDA(n_topics=len(X) + 1, n_iter=5).fit(X, y, terms=T)
    with pytest.raises(InvalidConfig, match="alpha"):
        LMLDA(alpha=-1.0).fit(X, y, terms=T)
    with pytest.raises(InvalidInput, match="rows of terms"):
        LMLDA(n_iter=5).fit(X, y, terms=T[:-1])
    with pytest.raises(InvalidInput, match="every row of terms is zero"):
        LMLDA(n_iter=5).fit(X, y, terms=np.zeros_like(T))
    blank = X.copy()
    blank[0] = 0
    with pytest.raises(InvalidInput, match="neither words nor terms"):
        LMLDA(n_iter=5).fit(blank, y)
    model = LMLDA(n_topics=4, n_iter=5, random_state=0).fit(X, y, terms=T)
    with pytest.raises(InvalidInput, match="features"):
        model.predict(X[:, :-1])
    with pytest.raises(InvalidInput, match="NaN"):
        model.predict(np.full_like(X[:1], np.nan))
    with pytest.raises(InvalidInput, match="words, terms or both"):
        model.predict(None)
    with pytest.raises(InvalidInput, match="not an LMLDA"):
        LMLDA.from_state({"meta": np.frombuffer(b"{}", dtype=np.uint8)})


def test_docstring_example():
    import doctest

    from graspling.concepts import lmlda

    result = doctest.testmod(lmlda)
    assert result.attempted > 0 and result.failed == 0
