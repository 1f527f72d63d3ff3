"""Concepts: open-ended category learners (incremental Naive Bayes, instance-based, MLDA, LM-LDA),
and words from phoneme strings (NPYLM segmentation, edit-distance voting, word selection).

They see histograms of visual words, never clouds, and follow scikit-learn's
estimator conventions (``fit``, ``partial_fit`` accepting new categories,
``predict``, ``predict_proba``, learned state ending in ``_``).
"""

from ._validation import UNKNOWN, HistogramError, LabelError, check_histograms, check_labels
from .instance_based import DISTANCES, InstanceBasedLearner, histogram_distances
from .naive_bayes import IncrementalNaiveBayes
from .mlda import MLDA, MissingModality, ModalityError
from .online_mlda import OnlineMLDA
from .pf_mlda import PFoMLDA
from .clustering_metrics import categorization_accuracy, concordance, match_categories
from .word_recall import recall_words, tfidf_word_probabilities, word_precision_recall
from .lmlda import LMLDA
from .phonemes import (EmptyUtterance, InventoryMismatch, PhonemeError, PhonemeInventory,
                       UnknownPhoneme)
from .npylm import NPYLM, OnlineNPYLM
from .word_voting import Lexicon, WordSelection, select_words, vote_histogram, voting_weight

__all__ = [
    "UNKNOWN",
    "HistogramError",
    "LabelError",
    "check_histograms",
    "check_labels",
    "IncrementalNaiveBayes",
    "InstanceBasedLearner",
    "DISTANCES",
    "histogram_distances",
    "MLDA",
    "OnlineMLDA",
    "PFoMLDA",
    "LMLDA",
    "ModalityError",
    "MissingModality",
    "categorization_accuracy",
    "concordance",
    "match_categories",
    "recall_words",
    "tfidf_word_probabilities",
    "word_precision_recall",
    "PhonemeInventory",
    "PhonemeError",
    "UnknownPhoneme",
    "EmptyUtterance",
    "InventoryMismatch",
    "NPYLM",
    "OnlineNPYLM",
    "Lexicon",
    "WordSelection",
    "select_words",
    "vote_histogram",
    "voting_weight",
]
