"""Unsupervised word segmentation of phoneme strings: the nested Pitman-Yor language model.

NPYLM (Mochihashi, Yamada and Ueda 2009; Sect. III of the word paper) is a
word bigram hierarchical Pitman-Yor language model (HPYLM, Eq. 10 of the word
paper) whose base measure, the probability of a word never seen, is a
character n-gram HPYLM over the phonemes, with the Poisson correction of word
lengths. It needs no lexicon: every substring could be a word, and the words
come out of the data. Learning is blocked Gibbs sampling: each utterance's
whole segmentation is removed, redrawn by forward filtering and backward
sampling over the lattice of all words of length up to ``max_word_length``
(L), and added back; the discounts and strengths of every depth are sampled
too (Teh 2006), and the Poisson mean from its Gamma posterior. For use, the
Viterbi segmentation.

:class:`OnlineNPYLM` is the pseudo-online version of the long-term paper
(Sect. II-C, Algorithm 2): each new utterance is segmented with the current
model and added; the latest ``window`` utterances (L = 100 there) are then
resampled ``sweeps_per_utterance`` times (J = 10), starting from their previous
segmentations. An utterance that leaves the window keeps its last
segmentation in the model's counts (Algorithm 2 drops it from the held set S,
not from the parameters Theta).

The lattice kernels are compiled with numba (:mod:`graspling.concepts._npylm_kernels`);
:mod:`graspling.concepts._npylm_reference` holds plain-Python forward filtering
and Viterbi that the tests compare them with.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

import numpy as np

from . import _npylm_kernels as K
from ._validation import check_count
from .phonemes import PhonemeInventory
from graspling.errors import InvalidConfig, InvalidInput, NotFitted

log = logging.getLogger(__name__)


class NPYLM:
    """Nested Pitman-Yor language model for word segmentation (batch blocked Gibbs).

    Parameters
    ----------
    max_word_length : int
        L, the longest word the lattice considers (>= 1).
    char_order : int
        n of the character n-gram HPYLM (3: a phoneme depends on the two before it).
    n_iter : int
        Gibbs sweeps over the corpus in ``fit``.
    sample_hyperparameters : bool
        Sample discounts, strengths and the Poisson mean after every sweep.
    inventory : PhonemeInventory, optional
        The phonemes utterances are written in (the default inventory).
    random_state : int or None
        Seed of the sampler; the same seed and data give the same segmentations.

    Attributes
    ----------
    segmentations_ : list of list of str
        The current sampled segmentation of every training utterance.
    discount_, strength_ : ndarray
        d and theta per depth (character depths 0 .. n-1, word unigram, word bigram).
    poisson_lambda_ : float
    n_iter_ : int
        Sweeps done so far.

    Examples
    --------
    >>> words = ["kupu", "redo", "bokusu", "isu", "sofuto"]
    >>> corpus = [a + b + c for a in words for b in words for c in words if len({a, b, c}) == 3]
    >>> model = NPYLM(max_word_length=8, n_iter=20, random_state=0).fit(corpus)
    >>> model.segment(["kupuisusofuto", "redobokusu"])
    [['kupu', 'isu', 'sofuto'], ['redo', 'bokusu']]
    """

    def __init__(self, max_word_length: int = 12, *, char_order: int = 3, n_iter: int = 200,
                 sample_hyperparameters: bool = True, inventory: PhonemeInventory | None = None,
                 random_state: int | None = None):
        self.max_word_length = max_word_length
        self.char_order = char_order
        self.n_iter = n_iter
        self.sample_hyperparameters = sample_hyperparameters
        self.inventory = inventory
        self.random_state = random_state

    # -- parameters ------------------------------------------------------------
    def _check_params(self) -> None:
        check_count("NPYLM max_word_length (L)", self.max_word_length)
        check_count("NPYLM char_order", self.char_order)
        if self.char_order > 4:
            raise InvalidConfig(f"NPYLM: char_order {self.char_order} > 4 makes the dense "
                                "character contexts too large; use 1-4")
        if isinstance(self.n_iter, bool) or not isinstance(self.n_iter, (int, np.integer)) \
                or self.n_iter < 0:
            raise InvalidConfig(f"NPYLM n_iter must be an integer >= 0, got {self.n_iter!r}")

    @property
    def inventory_(self) -> PhonemeInventory:
        return self.inventory or PhonemeInventory.default()

    # -- the corpus and the state ------------------------------------------------
    def _reset(self) -> None:
        self._check_params()
        inv = self.inventory_
        A, n, L = inv.size, int(self.char_order), int(self.max_word_length)
        C = A + 1
        n_ctx = sum(C ** level for level in range(n))
        self._dims = np.array([A, n, n_ctx, n_ctx * (A + 1), L], dtype=np.int64)
        self._vocab: dict[str, int] = {"<s>": K.BOS, "</s>": K.EOS}
        self._words: list[str] = ["", ""]
        self._word_chars: list[np.ndarray] = [np.zeros(0, np.int32), np.zeros(0, np.int32)]
        self._chars: list[np.ndarray] = []
        self._sub_ids: list[np.ndarray] = []
        self._seg = np.zeros(0, dtype=np.int64)
        self._seg_n = np.zeros(0, dtype=np.int64)
        self._n_sentences = 0
        self._total_chars = 0
        depth = np.zeros(n_ctx, dtype=np.int32)
        offset, width = 0, 1
        for level in range(n):
            depth[offset:offset + width] = level
            offset += width
            width *= C
        self._char_depth = depth
        # discounts and strengths start at the usual values (Teh 2006)
        disc = np.full(n + 2, 0.5)
        conc = np.full(n + 2, 1.0)
        st = K.NPYLMState(
            rest_c=np.zeros(n_ctx + 1, np.int64), rest_t=np.zeros(n_ctx + 1, np.int64),
            rest_depth=np.concatenate([depth, [n]]).astype(np.int32),
            pair_c=np.zeros(n_ctx * (A + 1), np.int32), pair_t=np.zeros(n_ctx * (A + 1), np.int32),
            pair_head=np.full(n_ctx * (A + 1), -1, np.int32),
            pair_rest=np.repeat(np.arange(n_ctx, dtype=np.int32), A + 1),
            node_size=np.zeros(0, np.int32), node_next=np.zeros(0, np.int32),
            free=np.array([-1], np.int64),
            hkeys=np.full(1024, -1, np.int64), hvals=np.zeros(1024, np.int32),
            n_pairs=np.array([n_ctx * (A + 1)], np.int64),
            disc=disc, conc=conc, lam=np.array([5.0]), len_prob=np.zeros(L + 1),
            word_ptr=np.zeros(3, np.int64), word_chars=np.zeros(0, np.int32), dims=self._dims)
        self._state = st
        K.seed(int(np.random.default_rng(self.random_state).integers(2**31 - 1)))
        self._rng = np.random.default_rng(self.random_state)
        self._refresh_words()
        K.update_length_distribution(self._state)

    def _word_id(self, text: str, codes: np.ndarray) -> int:
        wid = self._vocab.get(text)
        if wid is None:
            wid = len(self._words)
            self._vocab[text] = wid
            self._words.append(text)
            self._word_chars.append(codes)
        return wid

    def _encode_sentences(self, utterances: Sequence[str]) -> tuple[list[np.ndarray], list[np.ndarray]]:
        inv = self.inventory_
        texts = inv.check_all(utterances)
        L = int(self.max_word_length)
        chars, subs = [], []
        for text in texts:
            codes = inv.encode(text)
            N = len(text)
            ids = np.full(N * L, -1, dtype=np.int64)
            for i in range(N):
                for k in range(1, min(L, N - i) + 1):
                    ids[i * L + k - 1] = self._word_id(text[i:i + k], codes[i:i + k])
            chars.append(codes)
            subs.append(ids)
        return chars, subs

    def _refresh_words(self) -> None:
        """Bring the word tables and every capacity up to the corpus (vocabulary, pairs, tables)."""
        st = self._state
        n_words = len(self._words)
        lengths = np.fromiter((len(c) for c in self._word_chars), dtype=np.int64, count=n_words)
        word_ptr = np.zeros(n_words + 1, np.int64)
        np.cumsum(lengths, out=word_ptr[1:])
        word_chars = (np.concatenate(self._word_chars).astype(np.int32) if n_words > 2
                      else np.zeros(0, np.int32))
        self._state = st._replace(word_ptr=word_ptr, word_chars=word_chars)
        self._ensure_capacity()

    def _ensure_capacity(self) -> None:
        """Room for what one sweep can add: restaurants of every word, pairs, hash slots, tables.

        Called before every sweep: the kernels write into these arrays without
        bounds checks, and every word token of a sweep may create two new
        word pairs.
        """
        st = self._state
        n_words = len(self._words)
        n_ctx = int(self._dims[2])
        R = n_ctx + 1 + n_words
        rest_c, rest_t, rest_depth = st.rest_c, st.rest_t, st.rest_depth
        if rest_c.shape[0] < R:
            cap = max(R, 2 * rest_c.shape[0])
            rest_c = _grow(rest_c, cap, 0)
            rest_t = _grow(rest_t, cap, 0)
            rest_depth = _grow(rest_depth, cap, int(self.char_order) + 1)
        # every word token adds at most two word pairs; every table needs one node
        tokens = self._total_chars + self._n_sentences
        need_pairs = int(st.n_pairs[0]) + 2 * tokens + 16
        pair_c, pair_t, pair_head, pair_rest = st.pair_c, st.pair_t, st.pair_head, st.pair_rest
        if pair_c.shape[0] < need_pairs:
            cap = max(need_pairs, 2 * pair_c.shape[0])
            pair_c, pair_t = _grow(pair_c, cap, 0), _grow(pair_t, cap, 0)
            pair_head, pair_rest = _grow(pair_head, cap, -1), _grow(pair_rest, cap, 0)
        hkeys, hvals = st.hkeys, st.hvals
        word_pairs = need_pairs - int(self._dims[3])
        if hkeys.shape[0] < 2 * word_pairs:
            cap = 1 << int(np.ceil(np.log2(max(2 * word_pairs, 1024))))
            new_keys, new_vals = np.full(cap, -1, np.int64), np.zeros(cap, np.int32)
            K.rehash(hkeys, hvals, new_keys, new_vals)
            hkeys, hvals = new_keys, new_vals
        n = int(self.char_order)
        need_nodes = (2 + 2 * n) * (tokens + self._total_chars) + 64
        node_size, node_next, free = st.node_size, st.node_next, st.free
        if node_size.shape[0] < need_nodes:
            old = node_size.shape[0]
            cap = max(need_nodes, 2 * old)
            node_size = _grow(node_size, cap, 0)
            node_next = _grow(node_next, cap, -1)
            # link the new nodes in front of the free list
            node_next[old:cap - 1] = np.arange(old + 1, cap, dtype=np.int32)
            node_next[cap - 1] = free[0]
            free = np.array([old], np.int64)
        self._state = st._replace(rest_c=rest_c, rest_t=rest_t, rest_depth=rest_depth,
                                  pair_c=pair_c, pair_t=pair_t, pair_head=pair_head,
                                  pair_rest=pair_rest, node_size=node_size, node_next=node_next,
                                  free=free, hkeys=hkeys, hvals=hvals)


    def _add_corpus(self, utterances: Sequence[str]) -> np.ndarray:
        """Append utterances to the corpus (unsegmented); returns their indices."""
        chars, subs = self._encode_sentences(utterances)
        first = self._n_sentences
        self._chars.extend(chars)
        self._sub_ids.extend(subs)
        self._n_sentences += len(chars)
        self._total_chars += sum(len(c) for c in chars)
        self._seg = _grow(self._seg, self._total_chars, 0)
        self._seg_n = _grow(self._seg_n, self._n_sentences, 0)
        self._pack()
        self._refresh_words()
        return np.arange(first, self._n_sentences, dtype=np.int64)

    def _pack(self) -> None:
        lens = np.fromiter((len(c) for c in self._chars), dtype=np.int64, count=len(self._chars))
        self._sent_ptr = np.zeros(len(lens) + 1, np.int64)
        np.cumsum(lens, out=self._sent_ptr[1:])
        self._chars_flat = np.concatenate(self._chars).astype(np.int32)
        sub_lens = lens * int(self.max_word_length)
        self._sub_ptr = np.zeros(len(lens) + 1, np.int64)
        np.cumsum(sub_lens, out=self._sub_ptr[1:])
        self._sub_flat = np.concatenate(self._sub_ids)

    # -- learning ------------------------------------------------------------
    def fit(self, utterances: Sequence[str], y=None, *, init: Sequence[Sequence[str]] | None = None
            ) -> "NPYLM":
        """Segment ``utterances`` (phoneme strings) by ``n_iter`` blocked Gibbs sweeps.

        ``init`` optionally gives a starting segmentation of every utterance
        (lists of words that concatenate to it, each at most L long). By
        default every utterance starts as one word (Mochihashi et al. 2009),
        cut into equal pieces where it is longer than L: the sampler then
        splits words apart. (Drawing the first segmentations from the empty
        model instead settles in a mode of syllable-sized words on the
        teacher's small vocabulary.)

        Raises
        ------
        EmptyUtterance, UnknownPhoneme
            An empty string, no strings, or characters outside the inventory.
        """
        self._reset()
        self._active = self._add_corpus(utterances)
        self.n_iter_ = 0
        self._set_segmentations(utterances, init if init is not None else
                                [_whole(t, int(self.max_word_length)) for t in utterances])
        self.sweep(int(self.n_iter))
        return self

    def _set_segmentations(self, utterances, init) -> None:
        if len(init) != len(utterances):
            raise InvalidInput(f"init has {len(init)} segmentations for {len(utterances)} utterances")
        L = int(self.max_word_length)
        for s, (text, words) in enumerate(zip(utterances, init)):
            if "".join(words) != text or any(not 1 <= len(w) <= L for w in words):
                raise InvalidInput(f"init segmentation {list(words)} does not split {text!r} into "
                                   f"words of 1 .. {L} phonemes")
            c0 = self._sent_ptr[s]
            self._seg[c0:c0 + len(words)] = [len(w) for w in words]
            self._seg_n[s] = len(words)
        K.add_sentences(self._state, self._sent_ptr, self._sub_flat, self._sub_ptr, self._seg,
                        self._seg_n, self._active, L)
        self._update_parameters()

    def sweep(self, n_sweeps: int = 1, which: np.ndarray | None = None) -> "NPYLM":
        """Run blocked Gibbs sweeps over the training utterances (or the indices ``which``)."""
        self._check_fitted()
        which = self._active if which is None else np.asarray(which, dtype=np.int64)
        for _ in range(n_sweeps):
            self._ensure_capacity()
            order = self._rng.permutation(which).astype(np.int64)
            K.gibbs_sweep(self._state, self._chars_flat, self._sent_ptr, self._sub_flat,
                          self._sub_ptr, self._seg, self._seg_n, order, int(self.max_word_length))
            self._update_parameters()
            self.n_iter_ += 1
        return self

    def _update_parameters(self) -> None:
        if self.sample_hyperparameters:
            K.sample_hyperparameters(self._state, 1.0, 1.0, 1.0, 1.0)
            total, tables = K.unigram_table_lengths(self._state)
            # Poisson mean of the word lengths: Gamma(1 + sum of lengths, 1 + number of words)
            self._state.lam[0] = max(self._rng.gamma(1.0 + total, 1.0 / (1.0 + tables)), 0.5)
        K.update_length_distribution(self._state)

    def _check_fitted(self) -> None:
        if not hasattr(self, "_state") or getattr(self, "_n_sentences", 0) == 0:
            raise NotFitted(f"this {type(self).__name__} has learned nothing yet; call fit first")

    # -- results -------------------------------------------------------------
    def _words_of(self, s: int, seg: np.ndarray, m: int) -> list[str]:
        text = self.inventory_.decode(self._chars[s])
        out, t = [], 0
        for k in seg[self._sent_ptr[s]:self._sent_ptr[s] + m]:
            out.append(text[t:t + int(k)])
            t += int(k)
        return out

    @property
    def segmentations_(self) -> list[list[str]]:
        self._check_fitted()
        return [self._words_of(int(s), self._seg, int(self._seg_n[s])) for s in self._active]

    @property
    def discount_(self) -> np.ndarray:
        return self._state.disc.copy()

    @property
    def strength_(self) -> np.ndarray:
        return self._state.conc.copy()

    @property
    def poisson_lambda_(self) -> float:
        return float(self._state.lam[0])

    def _query(self, utterances: Sequence[str]) -> np.ndarray:
        """Indices of ``utterances`` in the corpus arrays, appended (not learned) when new."""
        return self._add_corpus(utterances)

    def segment(self, utterances: Sequence[str]) -> list[list[str]]:
        """The Viterbi segmentation of each utterance under the learned model (which is unchanged)."""
        seg, counts, _ = self._viterbi(utterances)
        return seg

    def segment_with_scores(self, utterances: Sequence[str]) -> tuple[list[list[str]], np.ndarray]:
        """Viterbi segmentations and their log-probabilities log p(words) under the model."""
        seg, _, logp = self._viterbi(utterances)
        return seg, logp

    def _viterbi(self, utterances):
        self._check_fitted()
        which = self._query(utterances)
        out_seg = np.zeros_like(self._seg)
        out_n = np.zeros(self._n_sentences, np.int64)
        out_logp = np.zeros(self._n_sentences)
        K.viterbi_segment(self._state, self._chars_flat, self._sent_ptr, self._sub_flat,
                          self._sub_ptr, which, int(self.max_word_length), out_seg, out_n, out_logp)
        words = [self._words_of(int(s), out_seg, int(out_n[s])) for s in which]
        self._forget_queries(which)
        return words, out_n[which], out_logp[which]

    def sample_segmentations(self, utterance: str, n_samples: int) -> list[list[str]]:
        """``n_samples`` segmentations of one utterance drawn from p(w | s, model) (model unchanged)."""
        return self.sample_segmentations_of([utterance], n_samples)[0]

    def sample_segmentations_of(self, utterances: Sequence[str], n_samples: int) -> list[list[list[str]]]:
        """``n_samples`` segmentations of each utterance from p(w | s, model), the model unchanged.

        The same as :meth:`sample_segmentations` per utterance, with the
        utterances added to the lattice once.
        """
        self._check_fitted()
        check_count("NPYLM.sample_segmentations_of n_samples", n_samples)
        texts = list(utterances)
        which = self._query(texts)
        out = []
        for s, text in zip(which, texts):
            ends = np.zeros((n_samples, len(text)), np.int8)
            K.sample_segment(self._state, self._chars_flat, self._sent_ptr, self._sub_flat,
                             self._sub_ptr, int(s), int(self.max_word_length), n_samples, ends)
            samples = []
            for row in ends:
                cuts = [0, *(np.flatnonzero(row) + 1).tolist()]
                samples.append([text[a:b] for a, b in zip(cuts[:-1], cuts[1:])])
            out.append(samples)
        self._forget_queries(which)
        return out

    def word_probability(self, word: str, previous: str | None = None) -> float:
        """p(word | previous word) of the model (``None``: the sentence start; ``""``: the end)."""
        self._check_fitted()
        inv = self.inventory_
        w = K.EOS if word == "" else self._word_id(inv.check(word, what="word"), inv.encode(word))
        u = K.BOS if previous is None else self._word_id(inv.check(previous, what="word"),
                                                           inv.encode(previous))
        self._refresh_words()
        return float(K.word_probability(self._state, u, w))

    def base_probability(self, words: Sequence[str]) -> np.ndarray:
        """G0(w) of each word: the character HPYLM's spelling probability with the length correction.

        The base measure of the word unigram (Mochihashi et al. 2009, Sect. 4.3):
        a distribution over every phoneme string, so a long string that was
        never seen as a word costs more than a short one.
        """
        self._check_fitted()
        inv = self.inventory_
        ids = np.fromiter((self._word_id(inv.check(w, what="word"), inv.encode(w)) for w in words),
                          dtype=np.int64, count=len(words))
        self._refresh_words()
        return K.word_bases(self._state, ids, np.zeros(len(ids)))

    def _forget_queries(self, which: np.ndarray) -> None:
        """Drop query utterances appended after the training corpus (they were not learned)."""
        if which.size == 0 or int(which[0]) < self._n_learned():
            return
        first = int(which[0])
        del self._chars[first:]
        del self._sub_ids[first:]
        self._n_sentences = first
        self._total_chars = int(sum(len(c) for c in self._chars))
        self._seg = self._seg[:self._total_chars].copy()
        self._seg_n = self._seg_n[:first].copy()
        self._pack()

    def _n_learned(self) -> int:
        return int(self._active.max()) + 1 if self._active.size else 0


class OnlineNPYLM(NPYLM):
    """Pseudo-online NPYLM (Algorithm 2 of the long-term paper).

    Parameters
    ----------
    window : int
        L of the paper: utterances held and resampled (100).
    sweeps_per_utterance : int
        J of the paper: sweeps over the held utterances after each new one (10).
    first_segmentation : {"sample", "whole"}
        How a new utterance enters the model: "sample" draws w(s) from the
        current model (line 2 of Algorithm 2); "whole" adds it as one word
        (cut into pieces of at most L), as the batch learner starts, for the
        J sweeps to split.
    Other parameters as :class:`NPYLM` (``n_iter`` is not used).

    Examples
    --------
    >>> words = ["kupu", "redo", "bokusu", "isu", "sofuto"]
    >>> corpus = [a + b + c for a in words for b in words for c in words if len({a, b, c}) == 3]
    >>> model = OnlineNPYLM(max_word_length=8, window=30, sweeps_per_utterance=3, random_state=0)
    >>> for text in corpus:
    ...     _ = model.partial_fit([text])
    >>> len(model.segmentations_), len(model._held)
    (60, 30)
    """

    def __init__(self, max_word_length: int = 12, *, window: int = 100, sweeps_per_utterance: int = 10,
                 first_segmentation: str = "sample", char_order: int = 3,
                 sample_hyperparameters: bool = True, inventory: PhonemeInventory | None = None,
                 random_state: int | None = None):
        super().__init__(max_word_length, char_order=char_order, n_iter=1,
                         sample_hyperparameters=sample_hyperparameters, inventory=inventory,
                         random_state=random_state)
        self.window = window
        self.sweeps_per_utterance = sweeps_per_utterance
        self.first_segmentation = first_segmentation

    def partial_fit(self, utterances: Sequence[str], y=None) -> "OnlineNPYLM":
        """Learn from new utterances, one at a time (Algorithm 2 for each)."""
        check_count("OnlineNPYLM window", self.window)
        check_count("OnlineNPYLM sweeps_per_utterance", self.sweeps_per_utterance)
        if self.first_segmentation not in ("sample", "whole"):
            raise InvalidConfig("OnlineNPYLM first_segmentation must be 'sample' or 'whole', "
                                f"got {self.first_segmentation!r}")
        if not hasattr(self, "_state"):
            self._reset()
            self._active = np.zeros(0, np.int64)
            self._held: list[int] = []
            self.n_iter_ = 0
        self.inventory_.check_all(utterances)
        for text in utterances:
            s = int(self._add_corpus([text])[0])
            self._active = np.append(self._active, s)
            L = int(self.max_word_length)
            if self.first_segmentation == "whole":
                words = _whole(text, L)
                c0 = self._sent_ptr[s]
                self._seg[c0:c0 + len(words)] = [len(w) for w in words]
                self._seg_n[s] = len(words)
                K.add_sentences(self._state, self._sent_ptr, self._sub_flat, self._sub_ptr,
                                self._seg, self._seg_n, np.array([s], np.int64), L)
            else:
                # line 2-4: w(s) ~ p(w | s, Theta), added to Theta; s joins the held set S
                K.gibbs_sweep(self._state, self._chars_flat, self._sent_ptr, self._sub_flat,
                              self._sub_ptr, self._seg, self._seg_n, np.array([s], np.int64), L)
            self._held.append(s)
            if len(self._held) > self.window:
                self._held.pop(0)          # line 5-7: leaves S, its words stay in Theta
            self.sweep(int(self.sweeps_per_utterance), which=np.array(self._held, np.int64))
        return self

    def fit(self, utterances: Sequence[str], y=None) -> "OnlineNPYLM":
        for name in ("_state", "_held"):
            if hasattr(self, name):
                delattr(self, name)
        return self.partial_fit(utterances)


def _whole(text: str, L: int) -> list[str]:
    """The utterance as one word, or as few equal pieces of at most L phonemes."""
    pieces = -(-len(text) // L)
    size = -(-len(text) // pieces)
    return [text[i:i + size] for i in range(0, len(text), size)]


def _grow(array: np.ndarray, size: int, fill) -> np.ndarray:
    if array.shape[0] >= size:
        return array
    out = np.full(size, fill, dtype=array.dtype)
    out[:array.shape[0]] = array
    return out
