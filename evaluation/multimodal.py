"""A seeded synthetic multimodal object set, in the spirit of the online MLDA paper's 50 objects.

The paper's robot saw 50 everyday objects in 11 categories and described each
with visual (DSIFT, 500 words), auditory (MFCC, 50), haptic (15) and word
histograms. Some categories look alike but sound or feel different (plastic
bottles and shampoo sound alike; yarn and plushies feel alike), which is what
makes the senses and the words matter. This generator builds such a set
without the simulator: each category draws its visual, auditory and haptic
distributions from a few shared prototypes, objects vary around them, and a
simulated teacher describes each object in a few words drawn from its
category's name, its attributes (hard/soft, makes a sound or not), a random
colour and function words.

The data are synthetic: accuracies on them are not comparable number for
number with the paper's, only in their trends.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass, field

import numpy as np

from graspling.concepts.clustering_metrics import categorization_accuracy
from graspling.concepts.mlda import MLDA
from graspling.concepts.online_mlda import INITS, OnlineMLDA
from graspling.concepts.pf_mlda import EVIDENCES, PFoMLDA
from graspling.concepts.word_recall import recall_words, tfidf_word_probabilities, word_precision_recall
from graspling.config import StageConfig, require_positive
from graspling.errors import InvalidConfig, InvalidInput
from graspling.perception.haptic import arctan_model, fit_arctan  # noqa: F401  (re-exported)
from .parallel import child_seeds
from .reporting import save_figure  # noqa: F401  (re-exported: the figures of mlda-eval and acquire)

MODALITIES = ("visual", "audio", "haptic", "words")

#: (name, visual prototype, sound prototype, haptic prototype, category words)
CATEGORIES: tuple[tuple[str, int, int, int, tuple[str, ...]], ...] = (
    ("plastic bottle", 0, 0, 0, ("plastic", "bottle", "drink")),
    ("glass bottle", 0, 1, 1, ("glass", "bottle", "juice")),
    ("shampoo", 1, 0, 2, ("shampoo", "refill")),
    ("spray can", 2, 2, 1, ("spray", "can", "cleaner")),
    ("noodle", 2, 3, 3, ("noodle", "cup", "food")),
    ("chips", 3, 3, 4, ("chips", "snack", "bag")),
    ("cookie", 4, 4, 5, ("cookie", "biscuit", "box")),
    ("yarn", 5, 5, 6, ("yarn", "wool")),
    ("plushie", 6, 5, 6, ("plushie", "animal", "bear")),
    ("rattle", 6, 6, 7, ("rattle", "toy", "bell")),
    ("tea can", 7, 5, 1, ("tea", "can", "metal")),
)
SOFT_HAPTICS = {2, 4, 6}
SILENT_SOUNDS = {5}
COLOURS = ("red", "blue", "green", "yellow", "white", "black", "pink", "brown")
FUNCTION_WORDS = ("this", "is", "a", "it")


@dataclass(frozen=True)
class MultimodalObjectSet:
    """Histograms of every object in every modality, with ground truth.

    Attributes
    ----------
    histograms : dict modality -> (n_objects, W_m) float array
    labels : (n_objects,) true category index
    category_names : names of the categories
    lexicon : the words, in the column order of ``histograms["words"]``
    descriptions : the words the teacher used for each object
    """

    histograms: dict[str, np.ndarray]
    labels: np.ndarray
    category_names: tuple[str, ...]
    lexicon: tuple[str, ...]
    descriptions: tuple[tuple[str, ...], ...]
    seed: int = 0
    sizes: dict[str, int] = field(default_factory=dict)

    @property
    def n_objects(self) -> int:
        return int(self.labels.shape[0])

    @property
    def n_categories(self) -> int:
        return len(self.category_names)

    def as_list(self, with_words=None, *, objects=None, drop: tuple[str, ...] = ()) -> list:
        """Histograms in :data:`MODALITIES` order, for the MLDA learners.

        Parameters
        ----------
        with_words : boolean mask or index array, optional
            Objects whose words are kept; the others get an empty word
            histogram (no words given). Default: all keep their words.
        objects : index array, optional
            Subset and order of objects.
        drop : modalities to give as ``None`` (not observed for any object)
        """
        words = self.histograms["words"].copy()
        if with_words is not None:
            keep = np.zeros(self.n_objects, dtype=bool)
            keep[np.asarray(with_words)] = True
            words[~keep] = 0.0
        out = []
        for name in MODALITIES:
            h = words if name == "words" else self.histograms[name]
            if objects is not None:
                h = h[np.asarray(objects)]
            out.append(None if name in drop else h)
        return out

    def grounded_words(self) -> np.ndarray:
        """(n_objects, n_words) bool: the words used to describe each object."""
        return self.histograms["words"] > 0


def _spread(objects: int, categories: int) -> np.ndarray:
    base = np.full(categories, objects // categories)
    base[: objects % categories] += 1
    return base


def make_multimodal_objects(n_objects: int = 50, seed: int = 0, *, n_categories: int | None = None,
                            visual_bins: int = 500,
                            audio_bins: int = 50, haptic_bins: int = 15, n_views: int = 36,
                            features_per_view: int = 30, n_frames: int = 200, n_taxels: int = 162,
                            n_grasps: int = 5, words_per_description: int = 6,
                            object_variation: float = 10.0, noise: float = 0.7) -> MultimodalObjectSet:
    """Generate the object set (deterministic from ``seed``).

    Parameters
    ----------
    n_objects : int, spread over the categories (at least one each)
    n_categories : int, optional
        Use the first this many of the 11 :data:`CATEGORIES` (default: all); the
        lexicon holds the words of those only
    visual_bins, audio_bins, haptic_bins : codebook sizes (paper: 500, 50, 15)
    n_views, features_per_view : visual words per object = their product
    n_frames : sound frames kept per shake; n_taxels, n_grasps : haptic features
    words_per_description : mean number of words the teacher says
    object_variation : Dirichlet concentration of an object around its category
        (smaller: objects of one category differ more)
    noise : share of every perceptual histogram drawn from a background
        distribution common to all objects

    Examples
    --------
    >>> data = make_multimodal_objects(seed=3)
    >>> data.n_objects, data.n_categories, data.histograms["haptic"].shape
    (50, 11, (50, 15))
    """
    n_cat = len(CATEGORIES) if n_categories is None else int(n_categories)
    if not 1 <= n_cat <= len(CATEGORIES):
        raise InvalidInput(f"n_categories must lie in [1, {len(CATEGORIES)}], got {n_categories}")
    categories = CATEGORIES[:n_cat]
    if n_objects < n_cat:
        raise InvalidInput(f"need at least {n_cat} objects (one per category), got {n_objects}")
    rng = np.random.default_rng(seed)
    sizes = {"visual": visual_bins, "audio": audio_bins, "haptic": haptic_bins}

    def prototypes(n: int, bins: int) -> np.ndarray:
        return rng.dirichlet(np.full(bins, 0.15), size=n)

    protos = {"visual": prototypes(8, visual_bins), "audio": prototypes(7, audio_bins),
              "haptic": prototypes(8, haptic_bins)}
    background = {m: rng.dirichlet(np.ones(b)) for m, b in sizes.items()}
    totals = {"visual": n_views * features_per_view, "audio": n_frames, "haptic": n_taxels * n_grasps}

    lexicon: list[str] = []
    for _, _, _, _, words in categories:
        lexicon.extend(w for w in words if w not in lexicon)
    lexicon.extend(["hard", "soft", "sound", "quiet"])
    lexicon.extend(COLOURS)
    lexicon.extend(FUNCTION_WORDS)
    index = {w: i for i, w in enumerate(lexicon)}

    labels = np.repeat(np.arange(n_cat), _spread(n_objects, n_cat))
    hist = {m: np.zeros((n_objects, b)) for m, b in sizes.items()}
    hist["words"] = np.zeros((n_objects, len(lexicon)))
    descriptions = []
    for j, c in enumerate(labels):
        _, v, a, h, cat_words = categories[c]
        for m, p in (("visual", v), ("audio", a), ("haptic", h)):
            proto = rng.dirichlet(object_variation * protos[m][p] + 1e-3)
            mix = (1.0 - noise) * proto + noise * background[m]
            hist[m][j] = rng.multinomial(totals[m], mix / mix.sum())
        pool = list(cat_words) + ["soft" if h in SOFT_HAPTICS else "hard",
                                  "quiet" if a in SILENT_SOUNDS else "sound"]
        colour = COLOURS[rng.integers(len(COLOURS))]
        n_words = max(2, int(rng.poisson(words_per_description)))
        said = []
        for _ in range(n_words):
            r = rng.random()
            if r < 0.6:
                said.append(pool[rng.integers(len(pool))])
            elif r < 0.75:
                said.append(colour)
            else:
                said.append(FUNCTION_WORDS[rng.integers(len(FUNCTION_WORDS))])
        for w in said:
            hist["words"][j, index[w]] += 1.0
        descriptions.append(tuple(said))
    sizes["words"] = len(lexicon)
    return MultimodalObjectSet(histograms=hist, labels=labels,
                               category_names=tuple(c[0] for c in categories),
                               lexicon=tuple(lexicon), descriptions=tuple(descriptions),
                               seed=seed, sizes=sizes)


def load_object_set(path) -> MultimodalObjectSet:
    """Read the ``histograms.npz`` written by ``graspling acquire`` as an object set.

    Raises
    ------
    InvalidInput
        The file is missing or lacks one of the four histograms, labels or names.
    """
    from pathlib import Path

    path = Path(path)
    try:
        data = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise InvalidInput(f"cannot read the object set {path}: {exc}") from exc
    needed = ("visual", "audio", "haptic", "words", "labels", "lexicon", "categories")
    missing = [k for k in needed if k not in data.files]
    if missing:
        raise InvalidInput(f"{path} lacks {missing} (expected the output of graspling acquire)")
    hist = {m: np.asarray(data[m], dtype=np.float64) for m in MODALITIES}
    lexicon = tuple(str(w) for w in data["lexicon"])
    descriptions = tuple(tuple(w for i, w in enumerate(lexicon) for _ in range(int(row[i])))
                         for row in hist["words"])
    return MultimodalObjectSet(histograms=hist, labels=np.asarray(data["labels"], dtype=np.int64),
                               category_names=tuple(str(c) for c in data["categories"]),
                               lexicon=lexicon, descriptions=descriptions, seed=-1,
                               sizes={m: int(h.shape[1]) for m, h in hist.items()})


def fit_config_to(cfg: "MLDAEvalConfig", data: MultimodalObjectSet) -> "MLDAEvalConfig":
    """The experiment settings adapted to an object set of another size (K, word counts)."""
    n = data.n_objects
    counts = tuple(sorted({min(w, n) for w in cfg.word_counts}))
    snapshots = tuple(sorted({min(s, n) for s in cfg.mds_snapshots}))
    return cfg.replace(n_objects=n, n_categories=data.n_categories, word_counts=counts,
                       mds_snapshots=snapshots, forgetting_words=min(cfg.forgetting_words, n),
                       mds_words=min(cfg.mds_words, n))


# ---------------------------------------------------------------------------
# The experiments of Sect. 5.3-5.5 of the online MLDA paper on this object set
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class MLDAEvalConfig(StageConfig):
    """Settings of ``graspling mlda-eval`` (paper values where it has them)."""

    n_objects: int = 50
    n_categories: int = 11                      # K = 11 (Sect. 5.1)
    trials: int = 5                             # the paper averages 100 trials
    weights: tuple = (200, 200, 200, 50)        # tokens per object: visual, audio, haptic, words
    alpha: float = 1.0
    pi: float = 1.0
    batch_iter: int = 200
    batch_init: int = 1                         # MLDA restarts kept by likelihood (n_init)
    online_iter: int = 50
    transform_iter: int = 30
    # lambda of the online learner. The paper's best fixed value on its robot's data is 0.1;
    # 0.02 was chosen on the synthetic sets (seeds 0-4, both alpha 1 / pi 1 and alpha 5 / pi 0.1)
    # as the value of {0, 0.02, 0.05, 0.1} with the smallest largest gap to batch MLDA (0 and
    # 0.02 tied within half a point; the one nearer the paper's kept). At 0.1 the counts hold
    # about 10 objects' worth against the visual prior's 500 pseudo-counts per category: 7-15
    # points under batch with pi = 1 (see concepts.online_mlda, and the forgetting experiment)
    forgetting_factor: float = 0.02
    n_particles: int = 30
    # what reweights PFoMLDA's particles and how its particles start an object (see
    # concepts.pf_mlda): the paper's word predictions; "all" with "mixture" ties the best fixed
    # lambda on the synthetic set's held-out seeds and falls far below it on acquired objects
    pf_evidence: str = "words"
    pf_init: str = "sequential"
    # where PFoMLDA's particles draw their forgetting factors from (uniform, and jittered
    # within it): the class's default, all of [0, 1]; (0, 0) pins every particle at lambda 0,
    # leaving the filter to select among the particles' alphas and draws only
    pf_forgetting_range: tuple = (0.0, 1.0)
    word_counts: tuple = (5, 20, 35, 50)        # objects given words (Fig. 11-12)
    forgetting_factors: tuple = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)
    forgetting_words: int = 15                  # Sect. 5.4: words on 15 objects
    forgetting_every: int = 5                   # evaluate every this many learned objects
    threshold_step: float = 0.01                # A grid (the paper: 0.001)
    mds_snapshots: tuple = (1, 10, 25, 50)
    mds_words: int = 35
    vb_iter: int = 10                           # VB LDA passes (scikit-learn's default)

    def validate(self) -> None:
        require_positive("MLDAEvalConfig", n_objects=self.n_objects, trials=self.trials,
                         batch_iter=self.batch_iter, batch_init=self.batch_init,
                         online_iter=self.online_iter,
                         transform_iter=self.transform_iter, n_particles=self.n_particles,
                         forgetting_every=self.forgetting_every, threshold_step=self.threshold_step)
        if self.n_objects < self.n_categories:
            raise InvalidConfig("MLDAEvalConfig: need at least one object per category")
        if any(not 0 <= w <= self.n_objects for w in self.word_counts):
            raise InvalidConfig("MLDAEvalConfig.word_counts must lie in [0, n_objects]")
        if any(not 0.0 <= f <= 1.0 for f in self.forgetting_factors):
            raise InvalidConfig("MLDAEvalConfig.forgetting_factors must lie in [0, 1]")
        if self.pf_evidence not in EVIDENCES:
            raise InvalidConfig(f"MLDAEvalConfig.pf_evidence must be one of {EVIDENCES}, got {self.pf_evidence!r}")
        if self.pf_init not in INITS:
            raise InvalidConfig(f"MLDAEvalConfig.pf_init must be one of {INITS}, got {self.pf_init!r}")
        try:
            low_high = tuple(self.pf_forgetting_range)
        except TypeError:                       # a single number
            low_high = ()
        if (len(low_high) != 2 or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                          for v in low_high)
                or not 0.0 <= low_high[0] <= low_high[1] <= 1.0):
            raise InvalidConfig("MLDAEvalConfig.pf_forgetting_range must be (low, high) with "
                                f"0 <= low <= high <= 1, got {self.pf_forgetting_range!r}")
        if self.pf_evidence == "all" and self.pf_init == "random":
            # as PFoMLDA refuses it, but before any trial has run
            raise InvalidConfig('MLDAEvalConfig: pf_evidence="all" needs pf_init "sequential", '
                                '"object" or "mixture" ("random" gives the object no score)')


def _learners(cfg: MLDAEvalConfig, seed: int) -> dict:
    common = dict(n_components=cfg.n_categories, pi=cfg.pi, weights=cfg.weights,
                  transform_iter=cfg.transform_iter, modality_names=MODALITIES, random_state=seed)
    return {
        "gibbs_batch": lambda: MLDA(alpha=cfg.alpha, n_iter=cfg.batch_iter, n_init=cfg.batch_init, **common),
        "gibbs_online": lambda: OnlineMLDA(alpha=cfg.alpha, n_iter=cfg.online_iter,
                                           forgetting_factor=cfg.forgetting_factor, **common),
        "pfomlda": lambda: PFoMLDA(n_particles=cfg.n_particles, n_iter=cfg.online_iter,
                                   evidence=cfg.pf_evidence, init=cfg.pf_init,
                                   forgetting_range=tuple(float(v) for v in cfg.pf_forgetting_range),
                                   **common),
    }


def _vb_labels(X: list, k: int, seed: int, max_iter: int = 10, weights=None, alpha: float | None = None,
               pi: float | None = None) -> np.ndarray:
    """scikit-learn's VB LDA on the concatenated histograms, each modality given the same
    per-object token weight as the Gibbs learners (so the comparison is of inference, not of input).
    """
    from sklearn.decomposition import LatentDirichletAllocation

    from graspling.concepts.mlda import _integer_counts

    weights = [None] * len(X) if weights is None else list(weights)
    parts = [(_integer_counts(np.asarray(x, dtype=np.float64), w) if w is not None else np.asarray(x))
             for x, w in zip(X, weights)]
    lda = LatentDirichletAllocation(n_components=k, learning_method="batch", max_iter=max_iter,
                                    doc_topic_prior=alpha, topic_word_prior=pi, random_state=seed)
    return lda.fit_transform(np.hstack(parts)).argmax(axis=1)


def majority_share(labels) -> float:
    """The accuracy a constant predictor gets under Hungarian matching: the largest category's share."""
    labels = np.asarray(labels)
    return float(np.bincount(labels).max() / labels.size)


def _fit_batch(model, X: list):
    """Batch fit on ``X``; a modality with no count at all (no words given yet) is left out.

    Returns the model and the indices of the modalities it was fitted on.
    """
    keep = [i for i, x in enumerate(X) if np.asarray(x).any()]
    if len(keep) == len(X):
        return model.fit(X), keep
    weights = model.weights
    if weights is not None and not np.isscalar(weights):
        model.set_params(weights=tuple(weights[i] for i in keep))
    names = model.modality_names
    if names is not None:
        model.set_params(modality_names=tuple(names[i] for i in keep))
    return model.fit([X[i] for i in keep]), keep


def _learn_online(model, X: list, order: np.ndarray):
    for j in order:
        model.partial_fit([x[j:j + 1] for x in X])
    return model


def accuracy_vs_words_trial(data: MultimodalObjectSet, cfg: MLDAEvalConfig, trial_seed: int) -> dict:
    """One trial of Sect. 5.3: every method, every number of objects given words."""
    rng = np.random.default_rng(trial_seed)
    word_order = rng.permutation(data.n_objects)
    order = rng.permutation(data.n_objects)
    out: dict = {}
    for n_words in cfg.word_counts:
        X = data.as_list(word_order[:n_words])
        learners = _learners(cfg, trial_seed)
        labels = {"vb_batch": _vb_labels(X, cfg.n_categories, trial_seed, cfg.vb_iter, cfg.weights),
                  "gibbs_batch": learners["gibbs_batch"]().fit(X).labels_,
                  "gibbs_online": _learn_online(learners["gibbs_online"](), X, order).predict(X),
                  "pfomlda": _learn_online(learners["pfomlda"](), X, order).predict(X)}
        out[n_words] = {name: {"accuracy": categorization_accuracy(data.labels, lab),
                               "labels": lab.tolist()} for name, lab in labels.items()}
    return out


def forgetting_trial(data: MultimodalObjectSet, cfg: MLDAEvalConfig, trial_seed: int) -> dict:
    """One trial of Sect. 5.4: accuracy on all objects while learning one by one (Fig. 14)."""
    rng = np.random.default_rng(trial_seed)
    X = data.as_list(rng.permutation(data.n_objects)[:cfg.forgetting_words])
    order = rng.permutation(data.n_objects)
    checkpoints = sorted({1, *range(cfg.forgetting_every, data.n_objects + 1, cfg.forgetting_every),
                          data.n_objects})
    learners = _learners(cfg, trial_seed)
    curves: dict[str, list[float]] = {}

    def run_online(model, name):
        accs, seen = [], 0
        for n in checkpoints:
            _learn_online(model, X, order[seen:n])
            seen = n
            accs.append(categorization_accuracy(data.labels, model.predict(X)))
        curves[name] = accs

    for lam in cfg.forgetting_factors:
        run_online(learners["gibbs_online"]().set_params(forgetting_factor=lam), f"lambda={lam:.1f}")
    run_online(learners["gibbs_online"](), "gibbs_online")   # the configured online learner
    run_online(learners["pfomlda"](), "pfomlda")
    batch = []
    for n in checkpoints:
        if n < cfg.n_categories:   # K categories need at least K objects
            batch.append(float("nan"))
            continue
        model, keep = _fit_batch(learners["gibbs_batch"](), [x[order[:n]] for x in X])
        batch.append(categorization_accuracy(data.labels, model.predict([X[i] for i in keep])))
    curves["gibbs_batch"] = batch
    return {"checkpoints": checkpoints, "curves": curves}


def likelihood_trace(data: MultimodalObjectSet, cfg: MLDAEvalConfig, seed: int,
                     n_init: int | None = None) -> dict:
    """Batch MLDA restarts (all words given): the joint log-likelihood after every sweep of
    each, its final value and the accuracy it reaches, and the accuracy of the restart that
    selection by likelihood keeps, beside the mean over restarts."""
    n_init = max(cfg.batch_init, 5) if n_init is None else n_init
    X = data.as_list()
    curves, accs = [], []
    for restart_seed in child_seeds(seed, n_init):
        model = _learners(cfg, restart_seed)["gibbs_batch"]().set_params(n_init=1).fit(X)
        curves.append(model.log_likelihoods_[0])
        accs.append(categorization_accuracy(data.labels, model.labels_))
    curves = np.array(curves)
    best = int(np.argmax(curves[:, -1]))
    return {"log_likelihoods": curves.tolist(), "accuracy": accs, "best_init": best,
            "accuracy_selected": accs[best], "accuracy_mean": float(np.mean(accs)),
            "rank_correlation": float(_spearman(curves[:, -1], np.array(accs)))}


def _spearman(a: np.ndarray, b: np.ndarray) -> float:
    from scipy.stats import spearmanr

    if np.ptp(a) == 0 or np.ptp(b) == 0:
        return float("nan")
    return float(spearmanr(a, b).statistic)


def word_recall_trial(data: MultimodalObjectSet, cfg: MLDAEvalConfig, trial_seed: int) -> dict:
    """One trial of Sect. 5.5: words of held-out objects (one per category) from perception."""
    rng = np.random.default_rng(trial_seed)
    test = np.array([rng.choice(np.flatnonzero(data.labels == c)) for c in range(data.n_categories)])
    train = rng.permutation(np.setdiff1d(np.arange(data.n_objects), test))
    model = _learners(cfg, trial_seed)["gibbs_online"]()
    _learn_online(model, data.as_list(objects=train), np.arange(train.size))
    X_test = data.as_list(objects=test)
    theta = model.transform(X_test, ignore=["words"])
    beta_w = model.beta_[3]
    plain = theta @ beta_w
    lo, hi = model._offsets[3], model._offsets[4]
    tfidf = tfidf_word_probabilities(theta, beta_w, model.n_wk_[lo:hi].T)
    grounded = data.grounded_words()[test]
    grid = np.round(np.arange(0.0, 1.0 + 1e-9, cfg.threshold_step), 6)
    out = {"A": grid.tolist()}
    for name, p in (("plain", plain), ("tfidf", tfidf)):
        rows = [word_precision_recall(recall_words(p, A), grounded) for A in grid]
        out[name] = {"precision": [r.precision for r in rows], "recall": [r.recall for r in rows],
                     "n_estimated": [r.n_estimated for r in rows]}
        top = [[data.lexicon[i] for i in np.flatnonzero(recall_words(p[j], 0.5)[0])]
               for j in range(test.size)]
        out[name]["words_at_A_0.5"] = dict(zip([data.category_names[c] for c in data.labels[test]], top))
    function_words = [data.lexicon.index(w) for w in FUNCTION_WORDS if w in data.lexicon]
    out["function_word_share"] = {
        name: float(p[:, function_words].sum(axis=1).mean()) if function_words else 0.0
        for name, p in (("plain", plain), ("tfidf", tfidf))}
    return out


def mds_snapshots(data: MultimodalObjectSet, cfg: MLDAEvalConfig, seed: int) -> dict:
    """theta of every object at several points of online learning, mapped by MDS (Fig. 13)."""
    from sklearn.manifold import MDS

    rng = np.random.default_rng(seed)
    X = data.as_list(rng.permutation(data.n_objects)[:cfg.mds_words])
    order = rng.permutation(data.n_objects)
    model = _learners(cfg, seed)["gibbs_online"]()
    seen, frames = 0, []
    for n in cfg.mds_snapshots:
        n = min(n, data.n_objects)
        _learn_online(model, X, order[seen:n])
        seen = n
        theta = model.transform(X)
        # Euclidean distances between thetas (the default metric in every scikit-learn version)
        options = {"init": "classical_mds"} if "init" in inspect.signature(MDS).parameters else {}
        embedding = MDS(n_components=2, random_state=seed, n_init=1, **options).fit_transform(theta)
        frames.append({"n_learned": n, "xy": embedding,
                       "accuracy": categorization_accuracy(data.labels, theta.argmax(axis=1))})
    return {"frames": frames}
