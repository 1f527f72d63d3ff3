"""A growing lexicon of phoneme words, edit-distance voting and word selection by the concepts.

* :class:`Lexicon`: words found by segmentation get the next free index as
  they appear, so a word histogram grows without rebuilding the model (the
  long-term paper's integration of oNPYLM with PFoMLDA: "an unoccupied index is
  assigned to a new word").
* :func:`vote_histogram`: Algorithm 3 and Eq. 5 of the long-term paper. A word
  heard votes for every lexicon word within edit distance with weight
  (length - distance) / length, length the longer of the two, when that weight
  exceeds ``threshold`` (D); so "kopu" heard for "kupu" still counts for it.
* :func:`select_words`: Sect. IV of the word paper, Eq. 11-12. Every utterance
  has N x L candidate word histograms (N-best phoneme strings, L segmentations
  each); for each object, an MLDA learned from the other objects (their
  senses and candidate words) gives p(word | this object's other senses)
  (Eq. 9), and per utterance the candidate with the highest likelihood under
  it is kept; the object's word histogram is the sum over its utterances.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from rapidfuzz.distance import Levenshtein
from rapidfuzz.process import cdist

from .phonemes import PhonemeInventory
from graspling.errors import InvalidConfig, InvalidInput


class Lexicon:
    """Words over a phoneme inventory, each with a fixed index in order of first appearance.

    Examples
    --------
    >>> lex = Lexicon()
    >>> lex.add("kupu"), lex.add("isu"), lex.add("kupu")
    (0, 1, 0)
    >>> len(lex), lex.words
    (2, ('kupu', 'isu'))
    """

    def __init__(self, words: Iterable[str] = (), inventory: PhonemeInventory | None = None):
        self.inventory = inventory or PhonemeInventory.default()
        self._index: dict[str, int] = {}
        self._words: list[str] = []
        for w in words:
            self.add(w)

    def add(self, word: str) -> int:
        """The word's index, a new one when the word is new."""
        i = self._index.get(word)
        if i is None:
            self.inventory.check(word, what="word")
            i = len(self._words)
            self._index[word] = i
            self._words.append(word)
        return i

    def index(self, word: str) -> int | None:
        return self._index.get(word)

    def __len__(self) -> int:
        return len(self._words)

    def __contains__(self, word: str) -> bool:
        return word in self._index

    @property
    def words(self) -> tuple[str, ...]:
        return tuple(self._words)

    def histogram(self, words: Iterable[str], size: int | None = None) -> np.ndarray:
        """Counts of ``words`` over the lexicon (new words added), length ``size`` or the lexicon's."""
        idx = [self.add(w) for w in words]
        n = len(self) if size is None else size
        if n < len(self):
            raise InvalidInput(f"histogram size {n} is smaller than the lexicon ({len(self)} words)")
        return np.bincount(np.asarray(idx, dtype=np.int64), minlength=n).astype(np.float64)

    # -- persistence ---------------------------------------------------------
    def get_state(self) -> dict[str, np.ndarray]:
        """Words and inventory as arrays (for the Perceptual Memory)."""
        return {"words": np.array(self._words, dtype=np.str_),
                "inventory": np.array([self.inventory.phonemes], dtype=np.str_)}

    @classmethod
    def from_state(cls, state, inventory: PhonemeInventory | None = None) -> "Lexicon":
        """Restore a lexicon; :class:`InventoryMismatch` if it was made over another inventory."""
        inventory = inventory or PhonemeInventory.default()
        if "words" not in state or "inventory" not in state:
            raise InvalidInput("lexicon state needs 'words' and 'inventory'")
        inventory.same_as(str(np.asarray(state["inventory"]).reshape(-1)[0]), what="lexicon")
        return cls([str(w) for w in np.asarray(state["words"]).reshape(-1)], inventory)


def voting_weight(heard: str, word: str) -> float:
    """Eq. 5 of the long-term paper: (length - edit distance) / length, length the longer word's."""
    n = max(len(heard), len(word))
    if n == 0:
        raise InvalidInput("voting weight of two empty words")
    return (n - Levenshtein.distance(heard, word)) / n


def vote_histogram(words: Sequence[str], lexicon: Lexicon, *, threshold: float = 0.5,
                   size: int | None = None, grow: bool = True) -> np.ndarray:
    """Algorithm 3 of the long-term paper: a word histogram built by edit-distance voting.

    Parameters
    ----------
    words : the words heard (one segmented utterance, or several)
    lexicon : the lexicon, grown by the new words when ``grow``
    threshold : D; a lexicon word gets a vote only when its weight exceeds it
    size : histogram length (a fixed capacity, as the paper's "as large as
        possible" BoW); default the lexicon's size after growing

    Examples
    --------
    >>> lex = Lexicon(["kupu", "isu"])
    >>> vote_histogram(["kopu"], lex, grow=False).round(2).tolist()
    [0.75, 0.0]
    """
    if not 0.0 <= threshold < 1.0:
        raise InvalidConfig(f"voting threshold D must lie in [0, 1), got {threshold}")
    words = [lexicon.inventory.check(w, what="word") for w in words]
    if grow:
        for w in words:
            lexicon.add(w)
    n = len(lexicon) if size is None else int(size)
    if n < len(lexicon):
        raise InvalidInput(f"histogram size {n} is smaller than the lexicon ({len(lexicon)} words)")
    h = np.zeros(n)
    if not words or not len(lexicon):
        return h
    vocab = list(lexicon.words)
    dist = cdist(words, vocab, scorer=Levenshtein.distance, dtype=np.int32, workers=1)
    longer = np.maximum(np.array([len(w) for w in words])[:, None],
                        np.array([len(w) for w in vocab])[None, :])
    weight = (longer - dist) / longer
    weight[weight <= threshold] = 0.0
    h[:len(vocab)] = weight.sum(axis=0)
    return h


# ---------------------------------------------------------------------------
# Word selection by the concepts (Sect. IV of the word paper)
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class WordSelection:
    """The outcome of :func:`select_words`.

    histograms : (n_objects, n_words) the selected word histograms (Eq. 12)
    chosen : per object, per utterance, the index of the chosen candidate
    lexicon : the words, in the histograms' column order
    """

    histograms: np.ndarray
    chosen: list[list[int]]
    lexicon: Lexicon


SCORES = ("likelihood", "per_word", "ratio")


def select_words(candidates: Sequence[Sequence[Sequence[Sequence[str]]]], other_senses: Sequence[np.ndarray],
                 make_model: Callable[[], object], *, lexicon: Lexicon | None = None,
                 score: str = "likelihood") -> WordSelection:
    """Eq. 11-12 of the word paper: per utterance, the candidate the concepts find most probable.

    Parameters
    ----------
    candidates : candidates[j][i] is the list of N x L candidate segmentations
        (lists of words) of utterance i of object j
    other_senses : the object's other modalities, one (n_objects, W_m) array each
    make_model : returns a fresh, unfitted MLDA-like learner with ``fit(X)`` and
        ``recall(X, modality=-1)`` (the word modality given last)
    lexicon : lexicon to grow (a new one by default)
    score : "likelihood" ranks candidates by sum_w h_w log p(w | senses), Eq. 11
        as written; "per_word" by its mean over the candidate's words, which
        does not favour candidates with fewer words (deletions, merged words);
        "ratio" by sum_w h_w log(p(w | senses) / p(w)), p(w) the model's word
        distribution averaged over the training objects: words every object
        has (function words, chunks of them) count for nothing, words of the
        object's concept for much

    For object j the learner is fitted on every other object's senses and the
    mean candidate histogram of each of its utterances (the set W^w_{-j} of
    step 3-i), p(word | senses of j) is recalled (Eq. 9), and each utterance of
    j keeps its best candidate (Eq. 11); the object's histogram is the sum of
    its utterances' (Eq. 12).
    """
    if score not in SCORES:
        raise InvalidConfig(f"select_words score must be one of {SCORES}, got {score!r}")
    lexicon = lexicon or Lexicon()
    n_obj = len(candidates)
    # word indices of every candidate: [object][utterance][candidate] -> int array
    index = []
    for obj in candidates:
        rows = []
        for utt in obj:
            if not utt:
                raise InvalidInput("an utterance has no candidate segmentation")
            rows.append([np.fromiter((lexicon.add(w) for w in cand), dtype=np.int64) for cand in utt])
        index.append(rows)
    senses = [np.asarray(x, dtype=np.float64) for x in other_senses]
    if any(x.ndim != 2 or x.shape[0] != n_obj for x in senses):
        raise InvalidInput(f"other_senses must be (n_objects={n_obj}, W_m) arrays")
    n_words = len(lexicon)
    expected = np.zeros((n_obj, n_words))
    for j, obj in enumerate(index):
        for utt in obj:
            for cand in utt:
                np.add.at(expected[j], cand, 1.0 / len(utt))
    selected = np.zeros((n_obj, n_words))
    chosen: list[list[int]] = []
    for j in range(n_obj):
        rest = np.flatnonzero(np.arange(n_obj) != j)
        model = make_model()
        model.fit([x[rest] for x in senses] + [expected[rest]])
        query = [x[j:j + 1] for x in senses] + [np.zeros((1, n_words))]
        log_p = np.log(np.maximum(np.asarray(model.recall(query, modality=len(senses)))[0], 1e-300))
        if score == "ratio":
            background = np.asarray(model.theta_).mean(axis=0) @ np.asarray(model.beta_[len(senses)])
            log_p = log_p - np.log(np.maximum(background, 1e-300))
        picks = []
        for utt in index[j]:
            values = [log_p[cand].mean() if score == "per_word" else log_p[cand].sum()
                      for cand in utt]
            c = int(np.argmax(values))                 # Eq. 11
            picks.append(c)
            np.add.at(selected[j], utt[c], 1.0)         # Eq. 12
        chosen.append(picks)
    return WordSelection(selected, chosen, lexicon)
