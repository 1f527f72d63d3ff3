"""The long-term learning loop of the long-term paper (Sect. II-C to II-E), object after object.

Each step the teacher shows the robot one object and says a few sentences
about it; the robot

1. hears them through the recognition channel (1-best phoneme strings with
   errors, :class:`~graspling.evaluation.speech.RecognitionChannel`);
2. segments them with the pseudo-online NPYLM (Algorithm 2: the latest
   ``window`` utterances held, ``sweeps_per_utterance`` sweeps per new one,
   :class:`~graspling.concepts.npylm.OnlineNPYLM`);
3. adds the new words to its lexicon, each at the next free index of a word
   histogram of fixed capacity ("as large as possible", Sect. II-C), and
   builds the object's word histogram, by edit-distance voting (Algorithm 3,
   Eq. 5) or by exact counts;
4. updates PFoMLDA with the object's visual, auditory, haptic and word
   histograms (Algorithm 1), the object's data then discarded.

Two robots learn side by side from the same speech and segmentation, one
with voting and one without; beside them, as references, one learns from the
words the teacher said (clean) and one from the senses alone. Along the run the loop records the lexicon
size and how much of it is meaningful (a word the teacher said, exactly, or a
misheard duplicate of one: within the voting distance D), the share of the
word histograms' mass on meaningful words, the categorisation accuracy of
the objects taught so far (Eq. 1, from each object's senses and the word
histogram it was given), and the words each robot
infers for held-out objects (one per category, never taught) from what it
sees (Eq. 2), with and without the TF-IDF weighting (Eq. 3-4): the share of
inferred words that suit the object (a word of its category or attribute,
duplicates included) and the share that are function words.

Where this departs from the paper: the teacher is simulated and says
sentences from templates (:mod:`~graspling.evaluation.speech`); the objects
are the synthetic set of :mod:`~graspling.evaluation.multimodal`, taught in a
seeded order that repeats them; inference uses the best particle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from rapidfuzz.distance import Levenshtein
from rapidfuzz.process import cdist

from graspling.concepts.clustering_metrics import categorization_accuracy
from graspling.concepts.npylm import OnlineNPYLM
from graspling.concepts.pf_mlda import PFoMLDA
from graspling.concepts.phonemes import PhonemeInventory
from graspling.concepts.word_recall import recall_words, tfidf_word_probabilities
from graspling.concepts.word_voting import Lexicon, vote_histogram
from graspling.config import StageConfig, require_positive
from graspling.errors import InvalidConfig

from .multimodal import CATEGORIES, SILENT_SOUNDS, SOFT_HAPTICS, make_multimodal_objects
from .speech import FUNCTION_WORDS, ChannelConfig, RecognitionChannel, speak_about

SENSES = ("visual", "audio", "haptic")
VARIANTS = ("voting", "exact")
#: References beside the two robots: the words the teacher said, clean, and no words at all.
REFERENCES = ("clean", "none")


@dataclass(frozen=True)
class LongTermConfig(StageConfig):
    """Settings of ``graspling long-term``.

    n_objects : learning steps (objects taught, one after another; the pool repeats)
    pool_objects : size of the synthetic object set (one object per category held out)
    utterances_per_object : teacher sentences per step
    error_rate : phoneme error rate of the recogniser
    window, sweeps_per_utterance : L and J of Algorithm 2 (100, 10)
    word_capacity : length of the word histograms (the paper's "as large as possible"
        BoW); a lexicon that outgrows it is an :class:`~graspling.errors.InvalidInput`
    voting_threshold : D of Algorithm 3
    n_particles, online_iter, transform_iter, weights, pi : PFoMLDA's settings (the words'
        prior pi small: the histograms have ``word_capacity`` columns, most of them empty)
    eval_every : steps between two evaluations (and the last step)
    A : word threshold of the inferred words (Eq. 17 of the online MLDA paper)
    """

    n_objects: int = 100
    pool_objects: int = 50
    utterances_per_object: int = 3
    error_rate: float = 0.2
    max_word_length: int = 10
    window: int = 100
    sweeps_per_utterance: int = 10
    word_capacity: int = 5000
    voting_threshold: float = 0.5
    n_particles: int = 10
    online_iter: int = 20
    transform_iter: int = 20
    weights: tuple = (200, 200, 200, 100)
    pi: tuple = (1.0, 1.0, 1.0, 0.01)
    eval_every: int = 10
    A: float = 0.5

    def validate(self) -> None:
        require_positive("LongTermConfig", n_objects=self.n_objects, pool_objects=self.pool_objects,
                         utterances_per_object=self.utterances_per_object,
                         max_word_length=self.max_word_length, window=self.window,
                         sweeps_per_utterance=self.sweeps_per_utterance, n_particles=self.n_particles,
                         online_iter=self.online_iter, transform_iter=self.transform_iter,
                         eval_every=self.eval_every)
        if self.pool_objects < 2 * len(CATEGORIES):
            raise InvalidConfig(f"LongTermConfig.pool_objects must be at least {2 * len(CATEGORIES)} "
                                "(one object per category is held out)")
        if not 0.0 <= self.error_rate <= 0.9:
            raise InvalidConfig("LongTermConfig.error_rate must lie in [0, 0.9]")
        if not 0.0 <= self.voting_threshold < 1.0 or not 0.0 <= self.A <= 1.0:
            raise InvalidConfig("LongTermConfig: voting_threshold in [0, 1), A in [0, 1]")
        if self.word_capacity < 1 or len(self.weights) != 4 or len(self.pi) != 4:
            raise InvalidConfig("LongTermConfig: word_capacity >= 1, four modality weights and priors")
        if any(not p > 0 for p in self.pi):
            raise InvalidConfig("LongTermConfig.pi: every modality's prior must be > 0")


class _WordKinds:
    """Which lexicon words are meaningful: said by the teacher, or a misheard duplicate of one."""

    def __init__(self, true_words, content_of_category, threshold: float):
        self.true = sorted(set(true_words))
        self.threshold = threshold
        self.content = content_of_category         # category -> set of suitable true words
        self.function = {w for w in self.true if w in _function_words()}
        self._nearest: dict[str, tuple[str, float]] = {}

    def nearest(self, words) -> None:
        new = [w for w in words if w not in self._nearest]
        if not new:
            return
        dist = cdist(new, self.true, scorer=Levenshtein.distance, dtype=np.int32, workers=1)
        longer = np.maximum(np.array([len(w) for w in new])[:, None],
                            np.array([len(w) for w in self.true])[None, :])
        weight = (longer - dist) / longer
        best = weight.argmax(axis=1)
        for w, b, row in zip(new, best, weight):
            self._nearest[w] = (self.true[b], float(row[b]))

    def kind(self, word: str) -> str:
        """"exact", "duplicate" (Eq. 5 weight above D to a true word) or "meaningless"."""
        self.nearest([word])
        target, weight = self._nearest[word]
        if weight >= 1.0:
            return "exact"
        return "duplicate" if weight > self.threshold else "meaningless"

    def meaning(self, word: str) -> str | None:
        """The true word a lexicon word stands for (itself or the one it duplicates), else None."""
        return self._nearest[word][0] if self.kind(word) != "meaningless" else None


def _function_words() -> set[str]:
    inv = PhonemeInventory.default()
    return {inv.romanise(w) for w in FUNCTION_WORDS}


def _category_content(inventory: PhonemeInventory) -> dict[int, set[str]]:
    out = {}
    for c, (_, _, a, h, words) in enumerate(CATEGORIES):
        pool = list(words) + ["soft" if h in SOFT_HAPTICS else "hard",
                              "quiet" if a in SILENT_SOUNDS else "sound"]
        out[c] = {inventory.romanise(w) for w in pool}
    return out


def _teaching_order(labels: np.ndarray, n_steps: int, rng: np.random.Generator):
    """Held-out objects (one per category) and the order the others are taught in (repeating)."""
    test = np.array([rng.choice(np.flatnonzero(labels == c)) for c in np.unique(labels)])
    train = np.setdiff1d(np.arange(labels.size), test)
    order = np.concatenate([rng.permutation(train) for _ in range(-(-n_steps // train.size))])
    return test, order[:n_steps]


def _pfomlda(cfg: LongTermConfig, k: int, seed, words: bool = True) -> PFoMLDA:
    m = 4 if words else 3
    return PFoMLDA(n_components=k, n_particles=cfg.n_particles, n_iter=cfg.online_iter,
                   transform_iter=cfg.transform_iter, weights=tuple(cfg.weights[:m]),
                   pi=tuple(cfg.pi[:m]), random_state=seed)


def _word_block(model: PFoMLDA) -> tuple[np.ndarray, np.ndarray]:
    """beta of the words (K, W) and the word counts (K, W) of the best particle."""
    return np.asarray(model.beta_[3]), model.feature_counts(3)


def long_term_run(cfg: LongTermConfig, seed: int, progress=None) -> dict:
    """Run the loop; returns the curves and the run's summary (see the module docstring)."""
    inventory = PhonemeInventory.default()
    data = make_multimodal_objects(cfg.pool_objects, seed=seed)
    test, order = _teaching_order(data.labels, cfg.n_objects, np.random.default_rng([seed, 21]))
    channel = RecognitionChannel(ChannelConfig(error_rate=cfg.error_rate, n_best=1))
    spoken, heard = [], []
    for t, j in enumerate(order):
        # a stream per step: a run of N objects is the beginning of a longer one
        step_rng = np.random.default_rng([seed, 22, t])
        said = speak_about([data.descriptions[j]], cfg.utterances_per_object,
                           int(step_rng.integers(2**31)))
        spoken.append(said)
        heard.append([channel.recognise(u, step_rng)[0].phonemes for _, u in said])
    true_words = {inventory.romanise(w) for w in data.lexicon} | _function_words()
    true_words = {w for w in true_words if w}
    kinds = _WordKinds(true_words, _category_content(inventory), cfg.voting_threshold)
    capacity = int(cfg.word_capacity)
    senses = [data.histograms[m] for m in SENSES]
    k = data.n_categories

    segmenter = OnlineNPYLM(max_word_length=cfg.max_word_length, window=cfg.window,
                            sweeps_per_utterance=cfg.sweeps_per_utterance, random_state=seed)
    lexicon = Lexicon(inventory=inventory)
    models = {v: _pfomlda(cfg, k, 1000 * seed + 31 + i, words=v != "none")
              for i, v in enumerate(VARIANTS + REFERENCES)}
    mass = {v: {"meaningful": 0.0, "total": 0.0} for v in VARIANTS}
    taught: list[int] = []
    clean_lexicon = Lexicon(inventory=inventory)
    # the word histogram each taught object was last given (for scoring only; the learners keep none)
    last_words: dict[str, dict[int, np.ndarray]] = {v: {} for v in VARIANTS + ("clean",)}
    curve: list[dict] = []
    for t, (j, strings) in enumerate(zip(order, heard)):
        segmenter.partial_fit(strings)
        words = [w for seg in segmenter.segmentations_[-len(strings):] for w in seg]
        for w in words:
            lexicon.add(w)
        kinds.nearest(lexicon.words)
        hist = {"voting": vote_histogram(words, lexicon, threshold=cfg.voting_threshold,
                                         size=capacity, grow=False),
                "exact": lexicon.histogram(words, size=capacity)}
        meaningful = np.zeros(capacity, dtype=bool)
        meaningful[:len(lexicon)] = [kinds.kind(w) != "meaningless" for w in lexicon.words]
        hist["clean"] = clean_lexicon.histogram([w for _, u in spoken[t] for w in u.words],
                                                size=capacity)
        for v in VARIANTS:
            mass[v]["meaningful"] += float(hist[v][meaningful].sum())
            mass[v]["total"] += float(hist[v].sum())
        for v in VARIANTS + REFERENCES:
            words_of = [] if v == "none" else [hist[v][None, :]]
            models[v].partial_fit([x[j:j + 1] for x in senses] + words_of)
            if v != "none":
                last_words[v][int(j)] = hist[v]
        taught.append(int(j))
        if (t + 1) % cfg.eval_every == 0 or t + 1 == cfg.n_objects:
            curve.append(_evaluate(cfg, t + 1, data, senses, models, lexicon, kinds, taught, test, mass,
                                   last_words))
            if progress is not None:
                progress(curve[-1])
    counts = {kd: sum(kinds.kind(w) == kd for w in lexicon.words) for kd in ("exact", "duplicate",
                                                                              "meaningless")}
    distinct_meanings = len({kinds.meaning(w) for w in lexicon.words} - {None})
    return {"curve": curve, "test_objects": test.tolist(), "order": order.tolist(),
            "word_capacity": capacity, "n_utterances": int(sum(len(s) for s in heard)),
            "lexicon": {"size": len(lexicon), **counts, "meanings": distinct_meanings,
                        "examples": list(lexicon.words[:40])},
            "measured_error_rate": float(np.mean([Levenshtein.distance(u.phonemes, h) / len(u.phonemes)
                                                  for step, hs in zip(spoken, heard)
                                                  for (_, u), h in zip(step, hs)]))}


def _evaluate(cfg, step, data, senses, models, lexicon, kinds, taught, test, mass, last_words) -> dict:
    seen = np.unique(taught)
    row = {"step": step, "lexicon_size": len(lexicon)}
    n = len(lexicon)
    kind_of = [kinds.kind(w) for w in lexicon.words]
    row["lexicon_exact"] = kind_of.count("exact")
    row["lexicon_duplicate"] = kind_of.count("duplicate")
    row["meaningful_share"] = (row["lexicon_exact"] + row["lexicon_duplicate"]) / n if n else 0.0
    row["exact_share"] = row["lexicon_exact"] / n if n else 0.0
    for v, model in models.items():
        # Eq. 1 for the objects taught, from everything each was given (its senses and words)
        words_of = [] if v == "none" else [np.vstack([last_words[v][int(j)] for j in seen])]
        labels = model.predict([x[seen] for x in senses] + words_of)
        row[f"accuracy_{v}"] = categorization_accuracy(data.labels[seen], labels)
        if v in REFERENCES:
            continue
        row[f"histogram_meaningful_share_{v}"] = (mass[v]["meaningful"] / mass[v]["total"]
                                                  if mass[v]["total"] else 0.0)
        # Eq. 2 from what the robot sees (the visual sense) for the held-out objects
        query = [senses[0][test], None, None, None]
        theta = model.transform(query)
        beta_w, counts = _word_block(model)
        for name, p in (("plain", theta @ beta_w),
                        ("tfidf", tfidf_word_probabilities(theta, beta_w, counts))):
            said = recall_words(p[:, :n], cfg.A)
            suitable = function = total = 0
            for obj, mask in zip(test, said):
                good = kinds.content[int(data.labels[obj])]
                for i in np.flatnonzero(mask):
                    meaning = kinds.meaning(lexicon.words[i])
                    total += 1
                    suitable += meaning in good
                    function += meaning in kinds.function
            row[f"inferred_suitable_{v}_{name}"] = suitable / total if total else 0.0
            row[f"inferred_function_{v}_{name}"] = function / total if total else 0.0
            row[f"inferred_words_{v}_{name}"] = total / len(test)
    return row
