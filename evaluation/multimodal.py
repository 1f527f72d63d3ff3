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

from dataclasses import dataclass, field

import numpy as np

from graspling.errors import InvalidInput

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


def make_multimodal_objects(n_objects: int = 50, seed: int = 0, *, visual_bins: int = 500,
                            audio_bins: int = 50, haptic_bins: int = 15, n_views: int = 36,
                            features_per_view: int = 30, n_frames: int = 200, n_taxels: int = 162,
                            n_grasps: int = 5, words_per_description: int = 6,
                            object_variation: float = 10.0, noise: float = 0.7) -> MultimodalObjectSet:
    """Generate the object set (deterministic from ``seed``).

    Parameters
    ----------
    n_objects : int, spread over the 11 categories (at least 11)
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
    n_cat = len(CATEGORIES)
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
    for _, _, _, _, words in CATEGORIES:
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
        _, v, a, h, cat_words = CATEGORIES[c]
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
                               category_names=tuple(c[0] for c in CATEGORIES),
                               lexicon=tuple(lexicon), descriptions=tuple(descriptions),
                               seed=seed, sizes=sizes)
