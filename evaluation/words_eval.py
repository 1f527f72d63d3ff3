"""The experiments of ``graspling words-eval``: words found in speech with recognition errors.

* Segmentation (word paper Sect. III; the issue's Must-show): teacher
  utterances through the recognition channel at several phoneme error rates,
  the 1-best strings segmented by NPYLM, boundary precision / recall / F and
  token F of the Viterbi segmentation against the true word boundaries
  projected onto each string, and F along the sweeps at one error rate.
* Word selection (word paper Sect. IV-V, Eq. 11-12, Fig. 7-9, Table I): for
  (N, L) in (1, 1), (10, 1), (1, 20), (10, 20), N-best strings x L sampled
  segmentations per utterance, the candidate chosen per utterance by an MLDA
  learned on the other objects; mean Levenshtein distance of the chosen
  phoneme strings to the spoken ones, number of distinct words, and
  categorisation accuracy of MLDA with the selected words, beside the same
  MLDA with the clean (spoken) words and with no words at all. The selected
  words are also scored through edit-distance voting (long-term paper
  Algorithm 3). Candidates are scored by ``selection_score`` ("base": Eq. 11
  with each category's word distribution a Dirichlet process over phoneme
  strings whose base measure is the NPYLM's spelling model, see
  :func:`~graspling.concepts.word_voting.select_words`) and, for comparison,
  by the other scores in ``compare_scores`` ("likelihood": Eq. 11 with the
  MLDA's own smoothing, as written).

The object set of the selection experiment is one where the words matter:
the synthetic objects (:func:`~graspling.evaluation.multimodal.make_multimodal_objects`)
with more background in every perceptual histogram (``sense_noise``), objects
varying more within a category (``object_variation``) and two senses
(``senses``: sight and touch, as a robot that has not shaken the objects).
There categorisation from the senses alone is about 0.5 and with the clean
words about 0.7 (development seed); on the default object set the senses
alone already reach 0.88 and words add nothing.

Splits: settings were chosen on the development seed (``DEV_SEED``); the
command reports on the seed it is given (default ``TEST_SEED``), whose
utterances, recognition errors and objects are all different.

Where this departs from the word paper: the NPYLM is learned from the 1-best
strings of all utterances (``selection_sweeps`` sweeps) and each of the N
hypotheses is then segmented L times by sampling from it, the model fixed;
learning it from all N x (near-duplicate) hypotheses would count every
utterance N times and make whole phrases words. The MLDA of step 3-i sees
each other object's candidates as their mean histogram; ``selection_rounds``
repeats step 3 with the other objects' selections in their place (the paper
makes one pass). Word selection needs a phoneme error rate and N-best; the
error rate used is ``selection_error_rate`` (0.2 by default).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from rapidfuzz.distance import Levenshtein

from graspling.concepts.clustering_metrics import categorization_accuracy
from graspling.concepts.mlda import MLDA
from graspling.concepts.npylm import NPYLM
from graspling.concepts.word_voting import Lexicon, select_words, vote_histogram
from graspling.config import StageConfig, require_positive
from graspling.errors import InvalidConfig

from .multimodal import make_multimodal_objects
from .speech import (ChannelConfig, RecognitionChannel, segmentation_scores, speak_about,
                     teacher_corpus)

DEV_SEED = 0
TEST_SEED = 1
CONDITIONS = ((1, 1), (10, 1), (1, 20), (10, 20))


@dataclass(frozen=True)
class WordsEvalConfig(StageConfig):
    """Settings of ``graspling words-eval`` (chosen on the development seed)."""

    n_utterances: int = 1000
    error_rates: tuple = (0.0, 0.1, 0.2, 0.3)
    sweeps: int = 200
    curve_rate: float = 0.1
    curve_every: int = 25
    max_word_length: int = 12
    # word selection
    n_objects: int = 50
    utterances_per_object: int = 6
    senses: tuple = ("visual", "haptic")
    sense_noise: float = 0.75
    object_variation: float = 5.0
    selection_error_rate: float = 0.2
    n_best: int = 10
    conditions: tuple = CONDITIONS
    selection_sweeps: int = 200
    mlda_iter: int = 100
    mlda_trials: int = 10
    transform_iter: int = 30
    sense_weight: int = 200
    word_weight: int = 100
    word_pi: float = 0.1
    voting_threshold: float = 0.5
    selection_score: str = "base"             # the one plotted
    compare_scores: tuple = ("likelihood",)   # Eq. 11 with the MLDA's smoothing, as written
    concentration: float = 100.0
    selection_rounds: int = 3

    def validate(self) -> None:
        require_positive("WordsEvalConfig", n_utterances=self.n_utterances, sweeps=self.sweeps,
                         curve_every=self.curve_every, max_word_length=self.max_word_length,
                         n_objects=self.n_objects, utterances_per_object=self.utterances_per_object,
                         n_best=self.n_best, selection_sweeps=self.selection_sweeps,
                         mlda_iter=self.mlda_iter, mlda_trials=self.mlda_trials,
                         sense_weight=self.sense_weight, word_weight=self.word_weight,
                         selection_rounds=self.selection_rounds)
        if not self.concentration > 0 or not self.word_pi > 0:
            raise InvalidConfig("WordsEvalConfig: concentration and word_pi must be > 0")
        if not 0.0 <= self.sense_noise < 1.0 or not self.object_variation > 0:
            raise InvalidConfig("WordsEvalConfig: sense_noise in [0, 1), object_variation > 0")
        from .multimodal import MODALITIES

        if not self.senses or any(m not in MODALITIES[:3] for m in self.senses) \
                or len(set(self.senses)) != len(self.senses):
            raise InvalidConfig(f"WordsEvalConfig.senses: distinct names among {MODALITIES[:3]}")
        if any(not 0.0 <= r <= 0.9 for r in (*self.error_rates, self.selection_error_rate)):
            raise InvalidConfig("WordsEvalConfig: error rates must lie in [0, 0.9]")
        from graspling.concepts.word_voting import SCORES

        if any(sc not in SCORES for sc in (self.selection_score, *self.compare_scores)):
            raise InvalidConfig(f"WordsEvalConfig: selection scores must be among {SCORES}")
        if any(n < 1 or n > self.n_best or l < 1 for n, l in self.conditions):
            raise InvalidConfig("WordsEvalConfig.conditions: (N, L) with 1 <= N <= n_best, L >= 1")


def _boundaries(words: list[str]) -> list[int]:
    return np.cumsum([len(w) for w in words])[:-1].astype(int).tolist()


def segmentation_experiment(cfg: WordsEvalConfig, seed: int, error_rate: float,
                            curve: bool = False) -> dict:
    """NPYLM on the 1-best strings of ``n_utterances`` teacher utterances at one error rate."""
    corpus = teacher_corpus(cfg.n_utterances, seed)
    channel = RecognitionChannel(ChannelConfig(error_rate=error_rate, n_best=1))
    rng = np.random.default_rng([seed, int(round(error_rate * 1000))])
    hyps = [channel.recognise(u, rng)[0] for u in corpus]
    texts = [h.phonemes for h in hyps]
    truth = [h.boundaries for h in hyps]
    lengths = [len(t) for t in texts]
    measured_per = float(np.mean([Levenshtein.distance(u.phonemes, t) / len(u.phonemes)
                                  for u, t in zip(corpus, texts)]))
    model = NPYLM(max_word_length=cfg.max_word_length, n_iter=0, random_state=seed).fit(texts)

    def score() -> dict:
        s = segmentation_scores([_boundaries(w) for w in model.segment(texts)], truth, lengths)
        return {"boundary_precision": s.boundary_precision, "boundary_recall": s.boundary_recall,
                "boundary_f": s.boundary_f, "token_f": s.token_f}

    trace = []
    done = 0
    while done < cfg.sweeps:
        step = min(cfg.curve_every if curve else cfg.sweeps, cfg.sweeps - done)
        model.sweep(step)
        done += step
        if curve:
            trace.append({"sweeps": done, **score()})
    result = {"error_rate": error_rate, "measured_error_rate": measured_per, **score(),
              "mean_length": float(np.mean(lengths)), "sweeps": cfg.sweeps,
              "discount": model.discount_.tolist(), "strength": model.strength_.tolist(),
              "poisson_lambda": model.poisson_lambda_,
              "examples": [{"heard": t, "segmented": w} for t, w in
                           zip(texts[:5], model.segment(texts[:5]))]}
    if curve:
        result["curve"] = trace
    return result


def _mlda(cfg: WordsEvalConfig, n_categories: int, seed: int, words: bool = True) -> MLDA:
    weights = [cfg.sense_weight] * len(cfg.senses) + ([cfg.word_weight] if words else [])
    pi = [1.0] * len(cfg.senses) + ([cfg.word_pi] if words else [])
    return MLDA(n_components=n_categories, n_iter=cfg.mlda_iter, transform_iter=cfg.transform_iter,
                weights=weights, pi=pi, random_state=seed)


def _accuracy(cfg: WordsEvalConfig, data, words: np.ndarray | None, seed: int) -> float:
    senses = [data.histograms[m] for m in cfg.senses]
    if words is not None:
        # the words of the histograms only: a lexicon column nobody uses carries only its prior,
        # and thousands of them (every candidate's words) would merge the categories
        words = words[:, words.sum(axis=0) > 0]
    accs = []
    for t in range(cfg.mlda_trials):
        if words is None:
            model = _mlda(cfg, data.n_categories, 1000 * seed + t, words=False).fit(senses)
        else:
            model = _mlda(cfg, data.n_categories, 1000 * seed + t).fit(senses + [words])
        accs.append(categorization_accuracy(data.labels, model.labels_))
    return float(np.mean(accs))


def _score_selection(cfg, data, senses, candidates, true_text, seed, score, base) -> dict:
    # the model of step 3-i sees the other objects only: at most one category per object
    k = min(data.n_categories, data.n_objects - 1)
    selection = select_words(candidates, senses, lambda: _mlda(cfg, k, seed), score=score,
                             base=base, concentration=cfg.concentration,
                             n_rounds=cfg.selection_rounds)
    chosen_words = [[cand_list[c] for cand_list, c in zip(candidates[j], selection.chosen[j])]
                    for j in range(data.n_objects)]
    chosen_text = ["".join(words) for obj in chosen_words for words in obj]
    dist = [Levenshtein.distance(a, b) for a, b in zip(chosen_text, true_text)]
    selected = selection.histograms
    # edit-distance voting of the selected words (Algorithm 3) over their lexicon
    flat = [[w for words in obj for w in words] for obj in chosen_words]
    vote_lex = Lexicon(w for words in flat for w in words)
    voted = np.vstack([vote_histogram(words, vote_lex, threshold=cfg.voting_threshold,
                                      size=len(vote_lex), grow=False) for words in flat])
    n_words = [len(words) for obj in chosen_words for words in obj]
    return {"levenshtein_mean": float(np.mean(dist)),
            "words_per_utterance": float(np.mean(n_words)),
            "changes_per_round": list(selection.changes),
            "distinct_words": int((selected.sum(axis=0) > 0).sum()),
            "accuracy": _accuracy(cfg, data, selected, seed),
            "accuracy_with_voting": _accuracy(cfg, data, voted, seed)}


def selection_experiment(cfg: WordsEvalConfig, seed: int) -> dict:
    """Word selection in every (N, L) condition, with the clean words and no words beside it."""
    data = make_multimodal_objects(cfg.n_objects, seed=seed, noise=cfg.sense_noise,
                                   object_variation=cfg.object_variation)
    spoken = speak_about(data.descriptions, cfg.utterances_per_object, seed + 7)
    channel = RecognitionChannel(ChannelConfig(error_rate=cfg.selection_error_rate, n_best=cfg.n_best))
    rng = np.random.default_rng([seed, 11])
    hyps = [channel.recognise(u, rng) for _, u in spoken]
    owner = np.array([j for j, _ in spoken])
    senses = [data.histograms[m] for m in cfg.senses]

    clean_lex = Lexicon()
    rows = [clean_lex.histogram(u.words) for _, u in spoken]
    clean = np.zeros((data.n_objects, len(clean_lex)))
    for j, h in zip(owner, rows):
        clean[j, :len(h)] += h
    out = {"clean_words": {"accuracy": _accuracy(cfg, data, clean, seed),
                           "distinct_words": int((clean.sum(axis=0) > 0).sum())},
           "no_words": {"accuracy": _accuracy(cfg, data, None, seed)},
           "one_best_error_rate": float(np.mean([Levenshtein.distance(u.phonemes, h[0].phonemes)
                                                 / len(u.phonemes) for (_, u), h in zip(spoken, hyps)])),
           "truth_in_n_best": float(np.mean([u.phonemes in [x.phonemes for x in h]
                                             for (_, u), h in zip(spoken, hyps)])),
           "conditions": {}}
    for n_best, n_seg in cfg.conditions:
        strings = [[x.phonemes for x in h[:n_best]] for h in hyps]
        # the language model is learned from what was heard (the 1-best strings); each of the N
        # hypotheses is then segmented L times by sampling from it (step 2)
        model = NPYLM(max_word_length=cfg.max_word_length, n_iter=cfg.selection_sweeps,
                      random_state=[seed, n_best, n_seg]).fit([ss[0] for ss in strings])
        candidates: list[list[list[list[str]]]] = [[] for _ in range(data.n_objects)]
        for u_index, ss in enumerate(strings):
            samples = model.sample_segmentations_of(ss, n_seg)
            candidates[owner[u_index]].append([seg for per in samples for seg in per])
        true_text = [u.phonemes for _, u in spoken]       # spoken is in object order
        by_score = {}
        for score in (cfg.selection_score, *[c for c in cfg.compare_scores if c != cfg.selection_score]):
            by_score[score] = _score_selection(cfg, data, senses, candidates, true_text, seed, score,
                                               model.base_probability)
        out["conditions"][f"{n_best},{n_seg}"] = {
            "N": n_best, "L": n_seg, "candidates_per_utterance": n_best * n_seg,
            **by_score[cfg.selection_score], "score": cfg.selection_score, "by_score": by_score}
    return out
