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
  Scored with the MLDA's own smoothing (``score="likelihood"``), a word no
  other object has costs the same whatever its length, so candidates that
  merge words or keep misheard variants are not penalised; ``score="base"``
  gives each category's word distribution the segmenter's spelling model as
  base measure, so an unseen string pays for its phonemes and the words the
  concepts know win (fewer distinct words, smaller distance to the spoken
  phonemes; see ``graspling words-eval``).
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
    changes : per round after the first, how many utterances changed their pick
    """

    histograms: np.ndarray
    chosen: list[list[int]]
    lexicon: Lexicon
    changes: tuple[int, ...] = ()


SCORES = ("likelihood", "per_word", "ratio", "base")


def select_words(candidates: Sequence[Sequence[Sequence[Sequence[str]]]], other_senses: Sequence[np.ndarray],
                 make_model: Callable[[], object], *, lexicon: Lexicon | None = None,
                 score: str = "likelihood", base: Callable[[Sequence[str]], np.ndarray] | None = None,
                 concentration: float = 1.0, n_rounds: int = 1) -> WordSelection:
    """Eq. 11-12 of the word paper: per utterance, the candidate the concepts find most probable.

    Parameters
    ----------
    candidates : candidates[j][i] is the list of N x L candidate segmentations
        (lists of words) of utterance i of object j
    other_senses : the object's other modalities, one (n_objects, W_m) array each
    make_model : returns a fresh, unfitted MLDA-like learner with ``fit(X)``,
        ``recall(X, modality=-1)`` and, for ``score="base"``, ``transform(X,
        ignore=...)``, ``n_wk_`` and ``n_features_`` (the word modality given last)
    lexicon : lexicon to grow (a new one by default)
    score : how a candidate histogram h is scored, given the object's senses s:

        * "likelihood": sum_w h_w log p(w | s), Eq. 11 with Eq. 9 as written,
          p(w | s) the MLDA's recall over the candidates' words;
        * "per_word": its mean over the candidate's words;
        * "ratio": sum_w h_w log(p(w | s) / p(w)), p(w) the model's word
          distribution averaged over the training objects;
        * "base": Eq. 11 with each category's word distribution a Dirichlet
          process over all phoneme strings, p(w | z) = (n_wz + gamma G0(w)) /
          (n_z + gamma), n the MLDA's word counts, gamma ``concentration`` and
          G0 the segmenter's spelling model (``base``, e.g.
          :meth:`~graspling.concepts.npylm.NPYLM.base_probability`). With
          "likelihood" every word no other object has gets the same smoothed
          probability however long it is, so merging words into one unseen
          chunk, or keeping a misheard variant, costs no more than a correct
          short word; under "base" an unseen string costs its spelling, phoneme
          by phoneme, and the words the concepts know win.
    base : G0 of a list of words (needed by ``score="base"``)
    concentration : gamma of ``score="base"``
    n_rounds : rounds of step 3. The first fits each object's model on the
        other objects' candidates (their mean histogram per utterance, the set
        W^w_{-j} of step 3-i); every further round fits it on the other
        objects' latest selections (those of this round for the objects
        already done, coordinate-wise, so that the rounds settle instead of
        swinging together), so that what one object's utterances settle on
        is what the next object's are scored against; the rounds stop early
        when no pick changes (1: the paper's single pass).

    Returns
    -------
    WordSelection

    Raises
    ------
    InvalidConfig
        An unknown score, ``score="base"`` without ``base``, ``concentration``
        <= 0 or ``n_rounds`` < 1.
    InvalidInput
        An utterance without candidates; senses of another number of objects.
    """
    if score not in SCORES:
        raise InvalidConfig(f"select_words score must be one of {SCORES}, got {score!r}")
    if score == "base" and base is None:
        raise InvalidConfig("select_words score='base' needs the spelling model 'base'")
    if not concentration > 0:
        raise InvalidConfig(f"select_words concentration must be > 0, got {concentration}")
    if isinstance(n_rounds, bool) or int(n_rounds) != n_rounds or n_rounds < 1:
        raise InvalidConfig(f"select_words n_rounds must be an integer >= 1, got {n_rounds!r}")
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
    g0 = np.asarray(base(list(lexicon.words)), dtype=np.float64) if score == "base" else None
    training = np.zeros((n_obj, n_words))
    for j, obj in enumerate(index):
        for utt in obj:
            for cand in utt:
                np.add.at(training[j], cand, 1.0 / len(utt))
    chosen: list[list[int]] = []
    changes: list[int] = []
    m = len(senses)
    for r in range(int(n_rounds)):
        selected = np.zeros((n_obj, n_words))
        picks_round: list[list[int]] = []
        for j in range(n_obj):
            rest = np.flatnonzero(np.arange(n_obj) != j)
            # "base" needs only the words the other objects have: the rest of the lexicon is G0's
            # (a model over thousands of empty columns would pay their prior in every category)
            cols = (np.flatnonzero(training[rest].sum(axis=0) > 0) if score == "base"
                    else np.arange(n_words))
            model = make_model()
            model.fit([x[rest] for x in senses] + [training[rest][:, cols]])
            query = [x[j:j + 1] for x in senses] + [np.zeros((1, cols.size))]
            log_p = np.log(np.maximum(_word_distribution(model, query, m, score, g0, concentration,
                                                         cols), 1e-300))
            picks = []
            for utt in index[j]:
                values = [log_p[cand].mean() if score == "per_word" else log_p[cand].sum()
                          for cand in utt]
                c = int(np.argmax(values))                 # Eq. 11
                picks.append(c)
                np.add.at(selected[j], utt[c], 1.0)         # Eq. 12
            picks_round.append(picks)
            if r:
                training[j] = selected[j]    # later objects of the round see this one's choice
        if r:
            changes.append(sum(a != b for old, new in zip(chosen, picks_round) for a, b in zip(old, new)))
        chosen = picks_round
        training = selected.copy()
        if r and changes[-1] == 0:
            break
    return WordSelection(selected, chosen, lexicon, tuple(changes))


def _word_distribution(model, query, m: int, score: str, g0: np.ndarray | None,
                       concentration: float, cols: np.ndarray) -> np.ndarray:
    """p(w | the object's senses) (Eq. 9) over the lexicon, as the score needs it.

    The model was fitted on the lexicon's columns ``cols`` (all of them unless "base").
    """
    if score != "base":
        p = np.asarray(model.recall(query, modality=m))[0]
        if score == "ratio":
            background = np.asarray(model.theta_).mean(axis=0) @ np.asarray(model.beta_[m])
            p = p / np.maximum(background, 1e-300)
        return p
    counts = np.zeros((model.n_components, g0.size))
    counts[:, cols] = model.feature_counts(m)                                  # (K, W)
    theta = np.asarray(model.transform(query, ignore=[m]))[0]
    per_category = (counts + concentration * g0[None, :]) / (counts.sum(axis=1, keepdims=True)
                                                              + concentration)
    return theta @ per_category
