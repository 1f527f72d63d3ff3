"""The simulated teacher's speech and the robot's phoneme recogniser.

The teacher says short sentences about the object in front of the robot
("this is a red cup", "it is soft"), with function words around the words that
mean something, as in the word paper's Fig. 6. A sentence becomes a phoneme
string over a small romanised inventory
(:class:`~graspling.concepts.phonemes.PhonemeInventory`), and then passes
through a recognition-error channel: a phoneme recogniser without a language
model, which substitutes similar phonemes, drops some and inserts others.

The channel is a confusion network. Every phoneme of the spoken string is a
slot whose candidates are the phoneme itself, a phoneme that sounds like it
and nothing (a deletion); between phonemes a slot holds nothing or an inserted
phoneme. Per slot, the recogniser's best candidate is drawn with the
configured rates (so the 1-best string has the configured phoneme error rate
(S + D + I) / N in expectation); the losing candidates get acoustic costs, the
true phoneme losing by a small margin when it lost (``margin_error``), wrong
ones by a larger one (``margin_correct``). The N-best hypotheses are the N
cheapest distinct paths through the network, ranked by likelihood: the truth
is often among them, not always first, as with a real recogniser.

Ground truth is kept for scoring: the spoken words, their phoneme string and
the word boundaries, projected onto each hypothesis through the network (a
boundary sits after everything the recogniser produced for the phonemes
before it).
"""

from __future__ import annotations

import heapq
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from graspling.concepts.phonemes import PhonemeInventory
from graspling.config import StageConfig
from graspling.errors import InvalidConfig, InvalidInput

#: Function words of the teacher's sentences.
FUNCTION_WORDS = ("this", "is", "a", "it", "the", "look", "here")

#: Sentence templates: {0}, {1} are content words; the rest are function words.
TEMPLATES = ("this is a {0}", "this is {0}", "it is {0}", "it is a {0} {1}", "look a {0}",
             "the {0} is {1}", "here is a {0}", "{0} {1}", "look it is {0}", "this {0} is {1}",
             "a {0}", "it is {0} {1}")


@dataclass(frozen=True)
class Utterance:
    """What the teacher said: the words (romanised), their phoneme string, the word boundaries.

    ``boundaries`` are the positions in ``phonemes`` where a word starts, the
    first (0) excluded.
    """

    words: tuple[str, ...]
    phonemes: str
    boundaries: tuple[int, ...]

    @classmethod
    def from_words(cls, words: Sequence[str]) -> "Utterance":
        words = tuple(words)
        if not words or any(not w for w in words):
            raise InvalidInput("an utterance needs at least one non-empty word")
        cuts = np.cumsum([len(w) for w in words])[:-1]
        return cls(words, "".join(words), tuple(int(c) for c in cuts))


@dataclass(frozen=True)
class Hypothesis:
    """One recognition hypothesis: the phoneme string, its log-likelihood, the true boundaries on it."""

    phonemes: str
    log_likelihood: float
    boundaries: tuple[int, ...]


def describe(content: Sequence[str], rng: np.random.Generator,
             inventory: PhonemeInventory | None = None) -> Utterance:
    """A teacher sentence about an object from one or two content words (English).

    A template is drawn, filled with the words in order, and every word is
    romanised into ``inventory``.
    """
    inventory = inventory or PhonemeInventory.default()
    content = [w for w in content if w]
    if not content:
        raise InvalidInput("the teacher needs at least one content word to describe an object")
    pool = [t for t in TEMPLATES if ("{1}" in t) == (len(content) > 1)]
    template = pool[int(rng.integers(len(pool)))]
    text = template.format(*content[:2])
    words = [inventory.romanise(w) for w in text.split()]
    return Utterance.from_words([w for w in words if w])


@dataclass(frozen=True)
class ChannelConfig(StageConfig):
    """The recognition-error channel.

    error_rate : expected phoneme error rate (S + D + I) / N of the 1-best string
    n_best : hypotheses returned per utterance (distinct strings)
    substitution, deletion, insertion : shares of the errors (sum to 1)
    similar_share : share of substitutions to a similar phoneme (the rest: any phoneme)
    margin_error : mean cost by which the true phoneme loses where the recogniser erred
    margin_correct : mean cost by which a wrong candidate loses where it was right
    """

    error_rate: float = 0.1
    n_best: int = 10
    substitution: float = 0.6
    deletion: float = 0.2
    insertion: float = 0.2
    similar_share: float = 0.8
    margin_error: float = 0.7
    margin_correct: float = 2.0

    def validate(self) -> None:
        if not 0.0 <= self.error_rate <= 0.9:
            raise InvalidConfig(f"ChannelConfig.error_rate must lie in [0, 0.9], got {self.error_rate}")
        if isinstance(self.n_best, bool) or not isinstance(self.n_best, int) or self.n_best < 1:
            raise InvalidConfig(f"ChannelConfig.n_best must be an integer >= 1, got {self.n_best!r}")
        shares = (self.substitution, self.deletion, self.insertion)
        if any(s < 0 for s in shares) or abs(sum(shares) - 1.0) > 1e-9:
            raise InvalidConfig("ChannelConfig: substitution + deletion + insertion must be 1, "
                                f"each >= 0; got {shares}")
        if not 0.0 <= self.similar_share <= 1.0:
            raise InvalidConfig("ChannelConfig.similar_share must lie in [0, 1]")
        if self.margin_error <= 0 or self.margin_correct <= 0:
            raise InvalidConfig("ChannelConfig margins must be > 0")


class RecognitionChannel:
    """A phoneme recogniser with errors and N-best output (see the module docstring).

    Examples
    --------
    >>> import numpy as np
    >>> channel = RecognitionChannel(ChannelConfig(error_rate=0.0, n_best=3))
    >>> u = Utterance.from_words(["zisu", "isu", "kupu"])
    >>> best = channel.recognise(u, np.random.default_rng(0))[0]
    >>> best.phonemes, best.boundaries
    ('zisuisukupu', (4, 7))
    """

    def __init__(self, config: ChannelConfig | None = None, inventory: PhonemeInventory | None = None):
        self.config = config or ChannelConfig()
        self.inventory = inventory or PhonemeInventory.default()

    def _substitute(self, phoneme: str, rng: np.random.Generator) -> str:
        near = self.inventory.neighbours(phoneme)
        if near and rng.random() < self.config.similar_share:
            return near[int(rng.integers(len(near)))]
        others = [c for c in self.inventory.phonemes if c != phoneme]
        return others[int(rng.integers(len(others)))] if others else phoneme

    def _network(self, phonemes: str, rng: np.random.Generator):
        """Slots of (candidates, costs) and, per slot, the index of the true phoneme it follows."""
        cfg = self.config
        p = cfg.error_rate
        slots: list[tuple[list[str], list[float]]] = []
        owner: list[int] = []
        for i, ph in enumerate(phonemes):
            sub = self._substitute(ph, rng)
            cands = [ph, sub, ""] if sub != ph else [ph, ""]
            r = rng.random()
            if sub != ph and r < p * cfg.substitution:
                win = 1
            elif r < p * (cfg.substitution + cfg.deletion):
                win = len(cands) - 1
            else:
                win = 0
            slots.append((cands, self._costs(len(cands), win, truth=0, rng=rng)))
            owner.append(i)
            # the insertion slot after phoneme i
            ins = self._substitute(ph, rng) if rng.random() < 0.5 else \
                self.inventory.phonemes[int(rng.integers(self.inventory.size))]
            win = 1 if rng.random() < p * cfg.insertion else 0
            slots.append((["", ins], self._costs(2, win, truth=0, rng=rng)))
            owner.append(i)
        return slots, owner

    def _costs(self, n: int, win: int, truth: int, rng: np.random.Generator) -> list[float]:
        costs = []
        for c in range(n):
            if c == win:
                costs.append(0.0)
            elif c == truth:
                costs.append(float(rng.exponential(self.config.margin_error)))
            else:
                costs.append(float(rng.exponential(self.config.margin_correct)) + 0.1)
        return costs

    def recognise(self, utterance: Utterance, rng: np.random.Generator) -> list[Hypothesis]:
        """The N-best hypotheses of one utterance, best first (distinct, non-empty strings)."""
        if not isinstance(utterance, Utterance):
            raise InvalidInput(f"recognise takes an Utterance, got {type(utterance).__name__}")
        self.inventory.check(utterance.phonemes)
        slots, owner = self._network(utterance.phonemes, rng)
        deviations = sorted((cost, s, c) for s, (cands, costs) in enumerate(slots)
                            for c, cost in enumerate(costs) if cost > 0.0)
        best_choice = [costs.index(0.0) for _, costs in slots]
        n_best = self.config.n_best
        seen: dict[str, Hypothesis] = {}
        # k cheapest subsets of deviations (each generated once), at most one per slot
        heap: list[tuple[float, int, tuple[int, ...]]] = [(0.0, -1, ())]
        pops = 0
        while heap and len(seen) < n_best and pops < 50 * n_best + 200:
            total, last, chosen = heapq.heappop(heap)
            pops += 1
            slots_used = [deviations[i][1] for i in chosen]
            if len(set(slots_used)) == len(slots_used):
                choice = list(best_choice)
                for i in chosen:
                    choice[deviations[i][1]] = deviations[i][2]
                text, bounds = self._path(slots, owner, choice, utterance.boundaries)
                if text and text not in seen:
                    seen[text] = Hypothesis(text, -total, bounds)
            nxt = last + 1
            if nxt < len(deviations):
                heapq.heappush(heap, (total + deviations[nxt][0], nxt, chosen + (nxt,)))
                if last >= 0:
                    heapq.heappush(heap, (total - deviations[last][0] + deviations[nxt][0], nxt,
                                          chosen[:-1] + (nxt,)))
        if not seen:  # everything deleted: the recogniser heard the phonemes as they are
            seen[utterance.phonemes] = Hypothesis(utterance.phonemes, 0.0, utterance.boundaries)
        return sorted(seen.values(), key=lambda h: -h.log_likelihood)

    @staticmethod
    def _path(slots, owner, choice, true_boundaries) -> tuple[str, tuple[int, ...]]:
        pieces = [slots[s][0][c] for s, c in enumerate(choice)]
        length_after = np.zeros(max(owner) + 2 if owner else 1, dtype=np.int64)
        for s, piece in enumerate(pieces):
            length_after[owner[s] + 1] += len(piece)
        position = np.cumsum(length_after)       # position[i]: output length before phoneme i
        text = "".join(pieces)
        bounds = sorted({int(position[b]) for b in true_boundaries} - {0, len(text)})
        return text, tuple(bounds)


def phoneme_error_rate(reference: str, hypothesis: str) -> float:
    """(S + D + I) / N by Levenshtein alignment."""
    from rapidfuzz.distance import Levenshtein

    if not reference:
        raise InvalidInput("phoneme error rate of an empty reference")
    return Levenshtein.distance(reference, hypothesis) / len(reference)


@dataclass(frozen=True)
class SegmentationScores:
    """Word-boundary precision/recall/F and word-token precision/recall/F."""

    boundary_precision: float
    boundary_recall: float
    boundary_f: float
    token_precision: float
    token_recall: float
    token_f: float


def _f(p: float, r: float) -> float:
    return 2 * p * r / (p + r) if p + r > 0 else 0.0


def segmentation_scores(predicted: Sequence[Sequence[int]], truth: Sequence[Sequence[int]],
                        lengths: Sequence[int]) -> SegmentationScores:
    """Score segmentations against the true boundaries (internal word starts, 0 excluded).

    A predicted word token is correct when both its ends are true boundaries
    with no true boundary between them (the usual token F of word segmentation).
    """
    if not (len(predicted) == len(truth) == len(lengths)):
        raise InvalidInput("segmentation_scores: predicted, truth and lengths differ in length")
    tp = n_pred = n_true = 0
    ttp = t_pred = t_true = 0
    for pred, true, n in zip(predicted, truth, lengths):
        ps, ts = set(pred), set(true)
        tp += len(ps & ts)
        n_pred += len(ps)
        n_true += len(ts)
        pw = _spans(sorted(ps), n)
        tw = _spans(sorted(ts), n)
        ttp += len(pw & tw)
        t_pred += len(pw)
        t_true += len(tw)
    bp = tp / n_pred if n_pred else 0.0
    br = tp / n_true if n_true else 0.0
    tp_ = ttp / t_pred if t_pred else 0.0
    tr = ttp / t_true if t_true else 0.0
    return SegmentationScores(bp, br, _f(bp, br), tp_, tr, _f(tp_, tr))


def _spans(bounds: list[int], n: int) -> set[tuple[int, int]]:
    cuts = [0, *bounds, n]
    return {(a, b) for a, b in zip(cuts[:-1], cuts[1:])}


def object_content_words(description: Sequence[str]) -> list[str]:
    """The words of an object description that mean something (function words dropped)."""
    drop = set(FUNCTION_WORDS)
    return [w for w in description if w not in drop]


def speak_about(descriptions: Sequence[Sequence[str]], utterances_per_object: int, seed: int,
                inventory: PhonemeInventory | None = None) -> list[tuple[int, Utterance]]:
    """Teacher sentences about every object, ``utterances_per_object`` each, seeded.

    Each sentence names one or two of the object's content words (its
    description without function words; the whole description when it has
    only function words), drawn without replacement.

    Returns
    -------
    list of (object index, Utterance), objects in order
    """
    if utterances_per_object < 1:
        raise InvalidConfig("utterances_per_object must be >= 1")
    rng = np.random.default_rng(seed)
    out = []
    for j, description in enumerate(descriptions):
        content = sorted(set(object_content_words(description))) or sorted(set(description))
        if not content:
            raise InvalidInput(f"object {j} has an empty description")
        for _ in range(utterances_per_object):
            k = min(len(content), 1 + int(rng.random() < 0.7))
            picked = [content[i] for i in rng.choice(len(content), size=k, replace=False)]
            out.append((j, describe(picked, rng, inventory)))
    return out


def teacher_corpus(n_utterances: int = 1000, seed: int = 0, n_objects: int = 50,
                   inventory: PhonemeInventory | None = None) -> list[Utterance]:
    """``n_utterances`` teacher sentences about the objects of the synthetic set (seeded)."""
    from .multimodal import make_multimodal_objects

    if n_utterances < 1:
        raise InvalidConfig("n_utterances must be >= 1")
    data = make_multimodal_objects(n_objects, seed=seed)
    per = -(-n_utterances // data.n_objects)
    spoken = speak_about(data.descriptions, per, seed + 1, inventory)
    rng = np.random.default_rng(seed + 2)
    order = rng.permutation(len(spoken))[:n_utterances]
    return [spoken[i][1] for i in order]


@dataclass(frozen=True)
class HeardWords:
    """Word histograms the robot builds from what it heard (see :func:`heard_word_histograms`).

    histograms : (n_objects, n_words) one row per object, over ``lexicon``
    lexicon : the words found by segmentation, in column order
    heard : per object, the 1-best phoneme strings of its utterances
    segmented : per object, their segmentations
    """

    histograms: np.ndarray
    lexicon: tuple[str, ...]
    heard: tuple[tuple[str, ...], ...]
    segmented: tuple[tuple[tuple[str, ...], ...], ...]


def heard_word_histograms(descriptions: Sequence[Sequence[str]], seed: int, *,
                          utterances_per_object: int = 4, error_rate: float = 0.1,
                          sweeps: int = 100, max_word_length: int = 10,
                          voting_threshold: float | None = 0.5,
                          inventory: PhonemeInventory | None = None) -> HeardWords:
    """The words modality from speech: the teacher's sentences heard with errors and segmented.

    Each object's description (written words) becomes ``utterances_per_object``
    teacher sentences (:func:`speak_about`), the recogniser's 1-best strings at
    ``error_rate`` (:class:`RecognitionChannel`), segmented by an NPYLM learned
    on all of them (``sweeps`` blocked Gibbs sweeps, then Viterbi); the words
    found make the lexicon, and each object's histogram is built by
    edit-distance voting (Algorithm 3 of the long-term paper, threshold D =
    ``voting_threshold``) or, with ``voting_threshold=None``, by exact counts.

    Raises
    ------
    InvalidConfig
        A bad count, error rate or threshold.
    """
    from graspling.concepts.npylm import NPYLM
    from graspling.concepts.word_voting import Lexicon, vote_histogram

    inventory = inventory or PhonemeInventory.default()
    if isinstance(sweeps, bool) or not isinstance(sweeps, int) or sweeps < 1:
        raise InvalidConfig(f"heard_word_histograms: sweeps must be an integer >= 1, got {sweeps!r}")
    channel = RecognitionChannel(ChannelConfig(error_rate=error_rate, n_best=1), inventory)
    spoken = speak_about(descriptions, utterances_per_object, seed, inventory)
    rng = np.random.default_rng([seed, 13])
    texts = [channel.recognise(u, rng)[0].phonemes for _, u in spoken]
    owner = [j for j, _ in spoken]
    model = NPYLM(max_word_length=max_word_length, n_iter=sweeps, inventory=inventory,
                  random_state=seed).fit(texts)
    segmented = model.segment(texts)
    lexicon = Lexicon(inventory=inventory)
    per_object: list[list[str]] = [[] for _ in descriptions]
    for j, words in zip(owner, segmented):
        per_object[j].extend(words)
        for w in words:
            lexicon.add(w)
    if voting_threshold is None:
        rows = [lexicon.histogram(words) for words in per_object]
    else:
        rows = [vote_histogram(words, lexicon, threshold=voting_threshold, grow=False)
                for words in per_object]
    heard = [[] for _ in descriptions]
    segs = [[] for _ in descriptions]
    for j, text, words in zip(owner, texts, segmented):
        heard[j].append(text)
        segs[j].append(tuple(words))
    return HeardWords(np.vstack(rows), lexicon.words, tuple(tuple(h) for h in heard),
                      tuple(tuple(s) for s in segs))
